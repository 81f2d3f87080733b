/* Passive joint moments of the musculoskeletal biped (Appendix B):
 *   M = -k3 theta - b2 theta_dot + k4 (theta_min - theta)^2   below the range,
 *   M = -k3 theta - b2 theta_dot                              inside it,
 *   M = -k3 theta - b2 theta_dot - k4 (theta - theta_max)^2   above it,
 * with jnt_user = [k3 (N m/rad), b2 (N m s/rad), k4 (N m/rad^2)] and the range
 * from jnt_range.  Hinge joints with all three zero get none.  The elastic part is
 * also added to qfrc_spring and the damping to qfrc_damper, so that the passive
 * joint moments can be read apart from the contact forces in qfrc_passive. */
#include "gait_native.h"

void gait_joint_moment(const mjtNum* user, const mjtNum range[2], mjtNum theta,
                       mjtNum theta_dot, mjtNum out[2]) {
  mjtNum k3 = user[0], b2 = user[1], k4 = user[2];
  mjtNum elastic = -k3 * theta;
  if (theta < range[0]) elastic += k4 * (range[0] - theta) * (range[0] - theta);
  if (theta > range[1]) elastic -= k4 * (theta - range[1]) * (theta - range[1]);
  out[0] = elastic;
  out[1] = -b2 * theta_dot;
}

void gait_joint_passive(const mjModel* m, mjData* d) {
  if (m->nuser_jnt < 3) return;
  for (int j = 0; j < m->njnt; j++) {
    const mjtNum* user = m->jnt_user + j * m->nuser_jnt;
    if (m->jnt_type[j] != mjJNT_HINGE || (user[0] == 0 && user[1] == 0 && user[2] == 0)) continue;
    int q = m->jnt_qposadr[j], v = m->jnt_dofadr[j];
    mjtNum out[2];
    gait_joint_moment(user, m->jnt_range + 2 * j, d->qpos[q], d->qvel[v], out);
    d->qfrc_spring[v] += out[0];
    d->qfrc_damper[v] += out[1];
    d->qfrc_passive[v] += out[0] + out[1];
  }
}
