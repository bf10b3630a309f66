import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sbamp_twin.controllers.hurwitz import lambda_max_lyapunov, lambda_max_sym
from sbamp_twin.controllers.seds import fit, pseudo_demonstrations

coord = st.floats(-3.0, 3.0, allow_nan=False)
points = st.tuples(coord, coord).map(np.array)
n_comp = st.integers(1, 4)


@settings(max_examples=30, deadline=None)
@given(points, points, n_comp)
def test_fitted_field_vanishes_at_attractor_and_every_component_is_eps_stable(s, g, K):
    ds = fit(s, g, n_components=K, eps=0.2)
    assert ds.A.shape == (K, 2, 2) and ds.b.shape == (K, 2)
    assert np.all(lambda_max_sym(ds.A) <= -0.2 + 1e-9)
    np.testing.assert_allclose(ds.velocity(g), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("kij,j->ki", ds.A, g) + ds.b, 0.0, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(points, points, n_comp, st.integers(0, 2**31 - 1))
def test_lyapunov_decreases_monotonically_and_trajectories_reach_attractor(s, g, K, seed):
    ds = fit(s, g, n_components=K)
    rng = np.random.default_rng(seed)
    x = g + rng.uniform(-6.0, 6.0, size=(8, 2))  # a batch of random starts
    V = ds.lyapunov(x)
    dt = 0.05
    for _ in range(2000):
        # RK4 on the whole batch
        k1 = ds.velocity(x)
        k2 = ds.velocity(x + 0.5 * dt * k1)
        k3 = ds.velocity(x + 0.5 * dt * k2)
        k4 = ds.velocity(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        V_new = ds.lyapunov(x)
        assert np.all((V_new < V) | (V < 1e-12))
        V = V_new
        if np.all(V < 1e-4):
            break
    assert np.all(np.linalg.norm(x - g, axis=1) < 1e-2)


def test_single_point_and_batch_velocity_agree():
    ds = fit(np.array([0.0, 0.0]), np.array([2.0, 1.0]), n_components=3)
    X = np.random.default_rng(1).normal(size=(50, 2)) * 3
    batch = ds.velocity(X)
    single = np.array([ds.velocity(x) for x in X])
    # the field the viewer draws (a batch) is the control step's, bit for bit
    np.testing.assert_array_equal(batch, single)
    # and both are the mixture f(xi) = sum_k gamma_k(xi) A_k (xi - x*)
    mixture = np.einsum("nk,kij,nj->ni", ds.gamma(X), ds.A, X - ds.attractor)
    np.testing.assert_allclose(batch, mixture, atol=1e-12)
    assert ds.velocity(X.reshape(5, 10, 2)).shape == (5, 10, 2)


def test_gamma_comes_from_position_marginal_and_sums_to_one():
    ds = fit(np.array([0.0, 0.0]), np.array([3.0, 0.0]), n_components=2)
    assert ds.means.shape == (2, 2) and ds.covariances.shape == (2, 2, 2)
    far = np.array([[1e3, -1e3], [0.2, 0.0], [2.8, 0.0]])
    G = ds.gamma(far)
    np.testing.assert_allclose(G.sum(1), 1.0)
    assert np.all(np.isfinite(G))
    # components are ordered by progress: the start region belongs to one, the goal to other
    assert np.argmax(G[1]) != np.argmax(G[2])


def test_field_cruises_at_nominal_speed_towards_goal_and_bends_back_onto_the_line():
    s, g = np.array([0.0, 0.0]), np.array([3.0, 0.0])
    ds = fit(s, g, n_components=2)
    v0 = ds.velocity(s)
    assert v0[0] > 0.7 and abs(v0[1]) < 0.2
    v_off = ds.velocity(np.array([1.0, 0.5]))
    # heads back towards the line (y -> 0) more steeply than the straight line to the goal
    assert v_off[1] < 0.0
    assert v_off[1] / v_off[0] < -0.5 / 2.0


def test_pseudo_demonstrations_include_offset_starts_not_only_the_line():
    pos, vel = pseudo_demonstrations(np.array([0.0, 0.0]), np.array([2.0, 0.0]))
    assert np.ptp(pos[:, 1]) > 1.0  # lateral spread
    assert pos[:, 0].min() < -0.1  # longitudinal offset behind the start
    assert np.all(np.linalg.norm(vel, axis=1) > 0)


def test_sklearn_gmm_option_gives_a_stable_field():
    pytest.importorskip("sklearn")
    ds = fit(np.array([0.0, 0.0]), np.array([1.0, 1.0]), gmm="sklearn", seed=4)
    assert np.all(lambda_max_sym(ds.A) <= -ds.eps + 1e-9)
    np.testing.assert_allclose(ds.velocity(np.array([1.0, 1.0])), 0.0, atol=1e-12)


def test_shared_lyapunov_fit_is_certified_by_its_P():
    ds = fit(np.array([0.0, 0.0]), np.array([2.0, 0.5]), stability="shared_lyapunov", eps=0.1)
    assert np.all(lambda_max_lyapunov(ds.A, ds.P) <= -0.1 + 1e-6)


def test_unknown_options_are_rejected_with_a_message():
    with pytest.raises(ValueError, match="stability must be"):
        fit(np.zeros(2), np.ones(2), stability="bogus")
    with pytest.raises(ValueError, match="gmm must be"):
        fit(np.zeros(2), np.ones(2), gmm="bogus")


def _velocity_reference(ds, x: float, y: float) -> tuple[float, float]:
    """The former single-point path: the mixture in Python floats."""
    import math

    prec = np.linalg.inv(ds.covariances)
    _, logdet = np.linalg.slogdet(ds.covariances)
    log_norm = np.log(ds.weights) - 0.5 * (2.0 * math.log(2.0 * math.pi) + logdet)
    logs = []
    for k in range(ds.n_components):
        dx, dy = x - float(ds.means[k, 0]), y - float(ds.means[k, 1])
        p00, p01x2, p11 = (float(prec[k, 0, 0]), float(prec[k, 0, 1] + prec[k, 1, 0]),
                           float(prec[k, 1, 1]))
        logs.append(float(log_norm[k]) - 0.5 * (p00 * dx * dx + p01x2 * dx * dy + p11 * dy * dy))
    top = max(logs)
    m = [0.0, 0.0, 0.0, 0.0]
    total = 0.0
    for k, lg in enumerate(logs):
        w = math.exp(lg - top)
        total += w
        for i, a in enumerate(ds.A[k].ravel()):
            m[i] += w * float(a)
    ex, ey = x - float(ds.attractor[0]), y - float(ds.attractor[1])
    inv = 1.0 / total
    return (m[0] * ex + m[1] * ey) * inv, (m[2] * ex + m[3] * ey) * inv


def test_the_compiled_single_point_field_equals_the_float_arithmetic_bit_for_bit():
    rng = np.random.default_rng(2)
    for i in range(60):
        s = rng.uniform(-20, 20, 2)
        ds = fit(s, s + rng.normal(size=2) * rng.uniform(0.05, 5.0),
                 n_components=int(rng.integers(1, 4)), seed=i)
        pts = ds.attractor + rng.normal(size=(200, 2)) * rng.choice([0.01, 0.3, 2.0, 30.0],
                                                                    size=(200, 1))
        for x, y in pts:
            assert ds.velocity_xy(float(x), float(y)) == _velocity_reference(ds, float(x),
                                                                              float(y))
            assert np.array_equal(ds.velocity(np.array([x, y])),
                                  np.array(_velocity_reference(ds, float(x), float(y))))
