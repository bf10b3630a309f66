"""Benchmark: SEDS segment fit and velocity query, ours against the authors' recipe.

Run: ``python benchmarks/bench_controller.py [--segments 30] [--seed 0]``.

The baseline is the authors' public recipe re-implemented here from its description, as a
yardstick only (it is not product code): per fit, a 2-component scikit-learn GMM on
(position, velocity) of 10 points of the straight line start -> goal, A_hat_k by
least squares on the points the GMM assigns to component k, then one cvxpy/SCS solve per
component of min |A - A_hat|_F s.t. A + A^T << -1e-6 I (their strict inequality
approximated by a tiny margin); a velocity query evaluates gamma_k with the 4-D GMM and a
zero-velocity placeholder (``predict_proba`` on [x, y, 0, 0]).

Printed (per segment the best of ``--repeat`` fits): median and p90 per fit and per
single-point query for each variant, and the ratios baseline / ours measured in the same
run on the same random segments.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from sbamp_twin.controllers.hurwitz import lambda_max_lyapunov
from sbamp_twin.controllers.seds import fit


class AuthorsRecipe:
    """The yardstick: what the authors' node computes on every odometry message."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, seed: int) -> None:
        import cvxpy as cp
        from sklearn.mixture import GaussianMixture

        pos = np.linspace(start, goal, 10)
        vel = np.repeat(((goal - start) / 1.0)[None], 10, axis=0)
        X = np.hstack((pos, vel))
        self.gmm = GaussianMixture(n_components=2, random_state=seed, reg_covar=1e-6).fit(X)
        labels = self.gmm.predict(X)
        self.goal = goal
        self.A = np.zeros((2, 2, 2))
        for k in range(2):
            m = labels == k
            e = pos[m] - goal if m.any() else pos - goal
            v = vel[m] if m.any() else vel
            A_hat = np.linalg.lstsq(e, v, rcond=None)[0].T
            A = cp.Variable((2, 2))
            prob = cp.Problem(
                cp.Minimize(cp.norm(A - A_hat, "fro")), [A + A.T << -1e-6 * np.eye(2)]
            )
            prob.solve(solver=cp.SCS)
            self.A[k] = A.value if A.value is not None else -np.eye(2)

    def velocity(self, x: np.ndarray) -> np.ndarray:
        g = self.gmm.predict_proba(np.array([[x[0], x[1], 0.0, 0.0]]))[0]
        return np.einsum("k,kij,j->i", g, self.A, x - self.goal)


def _time_fits(make, segments, repeat: int) -> tuple[np.ndarray, list]:
    """Per segment, the best of ``repeat`` fits (the machines are shared: the minimum is
    the least disturbed measurement)."""
    out, models = [], []
    for s, g in segments:
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            m = make(s, g)
            best = min(best, time.perf_counter() - t0)
        out.append(best)
        models.append(m)
    return np.array(out), models


def _time_queries(models, points, repeat: int) -> np.ndarray:
    out = []
    for m, x in zip(models, points, strict=True):
        m.velocity(x)  # warm
        t0 = time.perf_counter()
        for _ in range(repeat):
            m.velocity(x)
        out.append((time.perf_counter() - t0) / repeat)
    return np.array(out)


def _fmt(a: np.ndarray) -> str:
    return f"median {np.median(a) * 1e6:9.1f} us   p90 {np.percentile(a, 90) * 1e6:9.1f} us"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="fits per segment, best kept")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    starts = rng.uniform(-5, 5, size=(args.segments, 2))
    lengths = rng.uniform(0.5, 2.0, size=args.segments)
    ang = rng.uniform(-np.pi, np.pi, size=args.segments)
    goals = starts + lengths[:, None] * np.column_stack((np.cos(ang), np.sin(ang)))
    segments = list(zip(starts, goals, strict=True))
    queries = starts + 0.3 * (goals - starts) + rng.normal(scale=0.3, size=starts.shape)

    warnings.filterwarnings("ignore")  # sklearn/SCS chatter on degenerate line data
    # Warm up imports and caches so the first fit of any variant is not penalised.
    fit(starts[0], goals[0])
    fit(starts[0], goals[0], gmm="sklearn")
    AuthorsRecipe(starts[0], goals[0], args.seed)

    variants = {
        "ours (em, K=2)": lambda s, g: fit(s, g, n_components=2),
        "ours (sklearn GMM, K=2)": lambda s, g: fit(s, g, n_components=2, gmm="sklearn"),
        "ours (shared Lyapunov P, K=2)": lambda s, g: fit(s, g, stability="shared_lyapunov"),
        "authors' recipe": lambda s, g: AuthorsRecipe(s, g, args.seed),
    }
    fit_t, q_t, lam = {}, {}, {}
    for name, make in variants.items():
        fit_t[name], models = _time_fits(make, segments, args.repeat)
        q_t[name] = _time_queries(models, queries, repeat=200 if "authors" not in name else 20)
        # the certificate of each model: lambda_max(A^T P + P A), P = I unless shared
        lam[name] = max(
            float(np.max(lambda_max_lyapunov(m.A, getattr(m, "P", np.eye(2))))) for m in models
        )

    print(f"SEDS segment fit and single-point velocity query, {args.segments} random segments")
    for name in variants:
        print(f"  {name:32s} fit   {_fmt(fit_t[name])}")
        print(f"  {'':32s} query {_fmt(q_t[name])}   max lambda_max(A'P+PA) {lam[name]:+.2e}")
    base = "authors' recipe"
    ours = "ours (em, K=2)"
    print(
        f"ratio authors/ours (median): fit {np.median(fit_t[base]) / np.median(fit_t[ours]):.1f}x,"
        f" query {np.median(q_t[base]) / np.median(q_t[ours]):.1f}x"
    )
    print(
        "goals: fit <= 1000 us -> "
        f"{'met' if np.median(fit_t[ours]) <= 1e-3 else 'NOT met'}, query <= 10 us -> "
        f"{'met' if np.median(q_t[ours]) <= 1e-5 else 'NOT met'} (medians, this machine)"
    )


if __name__ == "__main__":
    main()
