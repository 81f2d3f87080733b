/* Stiffness filter for RK4 (docs/model-notes.md, "Integration of the stiff modes").
 *
 * The contact laws' velocity terms (friction slope mu GRF_y c, vertical damping) and the
 * fibre-length dynamics of weakly activated muscles have eigenvalues of -1e4 1/s and
 * beyond, which cap MuJoCo's RK4 at ~0.2 ms.  A model that defines the custom numeric
 * GAIT_STIFFNESS_LIMIT = z0 has each such mode's rate lambda seen by the integrator as
 * lambda g(h lambda), with u = z / z0 and
 *     g(z) = (1 + u^3) / (1 + u^3 + u^4),
 * so h lambda g(h lambda) < z0, inside RK4's stability interval (2.785), while
 * g = 1 - O(h^4): the filtered vector field differs from the thesis' by O(h^4) and RK4
 * keeps its fourth order wherever h lambda is small.  g is rational so that the matrix
 * function needs one linear solve, no eigen-decomposition.  The contact modes are the
 * generalised eigenmodes of (h Q, M), Q = -J' D J the callback's damping matrix;
 * the fibre modes are per muscle, lambda = -d(v_CE)/d(l_CE).
 */
#include <math.h>
#include <string.h>

#include "gait_native.h"

mjtNum gait_stiffness_limit(const mjModel* m) {
  if (m->nnumeric == 0) return 0;
  int i = mj_name2id(m, mjOBJ_NUMERIC, GAIT_STIFFNESS_LIMIT);
  if (i < 0 || m->numeric_size[i] < 1) return 0;
  mjtNum z0 = m->numeric_data[m->numeric_adr[i]];
  return z0 > 0 ? z0 : 0;
}

/* 1 - g(z) = u^4 / (1 + u^3 + u^4), u = z / z0. */
static mjtNum one_minus_g(mjtNum z, mjtNum z0) {
  mjtNum u = z / z0, u3 = u * u * u;
  return u3 * u / (1.0 + u3 + u3 * u);
}

mjtNum gait_filter_gain(mjtNum z, mjtNum z0) { return z > 0 ? 1.0 - one_minus_g(z, z0) : 1.0; }

/* Cholesky M = L L' of a dense symmetric positive definite n x n matrix (row-major, lower
 * triangle written into L).  Returns 0 if M is not positive definite. */
static int cholesky(const mjtNum* M, mjtNum* L, int n) {
  memset(L, 0, sizeof(mjtNum) * n * n);
  for (int i = 0; i < n; i++) {
    for (int j = 0; j <= i; j++) {
      mjtNum s = M[i * n + j];
      for (int k = 0; k < j; k++) s -= L[i * n + k] * L[j * n + k];
      if (i == j) {
        if (s <= 0) return 0;
        L[i * n + i] = sqrt(s);
      } else {
        L[i * n + j] = s / L[j * n + j];
      }
    }
  }
  return 1;
}

/* x = L^-1 b (forward substitution). */
static void solve_lower(const mjtNum* L, const mjtNum* b, mjtNum* x, int n) {
  for (int i = 0; i < n; i++) {
    mjtNum s = b[i];
    for (int k = 0; k < i; k++) s -= L[i * n + k] * x[k];
    x[i] = s / L[i * n + i];
  }
}

/* x = L'^-1 b (back substitution). */
static void solve_upper(const mjtNum* L, const mjtNum* b, mjtNum* x, int n) {
  for (int i = n - 1; i >= 0; i--) {
    mjtNum s = b[i];
    for (int k = i + 1; k < n; k++) s -= L[k * n + i] * x[k];
    x[i] = s / L[i * n + i];
  }
}

