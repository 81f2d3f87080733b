/* Hill-type musculotendon actuators (Appendix B). */
#include "gait_native.h"

mjtNum gait_act_dyn(const mjModel* m, const mjData* d, int id) { return 0; }
mjtNum gait_act_gain(const mjModel* m, const mjData* d, int id) { return 0; }
mjtNum gait_act_bias(const mjModel* m, const mjData* d, int id) { return 0; }
