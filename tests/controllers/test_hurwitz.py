import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sbamp_twin.controllers.hurwitz import (
    lambda_max_lyapunov,
    lambda_max_sym,
    project_negative_definite,
    project_negative_definite_cvxpy,
    project_shared_lyapunov,
)

finite = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)
batches = st.integers(1, 5).flatmap(lambda k: arrays(np.float64, (k, 2, 2), elements=finite))
eps_values = st.floats(1e-3, 2.0)


@given(batches, eps_values)
def test_projection_satisfies_lambda_max_bound_for_any_batch(A_hat, eps):
    A = project_negative_definite(A_hat, eps)
    assert A.shape == A_hat.shape
    assert np.all(lambda_max_sym(A) <= -eps + 1e-9 * (1 + np.abs(A_hat).max()))


@given(batches, eps_values)
def test_projection_is_idempotent_and_keeps_skew_part(A_hat, eps):
    A = project_negative_definite(A_hat, eps)
    np.testing.assert_allclose(project_negative_definite(A, eps), A, atol=1e-9)
    skew = lambda M: M - np.swapaxes(M, -1, -2)  # noqa: E731
    np.testing.assert_allclose(skew(A), skew(A_hat), atol=1e-9)


@given(arrays(np.float64, (2, 2), elements=finite), eps_values)
def test_projection_is_frobenius_nearer_than_other_feasible_matrices(A_hat, eps):
    A = project_negative_definite(A_hat, eps)
    rng = np.random.default_rng(0)
    others = project_negative_definite(A + rng.normal(size=(20, 2, 2)), eps)
    d_best = np.linalg.norm(A - A_hat)
    d_other = np.linalg.norm(others - A_hat, axis=(1, 2))
    assert np.all(d_best <= d_other + 1e-9)


def test_already_stable_matrix_is_unchanged():
    A = np.array([[-2.0, 1.0], [-1.5, -3.0]])
    np.testing.assert_array_equal(project_negative_definite(A, 0.5), A)


@settings(max_examples=15, deadline=None)
@given(batches, eps_values)
@example(A_hat=np.full((1, 2, 2), 7.0), eps=2.0**-8)  # both eigenvalues end on the boundary
def test_closed_form_matches_cvxpy_clarabel_to_1e6(A_hat, eps):
    np.testing.assert_allclose(
        project_negative_definite(A_hat, eps),
        project_negative_definite_cvxpy(A_hat, eps),
        atol=1e-6,
    )


def test_shared_lyapunov_projection_certifies_every_component_with_one_P():
    rng = np.random.default_rng(3)
    A_hat = rng.normal(size=(3, 2, 2))
    A, P = project_shared_lyapunov(A_hat, 0.1)
    assert np.all(np.linalg.eigvalsh(P) >= 1.0 - 1e-6)
    assert np.all(lambda_max_lyapunov(A, P) <= -0.1 + 1e-6)


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_non_positive_eps_is_rejected(bad):
    with pytest.raises(ValueError, match="eps must be > 0"):
        project_negative_definite(np.eye(2), bad)


def test_wrong_shape_is_rejected():
    with pytest.raises(ValueError, match="expected a"):
        project_negative_definite(np.eye(3), 0.1)
