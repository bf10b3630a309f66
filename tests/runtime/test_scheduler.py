"""The tick schedule: rates never drift and latencies are whole ticks."""

from __future__ import annotations

import itertools

from hypothesis import given
from hypothesis import strategies as st

from sbamp_twin.runtime.scheduler import Periodic, latency_ticks


def test_sixty_hertz_on_a_millisecond_grid_gives_sixty_ticks_per_second() -> None:
    clock = Periodic(1.0 / 60.0, 0.001)
    ticks = []
    for tick in range(10_000):
        if clock.due(tick):
            ticks.append(tick)
            clock.advance(tick)
    assert len(ticks) == 600
    gaps = {b - a for a, b in itertools.pairwise(ticks)}
    assert gaps <= {16, 17}


@given(st.floats(min_value=0.002, max_value=1.0), st.integers(min_value=1, max_value=5000))
def test_advance_skips_missed_ticks_but_never_the_future(period: float, tick: int) -> None:
    clock = Periodic(period, 0.001)
    clock.advance(tick)
    assert clock.next_tick > tick
    assert clock.next_tick - tick <= round(period / 0.001) + 1


def test_latency_is_at_least_one_tick_and_rounds_up() -> None:
    assert latency_ticks(0.0, 0.001) == 1
    assert latency_ticks(0.0101, 0.001) == 11
    assert latency_ticks(0.010, 0.001) == 10
