/* Passive joint moments of the musculoskeletal biped (Appendix B).
 * Joints without jnt_user parameters get none. */
#include "gait_native.h"

void gait_joint_passive(const mjModel* m, mjData* d) {
  if (m->nuser_jnt < 1) return;
}
