"""Reference signals: analytic derivatives against finite differences."""

import numpy as np
import pytest

import flatforce as ff

SIGNALS = [
    ff.Constant(2.5),
    ff.Sine(0.4, 0.25, offset=0.3, phase=0.2),
    ff.Polynomial([1.0, -0.5, 0.3, 0.02]),
    ff.MinimumJerk(0.1, 0.6, duration=2.0, t0=0.5),
    ff.Spline([0, 1, 2.5, 4], [0.0, 0.3, -0.2, 0.1]),
    ff.Sine(0.1, 1.0) + ff.MinimumJerk(0, 1, 3.0) + 0.5,
    ff.Hermite([0, 1, 2.5, 5], [0.0, 0.3, -0.2, 0.1], [0.1, -0.4, 0.2, 0.0], [0.0, 1.0, -2.0, 0.5]),
]


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: type(s).__name__)
def test_derivatives_against_fd(sig):
    h = 1e-5
    t = np.linspace(0.05, 4.9, 97) + 1e-3  # avoid the knots exactly
    d = sig.derivatives(t)
    assert d.shape == (3, t.size)
    fd1 = (sig(t + h) - sig(t - h)) / (2 * h)
    fd2 = (sig(t + h) - 2 * sig(t) + sig(t - h)) / h**2
    assert np.abs(d[1] - fd1).max() < 1e-7
    assert np.abs(d[2] - fd2).max() < 1e-3
    # a scalar time gives the same numbers as the array
    assert np.allclose(sig.derivatives(t[7]), d[:, 7], atol=0, rtol=0)


def test_minimum_jerk_is_rest_to_rest():
    mj = ff.MinimumJerk(0.2, 0.7, duration=2.0, t0=1.0)
    d0, d1 = mj.derivatives(1.0), mj.derivatives(3.0)
    assert d0[0] == pytest.approx(0.2) and d1[0] == pytest.approx(0.7)
    assert abs(d0[1]) < 1e-12 and abs(d1[1]) < 1e-12 and abs(d0[2]) < 1e-12 and abs(d1[2]) < 1e-12
    assert mj(2.0) == pytest.approx(0.45)  # symmetric: halfway at mid-time


def test_spline_passes_through_waypoints_and_holds():
    sp = ff.Spline([0, 1, 2], [0.0, 1.0, 0.5])
    assert np.allclose(sp([0, 1, 2]), [0, 1, 0.5])
    assert sp(5.0) == pytest.approx(0.5) and sp.derivatives(5.0)[1] == 0


def test_hermite_is_exact_at_its_samples_and_fifth_order_between():
    """Value, rate and acceleration at every sample to rounding; sin(3t) sampled every 0.1 s is
    matched between the samples within the quintic's error bound h⁶ max|f⁽⁶⁾| / 46080 (h 0.1 s)."""
    t = np.linspace(0.0, 2.0, 21)
    exact = lambda s: np.stack([np.sin(3 * s), 3 * np.cos(3 * s), -9 * np.sin(3 * s)])  # noqa: E731
    h = ff.Hermite(t, *exact(t))
    assert np.abs(h.derivatives(t) - exact(t)).max() < 1e-12  # |r̈| up to 9: the power-basis conversion
    mid = t[:-1] + 0.05
    assert np.abs(h(mid) - np.sin(3 * mid)).max() < 0.1**6 * 3**6 / 46080 * 1.01
    assert h.derivatives(3.0)[0] == pytest.approx(np.sin(6.0)) and h.derivatives(3.0)[1] == 0


def test_reference_binding_errors():
    ref = ff.Reference({"x": ff.Sine(0.1, 1)}, {"line": 5.0})
    b = ref.bind(["x"], ["line"])
    s = b(0.3)
    assert s.psi.shape == (1,) and s.lam.tolist() == [5.0]
    with pytest.raises(ff.ReferenceSpecError, match=r"no signal for \['y'\]"):
        ref.bind(["x", "y"], ["line"])
    with pytest.raises(ff.ReferenceSpecError, match="not tracked force rows"):
        ref.bind(["x"], [])
    with pytest.raises(ff.DimensionError, match="increase strictly"):
        ff.Spline([0, 0, 1], [1, 2, 3])
    with pytest.raises(ff.DimensionError, match="duration must be > 0"):
        ff.MinimumJerk(0, 1, duration=0)
