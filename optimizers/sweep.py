"""Sweep runner: many independent optimisations (model edits x guesses), each in its own
process, resumable, on local processes or a Ray cluster.

A *task* is a module-level function named ``"package.module:function"`` that takes a case's
plain-data ``params`` (a JSON object) and returns a JSON-able dict; workers import it
themselves, so no live MuJoCo or CasADi object crosses a process boundary.  Every finished
case is written atomically to ``OUT/cases/NAME.json``; ``resume=True`` skips the recorded ones
(``retry_failed=True`` re-runs the failed ones), and a case whose recorded params differ from
the requested ones is an error, never a silent reuse.  A task that raises is recorded as
failed with its reason; the other cases go on.

    records = run_sweep("gait_envs.optimizers.examples:point_mass_min_time",
                        [Case("m2", {"mass": 2.0}), Case("m4", {"mass": 4.0})], Path("out/sweep"),
                        backend="local", workers=2)
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from gait_envs.io import read_json, write_json

BACKENDS = ("local", "ray")
# One BLAS/OpenMP thread per worker: a sweep's parallelism is across cases.
SINGLE_THREAD_ENV = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
PARENT_POLL = 0.5  # s between a worker's checks that its parent is alive
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


@dataclass(frozen=True)
class Case:
    """One run of a sweep: a file-safe unique ``name`` and the task's plain-data ``params``."""

    name: str
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if not _NAME.match(self.name):
            raise ValueError(f"case name {self.name!r} must be letters, digits and _ . + - (it names a file)")


def resolve_task(task: str) -> Callable[[dict], dict]:
    """The function ``"module:function"`` names; ValueError if it does not exist."""
    module_name, _, attr = task.partition(":")
    if not module_name or not attr:
        raise ValueError(f"task {task!r} must be 'package.module:function'")
    try:
        function = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"task {task!r} cannot be imported: {err}") from err
    if not callable(function):
        raise ValueError(f"task {task!r} is not a function")
    return function


def run_case(task: str, name: str, params: dict) -> dict:
    """Runs one case in a worker; returns its record (status ok with the result, or failed
    with the exception's type and message)."""
    start = time.perf_counter()
    try:
        result = resolve_task(task)(params)
        if not isinstance(result, dict):
            raise TypeError(f"task {task} returned {type(result).__name__}, not a dict")
        record = {"status": "ok", "result": result}
    except Exception as err:  # noqa: BLE001  a failing case is data, not a crash of the sweep
        last = traceback.extract_tb(err.__traceback__)[-1]
        record = {"status": "failed", "error": f"{type(err).__name__}: {err}",
                  "where": f"{Path(last.filename).name}:{last.lineno}"}
    return {"name": name, "task": task, "params": params, **record, "wall_time": time.perf_counter() - start}


def _died(task: str, case: Case, error: str) -> dict:
    """The record of a case whose worker process died before returning one."""
    return {"name": case.name, "task": task, "params": case.params, "status": "failed", "error": error,
            "wall_time": 0.0}


def case_path(out: Path, name: str) -> Path:
    return Path(out) / "cases" / f"{name}.json"


def _to_run(task: str, cases: Sequence[Case], out: Path, *, resume: bool, retry_failed: bool) -> list[Case]:
    """The cases still to run; ValueError for a recorded case of other params or task."""
    todo = []
    for case in cases:
        path = case_path(out, case.name)
        if not path.is_file():
            todo.append(case)
            continue
        if not resume:
            raise ValueError(f"{path} exists: pass resume=True (--resume) to continue the sweep in {out}, "
                             f"or choose an empty folder")
        record = read_json(path)
        if record.get("params") != case.params or record.get("task") != task:
            raise ValueError(f"{path} was made with task {record.get('task')!r} and params {record.get('params')}, "
                             f"not {task!r} and {case.params}: use another folder")
        if record.get("status") != "ok" and retry_failed:
            todo.append(case)
    return todo


class Progress:
    """One text bar across the cases, and a line per finished case with its iterations."""

    def __init__(self, total: int, done: int, stream=None):
        self.total, self.done, self.stream = total, done, stream or sys.stderr

    def finished(self, record: dict) -> None:
        self.done += 1
        width = 20
        bar = "#" * round(width * self.done / max(self.total, 1))
        result = record.get("result") or {}
        its = f", {result['iterations']} iterations" if "iterations" in result else ""
        what = "ok" if record["status"] == "ok" else f"FAILED ({record['error']})"
        print(f"sweep [{bar:<{width}}] {self.done}/{self.total} {record['name']}: {what}{its}, "
              f"{record['wall_time']:.1f} s", file=self.stream, flush=True)


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """Sets environment variables for the processes started inside the block."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _watch_parent(parent: int) -> None:
    """A worker's watchdog: exit as soon as the process that started it is gone (its parent id
    changes), so that a killed sweep leaves no worker running its case, or the next queued one,
    into the sweep's folders."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL)
    os._exit(1)


