"""A SEDS-style dynamical system fitted online to one path segment, with no stored data.

For a segment start -> goal (the attractor x*), ``fit``:

1. generates pseudo-demonstrations: a family of trajectories from laterally and
   longitudinally offset starts that bend onto the segment line and converge on x*, with
   the speed profile the car should follow (cruise at ``nominal_speed``, then slow down
   linearly within ``nominal_speed / gain`` of x*);
2. fits a K-component Gaussian mixture on (position, velocity) (a small vectorised EM with
   a deterministic initialisation by progress along the segment, or scikit-learn's
   ``GaussianMixture`` with ``gmm="sklearn"``);
3. estimates A_hat_k by responsibility-weighted least squares on xi' = A_hat_k (xi - x*);
4. projects each A_hat_k onto {A : lambda_max(A + A^T) <= -eps} (closed form, see
   ``hurwitz``), or, with ``stability="shared_lyapunov"``, onto the set certified by one
   shared Lyapunov matrix P (cvxpy + Clarabel; slower, not the default);
5. sets b_k = -A_k x*, and gamma_k(xi) from the *position marginal* of the mixture.

The resulting field f(xi) = sum_k gamma_k(xi) (A_k xi + b_k) has f(x*) = 0 and
V = (xi - x*)^T P (xi - x*) (P = I by default) decreasing at rate >= eps V everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.controllers.config import DemoConfig
from sbamp_twin.controllers.hurwitz import project_negative_definite, project_shared_lyapunov
from sbamp_twin.messages import FloatArray

_LOG_2PI = math.log(2.0 * math.pi)


@nb.njit(cache=True, nogil=True, inline="always")
def _log_weight(x: float, y: float, comps: np.ndarray, k: int) -> float:
    """Component k's log weight at (x, y): its log prior and normalisation minus half the
    Mahalanobis term (``comps`` row layout: see ``SegmentDS.__post_init__``)."""
    dx = x - comps[k, 0]
    dy = y - comps[k, 1]
    return comps[k, 5] - 0.5 * (comps[k, 2] * dx * dx + comps[k, 3] * dx * dy
                                + comps[k, 4] * dy * dy)


@nb.njit(cache=True, nogil=True)
def _velocity_one(x: float, y: float, ax: float, ay: float,
                  comps: np.ndarray) -> tuple[float, float]:
    """f(x, y) of the mixture whose components are the rows of ``comps`` (see
    ``SegmentDS.__post_init__``): the scalar arithmetic of the batch path written out
    (log-sum-exp over the components, then the gamma-weighted A_k (xi - x*)), so one
    point costs no numpy temporaries. The first largest log weight is the shift, as
    Python's ``max`` picks it; the logs are recomputed in the second pass (the same
    floats) instead of being stored."""
    k_n = comps.shape[0]
    top = 0.0
    for k in range(k_n):
        lg = _log_weight(x, y, comps, k)
        if k == 0 or lg > top:
            top = lg
    m00 = 0.0
    m01 = 0.0
    m10 = 0.0
    m11 = 0.0
    total = 0.0
    for k in range(k_n):
        lg = _log_weight(x, y, comps, k)
        w = math.exp(lg - top)
        total += w
        m00 += w * comps[k, 6]
        m01 += w * comps[k, 7]
        m10 += w * comps[k, 8]
        m11 += w * comps[k, 9]
    ex = x - ax
    ey = y - ay
    inv = 1.0 / total
    return (m00 * ex + m01 * ey) * inv, (m10 * ex + m11 * ey) * inv


@nb.njit(cache=True, nogil=True)
def _velocity_many(pts: np.ndarray, ax: float, ay: float, comps: np.ndarray,
                   out: np.ndarray) -> None:
    """``_velocity_one`` at each row of ``pts`` (N, 2) into ``out`` (N, 2): the field the
    viewer draws is the one the control step queries, bit for bit."""
    for i in range(pts.shape[0]):
        out[i, 0], out[i, 1] = _velocity_one(pts[i, 0], pts[i, 1], ax, ay, comps)


@dataclass(frozen=True, eq=False)
class SegmentDS:
    """A fitted mixture of K linear systems converging on ``attractor``.

    ``weights``, ``means``, ``covariances`` are the position marginal of the mixture fitted
    on (position, velocity); ``P`` is the Lyapunov matrix that certifies stability
    (identity for the per-component projection).
    """

    A: FloatArray  # (K, 2, 2)
    b: FloatArray  # (K, 2)
    attractor: FloatArray  # (2,)
    weights: FloatArray  # (K,)
    means: FloatArray  # (K, 2)
    covariances: FloatArray  # (K, 2, 2)
    start: FloatArray  # (2,), the segment start (for logging)
    P: FloatArray = field(default_factory=lambda: np.eye(2))
    eps: float = 0.0
    _log_norm: FloatArray = field(init=False, repr=False)
    _prec: FloatArray = field(init=False, repr=False)
    _comps: FloatArray = field(init=False, repr=False)
    _ax: float = field(init=False, repr=False)
    _ay: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        prec = np.linalg.inv(self.covariances)
        _, logdet = np.linalg.slogdet(self.covariances)
        log_norm = np.log(self.weights) - 0.5 * (2.0 * _LOG_2PI + logdet)
        object.__setattr__(self, "_prec", prec)
        object.__setattr__(self, "_log_norm", log_norm)
        # One row per component for the single-point kernel: the position marginal's mean,
        # its precision (off-diagonal doubled: the quadratic form is symmetric), the log
        # normaliser and A_k.
        comps = np.empty((self.n_components, 10))
        comps[:, 0:2] = self.means
        comps[:, 2] = prec[:, 0, 0]
        comps[:, 3] = prec[:, 0, 1] + prec[:, 1, 0]
        comps[:, 4] = prec[:, 1, 1]
        comps[:, 5] = log_norm
        comps[:, 6:10] = self.A.reshape(-1, 4)
        object.__setattr__(self, "_comps", comps)
        object.__setattr__(self, "_ax", float(self.attractor[0]))
        object.__setattr__(self, "_ay", float(self.attractor[1]))

    @property
    def n_components(self) -> int:
        return int(self.A.shape[0])

    def _log_resp(self, x: FloatArray) -> FloatArray:
        d = x[:, None, :] - self.means[None]  # (N, K, 2)
        q = np.einsum("nki,kij,nkj->nk", d, self._prec, d)
        return self._log_norm[None] - 0.5 * q

    def gamma(self, x: FloatArray) -> FloatArray:
        """Activations gamma_k(xi) from the position marginal: (K,) or (N, K), sum 1."""
        x = np.asarray(x, dtype=np.float64)
        single = x.ndim == 1
        lr = self._log_resp(np.atleast_2d(x))
        lr -= lr.max(axis=1, keepdims=True)  # log-sum-exp: defined far from all components
        g = np.exp(lr)
        g /= g.sum(axis=1, keepdims=True)
        return g[0] if single else g

    def velocity(self, x: FloatArray) -> FloatArray:
        """f(xi) for one point (2,) or a batch (N, 2)."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 1:
            return self._velocity_one(float(x[0]), float(x[1]))
        pts = np.ascontiguousarray(x.reshape(-1, 2))
        out = np.empty_like(pts)
        _velocity_many(pts, self._ax, self._ay, self._comps, out)
        return out.reshape(x.shape)

    def velocity_xy(self, x: float, y: float) -> tuple[float, float]:
        """f(xi) at one point as two floats (the control step's query: one compiled call)."""
        return _velocity_one(x, y, self._ax, self._ay, self._comps)

    def _velocity_one(self, x: float, y: float) -> FloatArray:
        return np.array(_velocity_one(x, y, self._ax, self._ay, self._comps))

    def lyapunov(self, x: FloatArray) -> FloatArray:
        """V(xi) = (xi - x*)^T P (xi - x*): float or (N,)."""
        e = np.asarray(x, dtype=np.float64) - self.attractor
        return np.einsum("...i,ij,...j->...", e, self.P, e)


