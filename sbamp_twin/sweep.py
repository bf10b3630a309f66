"""Sweeps: one scenario run over conditions x arms x seeds, in parallel.

Each trial writes ``OUT/<condition>/<arm>/seed_<n>/metrics.json``; ``OUT/summary.json``
lists every finished trial. A trial whose metrics.json already exists is not run again,
so an interrupted sweep resumes where it stopped. Ctrl-C cancels what has not started,
keeps what finished and still writes the summary.
"""

from __future__ import annotations

import json
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from sbamp_twin.errors import UserInputError
from sbamp_twin.scenario import ARMS, Scenario, _validate


@dataclass(frozen=True)
class Trial:
    condition: str
    value: float | None
    arm: str
    seed: int
    out_dir: str


def plan_trials(scenario: Scenario, out: Path, *, trials: int | None = None,
                arms: tuple[str, ...] | None = None) -> list[Trial]:
    sw = scenario.sweep
    n = trials if trials is not None else sw.trials
    if n < 1:
        raise UserInputError("--trials must be at least 1")
    arms = arms or sw.arms
    for a in arms:
        if a not in ARMS:
            raise UserInputError(f"unknown arm {a!r} (allowed: {', '.join(ARMS)})")
    values: list[float | None] = list(sw.values) if sw.parameter else [None]
    out_trials = []
    for v in values:
        cond = "default" if v is None else f"{sw.parameter.split('.')[-1]}={v:g}"  # type: ignore[union-attr]
        for a in arms:
            for k in range(n):
                seed = scenario.seed + k
                d = out / cond / a / f"seed_{seed}"
                out_trials.append(Trial(cond, v, a, seed, str(d)))
    return out_trials


def trial_scenario(scenario: Scenario, trial: Trial) -> Scenario:
    sc = scenario
    if trial.value is not None and sc.sweep.parameter:
        sc = sc.with_path_value(sc.sweep.parameter, trial.value)
    return sc.with_overrides(arm=trial.arm, seed=trial.seed)


def _run_trial(scenario_data: dict[str, Any], source: str, trial: Trial,
               record: bool) -> dict[str, Any]:
    """Worker entry point (top level so it pickles)."""
    from sbamp_twin.runtime.sim_runner import run_scenario

    sc = trial_scenario(_validate(scenario_data, source), trial)
    if not record:
        sc = sc.with_overrides(record={"rerun": False, "mcap": False, "every_n": 1})
    return run_scenario(sc, Path(trial.out_dir), record=record).metrics


def _load_done(trial: Trial) -> dict[str, Any] | None:
    path = Path(trial.out_dir) / "metrics.json"
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            return None  # a torn file from a killed worker: run it again
    return None


def run_sweep(scenario: Scenario, out: Path, *, trials: int | None = None, workers: int = 2,
              executor: str = "local", arms: tuple[str, ...] | None = None,
              record: bool = False, console: Console | None = None) -> dict[str, Any]:
    if executor not in ("local", "ray"):
        raise UserInputError(f"unknown executor {executor!r} (allowed: local, ray)")
    if workers < 1:
        raise UserInputError("--workers must be at least 1")
    out.mkdir(parents=True, exist_ok=True)
    planned = plan_trials(scenario, out, trials=trials, arms=arms)
    results: dict[int, dict[str, Any]] = {}
    todo = []
    for i, tr in enumerate(planned):
        done = _load_done(tr)
        if done is not None:
            results[i] = done
        else:
            todo.append(i)
    data = scenario.model_dump()
    data.pop("source", None)
    t0 = time.perf_counter()
    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                        MofNCompleteColumn(), TimeRemainingColumn(), console=console,
                        transient=False)
    interrupted = False
    try:
        with progress:
            task = progress.add_task(f"sweep {scenario.name}", total=len(planned),
                                     completed=len(results))
            if executor == "ray":
                _run_ray(data, scenario.source, planned, todo, record, workers, results,
                         lambda: progress.advance(task))
            else:
                _run_local(data, scenario.source, planned, todo, record, workers, results,
                           lambda: progress.advance(task))
    except KeyboardInterrupt:
        interrupted = True
        # A trial can finish (its metrics.json written) between the last result the
        # parent collected and the interrupt: the files on disk are the record.
        for i in todo:
            if i not in results and (done := _load_done(planned[i])) is not None:
                results[i] = done
    summary = {
        "scenario": scenario.name,
        "source": scenario.source,
        "parameter": scenario.sweep.parameter,
        "label": scenario.sweep.label or scenario.sweep.parameter,
        "planned": len(planned),
        "completed": len(results),
        "interrupted": interrupted,
        "wall_time_s": round(time.perf_counter() - t0, 2),
        "trials": [
            {**asdict(planned[i]), "metrics": results[i]} for i in sorted(results)
        ],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if interrupted:
        raise KeyboardInterrupt
    return summary


def _run_local(data: dict[str, Any], source: str, planned: list[Trial], todo: list[int],
               record: bool, workers: int, results: dict[int, dict[str, Any]],
               advance: Any) -> None:
    if workers == 1:
        for i in todo:
            results[i] = _run_trial(data, source, planned[i], record)
            advance()
        return
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)
    futures: dict[Future[dict[str, Any]], int] = {}
    finished_cleanly = False
    try:
        pending = list(todo)
        while pending or futures:
            while pending and len(futures) < 2 * workers:
                i = pending.pop(0)
                futures[pool.submit(_run_trial, data, source, planned[i], record)] = i
            finished, _ = wait(futures, return_when=FIRST_COMPLETED)
            for f in finished:
                i = futures.pop(f)
                results[i] = f.result()
                advance()
        finished_cleanly = True
    finally:
        if not finished_cleanly:
            # Ctrl-C or a failed trial: drop what has not finished, stop the workers now.
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which stops them and keeps finished trials."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_ray(data: dict[str, Any], source: str, planned: list[Trial], todo: list[int],
             record: bool, workers: int, results: dict[int, dict[str, Any]],
             advance: Any) -> None:
    """Trials as Ray tasks: on the cluster at $RAY_ADDRESS if set, else on a local Ray
    instance with ``workers`` CPUs."""
    try:
        import ray
    except ImportError:
        raise UserInputError(
            "executor 'ray' needs Ray: pip install 'sbamp-twin[ray]' (or use --executor local)"
        ) from None
    import os

    if not ray.is_initialized():
        if os.environ.get("RAY_ADDRESS"):
            ray.init(log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(_run_trial)
    refs = {remote.remote(data, source, planned[i], record): i for i in todo}
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for r in ready:
                results[refs.pop(r)] = ray.get(r)
                advance()
    finally:
        for r in refs:
            ray.cancel(r)
