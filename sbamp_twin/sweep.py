"""Sweeps: one scenario run over conditions x arms x seeds, in parallel.

Each trial writes ``OUT/<condition>/<arm>/seed_<n>/metrics.json``; ``OUT/summary.json``
lists every finished trial. A trial whose metrics.json already exists (and was not
interrupted) is not run again, so an interrupted sweep resumes where it stopped. Every
condition is validated, and checked against the track, before anything is written, and
no trial path can leave OUT.
Ctrl-C or SIGTERM cancels what has not started, keeps what finished and still writes the
summary.
"""

from __future__ import annotations

import json
import os
import re
import resource
import signal
import socket
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from sbamp_twin.errors import ScenarioError, UserInputError
from sbamp_twin.interrupts import interrupt_deferred, raise_if_terminated
from sbamp_twin.outputs import atomic_path, check_out_dir, make_out_dir, write_json
from sbamp_twin.runtime.sim_runner import run_scenario
from sbamp_twin.runtime.track_checks import check_scenario_on_track
from sbamp_twin.scenario import ARMS, Scenario, _validate
from sbamp_twin.sim.tracks import load_track

MAX_TRIALS = 100_000  # a plan this large is a typo (and its list alone would fill memory)
MAX_WORKERS = 1024


@dataclass(frozen=True)
class Trial:
    condition: str
    value: float | None
    arm: str
    seed: int
    out_dir: str


def condition_name(parameter: str | None, value: float | None) -> str:
    """The directory name of a condition: ``<last part of the parameter>=<value>``, made of
    safe characters only (it can never be absolute, ``..`` or contain a separator)."""
    if value is None or not parameter:
        return "default"
    name = f"{parameter.split('.')[-1]}={value:g}"
    name = re.sub(r"[^A-Za-z0-9_.=+-]", "_", name).strip(".")
    return name or "condition"


def check_parameter(scenario: Scenario) -> None:
    """The sweep's parameter path must name an existing number in the scenario, and every
    value must give a valid scenario; raises ScenarioError naming the field otherwise."""
    sw = scenario.sweep
    src = scenario.source or "<scenario>"
    if not sw.parameter:
        return
    if not sw.values:
        raise ScenarioError(f"{src}: field 'sweep.values': empty; list the values of "
                            f"sweep.parameter '{sw.parameter}'")
    node: Any = scenario.model_dump()
    walked: list[str] = []
    for part in sw.parameter.split("."):
        here = ".".join(walked) or "<root>"
        if isinstance(node, list | tuple):
            if not re.fullmatch(r"\d+", part) or int(part) >= len(node):
                raise ScenarioError(
                    f"{src}: field 'sweep.parameter': '{sw.parameter}' does not exist: "
                    f"{here} has {len(node)} entries (indices 0..{len(node) - 1}), not {part!r}")
            node = node[int(part)]
        elif isinstance(node, dict):
            if part not in node:
                allowed = ", ".join(sorted(str(k) for k in node)) or "none"
                raise ScenarioError(
                    f"{src}: field 'sweep.parameter': '{sw.parameter}' does not exist: "
                    f"{here} has no {part!r} (it has: {allowed})")
            node = node[part]
        else:
            raise ScenarioError(f"{src}: field 'sweep.parameter': '{sw.parameter}' goes "
                                f"below the value at {here}")
        walked.append(part)
    if isinstance(node, bool) or not isinstance(node, int | float | type(None)):
        raise ScenarioError(f"{src}: field 'sweep.parameter': '{sw.parameter}' is not a "
                            f"number (it is {type(node).__name__})")
    for v in sw.values:
        try:
            scenario.with_path_value(sw.parameter, v)
        except ScenarioError as exc:
            raise ScenarioError(f"sweep value {v:g} of '{sw.parameter}': {exc}") from None
        except (LookupError, ValueError, TypeError) as exc:
            raise ScenarioError(f"{src}: field 'sweep.parameter': '{sw.parameter}' = {v:g} "
                                f"cannot be set ({exc})") from None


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
        if a == "policy" and not scenario.policy:
            raise UserInputError("arm 'policy' needs a controller: set policy: module:function "
                                 "in the scenario or pass --policy")
    check_parameter(scenario)
    values: list[float | None] = list(sw.values) if sw.parameter else [None]
    planned = len(values) * len(arms) * n
    if planned > MAX_TRIALS:
        raise UserInputError(f"--trials {n}: the sweep would plan {planned:,} trials "
                             f"(limit {MAX_TRIALS:,})")
    root = Path(out).resolve()
    out_trials = []
    for v in values:
        cond = condition_name(sw.parameter, v)
        for a in arms:
            for k in range(n):
                seed = scenario.seed + k
                d = out / cond / a / f"seed_{seed}"
                if root not in d.resolve().parents:  # the names are sanitised; belt and braces
                    raise UserInputError(f"sweep trial directory {d} would leave --out {out}")
                out_trials.append(Trial(cond, v, a, seed, str(d)))
    return out_trials