def pseudo_demonstrations(
    start: FloatArray, goal: FloatArray, cfg: DemoConfig = DemoConfig()
) -> tuple[FloatArray, FloatArray]:
    """(N, 2) positions and (N, 2) velocities of the demonstration family (closed form).

    Each demo starts at start + a L u + l n (u along the segment, n its normal) and follows
    the curve lat = l (d / d0)^p, d the distance still to go along u, so offset starts bend
    onto the line before reaching the goal. The goal point itself is excluded (f = 0).
    """
    s = np.asarray(start, dtype=np.float64)
    g = np.asarray(goal, dtype=np.float64)
    delta = g - s
    L = float(math.hypot(delta[0], delta[1]))
    u = delta / L if L > 1e-9 else np.array([1.0, 0.0])
    L = max(L, 1e-3)
    n = np.array([-u[1], u[0]])
    lon = np.asarray(cfg.longitudinal_offsets, dtype=np.float64)
    lat = np.asarray(cfg.lateral_offsets_m, dtype=np.float64)
    d0 = np.maximum((1.0 - lon) * L, 0.05)[:, None].repeat(lat.size, 1).ravel()  # (S,)
    l0 = np.tile(lat, lon.size)  # (S,)
    p = cfg.lateral_convergence
    sgrid = np.linspace(0.0, 1.0, cfg.points_per_demo, endpoint=False)  # (T,)
    frac = 1.0 - sgrid  # d / d0
    d = d0[:, None] * frac[None]  # (S, T) distance to go
    e_lat = l0[:, None] * frac[None] ** p
    # Tangent of the curve per unit of distance travelled along u (towards the goal).
    t_par = np.ones_like(d)
    t_lat = -p * e_lat / np.maximum(d, 1e-9)
    norm = np.hypot(t_par, t_lat)
    dist = np.hypot(d, e_lat)
    speed = np.minimum(cfg.nominal_speed, cfg.gain * dist)
    v_par = speed * t_par / norm
    v_lat = speed * t_lat / norm
    pos = g + (-d)[..., None] * u + e_lat[..., None] * n
    vel = v_par[..., None] * u + v_lat[..., None] * n
    return pos.reshape(-1, 2), vel.reshape(-1, 2)


