"""The compiled path queries of the control step equal the numpy expressions bit for bit."""

from __future__ import annotations

import math

import numpy as np

from sbamp_twin.controllers.path_kernels import interp_one, nearest_on_path, point_at_arc


def _nearest_reference(P: np.ndarray, cum: np.ndarray, x: np.ndarray) -> tuple[float, bool]:
    """Pure pursuit's former projection (numpy over every segment)."""
    a, b = P[:-1], P[1:]
    d = b - a
    L2 = np.maximum((d * d).sum(1), 1e-12)
    raw = np.einsum("ij,ij->i", x - a, d) / L2
    u = np.clip(raw, 0.0, 1.0)
    dist = np.linalg.norm(a + u[:, None] * d - x, axis=1)
    j = int(np.argmin(dist))
    return float(cum[j] + u[j] * math.sqrt(L2[j])), bool(j == len(d) - 1 and raw[j] > 1.0)


def _point_reference(P: np.ndarray, cum: np.ndarray, s: float) -> tuple[float, float]:
    s = min(max(s, 0.0), float(cum[-1]))
    j = int(np.searchsorted(cum, s, side="right")) - 1
    j = min(max(j, 0), len(P) - 2)
    seg = cum[j + 1] - cum[j]
    u = 0.0 if seg <= 0 else (s - cum[j]) / seg
    p = P[j] + u * (P[j + 1] - P[j])
    return float(p[0]), float(p[1])


def test_nearest_point_and_point_at_arc_length_equal_numpy_bit_for_bit():
    rng = np.random.default_rng(3)
    for it in range(400):
        k = int(rng.integers(2, 30))
        P = np.cumsum(rng.normal(size=(k, 2)) * rng.choice([0.01, 0.3, 2.0]), axis=0)
        if it % 5 == 0:  # repeated points: zero-length segments
            P[int(rng.integers(k))] = P[int(rng.integers(k))]
        if it % 7 == 0:  # on a lattice: ties between segments
            P = np.round(P, 1)
        cum = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))))
        for q in range(20):
            x = P[int(rng.integers(k))] + rng.normal(size=2) * rng.choice([0.0, 0.01, 0.5, 5.0])
            assert nearest_on_path(float(x[0]), float(x[1]), P, cum) == _nearest_reference(
                P, cum, x)
            s = float(rng.uniform(-1.0, cum[-1] + 1.0)) if q % 4 else float(
                cum[int(rng.integers(k))])
            assert point_at_arc(s, P, cum) == _point_reference(P, cum, s)


def test_interp_of_one_value_equals_np_interp_bit_for_bit():
    rng = np.random.default_rng(4)
    for it in range(3000):
        k = int(rng.integers(1, 20))
        xp = np.sort(rng.uniform(0.0, 10.0, k))
        if it % 3 == 0:  # repeated knots
            xp = np.maximum.accumulate(np.round(xp, 0))
        fp = rng.uniform(0.0, 5.0, k)
        x = float(rng.uniform(-1.0, 11.0)) if it % 4 else float(xp[int(rng.integers(k))])
        assert np.array_equal(interp_one(x, xp, fp), float(np.interp(x, xp, fp)))
    assert math.isnan(interp_one(math.nan, np.arange(3.0), np.ones(3)))
