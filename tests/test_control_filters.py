"""Controller filters against analytic frequency responses and numpy."""

import math

import numpy as np
import pytest
from scipy import signal

from atrias_pin.control.filters import LowPass, MovingAverage, Notch

DT = 1e-3


def _analytic_notch(f_hz, f0=27.0, zeta=0.1):
    """Continuous prototype (s^2 + w0^2)/(s^2 + 2 zeta w0 s + w0^2) at s = j 2 pi f."""
    s = 2j * np.pi * np.asarray(f_hz)
    w0 = 2 * np.pi * f0
    return (s**2 + w0**2) / (s**2 + 2 * zeta * w0 * s + w0**2)


def _prewarped(f_hz, dt=DT):
    """The analog frequency the bilinear transform maps the digital frequency f to (Hz):
    (2/dt) tan(pi f dt), rescaled so that the notch frequency maps onto itself (pre-warping)."""
    f0 = 27.0
    w0 = 2 * np.pi * f0
    K = w0 / np.tan(w0 * dt / 2)
    return K * np.tan(np.pi * np.asarray(f_hz) * dt) / (2 * np.pi)


def test_notch_coefficients_are_the_bilinear_image_of_the_prototype():
    """The digital response H_d(e^{j 2 pi f dt}) equals the prototype at the pre-warped frequency,
    an identity of the bilinear transform: to round-off (1e-12)."""
    n = Notch(27.0, DT, 0.1)
    f = np.array([0.5, 5.0, 20.0, 26.0, 27.0, 28.0, 40.0, 150.0, 450.0])
    _, h = signal.freqz(n.b, n.a, worN=2 * np.pi * f * DT)
    np.testing.assert_allclose(h, _analytic_notch(_prewarped(f)), atol=1e-12)


def _amplitude(t, y, f):
    """Amplitude of the f-Hz component of y by least squares on sin and cos (exact for a sampled
    sine, whatever the phase)."""
    basis = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.hypot(*coef))


def test_notch_gain_at_27_hz_and_far_from_it():
    """Measured in the time domain: a unit sine through the filter, amplitude fitted after the
    transient (its time constant 1/(zeta w0) = 59 ms; the fit starts after 2 s). Below -20 dB at
    27 Hz (analytically -inf: the zero is on the unit circle; measured about -260 dB, round-off);
    within 0.1 dB of 0 dB at 2 Hz and 200 Hz; and equal to the analytic gain |H(j w')| at the
    pre-warped frequency to 1e-6 dB (the transient left after 2 s is e^-34)."""
    t = np.arange(0, 4.0, DT)
    tail = t >= 2.0
    for f in (27.0, 2.0, 200.0, 20.0, 35.0):
        n = Notch(27.0, DT, 0.1)
        y = np.array([n(float(v)) for v in np.sin(2 * np.pi * f * t)])
        gain_db = 20 * np.log10(_amplitude(t[tail], y[tail], f))
        if f == 27.0:
            assert gain_db < -20.0, gain_db
            continue
        analytic_db = 20 * np.log10(abs(_analytic_notch(_prewarped(f))))
        assert abs(gain_db - analytic_db) < 1e-6, (f, gain_db, analytic_db)
        if f in (2.0, 200.0):
            assert abs(gain_db) < 0.1, (f, gain_db)


def test_notch_reset_is_steady_state_and_vectorised():
    n = Notch(27.0, DT, 0.1)
    n.reset(np.array([1.0, -2.0]))
    for _ in range(5):
        np.testing.assert_allclose(n(np.array([1.0, -2.0])), [1.0, -2.0], atol=1e-12)
    m = Notch(27.0, DT)
    m.reset(3.0)
    assert abs(m(3.0) - 3.0) < 1e-12


def test_moving_average_equals_numpy_convolve():
    """Against numpy.convolve with a box of 100 ones / 100 ('valid' part: full windows), over
    20 000 samples of noise with an offset (the running sum is re-summed once per window:
    round-off stays at 1e-12)."""
    rng = np.random.default_rng(1)
    x = 50.0 + rng.normal(size=20000)
    ma = MovingAverage(100)
    y = np.array([ma(float(v)) for v in x])
    ref = np.convolve(x, np.ones(100) / 100, mode="valid")
    np.testing.assert_allclose(y[99:], ref, atol=1e-12)
    # before a full window the buffer holds the first sample: the same as padding with x[0]
    padded = np.concatenate([np.full(99, x[0]), x[:99]])
    np.testing.assert_allclose(y[:99], np.convolve(padded, np.ones(100) / 100, mode="valid"), atol=1e-12)


def test_moving_average_vector():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(500, 3))
    ma = MovingAverage(7)
    y = np.array([ma(v) for v in x])
    for k in range(3):
        np.testing.assert_allclose(y[6:, k], np.convolve(x[:, k], np.ones(7) / 7, mode="valid"), atol=1e-12)


def test_lowpass_matches_the_analytic_two_pole_response():
    """The existing LowPass against the bilinear image of w^2/(s^2 + 2 zeta w s + w^2) (pre-warped
    at the cutoff: gain -3.01 dB at the cutoff for zeta = 1/sqrt 2)."""
    lp = LowPass(95.0, DT)
    _, h = signal.freqz(lp.b, lp.a, worN=[2 * np.pi * 95.0 * DT])
    assert abs(20 * np.log10(abs(h[0])) - 20 * np.log10(1 / math.sqrt(2))) < 1e-9


@pytest.mark.parametrize("bad", [dict(frequency_hz=0.0), dict(frequency_hz=600.0), dict(zeta=0.0)])
def test_notch_bad_inputs(bad):
    kw = dict(frequency_hz=27.0, dt=DT, zeta=0.1)
    kw.update(bad)
    with pytest.raises(ValueError):
        Notch(**kw)


def test_moving_average_bad_window():
    with pytest.raises(ValueError):
        MovingAverage(0)


@pytest.mark.parametrize("n", [None, 2, 16, 17])
def test_lowpass_steps_as_scipy_lfilter(rng, n):
    """LowPass stepped sample by sample equals scipy.signal.lfilter with its coefficients and the
    steady-state start, on a float (n None) and on arrays (n = 2, 16, 17): 1e-12."""
    lp = LowPass(95.0, DT)
    shape = (400,) if n is None else (400, n)
    x = rng.normal(size=shape) + 3.0
    zi = signal.lfilter_zi(lp.b, lp.a)
    cols = x[:, None] if n is None else x
    want = np.stack([signal.lfilter(lp.b, lp.a, c, zi=zi * c[0])[0] for c in cols.T], axis=1)
    if n is None:
        got = np.array([[lp(float(v))] for v in x])
    else:
        got = np.array([lp(v) for v in x])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_moving_average_pair_equals_numpy_convolve(rng):
    """The two-entry form (running sums in floats, re-summed once per window) against np.convolve."""
    x = rng.normal(size=(700, 2))
    ma = MovingAverage(100)
    y = np.array([ma(v) for v in x])
    for k in range(2):
        np.testing.assert_allclose(y[99:, k], np.convolve(x[:, k], np.ones(100) / 100, mode="valid"),
                                   atol=1e-12)
