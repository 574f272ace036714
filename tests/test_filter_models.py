"""Wharington and Gedeon models (eq. 2.3, 2.4) and their Jacobians."""
import numpy as np
import pytest

from thermaltrack.models import FILTER_MODELS, gedeon, get_filter_model, wharington


def test_wharington_known_points():
    W, R = 3.0, 150.0
    assert wharington(0.0, 0.0, W, R) == pytest.approx(W, rel=1e-15)
    # at r = R the Gaussian has fallen to W / e, whatever the direction
    for ang in np.linspace(0, 2 * np.pi, 7):
        assert wharington(R * np.cos(ang), R * np.sin(ang), W, R) == pytest.approx(W / np.e, rel=1e-14)
    # at r = 2R: W e^-4
    assert wharington(0.0, 2 * R, W, R) == pytest.approx(W * np.exp(-4.0), rel=1e-14)


def test_gedeon_known_points():
    W, R = 3.0, 150.0
    assert gedeon(0.0, 0.0, W, R) == pytest.approx(W, rel=1e-15)
    assert gedeon(R, 0.0, W, R) == pytest.approx(0.0, abs=1e-15)  # zero-lift radius
    # the sink ring is deepest at (r/R)^2 = 2, where w = -W e^-2
    assert gedeon(np.sqrt(2) * R, 0.0, W, R) == pytest.approx(-W * np.exp(-2.0), rel=1e-14)
    r = np.linspace(0, 4 * R, 4001)
    w = gedeon(r, 0.0, W, R)
    assert r[np.argmin(w)] == pytest.approx(np.sqrt(2) * R, abs=r[1])


def test_models_vectorise_and_broadcast():
    dx = np.linspace(-300, 300, 11)[:, None]
    dy = np.linspace(-300, 300, 5)[None, :]
    W = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    out = wharington(dx, dy, W, 100.0)
    assert out.shape == (11, 5)
    assert out[5, 2] == pytest.approx(3.0)  # dx = dy = 0, W = 3


@pytest.mark.parametrize("name", sorted(FILTER_MODELS))
def test_jacobian_matches_finite_differences(name):
    model = get_filter_model(name)
    rng = np.random.default_rng(1)
    state = np.column_stack([rng.uniform(1, 5, 20), rng.uniform(50, 250, 20), rng.uniform(-200, 200, 20), rng.uniform(-200, 200, 20)])
    e, n = rng.uniform(-300, 300, 20), rng.uniform(-300, 300, 20)
    J = model.jacobian(state, e, n)
    h = np.array([1e-6, 1e-4, 1e-4, 1e-4])
    for k in range(4):
        dp = np.zeros(4)
        dp[k] = h[k]
        fd = (model.measure(state + dp, e, n) - model.measure(state - dp, e, n)) / (2 * h[k])
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-6, atol=1e-9)


def test_measure_is_model_at_offset():
    state = np.array([3.0, 150.0, 500.0, 500.0])
    for name, fn in (("wharington", wharington), ("gedeon", gedeon)):
        m = get_filter_model(name)
        assert m.measure(state, 620.0, 410.0) == pytest.approx(fn(120.0, -90.0, 3.0, 150.0), rel=1e-15)


def test_registry():
    assert get_filter_model("Wharington") is FILTER_MODELS["wharington"]
    assert get_filter_model(FILTER_MODELS["gedeon"]) is FILTER_MODELS["gedeon"]
    with pytest.raises(ValueError, match="unknown thermal model 'allen'"):
        get_filter_model("allen")
