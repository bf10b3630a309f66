"""Reports for sweeps: Markdown tables (mean and 95% confidence interval per condition and
arm) and matplotlib PNGs (rates against the swept parameter, trajectory overlays)."""

from __future__ import annotations

import hashlib
import json
import logging
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import t as student_t

from sbamp_twin.errors import UserInputError
from sbamp_twin.failure_report import failure_section
from sbamp_twin.outputs import write_text

log = logging.getLogger(__name__)

TABLE_METRICS: tuple[tuple[str, str], ...] = (
    ("post_disturbance_planner_solution_rate_hz", "planner solution rate after disturbance (Hz)"),
    ("post_disturbance_valid_command_rate_hz", "valid-command rate after disturbance (Hz)"),
    ("planner_solution_rate_hz", "planner solution rate (Hz)"),
    ("valid_command_rate_hz", "valid-command rate (Hz)"),
    ("collisions", "collisions"),
    ("safety_interventions.episodes.aeb", "emergency-braking (AEB) episodes"),
    ("recovery_rate", "recovery rate"),
    ("time_to_recover_s", "time to recover (s)"),
    ("min_clearance_m", "min clearance (m)"),
    ("planner_latency_p95_s", "planner latency p95 (s)"),
    ("tracking_error_rms_m", "tracking error RMS (m)"),
    ("max_command_jump.speed", "max speed jump at handoff (m/s)"),
    ("max_command_jump.steering", "max steering jump at handoff (rad)"),
    ("progress_m", "progress (m)"),
)


def metric_value(metrics: dict[str, Any], key: str) -> float | None:
    if key == "time_to_recover_s":
        times = [float(t) for d in metrics.get("disturbances", [])
                 if d.get("recovered") and isinstance(t := d.get("time_to_recover_s"), int | float)
                 and not isinstance(t, bool) and math.isfinite(t)]
        return float(np.mean(times)) if times else None
    node: Any = metrics
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, int | float):
        return None  # absent, null (a non-finite value) or not a number
    return float(node) if math.isfinite(node) else None


