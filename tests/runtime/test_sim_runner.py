"""SimRun: what the loop skips when nobody records does not change a result."""

from __future__ import annotations

from pathlib import Path

import pytest

from sbamp_twin.metrics import without_wall_clock
from sbamp_twin.recording.base import NullRecorder
from sbamp_twin.runtime.sim_runner import SimRun
from sbamp_twin.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def _metrics(recorder):
    sc = load_scenario(ROOT / "scenarios" / "straightaway.yaml").with_overrides(
        duration_s=2.0, stop_at_end=False)
    run = SimRun(sc, recorder)
    out = run.run()
    return run, without_wall_clock(out)


@pytest.mark.slow
def test_runs_without_a_recorder_skip_field_sampling_and_give_the_same_metrics():
    quiet, m_quiet = _metrics(None)
    logged, m_logged = _metrics(NullRecorder())
    assert quiet.stack.config.controller.field_every_n_steps == 0
    assert logged.stack.config.controller.field_every_n_steps > 0
    assert m_quiet == m_logged
