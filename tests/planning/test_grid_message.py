"""The grid message's data equals the full-grid numpy expression, cell for cell."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.planning.grid_message import occupancy_percent


def occupancy_percent_reference(logodds: np.ndarray, known: np.ndarray) -> np.ndarray:
    """The full-grid numpy expression ``occupancy_percent`` must equal."""
    p = 1.0 - 1.0 / (1.0 + np.exp(logodds.astype(np.float64)))
    data = np.rint(100.0 * p).astype(np.int8)
    data[~known] = -1
    return data


def test_random_grids_of_runs_and_noise_give_the_expression_s_values():
    rng = np.random.default_rng(0)
    for shape in [(1, 1), (1, 7), (13, 1), (40, 55), (200, 300)]:
        # runs of equal values (as a fused grid has) mixed with single odd cells
        levels = rng.choice(np.float32([-2.0, 0.0, 3.5, 0.85, -0.4, 1e-8]), size=shape)
        odd = rng.random(shape) < 0.2
        levels[odd] = (rng.normal(size=odd.sum()) * 4).astype(np.float32)
        known = rng.random(shape) < 0.8
        out = occupancy_percent(levels, known)
        assert out.dtype == np.int8 and out.shape == shape
        np.testing.assert_array_equal(out, occupancy_percent_reference(levels, known))


def test_the_values_at_the_rounding_edges_are_the_expression_s():
    # log-odds right at and around each half-percent boundary, where a different
    # evaluation could round the other way
    pct = (np.arange(100) + 0.5) / 100.0
    edges = np.log(pct / (1.0 - pct)).astype(np.float32)
    near = np.concatenate([np.nextafter(edges, np.float32(np.inf)), edges,
                           np.nextafter(edges, np.float32(-np.inf))]).reshape(3, -1)
    known = np.ones_like(near, dtype=bool)
    np.testing.assert_array_equal(occupancy_percent(near, known),
                                  occupancy_percent_reference(near, known))


@pytest.mark.slow
def test_the_grids_of_a_run_give_the_expression_s_values():
    from sbamp_twin.runtime.sim_runner import SimRun
    from sbamp_twin.scenario import load_scenario

    sc = load_scenario(Path("scenarios/straightaway.yaml")).with_overrides(duration_s=15.0)
    run = SimRun(sc)
    run.run()  # past the box at 14 s: walls, the box, its shadow, free and unknown space
    mapper = run.stack.mapper
    grid = mapper.message(0.0).data
    ref = occupancy_percent_reference(mapper._logodds, mapper._known)
    np.testing.assert_array_equal(grid, ref)
    values = set(np.unique(grid).tolist())
    assert -1 in values and len(values) > 3, values  # unknown, free, walls and between