def _start_worker(parent: int, initializer: Callable | None, initargs: tuple) -> None:
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="parent-watchdog").start()
    if initializer is not None:
        initializer(*initargs)


@contextlib.contextmanager
def worker_pool(workers: int, *, initializer: Callable | None = None, initargs: tuple = ()
                ) -> Iterator[ProcessPoolExecutor]:
    """A spawn-context process pool of ``workers`` processes, each with one BLAS/OpenMP thread
    (``SINGLE_THREAD_ENV``): the parallelism is across tasks.  Each worker ends itself when this
    process dies (``_watch_parent``): a pool's workers outlive a killed parent otherwise."""
    with _environment(SINGLE_THREAD_ENV), ProcessPoolExecutor(
            workers, mp_context=get_context("spawn"), initializer=_start_worker,
            initargs=(os.getpid(), initializer, initargs)) as pool:
        yield pool


def _run_local(task: str, cases: list[Case], workers: int, on_record: Callable[[dict], None]) -> None:
    """A ``worker_pool``, one case per process at a time."""
    with worker_pool(workers) as pool:
        futures = {pool.submit(run_case, task, c.name, c.params): c for c in cases}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                case = futures[future]
                try:
                    on_record(future.result())
                except BrokenProcessPool as err:  # the worker died (killed, out of memory)
                    on_record(_died(task, case, f"worker process died: {err}"))


def _run_ray(task: str, cases: list[Case], workers: int, address: str | None,
             on_record: Callable[[dict], None]) -> None:
    """Ray tasks of one CPU each; joins the cluster at ``address`` or starts a local one.  The
    workers import the task themselves: gait_envs must be installed where they run (from a
    source checkout, start outside it, or its uninstalled ``gait_envs/`` shadows the package)."""
    try:
        import ray
    except ImportError as err:
        raise RuntimeError("backend 'ray' needs Ray: pip install 'gait_envs[cluster]'") from err
    if not ray.is_initialized():
        ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                 runtime_env={"env_vars": SINGLE_THREAD_ENV}, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(run_case)
    refs = {remote.remote(task, c.name, c.params): c for c in cases}
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        for ref in ready:
            case = refs[ref]
            try:
                on_record(ray.get(ref))
            except ray.exceptions.RayError as err:  # the worker died
                on_record(_died(task, case, f"ray worker failed: {type(err).__name__}"))


def pick_names(names: str | None, every: Sequence[str]) -> list[str]:
    """The comma-separated ``names`` (a --cases value) among ``every``, in ``every``'s order (None: all of
    them); ValueError naming any unknown one, or an empty choice."""
    if names is None:
        return list(every)
    chosen = [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in chosen if n not in every]
    if unknown or not chosen:
        raise ValueError(f"--cases {names!r}: unknown {unknown or 'empty'}; the cases are {sorted(every)}")
    return [n for n in every if n in chosen]


def run_sweep(task: str, cases: Sequence[Case], out: Path, *, backend: str = "local", workers: int = 1,
              address: str | None = None, resume: bool = False, retry_failed: bool = False,
              progress: bool = True) -> list[dict]:
    """Runs the cases not yet recorded in ``out`` and returns every case's record, in the
    order of ``cases``."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if address is not None and backend != "ray":
        raise ValueError(f"address {address!r} is only for backend 'ray'")
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise ValueError(f"case names repeat: {sorted({n for n in names if names.count(n) > 1})}")
    resolve_task(task)  # fail now, not in every worker
    out = Path(out)
    todo = _to_run(task, cases, out, resume=resume, retry_failed=retry_failed)
    bar = Progress(len(cases), len(cases) - len(todo)) if progress else None

    def on_record(record: dict) -> None:
        write_json(case_path(out, record["name"]), record)
        if bar:
            bar.finished(record)

    if todo:
        (out / "cases").mkdir(parents=True, exist_ok=True)
        if backend == "local":
            _run_local(task, todo, workers, on_record)
        else:
            _run_ray(task, todo, workers, address, on_record)
    return [read_json(case_path(out, n)) for n in names]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The sweep options of a study's command line."""
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="local: a process pool on this machine; ray: Ray tasks (pip install 'gait_envs[cluster]')")
    parser.add_argument("--workers", type=int, default=1,
                        help="parallel cases (processes, or Ray CPUs when Ray starts locally)")
    parser.add_argument("--address", default=None, help="Ray cluster address, e.g. ray://head:10001 (backend ray)")
    parser.add_argument("--resume", action="store_true", help="skip the cases already recorded in --out")
    parser.add_argument("--retry-failed", action="store_true", help="with --resume, re-run the failed cases")
