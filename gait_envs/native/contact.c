/* Foot-floor contact laws of the thesis, applied at MuJoCo sites.
 *
 * The floor is the plane z = 0.  A site takes part when site_user[0] names a
 * law; its parameters follow in site_user[1:].  Forces go to qfrc_passive
 * through the site Jacobian, and each contact site's force and penetration are
 * written to mjData.userdata (GAIT_CONTACT_OUT values per contact site, in
 * site order) for read-out.
 */
#include <math.h>
#include <string.h>

#include "gait_native.h"

/* Smooth Heaviside step, eq. 3.12. */
static mjtNum smooth_step(mjtNum z, mjtNum s) { return 0.5 + 0.5 * tanh(z / s); }

/* Smooth max(0, z): 0.5 (z + sqrt(z^2 + eps^2)); eps = 0 gives z itself. */
static mjtNum tension_free(mjtNum z, mjtNum eps) {
  return eps > 0 ? 0.5 * (z + sqrt(z * z + eps * eps)) : z;
}

/* Ch. 3 Marhefka-Orin law.  params: a, b, c, mu, s_height, s_tension.
 * Eq. 3.13 is read as cone-bounded Coulomb friction with a viscous (linear) core,
 * GRF_x = mu GRF_y tanh(c xdot_f), c in s/m as Appendix A prints it: the floor never
 * pushes a foot sideways by more than mu times its vertical force.  GRF_x is the
 * friction opposing sliding, so the force on the foot is its negative; s_tension > 0
 * keeps eq. 3.9's damping factor (1 + b delta_dot) from going negative, so the floor
 * never pulls (docs/model-notes.md). */
static void marhefka_orin(const mjtNum* p, mjtNum y, mjtNum vx, mjtNum vy,
                          mjtNum out[GAIT_CONTACT_OUT]) {
  mjtNum a = p[0], b = p[1], c = p[2], mu = p[3], s_h = p[4], s_t = p[5];
  mjtNum h = smooth_step(-y, s_h);
  mjtNum delta = -y * h;         /* eq. 3.10 */
  mjtNum delta_dot = -vy * h;    /* eq. 3.11 */
  mjtNum grf_y = a * delta * delta * delta * tension_free(1.0 + b * delta_dot, s_t); /* eq. 3.9 */
  mjtNum grf_x = mu * grf_y * tanh(c * vx);                                           /* eq. 3.13 */
  out[0] = -grf_x;
  out[1] = grf_y;
  out[2] = delta;
}

/* Ch. 4-6 law (van den Bogert et al. 2009 form).  params: k1, k2, b, mu, c,
 * separation.  With separation != 0 the force vanishes when a penetrating
 * point rises faster than 1/b (eq. 5.8, third case). */
static void bogert(const mjtNum* p, mjtNum y, mjtNum vx, mjtNum vy,
                   mjtNum out[GAIT_CONTACT_OUT]) {
  mjtNum k1 = p[0], k2 = p[1], b = p[2], mu = p[3], c = p[4], sep = p[5];
  mjtNum grf_y;
  if (y >= 0) {
    grf_y = -k1 * y * (1.0 - b * vy);
  } else if (sep != 0 && vy > 1.0 / b) {
    grf_y = 0;
  } else {
    grf_y = (-k1 * y - k2 * y * y * y) * (1.0 - b * vy);
  }
  out[0] = -mu * grf_y * tanh(c * vx);
  out[1] = grf_y;
  out[2] = y < 0 ? -y : 0;
}

void gait_contact_point(int kind, const mjtNum* params, mjtNum height,
                        mjtNum vel_x, mjtNum vel_z, mjtNum out[GAIT_CONTACT_OUT]) {
  switch (kind) {
    case GAIT_CONTACT_MARHEFKA_ORIN:
      marhefka_orin(params, height, vel_x, vel_z, out);
      break;
    case GAIT_CONTACT_BOGERT:
      bogert(params, height, vel_x, vel_z, out);
      break;
    default:
      out[0] = out[1] = out[2] = 0;
  }
}

void gait_contact_passive(const mjModel* m, mjData* d) {
  if (m->nuser_site < 1) return;
  int nv = m->nv;
  int ncontact = 0;
  mj_markStack(d);
  mjtNum* jacp = mj_stackAllocNum(d, 3 * nv);
  for (int i = 0; i < m->nsite; i++) {
    const mjtNum* user = m->site_user + i * m->nuser_site;
    int kind = (int)user[0];
    if (kind == GAIT_CONTACT_NONE) continue;
    mj_jacSite(m, d, jacp, NULL, i);
    mjtNum vel[3];
    mju_mulMatVec(vel, jacp, d->qvel, 3, nv);
    mjtNum out[GAIT_CONTACT_OUT];
    gait_contact_point(kind, user + 1, d->site_xpos[3 * i + 2], vel[0], vel[2], out);
    for (int j = 0; j < nv; j++) {
      d->qfrc_passive[j] += jacp[j] * out[0] + jacp[2 * nv + j] * out[1];
    }
    if (GAIT_CONTACT_OUT * (ncontact + 1) <= m->nuserdata) {
      memcpy(d->userdata + GAIT_CONTACT_OUT * ncontact, out, sizeof(out));
    }
    ncontact++;
  }
  mj_freeStack(d);
}
