"""Block-wise quasi-Newton Hessian of the Lagrangian of a ``MultipleShooting`` NLP.

Continuity defect j depends only on (t_f, s_j, z_j) (and linearly on s_{j+1}), so the
Hessian of lambda^T d is block diagonal in those 1 + nx + nu variables, the t_f entries
summed over blocks.  Each block gets its own damped (Powell) BFGS update from the change
of its interval's Lagrangian gradient J_j^T lambda_j between iterates, which is what
multiple-shooting codes do (Bock and Plitt's high-rank block updates) and what a single
limited-memory approximation of the whole Hessian cannot: it resolves every interval's
curvature from every step.  The objective and the node/periodicity constraints are
CasADi expressions and enter with their exact Hessian.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from gait_envs.optimizers.shooting import MultipleShooting

DAMPING = 0.2  # Powell: keep s^T y >= 0.2 s^T H s, so every block stays positive definite
MIN_STEP = 1e-14  # squared step norm below which a block is not updated
NOISE = 1e-6  # |y_j| below NOISE |J_j| |lambda_j| is finite-difference noise, not curvature: no update


class BlockBFGS(ca.Callback):
    """IPOPT's ``hess_lag`` (x, p, lam_f, lam_g) -> upper triangle of the Hessian."""

    def __init__(self, shooting: MultipleShooting, w: ca.MX, objective: ca.MX, extra: ca.MX, n_con: int,
                 initial_curvature: float = 0.0, rayleigh_start: bool = False):
        ca.Callback.__init__(self)
        self.shooting = sh = shooting
        m, nx, nu = sh.m, sh.nx, sh.nu
        self.g = 1 + nx + nu
        j = np.arange(m)[:, None]
        s_end = 1 + sh.n * nx
        self.index = np.hstack([np.zeros((m, 1), dtype=np.int64), 1 + j * nx + np.arange(nx),
                                s_end + j * nu + np.arange(nu)])  # (m, g) variables of each block
        # initial_curvature x identity until a block's first update: 0 is exact for linear
        # dynamics; 1 (IPOPT's L-BFGS start) keeps the first steps of a stiff contact
        # problem within reach of its linearisation.
        self.blocks = np.tile(initial_curvature * np.eye(self.g), (m, 1, 1))
        self._fresh = np.ones(m, dtype=bool)
        self._rayleigh = bool(rayleigh_start)
        # Variables fixed by their bounds never move: their rows of y would only add spurious curvature.
        self._movable = (sh.scaled_upper > sh.scaled_lower)[self.index]
        self.n_con = n_con
        self.n_extra = n_con - sh.n_defect
        lam_f = ca.MX.sym("lam_f")
        lam_e = ca.MX.sym("lam_e", self.n_extra)
        lagrangian = lam_f * objective + (ca.dot(lam_e, extra) if self.n_extra else 0)
        exact = ca.triu(ca.hessian(lagrangian, w)[0])
        self._exact = ca.Function("exact_hessian", [w, lam_f, lam_e], [exact])
        ex_sp = self._exact.sparsity_out(0)
        ex_rows, ex_cols = ex_sp.get_triplet()
        iu, ju = np.triu_indices(self.g)
        b_rows = np.minimum(self.index[:, iu], self.index[:, ju]).ravel()
        b_cols = np.maximum(self.index[:, iu], self.index[:, ju]).ravel()
        self._triu = (iu, ju)
        rows = np.concatenate([b_rows, np.asarray(ex_rows, dtype=np.int64)])
        cols = np.concatenate([b_cols, np.asarray(ex_cols, dtype=np.int64)])
        pattern = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(sh.n_var, sh.n_var)).tocsc()
        pattern.sum_duplicates()
        pattern.sort_indices()
        self.sparsity = ca.Sparsity(sh.n_var, sh.n_var, pattern.indptr.tolist(), pattern.indices.tolist())
        position = sp.csc_matrix((np.arange(pattern.nnz) + 1.0, pattern.indices, pattern.indptr),
                                 shape=pattern.shape)
        self._slot = np.asarray(position[rows, cols]).ravel().astype(np.int64) - 1  # triplet -> CCS slot
        self._nnz = pattern.nnz
        self._n_block_triplets = len(b_rows)
        self._previous: tuple[bytes, np.ndarray, np.ndarray] | None = None  # (key, w, block Jacobians)
        self.updates = 0
        self.construct("hess_lag", {})

    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ("x", "p", "lam_f", "lam_g")[i]

    def get_name_out(self, i):
        return "hess_gamma_x_x"

    def get_sparsity_in(self, i):
        return (ca.Sparsity.dense(self.shooting.n_var, 1), ca.Sparsity(0, 0), ca.Sparsity.dense(1, 1),
                ca.Sparsity.dense(self.n_con, 1))[i]

    def get_sparsity_out(self, i):
        return self.sparsity

    def _block_jacobians(self, w: np.ndarray) -> np.ndarray:
        """d(defect_j)/d(t_f, s_j, z_j) as an (m, nx, g) array."""
        sh = self.shooting
        flat = np.empty(sh.m * sh.nx * (self.g + 1))
        flat[sh._ccs_order] = sh.jacobian(w)
        return flat.reshape(sh.m, sh.nx, self.g + 1)[..., :self.g]

    def update(self, w: np.ndarray, lam: np.ndarray) -> None:
        """Damped BFGS update of every block from the step since the previous call."""
        sh = self.shooting
        key = w.tobytes()
        if self._previous is not None and self._previous[0] == key:
            return
        jac = self._block_jacobians(w)
        if self._previous is not None:
            _, w_old, jac_old = self._previous
            lam_d = lam[:sh.n_defect].reshape(sh.m, sh.nx)
            y = np.einsum("jrc,jr->jc", jac - jac_old, lam_d) * self._movable
            floor = NOISE * np.linalg.norm(jac, axis=(1, 2)) * np.linalg.norm(lam_d, axis=1)
            y[np.linalg.norm(y, axis=1) <= floor] = 0.0
            s = w[self.index] - w_old[self.index]
            self._bfgs(s, y)
        self._previous = (key, w.copy(), jac)

    def _bfgs(self, s: np.ndarray, y: np.ndarray) -> None:
        ss = np.einsum("jc,jc->j", s, s)
        active = (ss > MIN_STEP) & np.any(y != 0.0, axis=1)
        if not active.any():
            return
        sy = np.einsum("jc,jc->j", s, y)
        # At its first step with positive curvature a block is rescaled to |y|^2 / s^T y times
        # the identity (Shanno-Phua), or with rayleigh_start to s^T y / s^T s (smaller: it does not
        # blow up where s^T y is small), before its first BFGS update.
        init = self._fresh & active & (sy > 0)
        yy = np.einsum("jc,jc->j", y, y)
        start = sy / np.where(ss > 0, ss, 1.0) if self._rayleigh else yy / np.where(sy > 0, sy, 1.0)
        self.blocks[init] = start[init][:, None, None] * np.eye(self.g)
        self._fresh &= ~init
        active &= ~self._fresh
        hs = np.einsum("jab,jb->ja", self.blocks, s)
        shs = np.einsum("ja,ja->j", s, hs)
        theta = np.where(sy >= DAMPING * shs, 1.0, (1 - DAMPING) * shs / np.where(shs - sy != 0, shs - sy, 1.0))
        r = theta[:, None] * y + (1 - theta[:, None]) * hs
        sr = np.einsum("ja,ja->j", s, r)
        ok = active & (shs > 0) & (sr > 0)
        upd = (np.einsum("ja,jb->jab", r, r) / np.where(ok, sr, 1.0)[:, None, None]
               - np.einsum("ja,jb->jab", hs, hs) / np.where(ok, shs, 1.0)[:, None, None])
        self.blocks[ok] += upd[ok]
        self.updates += 1

    def state(self) -> dict[str, np.ndarray]:
        """What the updates have learnt, as plain arrays: the blocks, which are still at their first
        curvature, and the previous iterate with its block Jacobians (the next update's start)."""
        state = {"blocks": self.blocks.copy(), "fresh": self._fresh.copy()}
        if self._previous is not None:
            state |= {"previous_w": self._previous[1].copy(), "previous_jacobian": self._previous[2].copy()}
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Go on from ``state()``.  Without its previous iterate (a problem whose discretisation changed,
        where the block Jacobians at the old iterate are another function's) the next update only records."""
        blocks, fresh = np.asarray(state["blocks"], dtype=float), np.asarray(state["fresh"], dtype=bool)
        if blocks.shape != self.blocks.shape or fresh.shape != self._fresh.shape:
            raise ValueError(f"BlockBFGS.set_state: blocks {blocks.shape} and fresh {fresh.shape} do not fit this "
                             f"problem's {self.blocks.shape} and {self._fresh.shape}")
        self.blocks, self._fresh, self._previous = blocks.copy(), fresh.copy(), None
        if "previous_w" in state:
            w = np.asarray(state["previous_w"], dtype=float)
            self._previous = (w.tobytes(), w.copy(), np.asarray(state["previous_jacobian"], dtype=float).copy())

    def _values(self, w: np.ndarray, lam_f: float, lam: np.ndarray) -> np.ndarray:
        """The upper triangle's nonzeros in ``sparsity``'s order: the blocks as they are, plus the
        objective's and node constraints' exact Hessian at ``w``."""
        iu, ju = self._triu
        values = np.zeros(self._nnz)
        np.add.at(values, self._slot[:self._n_block_triplets], self.blocks[:, iu, ju].ravel())
        exact = self._exact(w, lam_f, lam[self.shooting.n_defect:])
        np.add.at(values, self._slot[self._n_block_triplets:], np.asarray(exact.nonzeros()))
        return values

    def matrix(self, w: np.ndarray, lam_f: float, lam: np.ndarray) -> sp.csc_matrix:
        """The whole (symmetric) Hessian approximation at ``w`` without updating it, for a QP outside IPOPT."""
        colind, row = self.sparsity.get_ccs()
        upper = sp.csc_matrix((self._values(np.asarray(w, float), float(lam_f), np.asarray(lam, float)), row, colind),
                              shape=(self.shooting.n_var, self.shooting.n_var))
        return (upper + sp.triu(upper, k=1).T).tocsc()

    def eval(self, arg):
        w = np.asarray(arg[0]).ravel()
        lam_f = float(arg[2])
        lam = np.asarray(arg[3]).ravel()
        self.update(w, lam)
        return [ca.DM(self.sparsity, self._values(w, lam_f, lam))]
