"""Projection of 2x2 system matrices onto the Lyapunov-stable set.

Convention used everywhere in sbamp-twin: a matrix ``A`` is *eps-stable* when

    lambda_max(A + A^T) <= -eps,

so that V(xi) = |xi - x*|^2 obeys dV/dt = (xi - x*)^T (A + A^T) (xi - x*) <= -eps V along
xi' = A (xi - x*). Any convex combination of eps-stable matrices is eps-stable, which is
why a mixture sum_k gamma_k(xi) A_k (xi - x*) keeps the same certificate.

The Frobenius-nearest eps-stable matrix has a closed form: the skew part of A_hat is
free (it does not enter A + A^T), and the symmetric part S = (A_hat + A_hat^T)/2 is
projected onto {S <= -eps/2 I} by clipping its eigenvalues at -eps/2. For 2x2 matrices
the eigen-decomposition is written out, so no solver and no LAPACK call is needed.
``project_negative_definite_cvxpy`` solves the same problem with cvxpy + Clarabel and is
the cross-check in tests; ``project_shared_lyapunov`` is the stronger variant with one
quadratic Lyapunov matrix P shared by all components.
"""

from __future__ import annotations

import numpy as np

from sbamp_twin.messages import FloatArray

# Tight tolerances: with a sum_squares objective Clarabel then matches the closed form
# to < 1e-7 (a Frobenius-norm objective stalls around 4e-5, see FIELD-NOTES). 1e-10 is
# not enough when both eigenvalues end on the boundary (e.g. A_hat = 7 * ones, eps = 2^-8:
# 1.6e-6 off), 1e-12 is; but 1e-12 sometimes stalls ("insufficient progress", e.g.
# A_hat = -2 * ones, eps = 0.5), so the solve falls back to the looser set.
_CLARABEL_TOLS = (
    {
        "tol_gap_abs": 1e-12,
        "tol_gap_rel": 1e-12,
        "tol_feas": 1e-12,
        "tol_ktratio": 1e-12,
        "max_iter": 500,
    },
    {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
)


def _solve_tight(prob, var) -> FloatArray:
    """Solve with the tightest Clarabel settings that succeed; the variable's value."""
    # lazy: cvxpy (optional shared-Lyapunov fits, ~1 s to import)
    import cvxpy as cp

    status = "not solved"
    for tol in _CLARABEL_TOLS:
        try:
            prob.solve(solver=cp.CLARABEL, **tol)
        except cp.error.SolverError:
            continue
        status = prob.status
        if var.value is not None and status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return np.array(var.value, dtype=np.float64)
    raise RuntimeError(f"Clarabel returned no solution (status {status})")


def _as_batch(A_hat: FloatArray) -> tuple[FloatArray, bool]:
    A = np.asarray(A_hat, dtype=np.float64)
    if A.shape[-2:] != (2, 2) or A.ndim not in (2, 3):
        raise ValueError(f"expected a (2, 2) or (K, 2, 2) array, got shape {A.shape}")
    single = A.ndim == 2
    return (A[None] if single else A), single


def _check_eps(eps: float) -> None:
    if not eps > 0.0:
        raise ValueError(f"eps must be > 0 (lambda_max(A + A^T) <= -eps), got {eps}")


def lambda_max_sym(A: FloatArray) -> FloatArray | float:
    """lambda_max(A + A^T) for a (2, 2) or (K, 2, 2) array (float or (K,))."""
    B, single = _as_batch(A)
    a = 2.0 * B[:, 0, 0]
    d = 2.0 * B[:, 1, 1]
    c = B[:, 0, 1] + B[:, 1, 0]
    lam = 0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + c**2)
    return lam[0] if single else lam


def project_negative_definite(A_hat: FloatArray, eps: float) -> FloatArray:
    """Frobenius-nearest A with lambda_max(A + A^T) <= -eps, in closed form.

    Accepts (2, 2) or (K, 2, 2) and returns the same shape. The result is exact up to
    rounding: keep the skew part, clip the eigenvalues of the symmetric part at -eps/2.
    """
    _check_eps(eps)
    B, single = _as_batch(A_hat)
    s00 = B[:, 0, 0]
    s11 = B[:, 1, 1]
    s01 = 0.5 * (B[:, 0, 1] + B[:, 1, 0])
    k01 = 0.5 * (B[:, 0, 1] - B[:, 1, 0])
    m = 0.5 * (s00 + s11)
    h = 0.5 * (s00 - s11)
    r = np.sqrt(h * h + s01 * s01)
    lo = -0.5 * eps
    l1 = np.minimum(m + r, lo)
    l2 = np.minimum(m - r, lo)
    # S = m I + r N with N = (S - m I)/r symmetric, traceless, N^2 = I; the clipped matrix
    # is (l1 + l2)/2 I + (l1 - l2)/2 N. Where r == 0 both eigenvalues coincide, so the N
    # term vanishes and the division is avoided.
    half_sum = 0.5 * (l1 + l2)
    half_diff = 0.5 * (l1 - l2)
    scale = np.divide(half_diff, r, out=np.zeros_like(r), where=r > 0.0)
    out = np.empty_like(B)
    out[:, 0, 0] = half_sum + scale * h
    out[:, 1, 1] = half_sum - scale * h
    out[:, 0, 1] = scale * s01 + k01
    out[:, 1, 0] = scale * s01 - k01
    return out[0] if single else out


