"""Covariance matrix adaptation evolution strategy (CMA-ES), minimising, as an ask/tell object.

The standard (mu/mu_w, lambda)-CMA-ES with rank-one and rank-mu updates and cumulative step-size
adaptation, with the default constants of Hansen, "The CMA Evolution Strategy: A Tutorial"
(arXiv:1604.00772, 2016), Table 1.  For black-box searches whose evaluations are simulations
(the reflex walker's gains): its whole state is plain data (``state()`` / ``from_state``), so a
search checkpoints after each generation and resumes with the same samples, and each
generation's samples come from ``seed`` and the generation number alone.
"""
from __future__ import annotations

import numpy as np


class CMAES:
    """Minimises f(x) over R^n from ``mean`` with initial step ``sigma`` (in x's units)."""

    def __init__(self, mean, sigma: float, *, seed: int = 0, popsize: int | None = None):
        mean = np.asarray(mean, dtype=float)
        if mean.ndim != 1 or len(mean) < 1 or not np.all(np.isfinite(mean)):
            raise ValueError(f"CMA-ES mean must be a finite vector, got {mean!r}")
        if not (np.isfinite(sigma) and sigma > 0):
            raise ValueError(f"CMA-ES sigma must be positive, got {sigma!r}")
        n = len(mean)
        lam = int(popsize) if popsize is not None else 4 + int(3 * np.log(n))
        if lam < 2:
            raise ValueError(f"CMA-ES popsize must be at least 2, got {popsize!r}")
        self.n, self.popsize, self.seed = n, lam, int(seed)
        self.mean, self.sigma = mean.copy(), float(sigma)
        self.cov = np.eye(n)
        self.path_sigma, self.path_c = np.zeros(n), np.zeros(n)
        self.generation = 0

    # --- constants (Hansen 2016, Table 1) -------------------------------------------------
    @property
    def weights(self) -> np.ndarray:
        mu = self.popsize // 2
        w = np.log((self.popsize + 1) / 2) - np.log(np.arange(1, mu + 1))
        return w / w.sum()

    def _constants(self):
        n, w = self.n, self.weights
        mu_eff = 1.0 / np.sum(w ** 2)
        c_sigma = (mu_eff + 2) / (n + mu_eff + 5)
        d_sigma = 1 + 2 * max(0.0, np.sqrt((mu_eff - 1) / (n + 1)) - 1) + c_sigma
        c_c = (4 + mu_eff / n) / (n + 4 + 2 * mu_eff / n)
        c_1 = 2 / ((n + 1.3) ** 2 + mu_eff)
        c_mu = min(1 - c_1, 2 * (mu_eff - 2 + 1 / mu_eff) / ((n + 2) ** 2 + mu_eff))
        chi_n = np.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n ** 2))  # E||N(0, I)||
        return mu_eff, c_sigma, d_sigma, c_c, c_1, c_mu, chi_n

    def _eig(self) -> tuple[np.ndarray, np.ndarray]:
        cov = (self.cov + self.cov.T) / 2
        values, vectors = np.linalg.eigh(cov)
        return np.sqrt(np.maximum(values, 1e-20)), vectors

    # --- ask / tell -------------------------------------------------------------------------
    def ask(self) -> np.ndarray:
        """This generation's ``popsize`` candidates, shape (popsize, n); the same on every call."""
        d, b = self._eig()
        z = np.random.default_rng([self.seed, self.generation]).standard_normal((self.popsize, self.n))
        return self.mean + self.sigma * (z * d) @ b.T

    def tell(self, candidates, values) -> None:
        """Updates the distribution from ``ask()``'s candidates and their values f (lower is better)."""
        x = np.asarray(candidates, dtype=float)
        f = np.asarray(values, dtype=float)
        if x.shape != (self.popsize, self.n) or f.shape != (self.popsize,):
            raise ValueError(f"tell needs ({self.popsize}, {self.n}) candidates and {self.popsize} values, "
                             f"got {x.shape} and {f.shape}")
        if not np.all(np.isfinite(f)):
            raise ValueError(f"CMA-ES values must be finite, got {f}")
        mu_eff, c_sigma, d_sigma, c_c, c_1, c_mu, chi_n = self._constants()
        w = self.weights
        d, b = self._eig()
        y = (x[np.argsort(f, kind="stable")[:len(w)]] - self.mean) / self.sigma
        y_w = w @ y
        self.mean = self.mean + self.sigma * y_w
        inv_sqrt = b @ np.diag(1 / d) @ b.T
        self.path_sigma = (1 - c_sigma) * self.path_sigma + np.sqrt(c_sigma * (2 - c_sigma) * mu_eff) * inv_sqrt @ y_w
        norm = np.linalg.norm(self.path_sigma) / np.sqrt(1 - (1 - c_sigma) ** (2 * (self.generation + 1)))
        h_sigma = float(norm < (1.4 + 2 / (self.n + 1)) * chi_n)
        self.path_c = (1 - c_c) * self.path_c + h_sigma * np.sqrt(c_c * (2 - c_c) * mu_eff) * y_w
        rank_mu = (y * w[:, None]).T @ y
        self.cov = ((1 - c_1 - c_mu) * self.cov
                    + c_1 * (np.outer(self.path_c, self.path_c) + (1 - h_sigma) * c_c * (2 - c_c) * self.cov)
                    + c_mu * rank_mu)
        self.sigma *= float(np.exp((c_sigma / d_sigma) * (np.linalg.norm(self.path_sigma) / chi_n - 1)))
        self.generation += 1

    # --- checkpoints --------------------------------------------------------------------------
    def state(self) -> dict:
        """Everything needed to go on, as JSON-ready data."""
        return {"mean": self.mean.tolist(), "sigma": self.sigma, "cov": self.cov.tolist(),
                "path_sigma": self.path_sigma.tolist(), "path_c": self.path_c.tolist(),
                "generation": self.generation, "seed": self.seed, "popsize": self.popsize}

    @classmethod
    def from_state(cls, state: dict) -> "CMAES":
        es = cls(state["mean"], state["sigma"], seed=state["seed"], popsize=state["popsize"])
        es.cov = np.asarray(state["cov"], dtype=float)
        es.path_sigma = np.asarray(state["path_sigma"], dtype=float)
        es.path_c = np.asarray(state["path_c"], dtype=float)
        es.generation = int(state["generation"])
        return es