def trial_scenario(scenario: Scenario, trial: Trial) -> Scenario:
    sc = scenario
    if trial.value is not None and sc.sweep.parameter:
        sc = sc.with_path_value(sc.sweep.parameter, trial.value)
    return sc.with_overrides(arm=trial.arm, seed=trial.seed)


def check_conditions_on_track(scenario: Scenario, planned: list[Trial]) -> None:
    """Every condition x arm validates, and fits the track (start, teleports, obstacles),
    before anything is written: the track is loaded once, here."""
    space = None
    track = None
    for cond in sorted({(tr.condition, tr.value, tr.arm) for tr in planned}, key=str):
        sc = trial_scenario(scenario, Trial(cond[0], cond[1], cond[2], scenario.seed, ""))
        if track is None:
            track = load_track(sc.track, centerline=sc.centerline)
        try:
            space = check_scenario_on_track(sc, track, sc.stack_config(), space)
        except ScenarioError as exc:
            if cond[1] is None:
                raise
            raise ScenarioError(f"sweep value {cond[1]:g} of '{scenario.sweep.parameter}': "
                                f"{exc}") from None


def _run_trial(scenario_data: dict[str, Any], source: str, trial: Trial,
               record: bool, out_dir: Path | None = None) -> dict[str, Any]:
    """Worker entry point (top level so it pickles): the trial's metrics, its files in
    ``out_dir`` (default: the trial's own directory). ``record`` True records both files;
    False none (a sweep ignores the scenario's record: section)."""
    sc = trial_scenario(_validate(scenario_data, source), trial)
    return run_scenario(sc, out_dir or Path(trial.out_dir), record=record).metrics


def _load_done(trial: Trial) -> dict[str, Any] | None:
    """The metrics of a trial that ran to its end, else None (it must run again)."""
    path = Path(trial.out_dir) / "metrics.json"
    if not path.is_file():
        return None
    try:
        metrics = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, OSError):
        return None  # a torn or foreign file: run it again
    if not isinstance(metrics, dict) or metrics.get("interrupted"):
        return None  # a trial stopped part-way (Ctrl-C / SIGTERM in a one-worker sweep)
    return metrics