def mean_ci(values: list[float]) -> tuple[float, float, int]:
    """Mean and half-width of the 95% confidence interval (Student t)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan, 0
    mean = float(np.mean(values))
    if n == 1:
        return mean, math.nan, 1
    half = float(student_t.ppf(0.975, n - 1) * np.std(values, ddof=1) / math.sqrt(n))
    return mean, half, n


def _fmt(mean: float, half: float, n: int) -> str:
    if n == 0 or math.isnan(mean):
        return "n/a"
    if math.isnan(half):
        return f"{mean:.3g} (n={n})"
    return f"{mean:.3g} ± {half:.2g} (n={n})"


def load_summary(sweep_dir: Path) -> dict[str, Any]:
    """Read and check ``summary.json``; a malformed one is a UserInputError naming the
    field (the report is never half written from it)."""
    path = sweep_dir / "summary.json"
    if not sweep_dir.is_dir():
        raise UserInputError(f"{sweep_dir}: not a directory (pass the --out of a sweep)")
    if not path.is_file():
        raise UserInputError(f"{sweep_dir}: no summary.json (run `sbamp-twin sweep` first)")
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise UserInputError(f"{path}: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise UserInputError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})"
                             ) from None
    except RecursionError:
        raise UserInputError(f"{path}: nested too deeply to be a sweep summary") from None
    check_summary(summary, path)
    return summary


def _need(ok: bool, path: Path, field: str, what: str) -> None:
    if not ok:
        raise UserInputError(f"{path}: field '{field}' must be {what}")


def check_summary(summary: Any, path: Path) -> None:
    """The fields the report reads, with the types it reads them as."""
    _need(isinstance(summary, dict), path, "<root>", "an object (a sweep summary)")
    _need(isinstance(summary.get("scenario"), str), path, "scenario", "text")
    for key in ("planned", "completed"):
        v = summary.get(key)
        _need(isinstance(v, int) and not isinstance(v, bool) and v >= 0, path, key,
              "a whole number >= 0")
    for key in ("parameter", "label", "source"):
        _need(summary.get(key) is None or isinstance(summary[key], str), path, key,
              "text or null")
    trials = summary.get("trials")
    _need(isinstance(trials, list), path, "trials", "a list")
    for i, tr in enumerate(trials):
        where = f"trials.{i}"
        _need(isinstance(tr, dict), path, where, "an object")
        for key in ("condition", "arm", "out_dir"):
            _need(isinstance(tr.get(key), str), path, f"{where}.{key}", "text")
        v = tr.get("value")
        _need(v is None or (isinstance(v, int | float) and not isinstance(v, bool)
                            and math.isfinite(v)), path, f"{where}.value",
              "a finite number or null")
        _need(isinstance(tr.get("metrics"), dict), path, f"{where}.metrics", "an object")
        dist = tr["metrics"].get("disturbances", [])
        _need(isinstance(dist, list) and all(isinstance(d, dict) for d in dist), path,
              f"{where}.metrics.disturbances", "a list of objects")


def group(summary: dict[str, Any]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for tr in summary["trials"]:
        groups[(tr["condition"], tr["arm"])].append(tr)
    return groups


def write_report(sweep_dir: Path) -> Path:
    summary = load_summary(sweep_dir)
    groups = group(summary)
    conditions = sorted({c for c, _ in groups}, key=lambda c: _cond_sort_key(summary, c))
    arms = sorted({a for _, a in groups})
    lines = [f"# Sweep report: {summary['scenario']}", "",
             f"Source: `{summary.get('source', '')}`; {summary['completed']} of "
             f"{summary['planned']} trials finished"
             + (" (interrupted)" if summary.get("interrupted") else "") + ".", "",
             "Each cell: mean ± half-width of the 95% confidence interval (Student t), "
             "with the number of trials.", ""]
    for key, title in TABLE_METRICS:
        rows = []
        for c in conditions:
            cells = []
            for a in arms:
                vals = [v for tr in groups.get((c, a), [])
                        if (v := metric_value(tr["metrics"], key)) is not None]
                cells.append(_fmt(*mean_ci(vals)))
            rows.append(f"| {c} | " + " | ".join(cells) + " |")
        lines += [f"### {title}", "", "| condition | " + " | ".join(arms) + " |",
                  "|---" * (len(arms) + 1) + "|", *rows, ""]
    lines += failure_list(summary)
    pngs = _plots(sweep_dir, summary, groups, conditions, arms)
    if pngs:
        lines += ["## Plots", ""] + [f"![{p.stem}]({p.name})" for p in pngs] + [""]
    path = sweep_dir / "report.md"
    write_text(path, "\n".join(lines))
    return path


def failure_list(summary: dict[str, Any]) -> list[str]:
    """Disturbances by kind and every failure with its seed, time, kind and re-run command
    (kept apart from the tables above: ``failure_report`` owns it)."""
    return failure_section(summary)


def _cond_sort_key(summary: dict[str, Any], cond: str) -> tuple[float, str]:
    for tr in summary["trials"]:
        if tr["condition"] == cond and tr.get("value") is not None:
            return float(tr["value"]), cond
    return math.inf, cond


def _plots(sweep_dir: Path, summary: dict[str, Any],
           groups: dict[tuple[str, str], list[dict[str, Any]]], conditions: list[str],
           arms: list[str]) -> list[Path]:
    # lazy: matplotlib only for the plots, its Agg backend set first
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: after the backend is chosen

    out: list[Path] = []
    if summary.get("parameter"):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for ax, key, title in (
                (axes[0], "post_disturbance_planner_solution_rate_hz", "planner solution rate"),
                (axes[1], "post_disturbance_valid_command_rate_hz", "valid-command rate")):
            for a in arms:
                xs, ms, hs = [], [], []
                for c in conditions:
                    trials = groups.get((c, a), [])
                    vals = [v for tr in trials
                            if (v := metric_value(tr["metrics"], key)) is not None]
                    if not vals:
                        continue
                    m, h, _ = mean_ci(vals)
                    xs.append(trials[0]["value"])
                    ms.append(m)
                    hs.append(0.0 if math.isnan(h) else h)
                style = {"sbamp": ("o", "-"), "rrt_pure_pursuit": ("s", "--")}.get(a, ("^", ":"))
                ax.errorbar(xs, ms, yerr=hs, marker=style[0], ls=style[1], capsize=3, label=a,
                            markersize=7 if style[0] == "s" else 5)
            ax.set_title(f"{title} after the disturbance", fontsize=10)
            ax.set_ylim(bottom=0.0, top=max(1.0, ax.get_ylim()[1] * 1.15))
            if key.endswith("planner_solution_rate_hz"):
                ax.axhline(2.0, color="grey", ls="--", lw=1, label="2 Hz threshold")
            ax.set_xlabel(summary.get("label") or summary["parameter"])
            ax.set_ylabel("Hz")
            ax.grid(alpha=0.3)
            ax.legend()
        fig.tight_layout()
        path = sweep_dir / "rates.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        out.append(path)
    out += _trajectory_plots(sweep_dir, groups, conditions, arms, plt)
    out += _lap_speed_plots(sweep_dir, groups, conditions, arms, plt)
    return out


def _lap_speed_plots(sweep_dir: Path, groups: dict[tuple[str, str], list[dict[str, Any]]],
                     conditions: list[str], arms: list[str], plt: Any) -> list[Path]:
    """Speed along the centerline over each trial's last completed lap (closed tracks),
    one panel per condition with a line per arm: where each arm is fast and where slow."""
    fig, axes = plt.subplots(len(conditions), 1, figsize=(10, 2.6 * len(conditions)),
                             squeeze=False)
    drew = False
    for ax, c in zip(axes[:, 0], conditions, strict=True):
        for a in arms:
            for k, tr in enumerate(groups.get((c, a), [])[:1]):
                laps = tr["metrics"].get("laps") or []
                traj = Path(tr["out_dir"]) / "trajectory.csv"
                scene = Path(tr["out_dir"]) / "scene.json"
                if not laps or not traj.is_file() or not scene.is_file():
                    continue
                lap = laps[-1]
                data = np.loadtxt(traj, delimiter=",", skiprows=1, ndmin=2)
                # laps follow each other from the first sample (older runs lack start_s)
                t0 = lap.get("start_s", sum(x["lap_time_s"] for x in laps[:-1]))
                t1 = t0 + lap["lap_time_s"]
                data = data[(data[:, 0] >= t0) & (data[:, 0] <= t1)]
                cl = np.array(json.loads(scene.read_text())["centerline"])
                s = _arc_lengths(cl, data[:, 1:3])
                order = np.argsort(s)
                ax.plot(s[order], data[order, 4], lw=1.2, label=f"{a} ({lap['lap_time_s']:.1f} s)",
                        ls="-" if a == "sbamp" else "--")
                drew = drew or k == 0
        ax.set_title(f"{c}: speed over the last lap", fontsize=10)
        ax.set_xlabel("centerline arc length (m)")
        ax.set_ylabel("speed (m/s)")
        ax.grid(alpha=0.3)
        if ax.get_lines():
            ax.legend(fontsize=8)
    out = []
    if drew:
        fig.tight_layout()
        path = sweep_dir / "lap_speed.png"
        fig.savefig(path, dpi=110)
        out.append(path)
    plt.close(fig)
    return out


def _arc_lengths(line: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Arc length along the closed polyline ``line`` of the nearest point to each of ``pts``."""
    a = line
    d = np.roll(line, -1, axis=0) - a
    seglen = np.hypot(d[:, 0], d[:, 1])
    cum = np.concatenate(([0.0], np.cumsum(seglen)[:-1]))
    out = np.empty(len(pts))
    for i, p in enumerate(pts):
        u = np.clip(((p - a) * d).sum(1) / np.maximum(seglen**2, 1e-12), 0.0, 1.0)
        dist = np.hypot(*(a + u[:, None] * d - p).T)
        j = int(np.argmin(dist))
        out[i] = cum[j] + u[j] * seglen[j]
    return out


