"""The failure list and the per-kind table of a sweep's disturbances (for ``report``).

Every disturbance that did not recover is listed with its arm, seed, time, kind, size and
why it failed, and with the command that re-runs exactly that trial up to just past the
failure (runs are deterministic per seed, so the re-run shows the same failure).
"""

from __future__ import annotations

import math
import shlex
from collections import defaultdict
from typing import Any

RERUN_MARGIN_S = 10.0  # s of sim after the failed disturbance that the re-run keeps


def failures(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per disturbance that did not recover, in arm, seed, time order."""
    rows = []
    for tr in summary.get("trials", []):
        m = tr.get("metrics") or {}
        for d in m.get("disturbances", []) or []:
            if d.get("recovered"):
                continue
            rows.append({"condition": tr.get("condition"), "value": tr.get("value"),
                         "arm": tr.get("arm"), "seed": tr.get("seed"), "t": d.get("t"),
                         "kind": d.get("kind"), "magnitude": d.get("magnitude"),
                         "failure": d.get("failure"),
                         "duration_s": m.get("duration_s")})
    return sorted(rows, key=lambda r: (str(r["arm"]), r["seed"] or 0, r["t"] or 0.0))


def rerun_command(summary: dict[str, Any], row: dict[str, Any]) -> str:
    """``sbamp-twin run`` of this trial, cut ``RERUN_MARGIN_S`` after the disturbance."""
    t = float(row["t"] or 0.0)
    duration = math.ceil(t + RERUN_MARGIN_S)
    if row.get("duration_s"):
        duration = min(duration, math.ceil(float(row["duration_s"])))
    source = summary.get("source") or "SCENARIO.yaml"
    out = f"runs/rerun_{row['arm']}_seed{row['seed']}_t{t:.0f}"
    cmd = (f"sbamp-twin run {shlex.quote(source)} --arm {row['arm']} --seed {row['seed']} "
           f"--duration {duration} --out {out}")
    if summary.get("parameter") and row.get("value") is not None:
        cmd += f"  # with {summary['parameter']} = {row['value']:g} set in the scenario"
    return cmd


def by_kind(summary: dict[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    """(arm, kind) -> count, recovered, collisions and the worst fault measurements."""
    table: dict[tuple[str, str], dict[str, Any]] = defaultdict(
        lambda: {"count": 0, "recovered": 0, "collision": 0, "stop": None,
                 "standstill": None, "blind": None})
    for tr in summary.get("trials", []):
        for d in (tr.get("metrics") or {}).get("disturbances", []) or []:
            row = table[(str(tr.get("arm")), str(d.get("kind")))]
            row["count"] += 1
            row["recovered"] += int(bool(d.get("recovered")))
            fault = d.get("fault") or {}
            row["collision"] += int(d.get("failure") == "collision"
                                    or bool(fault.get("collisions_during")))
            for key, src in (("stop", "time_to_stop_command_s"),
                             ("standstill", "time_to_standstill_s"),
                             ("blind", "distance_blind_m")):
                v = fault.get(src) if fault.get("blind") else None
                if v is not None:
                    row[key] = v if row[key] is None else max(row[key], v)
    return dict(table)


def failure_section(summary: dict[str, Any]) -> list[str]:
    """Markdown: disturbances by kind and arm, then every failure with its re-run."""
    table = by_kind(summary)
    if not table:
        return []
    lines = ["## Disturbances by kind", "",
             "Blind faults (the stack cannot see or locate itself): the worst time from the "
             "onset to a zero-speed command reaching the car and to standstill, and the "
             "distance driven blind.", "",
             "| arm | kind | n | recovered | collisions | max time to stop command (s) | "
             "max time to standstill (s) | max distance blind (m) |",
             "|---|---|---|---|---|---|---|---|"]
    for (arm, kind), r in sorted(table.items()):
        cells = [_opt(r["stop"]), _opt(r["standstill"]), _opt(r["blind"])]
        lines.append(f"| {arm} | {kind} | {r['count']} | {r['recovered']} "
                     f"({r['recovered'] / r['count']:.1%}) | {r['collision']} | "
                     + " | ".join(cells) + " |")
    for arm in sorted({a for a, _ in table}):
        n = sum(r["count"] for (a, _), r in table.items() if a == arm)
        ok = sum(r["recovered"] for (a, _), r in table.items() if a == arm)
        lines.append(f"| {arm} | **all** | {n} | {ok} ({ok / n:.1%}) | "
                     f"{sum(r['collision'] for (a, _), r in table.items() if a == arm)} "
                     "| | | |")
    rows = failures(summary)
    lines += ["", f"## Failures ({len(rows)})", ""]
    if not rows:
        return [*lines, "Every disturbance recovered.", ""]
    lines += ["Each re-run command reproduces the trial (same seed) up to "
              f"{RERUN_MARGIN_S:g} s after the failed disturbance.", "",
              "| arm | seed | t (s) | kind | size | failure | re-run |",
              "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['arm']} | {r['seed']} | {r['t']:.2f} | {r['kind']} | "
                     f"{r['magnitude']:.3g} | {r['failure']} | "
                     f"`{rerun_command(summary, r)}` |")
    return [*lines, ""]


def _opt(v: float | None) -> str:
    return "" if v is None else f"{v:.3f}"
