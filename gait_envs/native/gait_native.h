/* Native physics callbacks for gait_envs.
 *
 * MuJoCo callbacks are process-global, so nothing here keeps state: every
 * parameter is read from the mjModel passed in (site_user for contact points,
 * actuator gainprm/dynprm/biasprm for muscles, jnt_user for passive joint
 * moments).  Two models with different parameters can run side by side.
 */
#ifndef GAIT_NATIVE_H_
#define GAIT_NATIVE_H_

#include <mujoco/mujoco.h>

/* site_user[0] selects the contact law of a contact site. */
#define GAIT_CONTACT_NONE 0
#define GAIT_CONTACT_MARHEFKA_ORIN 1 /* Ch. 3, eqs. 3.9-3.13 (SLIP biped) */
#define GAIT_CONTACT_BOGERT 2        /* Ch. 4-6, eqs. 4.1/5.8 and 4.2/5.9 */

/* Number of mjData.userdata entries each contact site writes:
 * world-frame force on the foot (x, z) and the penetration depth. */
#define GAIT_CONTACT_OUT 3

/* Contact force of one point from its height, velocities and parameters.
 * params = site_user + 1.  Writes the force on the foot, in world x and z. */
void gait_contact_point(int kind, const mjtNum* params, mjtNum height,
                        mjtNum vel_x, mjtNum vel_z, mjtNum out[GAIT_CONTACT_OUT]);

/* Same, plus the velocity derivatives of the force on the foot, d[0] = dF_x/dv_x and
 * d[1] = dF_z/dv_z, for the stiffness filter. */
void gait_contact_point_deriv(int kind, const mjtNum* params, mjtNum height, mjtNum vel_x,
                              mjtNum vel_z, mjtNum out[GAIT_CONTACT_OUT], mjtNum deriv[2]);

/* Stiffness filter (stiffness.c).  The custom numeric GAIT_STIFFNESS_LIMIT holds z0, the
 * largest h*lambda RK4 is to see from a contact-damping or fibre-length mode; 0 if the
 * model has none (no filter: the thesis' vector field as it is). */
#define GAIT_STIFFNESS_LIMIT "gait_stiffness_limit"
mjtNum gait_stiffness_limit(const mjModel* m);
/* g(z) = (1 + u^3) / (1 + u^3 + u^4), u = z / z0: the factor on a mode of rate lambda, z = h lambda. */
mjtNum gait_filter_gain(mjtNum z, mjtNum z0);
/* Correction to nrow contact-force rows (Jacobian rows jac, nrow x nv) whose velocity
 * parts force_d have damping coefficients damping (>= 0, N s/m): each generalised
 * eigenmode of (h J' diag(damping) J, M) gets its damping force scaled by g. */
void gait_filter_damping(const mjModel* m, mjData* d, mjtNum z0, int nrow, const mjtNum* jac,
                         const mjtNum* damping, const mjtNum* force_d, mjtNum* correction);

/* Adds all contact-site forces of the model to qfrc_passive. */
void gait_contact_passive(const mjModel* m, mjData* d);

/* Passive joint moment (Appendix B) of one hinge: user = jnt_user (k3, b2, k4),
 * range = jnt_range.  Writes the elastic and the damping part. */
void gait_joint_moment(const mjtNum* user, const mjtNum range[2], mjtNum theta,
                       mjtNum theta_dot, mjtNum out[2]);

/* Adds user passive joint moments (jnt_user) to qfrc_passive. */
void gait_joint_passive(const mjModel* m, mjData* d);

/* Hill-type musculotendon (Appendix B): gait_muscle_state writes, from the
 * actuator's gainprm and biasprm, the MT length, fibre length and activation:
 * F_SEE (N), F_CE (N), v_CE (m/s, shortening negative), f_l, f_v, F_HPE, F_LPE (N). */
#define GAIT_MUSCLE_OUT 7
void gait_muscle_state(const mjtNum* gain, const mjtNum* bias, mjtNum l_mt, mjtNum l_ce,
                       mjtNum a, mjtNum out[GAIT_MUSCLE_OUT]);

/* He et al. (1991) activation rate; dyn = dynprm (t_act, t_deact, a_min). */
mjtNum gait_activation_rate(const mjtNum* dyn, mjtNum u, mjtNum a);

/* Whether actuator id is a gait_envs muscle (user dynamics, act = [l_CE, a]). */
int gait_is_muscle(const mjModel* m, int id);

/* Musculotendon length l_MT of muscle actuator id (m). */
mjtNum gait_muscle_length(const mjModel* m, const mjData* d, int id);

/* The installed callbacks. */
void gait_passive(const mjModel* m, mjData* d);
mjtNum gait_act_dyn(const mjModel* m, const mjData* d, int id);
mjtNum gait_act_gain(const mjModel* m, const mjData* d, int id);
mjtNum gait_act_bias(const mjModel* m, const mjData* d, int id);

#endif