def _initial_responsibilities(pos: FloatArray, start: FloatArray, goal: FloatArray, K: int):
    """One-hot responsibilities by progress along the segment: deterministic EM start."""
    delta = goal - start
    L2 = max(float(delta @ delta), 1e-12)
    prog = np.clip(((pos - start) @ delta) / L2, 0.0, 1.0 - 1e-9)
    lab = np.minimum((prog * K).astype(np.int64), K - 1)
    resp = np.zeros((pos.shape[0], K))
    resp[np.arange(pos.shape[0]), lab] = 1.0
    # A component that received no point would have no mean: give it a uniform share.
    empty = resp.sum(0) == 0
    if empty.any():
        resp[:, empty] = 1.0 / K
    return resp


def _em(X: FloatArray, resp: FloatArray, n_iter: int, reg: float) -> tuple:
    """A full-covariance Gaussian-mixture EM on the rows of X, vectorised over K.

    ``resp`` is (N, K); internally responsibilities are kept as (K, N) so every reduction
    runs over contiguous memory. Returns (weights, means, covariances, resp (N, K)).
    """
    N, D = X.shape
    eye = reg * np.eye(D)
    R = np.ascontiguousarray(resp.T)
    for it in range(n_iter + 1):
        # M step
        Nk = R.sum(1) + 1e-12
        mu = (R @ X) / Nk[:, None]
        diff = X[None] - mu[:, None]  # (K, N, D)
        cov = np.matmul((diff * R[:, :, None]).transpose(0, 2, 1), diff)
        cov = cov / Nk[:, None, None] + eye
        if it == n_iter:
            break
        # E step (the shared D/2 log(2 pi) cancels in the normalisation)
        prec = np.linalg.inv(cov)
        _, logdet = np.linalg.slogdet(cov)
        q = (np.matmul(diff, prec) * diff).sum(-1)  # (K, N) Mahalanobis distances
        lr = (np.log(Nk) - 0.5 * logdet)[:, None] - 0.5 * q
        lr -= lr.max(0)
        R = np.exp(lr)
        R /= R.sum(0)
    return Nk / N, mu, cov, R.T