def run_sweep(scenario: Scenario, out: Path, *, trials: int | None = None, workers: int = 2,
              executor: str = "local", arms: tuple[str, ...] | None = None,
              record: bool = False, console: Console | None = None) -> dict[str, Any]:
    if executor not in ("local", "ray"):
        raise UserInputError(f"unknown executor {executor!r} (allowed: local, ray)")
    if not 1 <= workers <= MAX_WORKERS:
        raise UserInputError(f"--workers must be in 1..{MAX_WORKERS}, got {workers}")
    out = check_out_dir(out)
    planned = plan_trials(scenario, out, trials=trials, arms=arms)
    check_conditions_on_track(scenario, planned)
    make_out_dir(out)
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
    cluster: dict[str, Any] | None = None
    try:
        with progress:
            task = progress.add_task(f"sweep {scenario.name}", total=len(planned),
                                     completed=len(results))
            def advance() -> None:
                progress.advance(task)
                raise_if_terminated()  # a SIGTERM lost inside a trial still stops the sweep

            if executor == "ray":
                cluster = _run_ray(data, scenario.source, planned, todo, record, workers,
                                   results, advance)
            else:
                _run_local(data, scenario.source, planned, todo, record, workers, results,
                           advance)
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
        "executor": executor,
        "workers": workers,
        **({"ray": cluster} if cluster is not None else {}),
        "trials": [
            {**asdict(planned[i]), "metrics": results[i]} for i in sorted(results)
        ],
    }
    with interrupt_deferred():  # a second Ctrl-C must not lose the summary
        write_json(out / "summary.json", summary)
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
    pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo))),
                               initializer=_ignore_sigint)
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
    """Workers leave Ctrl-C to the parent, which stops them (SIGTERM, default action: the
    trial dies and its staged files never replace anything) and keeps finished trials."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's handler, if inherited


def _run_trial_collected(scenario_data: dict[str, Any], source: str, trial: Trial,
                         record: bool) -> dict[str, Any]:
    """Ray task: run the trial in a scratch directory on whichever node runs it and return
    its files, so the nodes of a cluster need not share a filesystem with the driver."""
    with tempfile.TemporaryDirectory(prefix="sbamp-trial-") as tmp:
        out = Path(tmp) / "trial"
        metrics = _run_trial(scenario_data, source, trial, record, out)
        files = {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}
    # ru_maxrss is KiB on Linux; a Ray worker process is reused, so this is its peak so far
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"metrics": metrics, "files": files, "peak_rss_mib": peak_mib,
            "node": socket.gethostname()}


def _store_collected(trial: Trial, collected: dict[str, Any]) -> dict[str, Any]:
    """Write a Ray trial's files into its directory; metrics.json last (it marks the trial
    done for a resumed sweep)."""
    out = make_out_dir(trial.out_dir)
    files: dict[str, bytes] = collected["files"]
    for name in sorted(files, key=lambda n: n == "metrics.json"):
        with atomic_path(out / name) as tmp:
            tmp.write_bytes(files[name])
    metrics: dict[str, Any] = collected["metrics"]
    return metrics


def _check_reachable(address: str) -> None:
    """Refuse a RAY_ADDRESS of the form host:port that nothing listens on at once (ray.init
    would retry for minutes); other forms (auto, ray://...) are left to Ray."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "/" in host or not host:
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5.0).close()
    except OSError as exc:
        raise UserInputError(f"RAY_ADDRESS={address}: cannot connect to a Ray cluster there "
                             f"({exc.strerror or exc})") from None


def _run_ray(data: dict[str, Any], source: str, planned: list[Trial], todo: list[int],
             record: bool, workers: int, results: dict[int, dict[str, Any]],
             advance: Any) -> dict[str, Any]:
    """Trials as Ray tasks: on the cluster at $RAY_ADDRESS if set, else on a local Ray
    instance with ``workers`` CPUs. Each task returns its trial's files, which the driver
    writes under OUT. Returns what the summary says of the cluster: its address, the nodes
    that ran trials, the workers' peak memory and the bytes collected."""
    try:
        # lazy: Ray is optional (the sweep's cluster executor)
        import ray
    except ImportError:
        raise UserInputError(
            "executor 'ray' needs Ray: pip install 'sbamp-twin[ray]' (or use --executor local)"
        ) from None
    address = os.environ.get("RAY_ADDRESS")
    if not ray.is_initialized():
        if address:
            _check_reachable(address)
            try:
                ray.init(address=address, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                reason = " ".join(str(exc).split())[:200]
                raise UserInputError(f"RAY_ADDRESS={address}: cannot connect to a Ray "
                                     f"cluster there ({reason})") from None
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(_run_trial_collected)
    refs = {remote.remote(data, source, planned[i], record): i for i in todo}
    nodes: set[str] = set()
    peak, collected = 0.0, 0
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for r in ready:
                i = refs.pop(r)
                got = ray.get(r)
                results[i] = _store_collected(planned[i], got)
                nodes.add(got["node"])
                peak = max(peak, got["peak_rss_mib"])
                collected += sum(len(b) for b in got["files"].values())
                advance()
    finally:
        for r in refs:
            ray.cancel(r)
    return {"address": address or "local", "nodes": sorted(nodes),
            "peak_worker_rss_mib": round(peak, 1), "collected_mib": round(collected / 2**20, 3)}
