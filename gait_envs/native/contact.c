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

/* Smooth max(0, z): 0.5 (z + sqrt(z^2 + eps^2)); eps = 0 gives z itself.  *slope gets
 * its derivative. */
static mjtNum tension_free(mjtNum z, mjtNum eps, mjtNum* slope) {
  if (eps <= 0) {
    *slope = 1;
    return z;
  }
  mjtNum r = sqrt(z * z + eps * eps);
  *slope = 0.5 * (1.0 + z / r);
  return 0.5 * (z + r);
}

/* Ch. 3 Marhefka-Orin law.  params: a, b, c, mu, s_height, s_tension.
 * Eq. 3.13 is read as cone-bounded Coulomb friction with a viscous (linear) core,
 * GRF_x = mu GRF_y tanh(c xdot_f), c in s/m as Appendix A prints it: the floor never
 * pushes a foot sideways by more than mu times its vertical force.  GRF_x is the
 * friction opposing sliding, so the force on the foot is its negative; s_tension > 0
 * keeps eq. 3.9's damping factor (1 + b delta_dot) from going negative, so the floor
 * never pulls (docs/model-notes.md). */
static void marhefka_orin(const mjtNum* p, mjtNum y, mjtNum vx, mjtNum vy,
                          mjtNum out[GAIT_CONTACT_OUT], mjtNum deriv[2]) {
  mjtNum a = p[0], b = p[1], c = p[2], mu = p[3], s_h = p[4], s_t = p[5];
  mjtNum h = smooth_step(-y, s_h);
  mjtNum delta = -y * h;         /* eq. 3.10 */
  mjtNum delta_dot = -vy * h;    /* eq. 3.11 */
  mjtNum slope;
  mjtNum elastic = a * delta * delta * delta;
  mjtNum grf_y = elastic * tension_free(1.0 + b * delta_dot, s_t, &slope); /* eq. 3.9 */
  mjtNum th = tanh(c * vx);
  mjtNum grf_x = mu * grf_y * th;                                              /* eq. 3.13 */
  out[0] = -grf_x;
  out[1] = grf_y;
  out[2] = delta;
  deriv[1] = -elastic * slope * b * h;
  deriv[0] = -mu * grf_y * c * (1.0 - th * th);
}

/* Ch. 4-6 law (van den Bogert et al. 2009 form).  params: k1, k2, b, mu, c,
 * separation.  With separation != 0 the force vanishes when a penetrating
 * point rises faster than 1/b (eq. 5.8, third case). */
static void bogert(const mjtNum* p, mjtNum y, mjtNum vx, mjtNum vy,
                   mjtNum out[GAIT_CONTACT_OUT], mjtNum deriv[2]) {
  mjtNum k1 = p[0], k2 = p[1], b = p[2], mu = p[3], c = p[4], sep = p[5];
  mjtNum elastic;
  if (y >= 0) {
    elastic = -k1 * y;
  } else if (sep != 0 && vy > 1.0 / b) {
    elastic = 0;
  } else {
    elastic = -k1 * y - k2 * y * y * y;
  }
  mjtNum grf_y = elastic * (1.0 - b * vy);
  mjtNum th = tanh(c * vx);
  out[0] = -mu * grf_y * th;
  out[1] = grf_y;
  out[2] = y < 0 ? -y : 0;
  deriv[1] = -elastic * b;
  deriv[0] = -mu * grf_y * c * (1.0 - th * th);
}

void gait_contact_point_deriv(int kind, const mjtNum* params, mjtNum height, mjtNum vel_x,
                              mjtNum vel_z, mjtNum out[GAIT_CONTACT_OUT], mjtNum deriv[2]) {
  switch (kind) {
    case GAIT_CONTACT_MARHEFKA_ORIN:
      marhefka_orin(params, height, vel_x, vel_z, out, deriv);
      break;
    case GAIT_CONTACT_BOGERT:
      bogert(params, height, vel_x, vel_z, out, deriv);
      break;
    default:
      out[0] = out[1] = out[2] = 0;
      deriv[0] = deriv[1] = 0;
  }
}