def _trajectory_plots(sweep_dir: Path, groups: dict[tuple[str, str], list[dict[str, Any]]],
                      conditions: list[str], arms: list[str], plt: Any) -> list[Path]:
    out = []
    for c in conditions:
        fig, axes = plt.subplots(1, len(arms), figsize=(6 * len(arms), 4), squeeze=False)
        drew = False
        for ax, a in zip(axes[0], arms, strict=True):
            for tr in groups.get((c, a), [])[:20]:
                data = _read_trajectory(Path(tr["out_dir"]) / "trajectory.csv")
                if data is not None:
                    ax.plot(data[:, 1], data[:, 2], lw=1, alpha=0.7)
                    drew = True
            _draw_track(ax, groups.get((c, a), []))
            ax.set_title(f"{c}: {a}")
            ax.set_aspect("equal")
            ax.grid(alpha=0.3)
        if drew:
            fig.tight_layout()
            path = sweep_dir / f"trajectories_{_slug(c)}.png"
            fig.savefig(path, dpi=110)
            out.append(path)
        plt.close(fig)
    return out


def _read_trajectory(path: Path) -> np.ndarray | None:
    """(N, >=3) rows t, x, y, ... of a trial's trajectory.csv; None if absent or unreadable
    (a report of what is there beats no report)."""
    if not path.is_file():
        return None
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (ValueError, OSError, UnicodeDecodeError):
        log.warning("%s: not a trajectory table; left out of the plot", path)
        return None
    if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] < 3:
        return None
    return data


def _draw_track(ax: Any, trials: list[dict[str, Any]]) -> None:
    if not trials:
        return
    scene = Path(trials[0]["out_dir"]) / "scene.json"
    if not scene.is_file():
        return
    try:
        data = json.loads(scene.read_text(encoding="utf-8"))
        outlines = [np.asarray(o, dtype=np.float64) for o in
                    [*data["walls"], *data.get("obstacles", [])]]
        cl = np.asarray(data["centerline"], dtype=np.float64)
        if any(o.ndim != 2 or o.shape[1] != 2 for o in outlines) or cl.ndim != 2:
            raise ValueError("outlines must be (N, 2)")
    except (ValueError, TypeError, KeyError, OSError, UnicodeDecodeError, AttributeError):
        log.warning("%s: not a scene file; the track is left out of the plot", scene)
        return
    for corners in outlines:
        ax.fill(corners[:, 0], corners[:, 1], color="0.3")
    ax.plot(cl[:, 0], cl[:, 1], "k--", lw=0.8)


def _slug(text: str) -> str:
    """A file-name-safe form of a condition name (no separators, bounded length)."""
    slug = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in text)
    if len(slug) > 80:
        slug = slug[:64] + "_" + hashlib.sha1(text.encode()).hexdigest()[:10]
    return slug.strip(".") or "condition"