def project_negative_definite_cvxpy(A_hat: FloatArray, eps: float) -> FloatArray:
    """The same projection solved with cvxpy + Clarabel (tests' cross-check).

    min sum_squares(A - A_hat) s.t. -(A + A^T) - eps I >= 0 (PSD), per component.
    """
    import cvxpy as cp  # lazily: never on the control path

    _check_eps(eps)
    B, single = _as_batch(A_hat)
    A_var = cp.Variable((2, 2))
    A_par = cp.Parameter((2, 2))
    S = cp.Variable((2, 2), symmetric=True)
    prob = cp.Problem(
        cp.Minimize(cp.sum_squares(A_var - A_par)),
        [S == -(A_var + A_var.T) - eps * np.eye(2), S >> 0],
    )
    out = np.empty_like(B)
    for k in range(B.shape[0]):
        A_par.value = B[k]
        out[k] = _solve_tight(prob, A_var)
    return out[0] if single else out


def estimate_shared_lyapunov(
    A_hat: FloatArray, eps: float, *, max_condition: float = 100.0
) -> tuple[FloatArray, float]:
    """Find P (I <= P <= max_condition I) that makes the A_hat_k as stable as possible.

    Maximises t s.t. A_hat_k^T P + P A_hat_k <= -t I for all k. Returns (P, t); if t >= eps
    the A_hat_k are already eps-stable for V = (xi - x*)^T P (xi - x*).
    """
    # lazy: cvxpy (optional shared-Lyapunov fits, ~1 s to import)
    import cvxpy as cp

    _check_eps(eps)
    B, _ = _as_batch(A_hat)
    P = cp.Variable((2, 2), symmetric=True)
    t = cp.Variable()
    cons = [P >> np.eye(2), max_condition * np.eye(2) - P >> 0]
    for k in range(B.shape[0]):
        M = cp.Variable((2, 2), symmetric=True)
        cons += [M == -(B[k].T @ P + P @ B[k]) - t * np.eye(2), M >> 0]
    # Cap t so the problem stays bounded when A_hat is strongly stable.
    prob = cp.Problem(cp.Maximize(cp.minimum(t, 10.0 * eps)), cons)
    try:
        Pv = _solve_tight(prob, P)
    except RuntimeError:
        return np.eye(2), -np.inf
    if t.value is None:  # solved means every variable has a value; never taken
        return np.eye(2), -np.inf
    Pv = 0.5 * (Pv + Pv.T)
    return Pv, float(t.value)


def project_shared_lyapunov(
    A_hat: FloatArray, eps: float, *, max_condition: float = 100.0
) -> tuple[FloatArray, FloatArray]:
    """Stronger variant: one Lyapunov matrix P shared by all components.

    Two convex stages (the joint problem is bilinear in P and A_k): first P is chosen to
    make the A_hat_k as stable as possible (``estimate_shared_lyapunov``); then, with P
    fixed, min sum_k |A_k - A_hat_k|_F^2 s.t. lambda_max(A_k^T P + P A_k) <= -eps.
    With P = I this is exactly ``project_negative_definite``. Returns (A, P).
    """
    # lazy: cvxpy (optional shared-Lyapunov fits, ~1 s to import)
    import cvxpy as cp

    _check_eps(eps)
    B, single = _as_batch(A_hat)
    P, t = estimate_shared_lyapunov(B, eps, max_condition=max_condition)
    if not np.isfinite(t):
        P = np.eye(2)
    out = np.empty_like(B)
    A_var = cp.Variable((2, 2))
    A_par = cp.Parameter((2, 2))
    M = cp.Variable((2, 2), symmetric=True)
    prob = cp.Problem(
        cp.Minimize(cp.sum_squares(A_var - A_par)),
        [M == -(A_var.T @ P + P @ A_var) - eps * np.eye(2), M >> 0],
    )
    for k in range(B.shape[0]):
        A_par.value = B[k]
        out[k] = _solve_tight(prob, A_var)
    return (out[0] if single else out), P


def lambda_max_lyapunov(A: FloatArray, P: FloatArray) -> FloatArray | float:
    """lambda_max(A^T P + P A) for (2, 2) or (K, 2, 2) A and a (2, 2) P (float or (K,))."""
    B, single = _as_batch(A)
    Q = np.swapaxes(B, 1, 2) @ P + P @ B
    lam = np.asarray(np.linalg.eigvalsh(0.5 * (Q + np.swapaxes(Q, 1, 2)))[:, -1], np.float64)
    return lam[0] if single else lam
