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
        self.x1 = self.x2 = self.y1 = self.y2 = None

    def reset(self, value) -> None:
        """Start at steady state ``value``."""
        v = np.array(value, dtype=float)
        self.x1, self.x2, self.y1, self.y2 = v.copy(), v.copy(), v.copy(), v.copy()

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        if self.x1 is None:
            self.reset(x)
        y = self.b[0] * x + self.b[1] * self.x1 + self.b[2] * self.x2 - self.a[1] * self.y1 - self.a[2] * self.y2
        self.x2, self.x1 = self.x1, x.copy()
        self.y2, self.y1 = self.y1, y.copy()
        return y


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
        p = np.asarray(positions, dtype=float)
        if self.previous is None:
            self.reset(p)
        raw = (p - self.previous) / self.dt
        self.previous = p.copy()
        return self.filter(raw)
