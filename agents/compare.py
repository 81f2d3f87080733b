"""``gait-compare [--jog DIR] [--optimum DIR] [--ppo DIR] [--sac DIR] [--out DIR]``.

Compares the PD jog, the time-optimal sprint and the PPO/SAC agents on
Sprint20m-v0.  Each folder is read as its producer left it (jog and optimum:
``summary.json`` + ``solution.npz`` of ``gait-reproduce jog`` / ``sprint20m``;
RL: ``eval.json`` + ``solution.npz`` of ``gait-eval`` and ``learning_curve.json``
of ``gait-train``).  Top speed, steps, contact times and GRF impulses are
recomputed from every ``solution.npz`` by ``gait_envs.agents.metrics`` (``gait_envs.gait``'s one
definition for all four, at a fifth of the integrator step); a missing folder or file becomes a row with a note, not an error.

Writes ``compare.md``, ``compare.json``, ``compare.png`` (speed and distance
over time) and ``learning_curve.png`` (RL finish time and distance vs env steps,
the optimum and the jog drawn as lines).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gait_envs.agents.metrics import gait_metrics, replay
from gait_envs.commandline import Parser, check_writable_folder, fail
from gait_envs.io import atomic_path, atomic_write, read_json, read_solution, write_json

DISTANCE = 20.0  # m, Sprint20m-v0
SOURCES = ("jog", "optimum", "ppo", "sac")
LABELS = {"jog": "PD jog", "optimum": "optimal control", "ppo": "PPO", "sac": "SAC"}
PRODUCERS = {"jog": "gait-reproduce jog", "optimum": "gait-reproduce sprint20m",
             "ppo": "gait-train --algo ppo + gait-eval", "sac": "gait-train --algo sac + gait-eval"}
THESIS_FINISH = {"jog": 6.64, "optimum": 2.79}  # s, Celik Ch. 3
COLUMNS = (("finish_time", "finish time [s]"), ("finish_fraction", "finishing"), ("distance", "distance [m]"), ("top_speed", "top speed [m/s]"),
           ("foot_contacts", "foot contacts"), ("mean_contact_time", "mean contact [s]"),
           ("net_horizontal_impulse_bw_s", "net GRF_x impulse [BW s]"),
           ("propulsive_impulse_bw_s", "propulsive [BW s]"), ("braking_impulse_bw_s", "braking [BW s]"), ("env_steps", "env steps"), ("wall_time_s", "wall time [s]"))
SUMMARY_FALLBACK = ("top_speed", "foot_contacts", "mean_contact_time", "net_horizontal_impulse_bw_s")


def _read(path: Path, reader):
    try:
        return reader(path)
    except (OSError, ValueError, KeyError):
        return None


def load_source(name: str, folder: Path | None) -> dict:
    """One table row: the reported finish time, recomputed gait metrics, budget and notes."""
    row: dict = {"source": name, "label": LABELS[name], "folder": str(folder) if folder else None, "notes": []}
    if folder is None or not Path(folder).is_dir():
        row["notes"].append(f"missing: no folder {folder} (run {PRODUCERS[name]})")
        return row
    folder = Path(folder)
    rl = name in ("ppo", "sac")
    report = _read(folder / ("eval.json" if rl else "summary.json"), read_json)
    if report is None:
        row["notes"].append(f"missing: {folder / ('eval.json' if rl else 'summary.json')}")
    elif rl:
        s = report["summary"]
        ft = s.get("finish_time")
        row.update(finish_time=ft["median"] if ft else None, finish_fraction=s.get("finish_fraction"),
                   finish_time_distribution=ft, eval_episodes=s.get("episodes"),
                   env_steps=report["training"]["env_steps"], wall_time_s=report["training"]["wall_time_s"])
        if ft:
            row["notes"].append(f"finish time = median of {s['episodes']} deterministic episodes "
                                f"(min {ft['min']:.3f}, max {ft['max']:.3f} s)")
        else:
            row["notes"].append(f"no episode of {s['episodes']} finished; mean distance "
                                f"{s['mean_distance_covered']:.2f} m")
    else:
        finished = report.get("finished", report.get("finish_time") is not None)
        row.update(finish_time=report.get("finish_time"), wall_time_s=report.get("wall_time"),
                   finish_fraction=float(bool(finished)), thesis_finish_time=THESIS_FINISH[name])
        if report.get("iterations") is not None:
            row["iterations"] = report["iterations"]
    solution = _read(folder / "solution.npz", read_solution)
    if solution is None:
        row["notes"].append("no solution.npz: gait metrics from the report where it has them")
        for key in SUMMARY_FALLBACK:
            if report is not None and key in report and key not in row:
                row[key] = report[key]
    else:
        gait = gait_metrics(solution, distance=DISTANCE)
        row.update({k: v for k, v in gait.items() if k not in ("contacts", "finish_time")})
        row["contacts"] = gait["contacts"]
        row["trajectory_finish_time"] = gait["finish_time"]
        row["_solution"] = solution
    return row


def _fmt(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, (int, np.integer)):
        return f"{value:,d}"
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 100 else f"{value:,.0f}"
    return str(value)


def markdown_table(rows: list[dict]) -> str:
    head = "| | " + " | ".join(title for _, title in COLUMNS) + " |"
    sep = "|---" * (len(COLUMNS) + 1) + "|"
    lines = [head, sep]
    for r in rows:
        cells = []
        for key, _ in COLUMNS:
            v = r.get(key)
            cells.append(f"{v:.0%}" if key == "finish_fraction" and v is not None else _fmt(v))
        lines.append(f"| {r['label']} | " + " | ".join(cells) + " |")
    notes = [f"- **{r['label']}**: {n}" for r in rows for n in r["notes"]]
    text = ["# Sprint20m-v0: PD jog vs optimal control vs PPO vs SAC", "", *lines, ""]
    text += ["Gait metrics are recomputed from each `solution.npz` at a fifth of its integrator step "
             "(`gait_envs.agents.metrics`); finish time is the producer's own report (RL: median over evaluation "
             "episodes; the jog and the optimum are single deterministic runs). "
             f"Thesis: jog {THESIS_FINISH['jog']} s, optimum {THESIS_FINISH['optimum']} s.", ""]
    if notes:
        text += ["Notes:", *notes, ""]
    return "\n".join(text)


def _savefig(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)


def plot_trajectories(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_v, ax_x) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for r in rows:
        if "_solution" not in r:
            continue
        s = replay(r["_solution"])
        ax_v.plot(s["t"], s["hip_vx"], label=r["label"])
        ax_x.plot(s["t"], s["trunk_com_x"], label=r["label"])
    ax_x.axhline(DISTANCE, color="k", lw=0.8, ls=":")
    ax_v.set_ylabel("hip forward velocity [m/s]")
    ax_x.set_ylabel("trunk COM x [m]")
    ax_x.set_xlabel("time [s]")
    ax_v.legend()
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def plot_learning_curves(curves: dict[str, list[dict]], rows: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_d) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, evaluations in curves.items():
        steps = np.array([e["env_steps"] for e in evaluations], dtype=float)
        finish = np.array([e["finish_time"]["mean"] if e.get("finish_time") else np.nan for e in evaluations])
        ax_t.plot(steps, finish, "o-", ms=3, label=LABELS[name])
        ax_d.plot(steps, [e["mean_distance_covered"] for e in evaluations], "o-", ms=3, label=LABELS[name])
    for name, style in (("optimum", "--"), ("jog", ":")):
        ft = rows.get(name, {}).get("finish_time")
        if ft is not None:
            ax_t.axhline(ft, color="k", ls=style, lw=1, label=f"{LABELS[name]} {ft:.2f} s")
    ax_d.axhline(DISTANCE, color="k", ls="--", lw=1)
    ax_t.set_ylabel("finish time [s]\n(mean over finishing episodes)")
    ax_d.set_ylabel("distance reached [m]")
    ax_d.set_xlabel("env steps")
    ax_t.legend(fontsize=8)
    ax_d.legend(fontsize=8)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def compare(folders: dict[str, Path | None], out: Path) -> dict:
    """Builds the table, the JSON and both figures into ``out``; returns the JSON content."""
    unknown = set(folders) - set(SOURCES)
    if unknown:
        raise ValueError(f"unknown sources {sorted(unknown)}; expected {SOURCES}")
    rows = [load_source(name, folders.get(name)) for name in SOURCES]
    curves = {}
    for r in rows:
        if r["source"] in ("ppo", "sac") and r["folder"]:
            lc = _read(Path(r["folder"]) / "learning_curve.json", read_json)
            if lc and lc.get("evaluations"):
                curves[r["source"]] = lc["evaluations"]
    out = Path(out)
    plot_trajectories(rows, out / "compare.png")
    plot_learning_curves(curves, {r["source"]: r for r in rows}, out / "learning_curve.png")
    table = markdown_table(rows)
    atomic_write(out / "compare.md", lambda fh: fh.write(table.encode()))
    result = {"distance": DISTANCE, "rows": [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows],
              "learning_curves": curves}
    write_json(out / "compare.json", result)
    return result


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="gait-compare", description="PD jog vs optimum vs PPO vs SAC on Sprint20m-v0.")
    p.add_argument("--jog", type=Path, default=Path("out/jog"), help="output folder of gait-reproduce jog")
    p.add_argument("--optimum", type=Path, default=Path("out/sprint20m"), help="output folder of gait-reproduce sprint20m")
    p.add_argument("--ppo", type=Path, default=Path("results/rl/sprint20m_ppo"), help="gait-train/gait-eval folder of PPO")
    p.add_argument("--sac", type=Path, default=Path("results/rl/sprint20m_sac"), help="gait-train/gait-eval folder of SAC")
    p.add_argument("--out", type=Path, default=Path("results/rl/compare"), help="where the table and figures go")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        check_writable_folder(args.out, "--out")
        result = compare({"jog": args.jog, "optimum": args.optimum, "ppo": args.ppo, "sac": args.sac}, args.out)
    except (ValueError, OSError) as exc:
        return fail("gait-compare", exc)
    print((args.out / "compare.md").read_text())
    return 0 if result["rows"] else 1


if __name__ == "__main__":
    sys.exit(main())
