"""Discrete filters used by the controllers (sampled at the control period)."""

from __future__ import annotations

import math

import numpy as np


class LowPass:
    """Two-pole low-pass filter (bilinear transform of w^2 / (s^2 + 2 zeta w s + w^2)).

    ``cutoff_hz`` (Hz), ``dt`` (s) the sample period, ``zeta`` the damping ratio (0.707: Butterworth,
    as the authors' velocity filters). Works on numpy arrays of any fixed shape.
    """

    def __init__(self, cutoff_hz: float, dt: float, zeta: float = 0.7071067811865476):
        if not (cutoff_hz > 0 and dt > 0 and cutoff_hz < 0.5 / dt):
            raise ValueError(f"cutoff_hz = {cutoff_hz}: must be in (0, Nyquist = {0.5 / dt:g}) Hz")
        w = 2.0 / dt * math.tan(math.pi * cutoff_hz * dt)  # pre-warped
        k = 2.0 / dt
        a0 = k * k + 2 * zeta * w * k + w * w
        self.b = np.array([w * w, 2 * w * w, w * w]) / a0
        self.a = np.array([1.0, (2 * w * w - 2 * k * k) / a0, (k * k - 2 * zeta * w * k + w * w) / a0])
        self._coef = (*self.b.tolist(), *self.a[1:].tolist())  # b0, b1, b2, a1, a2 as floats
        self.x1 = self.x2 = self.y1 = self.y2 = None

    def reset(self, value) -> None:
        """Start at steady state ``value`` (a number or an array of any fixed shape)."""
        v = np.array(value, dtype=float)
        self.x1, self.x2, self.y1, self.y2 = v.copy(), v.copy(), v.copy(), v.copy()

    def __call__(self, x):
        """One sample ``x`` (the shape of the start's); returns the filtered value (a numpy scalar or
        array)."""
        if self.x1 is None:
            self.reset(x)
        b0, b1, b2, a1, a2 = self._coef
        x = np.array(x, dtype=float)  # a copy: the filter's state
        y = b0 * x + b1 * self.x1 + b2 * self.x2 - a1 * self.y1 - a2 * self.y2
        self.x2, self.x1 = self.x1, x
        self.y2, self.y1 = self.y1, y
        return y.copy() if y.ndim else y[()]


class VelocityEstimator:
    """Velocity from sampled positions: backward difference then a two-pole low-pass (rad/s)."""

    def __init__(self, dt: float, cutoff_hz: float = 100.0):
        self.dt = dt
        self.filter = LowPass(cutoff_hz, dt)
        self.previous = None

    def reset(self, positions) -> None:
        self.previous = np.array(positions, dtype=float)
        self.filter.reset(np.zeros_like(self.previous))

    def __call__(self, positions):
        p = np.array(positions, dtype=float)  # a copy: the next tick's previous
        if self.previous is None:
            self.reset(p)
        raw = (p - self.previous) / self.dt
        self.previous = p
        return self.filter(raw)


class Notch:
    """Second-order notch filter (paper III-C1: 27 Hz on the SEA command against the leaf-spring
    resonance; sheet section 6: zeta = 0.1).

    Continuous prototype H(s) = (s^2 + w0^2) / (s^2 + 2 zeta w0 s + w0^2) with w0 = 2 pi
    ``frequency_hz``, discretised by the bilinear transform s = K (z - 1)/(z + 1) with the
    pre-warping K = w0 / tan(w0 dt / 2), so that the digital notch lies exactly at ``frequency_hz``
    (its gain there is zero). The -3 dB width is about 2 zeta ``frequency_hz``. ``dt`` (s) is the
    sample period. Works on floats or numpy arrays of a fixed shape (direct form II transposed).
    """

    def __init__(self, frequency_hz: float, dt: float, zeta: float = 0.1):
        if not (dt > 0 and 0 < frequency_hz < 0.5 / dt):
            raise ValueError(f"frequency_hz = {frequency_hz}: must be in (0, Nyquist = {0.5 / dt:g}) Hz")
        if not zeta > 0:
            raise ValueError(f"zeta = {zeta}: must be > 0")
        w0 = 2.0 * math.pi * frequency_hz
        K = w0 / math.tan(w0 * dt / 2.0)
        a0 = K * K + 2.0 * zeta * w0 * K + w0 * w0
        self.frequency_hz, self.dt, self.zeta = frequency_hz, dt, zeta
        self.b = (( K * K + w0 * w0) / a0, 2.0 * (w0 * w0 - K * K) / a0, (K * K + w0 * w0) / a0)
        self.a = (1.0, 2.0 * (w0 * w0 - K * K) / a0, (K * K - 2.0 * zeta * w0 * K + w0 * w0) / a0)
        self.s1 = self.s2 = None

    def reset(self, value=0.0) -> None:
        """Start at steady state ``value`` (the notch's DC gain is 1)."""
        b0, b1, b2 = self.b
        _, a1, a2 = self.a
        v = value if isinstance(value, float) else np.array(value, dtype=float)
        # steady state of the transposed form: y = x = v
        self.s2 = (b2 - a2) * v
        self.s1 = (b1 - a1) * v + self.s2

    def __call__(self, x):
        if self.s1 is None:
            self.reset(x if isinstance(x, float) else np.asarray(x, dtype=float))
        b0, b1, b2 = self.b
        _, a1, a2 = self.a
        y = b0 * x + self.s1
        self.s1 = b1 * x - a1 * y + self.s2
        self.s2 = b2 * x - a2 * y
        return y


class MovingAverage:
    """Average of the last ``samples`` inputs (paper III-D2: 100 ms at 1 kHz = 100 samples).

    Recursive (running sum over a ring buffer, re-summed exactly once per window so that round-off
    does not accumulate). Until ``samples`` inputs have been seen the buffer holds the first input
    (``reset(value)`` fills it with ``value``). Floats or numpy arrays of a fixed shape.
    """

    def __init__(self, samples: int):
        if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
            raise ValueError(f"samples = {samples!r}: must be a whole number >= 1")
        self.samples = int(samples)
        self.buffer = None
        self.index = 0
        self.total = None

    def reset(self, value) -> None:
        v = np.array(value, dtype=float)
        self.buffer = np.repeat(v[None, ...], self.samples, axis=0)
        self.total = v * self.samples
        self.index = 0
        # a 1-D input of 2 keeps its running sum in floats (the same sums; the buffer stays numpy)
        self._pair = v.shape == (2,)
        self._rows = self.buffer.tolist() if self._pair else None

    def __call__(self, x):
        if self.buffer is None:
            self.reset(np.asarray(x, dtype=float))
        i = self.index
        if self._pair and isinstance(x, np.ndarray) and x.shape == (2,):
            x0, x1 = x.tolist()
            r = self._rows[i]
            t0, t1 = self.total.tolist()
            t0, t1 = t0 + (x0 - r[0]), t1 + (x1 - r[1])
            self._rows[i] = [x0, x1]
            self.buffer[i] = x
            i += 1
            if i == self.samples:
                i = 0
                t0, t1 = self.buffer.sum(axis=0).tolist()
            self.total = np.array([t0, t1])
            self.index = i
            n = self.samples
            return np.array([t0 / n, t1 / n])
        xa = np.asarray(x, dtype=float)
        i = self.index
        self.total = self.total + (xa - self.buffer[i])
        self.buffer[i] = xa
        if self._rows is not None:
            self._rows[i] = xa.tolist()
        i += 1
        if i == self.samples:
            i = 0
            self.total = self.buffer.sum(axis=0)
        self.index = i
        out = self.total / self.samples
        return float(out) if out.ndim == 0 else out