void gait_contact_point(int kind, const mjtNum* params, mjtNum height,
                        mjtNum vel_x, mjtNum vel_z, mjtNum out[GAIT_CONTACT_OUT]) {
  mjtNum deriv[2];
  gait_contact_point_deriv(kind, params, height, vel_x, vel_z, out, deriv);
}

/* With the model's stiffness limit set, the velocity part of each force, F(v) - F(0), is
 * filtered (stiffness.c) before the forces go to qfrc_passive; the read-out in userdata
 * is the force applied. */
void gait_contact_passive(const mjModel* m, mjData* d) {
  if (m->nuser_site < 1) return;
  int nv = m->nv;
  mjtNum z0 = gait_stiffness_limit(m);
  mj_markStack(d);
  int nc = 0;
  for (int i = 0; i < m->nsite; i++) {
    if ((int)m->site_user[i * m->nuser_site] != GAIT_CONTACT_NONE) nc++;
  }
  /* rows 2k (x) and 2k+1 (z) of contact site k */
  mjtNum* jac = mj_stackAllocNum(d, 2 * nc * nv + 1);
  mjtNum* force = mj_stackAllocNum(d, 2 * nc + 1);
  mjtNum* force_d = mj_stackAllocNum(d, 2 * nc + 1);
  mjtNum* damping = mj_stackAllocNum(d, 2 * nc + 1);
  mjtNum* depth = mj_stackAllocNum(d, nc + 1);
  mjtNum* jacp = mj_stackAllocNum(d, 3 * nv);
  int k = 0, stiff = 0;
  for (int i = 0; i < m->nsite; i++) {
    const mjtNum* user = m->site_user + i * m->nuser_site;
    int kind = (int)user[0];
    if (kind == GAIT_CONTACT_NONE) continue;
    mj_jacSite(m, d, jacp, NULL, i);
    mju_copy(jac + 2 * k * nv, jacp, nv);
    mju_copy(jac + (2 * k + 1) * nv, jacp + 2 * nv, nv);
    mjtNum vel[3];
    mju_mulMatVec(vel, jacp, d->qvel, 3, nv);
    mjtNum out[GAIT_CONTACT_OUT], deriv[2];
    mjtNum height = d->site_xpos[3 * i + 2];
    gait_contact_point_deriv(kind, user + 1, height, vel[0], vel[2], out, deriv);
    force[2 * k] = out[0];
    force[2 * k + 1] = out[1];
    depth[k] = out[2];
    if (z0 > 0) {
      mjtNum rest[GAIT_CONTACT_OUT], rest_deriv[2];
      gait_contact_point_deriv(kind, user + 1, height, 0, 0, rest, rest_deriv);
      force_d[2 * k] = out[0] - rest[0];
      force_d[2 * k + 1] = out[1] - rest[1];
      damping[2 * k] = deriv[0] < 0 ? -deriv[0] : 0;
      damping[2 * k + 1] = deriv[1] < 0 ? -deriv[1] : 0;
      stiff = stiff || damping[2 * k] > 0 || damping[2 * k + 1] > 0;
    }
    k++;
  }
  if (stiff) {
    mjtNum* correction = mj_stackAllocNum(d, 2 * nc);
    gait_filter_damping(m, d, z0, 2 * nc, jac, damping, force_d, correction);
    mju_addTo(force, correction, 2 * nc);
  }
  for (k = 0; k < nc; k++) {
    for (int j = 0; j < nv; j++) {
      d->qfrc_passive[j] += jac[2 * k * nv + j] * force[2 * k] + jac[(2 * k + 1) * nv + j] * force[2 * k + 1];
    }
    if (GAIT_CONTACT_OUT * (k + 1) <= m->nuserdata) {
      mjtNum out[GAIT_CONTACT_OUT] = {force[2 * k], force[2 * k + 1], depth[k]};
      memcpy(d->userdata + GAIT_CONTACT_OUT * k, out, sizeof(out));
    }
  }
  mj_freeStack(d);
}
