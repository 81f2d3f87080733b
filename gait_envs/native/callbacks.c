/* The callbacks gait_envs installs in MuJoCo (see gait_native.h). */
#include "gait_native.h"

void gait_passive(const mjModel* m, mjData* d) {
  gait_contact_passive(m, d);
  gait_joint_passive(m, d);
}
