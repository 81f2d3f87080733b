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

/* Adds all contact-site forces of the model to qfrc_passive. */
void gait_contact_passive(const mjModel* m, mjData* d);

/* Adds user passive joint moments (jnt_user) to qfrc_passive. */
void gait_joint_passive(const mjModel* m, mjData* d);

/* The installed callbacks. */
void gait_passive(const mjModel* m, mjData* d);
mjtNum gait_act_dyn(const mjModel* m, const mjData* d, int id);
mjtNum gait_act_gain(const mjModel* m, const mjData* d, int id);
mjtNum gait_act_bias(const mjModel* m, const mjData* d, int id);

#endif
