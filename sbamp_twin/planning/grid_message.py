"""The occupancy grid as a ROS message's data: -1 unknown, else probability 0..100.

``occupancy_percent`` gives exactly what the full-grid numpy expression gives,
``rint(100 * (1 - 1 / (1 + exp(l))))`` per known cell, at a fraction of the cost. A fused
grid is mostly long runs of equal log-odds (free space at the clamp, unknown space, walls
at the other clamp), so the expression runs once per run, in numpy on the runs' values
(the same ufuncs on the same float64 values, hence the same bits), and a compiled pass
spreads the results back over the cells. The recorders build one of these every few
seconds of sim time; on a 200,000-cell grid the full-grid expression cost ~1.2 ms and a
megabyte of temporaries.
"""

from __future__ import annotations

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)


@nb.njit(cache=True, nogil=True)
def _run_starts(logodds: np.ndarray, starts: np.ndarray) -> int:
    """Indices where a run of equal log-odds starts (flat order) into ``starts``; their
    count."""
    n = 0
    for i in range(logodds.shape[0]):
        if i == 0 or logodds[i] != logodds[i - 1]:
            starts[n] = i
            n += 1
    return n


@nb.njit(cache=True, nogil=True)
def _spread(starts: np.ndarray, values: np.ndarray, known: np.ndarray,
            out: np.ndarray) -> None:
    """Each run's value over its cells, -1 where a cell is unknown."""
    n_runs = values.shape[0]
    size = out.shape[0]
    for j in range(n_runs):
        end = starts[j + 1] if j + 1 < n_runs else size
        v = values[j]
        for i in range(starts[j], end):
            out[i] = v if known[i] else -1


def occupancy_percent(logodds: np.ndarray, known: np.ndarray) -> np.ndarray:
    """(H, W) int8: -1 where not ``known``, else the rounded occupancy probability (%)."""
    flat = np.ascontiguousarray(logodds).reshape(-1)
    starts = np.empty(flat.shape[0], dtype=np.int64)
    n = _run_starts(flat, starts)
    run_l = flat[starts[:n]].astype(np.float64)
    p = 1.0 - 1.0 / (1.0 + np.exp(run_l))
    values = np.rint(100.0 * p).astype(np.int8)
    out = np.empty(flat.shape[0], dtype=np.int8)
    _spread(starts[:n], values, np.ascontiguousarray(known).reshape(-1), out)
    return out.reshape(logodds.shape)