def fit(
    start: FloatArray,
    goal: FloatArray,
    *,
    n_components: int = 2,
    seed: int = 0,
    stability: str = "per_component",
    eps: float = 0.2,
    demos: DemoConfig = DemoConfig(),
    gmm: str = "em",
    em_iterations: int = 5,
    reg_covar: float = 1e-4,
) -> SegmentDS:
    """Fit a stable SegmentDS converging on ``goal`` for the segment start -> goal.

    ``stability``: "per_component" (closed-form projection, lambda_max(A_k + A_k^T) <= -eps)
    or "shared_lyapunov" (one P for all k; cvxpy + Clarabel). ``gmm``: "em" (built-in,
    deterministic) or "sklearn" (``GaussianMixture(random_state=seed)``).
    """
    if n_components < 1:
        raise ValueError(f"n_components must be >= 1, got {n_components}")
    if stability not in ("per_component", "shared_lyapunov"):
        raise ValueError(
            f"stability must be 'per_component' or 'shared_lyapunov', got {stability!r}"
        )
    s = np.asarray(start, dtype=np.float64).reshape(2)
    g = np.asarray(goal, dtype=np.float64).reshape(2)
    if not (np.isfinite(s).all() and np.isfinite(g).all()):
        raise ValueError(f"segment end points must be finite, got {s} -> {g}")
    pos, vel = pseudo_demonstrations(s, g, demos)
    X = np.hstack((pos, vel))
    K = n_components
    resp0 = _initial_responsibilities(pos, s, g, K)
    if gmm == "em":
        w, mu, cov, resp = _em(X, resp0, em_iterations, reg_covar)
    elif gmm == "sklearn":
        from sklearn.mixture import GaussianMixture  # lazily: fit path only

        Nk = resp0.sum(0)
        gm = GaussianMixture(
            n_components=K,
            covariance_type="full",
            reg_covar=reg_covar,
            random_state=seed,
            means_init=(resp0.T @ X) / Nk[:, None],
        ).fit(X)
        w, mu, cov, resp = gm.weights_, gm.means_, gm.covariances_, gm.predict_proba(X)
    else:
        raise ValueError(f"gmm must be 'em' or 'sklearn', got {gmm!r}")

    # Responsibility-weighted least squares: A_hat_k = (sum h xdot e^T)(sum h e e^T)^-1.
    e = pos - g
    he = resp.T[:, :, None] * e[None]  # (K, N, 2)
    Exx = np.matmul(he.transpose(0, 2, 1), e) + 1e-9 * np.eye(2)
    Evx = np.matmul(vel.T[None], he)
    A_hat = np.linalg.solve(np.swapaxes(Exx, 1, 2), np.swapaxes(Evx, 1, 2)).swapaxes(1, 2)
    if stability == "per_component":
        A = project_negative_definite(A_hat, eps)
        P = np.eye(2)
    else:
        A, P = project_shared_lyapunov(A_hat, eps)
    b = -np.einsum("kij,j->ki", A, g)
    return SegmentDS(
        A=A,
        b=b,
        attractor=g.copy(),
        weights=np.asarray(w, dtype=np.float64),
        means=np.ascontiguousarray(mu[:, :2]),
        covariances=np.ascontiguousarray(cov[:, :2, :2]),
        start=s.copy(),
        P=P,
        eps=eps,
    )