void gait_filter_damping(const mjModel* m, mjData* d, mjtNum z0, int nrow, const mjtNum* jac,
                         const mjtNum* damping, const mjtNum* force_d, mjtNum* correction) {
  int nv = m->nv;
  mjtNum h = m->opt.timestep;
  memset(correction, 0, sizeof(mjtNum) * nrow);
  mj_markStack(d);
  mjtNum* M = mj_stackAllocNum(d, nv * nv);
  mjtNum* L = mj_stackAllocNum(d, nv * nv);
  mjtNum* K = mj_stackAllocNum(d, nv * nv);
  mjtNum* K2 = mj_stackAllocNum(d, nv * nv);
  mjtNum* B = mj_stackAllocNum(d, nv * nv);
  mjtNum* col = mj_stackAllocNum(d, nv);
  mjtNum* tmp = mj_stackAllocNum(d, nv);
  mjtNum* u = mj_stackAllocNum(d, nv);

  mj_fullM(m, d, M);
  if (!cholesky(M, L, nv)) goto done;

  /* Q = sum_r damping_r J_r' J_r (in K2), then K = h L^-1 Q L^-T, symmetric PSD, whose
   * eigenvalues are the h lambda of the generalised modes of (h Q, M). */
  mjtNum* Q = K2;
  memset(Q, 0, sizeof(mjtNum) * nv * nv);
  for (int r = 0; r < nrow; r++) {
    if (damping[r] <= 0) continue;
    const mjtNum* jr = jac + r * nv;
    for (int i = 0; i < nv; i++) {
      if (jr[i] == 0) continue;
      for (int j = 0; j < nv; j++) Q[i * nv + j] += damping[r] * jr[i] * jr[j];
    }
  }
  for (int j = 0; j < nv; j++) { /* B <- L^-1 Q, column by column */
    for (int i = 0; i < nv; i++) col[i] = Q[i * nv + j];
    solve_lower(L, col, tmp, nv);
    for (int i = 0; i < nv; i++) B[i * nv + j] = tmp[i];
  }
  for (int j = 0; j < nv; j++) { /* K <- h (L^-1 (L^-1 Q)') */
    for (int i = 0; i < nv; i++) col[i] = B[j * nv + i];
    solve_lower(L, col, tmp, nv);
    for (int i = 0; i < nv; i++) K[i * nv + j] = h * tmp[i] / z0; /* scaled: U = K / z0 */
  }
  mjtNum trace = 0;
  for (int i = 0; i < nv; i++) {
    for (int j = 0; j < i; j++) K[i * nv + j] = K[j * nv + i] = 0.5 * (K[i * nv + j] + K[j * nv + i]);
    trace += K[i * nv + i];
  }
  /* The largest u is at most the trace; below 1e-4, 1 - g < 1e-16. */
  if (trace < 1e-4) goto done;

  /* u = M^-1 J' F_d: the accelerations of the damping forces;
   * t = J' diag(damping) J u (in col). */
  memset(col, 0, sizeof(mjtNum) * nv);
  for (int r = 0; r < nrow; r++) mju_addToScl(col, jac + r * nv, force_d[r], nv);
  solve_lower(L, col, tmp, nv);
  solve_upper(L, tmp, u, nv);
  memset(col, 0, sizeof(mjtNum) * nv);
  for (int r = 0; r < nrow; r++) {
    if (damping[r] > 0) mju_addToScl(col, jac + r * nv, damping[r] * mju_dot(jac + r * nv, u, nv), nv);
  }

  /* s = L^-T phi(K) L^-1 t with phi(z) = (1 - g(z)) / z^2 = U^2 (I + U^3 + U^4)^-1 / z0^2;
   * correction = -h^2 diag(damping) J s: each mode's damping force scaled by g. */
  mju_mulMatMat(K2, K, K, nv, nv, nv);
  mju_mulMatMat(B, K2, K, nv, nv, nv);
  mju_mulMatMat(M, K2, K2, nv, nv, nv); /* M now holds U^4 */
  for (int i = 0; i < nv * nv; i++) B[i] += M[i];
  for (int i = 0; i < nv; i++) B[i * nv + i] += 1;
  if (!cholesky(B, M, nv)) goto done;
  solve_lower(L, col, tmp, nv);
  solve_lower(M, tmp, u, nv);
  solve_upper(M, u, tmp, nv);
  mju_mulMatVec(u, K2, tmp, nv, nv);
  solve_upper(L, u, col, nv);
  mjtNum scale = -h * h / (z0 * z0);
  for (int r = 0; r < nrow; r++) {
    if (damping[r] > 0) correction[r] = scale * damping[r] * mju_dot(jac + r * nv, col, nv);
  }
done:
  mj_freeStack(d);
}
