"""Cost of the multiple-shooting optimiser on the SLIP biped.

Prints the time of one bare rollout of all intervals (the defects), of one sparse FD
Jacobian and their ratio (ideal: 1 + nx + nu = 19 batched rollouts' worth of work,
less with threads), the nonzeros of the constraint Jacobian IPOPT receives (it must be
the sparse pattern, not dense), then the time per IPOPT iteration for a few iterations
of a time-optimal problem with each Hessian approximation (limited-memory is the
baseline).  Baseline and measurements run in this process.

    python benchmarks/optimizer_timing.py [--nodes 41] [--substeps 25] [--iterations 10] [--threads 2]
"""
from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.studies.sprint20m import sprint_problem
from gait_envs.optimizers import Guess, MultipleShooting, SolverOptions, solve


def forward_guess(shooting: MultipleShooting, final_time: float) -> Guess:
    """Nodes from a forward simulation of the biped dropped from rest with constant leg thrust."""
    m = shooting.problem.model
    data = mujoco.MjData(m)
    data.qpos[m.joint("y").qposadr[0]] = 0.985
    controls = np.tile([0.0, 0.0, 120.0, 120.0], (shooting.m, 1))
    states = [np.concatenate([data.qpos, data.qvel])]
    for j in range(shooting.m):
        z = shooting.pack(final_time, np.tile(states[-1], (shooting.n, 1)), controls)
        states.append(shooting.simulate(z)[0])
    states = np.array(states)
    states[0, m.nq:] = 0.0
    return Guess(final_time, states, controls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=41)
    parser.add_argument("--substeps", type=int, default=25)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    model = load_model(SLIP_BIPED)
    final_time = 0.0125 * (args.nodes - 1)  # s: 12.5 ms intervals, dt = 0.5 ms at 25 substeps
    problem = sprint_problem(model, n_nodes=args.nodes, distance=0.05, substeps=args.substeps,
                             final_time_max=2 * final_time)
    shooting = MultipleShooting(problem, threads=args.threads)
    guess = forward_guess(shooting, final_time)
    w = shooting.scale(shooting.pack(guess.final_time, guess.states, guess.controls))

    def best_of(fn) -> float:
        times = []
        for k in range(args.repeats):
            w_k = w + 1e-12 * (k + 1)  # defeat the caches
            t0 = time.perf_counter()
            fn(w_k)
            times.append(time.perf_counter() - t0)
        return min(times)

    t_rollout = best_of(shooting.defects)
    t_jac = best_of(lambda wk: shooting.jacobian(wk + 1e-13))
    steps = shooting.m * args.substeps
    print(f"problem: {args.nodes} nodes, {args.substeps} substeps, {shooting.n_var} variables, threads {args.threads}")
    print(f"bare rollout of all intervals: {t_rollout * 1e3:8.2f} ms ({t_rollout / steps * 1e6:.2f} us per RK4 step)")
    print(f"sparse FD Jacobian:            {t_jac * 1e3:8.2f} ms")
    print(f"Jacobian / rollout ratio:      {t_jac / t_rollout:8.2f} (batched groups: {1 + shooting.nx + shooting.nu})")

    import casadi as ca

    from gait_envs.optimizers.ipopt import _Defects

    sym = ca.MX.sym("w", shooting.n_var)
    defects = _Defects(shooting)
    nnz = ca.jacobian(defects(sym), sym).nnz()
    print(f"defect Jacobian nonzeros seen by IPOPT: {nnz} (declared {shooting.jacobian_sparsity.nnz()}, "
          f"dense {shooting.n_defect * shooting.n_var})")

    per_iteration = {}
    for hessian in ("limited-memory", "block-bfgs"):
        start = time.perf_counter()
        result = solve(shooting, guess, SolverOptions(max_iterations=args.iterations, progress=False,
                                                      checkpoint_every=0, hessian=hessian))
        total = time.perf_counter() - start
        iters = max(result.iterations, 1)
        per_iteration[hessian] = total / iters
        print(f"IPOPT {hessian:14s}: {result.iterations} iterations, {total:.2f} s total, "
              f"{total / iters * 1e3:.1f} ms per iteration ({total / iters / t_jac:.2f} Jacobians' worth), "
              f"status {result.status}")
    print(f"block-bfgs / limited-memory time per iteration: "
          f"{per_iteration['block-bfgs'] / per_iteration['limited-memory']:.2f}")
    shooting.close()


if __name__ == "__main__":
    main()
