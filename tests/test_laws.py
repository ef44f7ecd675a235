import numpy as np
import pytest

from ilc_mj.control.laws import classic as laws
from ilc_mj.control.policies.classic import desired_regressor
from ilc_mj.run import metrics


def test_p_type_is_eq_2_4_and_converges_on_a_static_plant():
    # thesis §2.2: y = g u, e_{i+1} = (1 − p g) e_i
    g, p = 2.0, 0.3
    y_d = np.linspace(0, 1, 50)[:, None]
    u = np.zeros_like(y_d)
    errors = []
    for _ in range(6):
        e = y_d - g * u
        errors.append(np.max(np.abs(e)))
        u = laws.p_type_update(u, e, p)
    ratios = np.array(errors[1:]) / np.array(errors[:-1])
    np.testing.assert_allclose(ratios, abs(1 - p * g))


def test_p_type_lead_shifts_the_error_and_holds_the_last_sample():
    e = np.arange(5.0)[:, None]
    np.testing.assert_array_equal(laws.p_type_update(np.zeros((5, 1)), e, 1.0, lead=2)[:, 0], [2, 3, 4, 4, 4])


def test_pd_type_sign_convention():
    u = np.zeros((3, 1))
    e = np.array([[1.0], [0.0], [-1.0]])
    e_dot = np.array([[0.0], [2.0], [0.0]])
    out = laws.pd_type_update(u, e, e_dot, gamma=0.8, r=-0.12)
    np.testing.assert_allclose(out[:, 0], [0.8 * 0.12, 0.8 * 2.0, -0.8 * 0.12])


def test_projection_clips_to_bound():
    np.testing.assert_array_equal(laws.project(np.array([-5.0, 0.5, 5.0]), 2.0), [-2.0, 0.5, 2.0])


def test_adaptive_update_and_control_shapes():
    n, c = 10, 1
    s = np.ones((n, c))
    y = desired_regressor(np.full((n, c), 0.5), np.full((n, c), 2.0))
    assert y.shape == (n, c, 2)
    h, theta = laws.adaptive_update(
        np.zeros((n, c)), np.zeros((n, 2)), s, y, beta=1.0, gain_l=2.0, h_bound=1.5, theta_bound=10.0
    )
    np.testing.assert_allclose(h, 1.5)  # 2·1 = 2 clipped to 1.5
    np.testing.assert_allclose(theta, [[0.5, 2.0]] * n)
    u = laws.adaptive_control(s[0], h[0], theta[0], y[0], beta=1.0, gain_l=2.0)
    # β·L·s + H + Y·(Θ̂ + β·Yᵀ·s): the current trial's estimate (eq. 3.49 in eq. 3.45)
    assert u == pytest.approx(2.0 + 1.5 + (0.25 + 4.0) + (0.25 + 4.0))


def test_converged_at_requires_staying_converged():
    e = np.array([[5.0], [0.5], [2.0], [0.4], [0.3]])
    assert metrics.converged_at(e, 1.0) == 4
    assert metrics.converged_at(e[:3], 1.0) is None
    assert metrics.converged_at(np.array([[0.1], [0.1]]), 1.0) == 1
    assert metrics.converged_at(np.array([[0.1, 2.0]]), 1.0) is None  # every channel


@pytest.mark.parametrize("order", [1, 2, 4])
def test_zero_phase_lowpass_designs_its_filter_once_and_filters_as_scipy(order):
    """The Butterworth design is kept per (order, wn) (read-only arrays, the same each call)
    and the filtered signal is scipy's filtfilt / sosfiltfilt of a fresh design, bitwise."""
    from scipy import signal

    x = np.random.default_rng(3).normal(size=(300, 2))
    wn = 2.0 * 2.0 * 0.002
    fresh = signal.butter(order, wn, output="sos" if order > 2 else "ba")
    if order > 2:
        want = signal.sosfiltfilt(fresh, x, axis=0, padtype="odd", padlen=3 * (order + 1))
    else:
        want = signal.filtfilt(*fresh, x, axis=0, padtype="odd", padlen=3 * (order + 1))
    for _ in range(2):  # the second call takes the kept design
        assert np.array_equal(laws.zero_phase_lowpass(x, 2.0, 0.002, order), want)
    kept = laws.butterworth(order, wn, sos=order > 2)
    assert kept is laws.butterworth(order, wn, sos=order > 2)
    for a, b in zip(kept if order <= 2 else (kept,), fresh if order <= 2 else (fresh,), strict=True):
        assert not a.flags.writeable and np.array_equal(a, b)
