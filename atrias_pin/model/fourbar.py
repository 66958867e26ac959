"""Four-bar leg kinematics of ATRIAS (paper section III, eqs. 6-8), vectorised over numpy arrays.

Conventions (the authors' CMU code, parameters sheet section 7a): a segment angle theta is measured in
the sagittal plane from straight up towards forward, so theta = pi points straight down. The front
segment (thigh) has the smaller angle. With the splay rho = theta_back - theta_front:

* leg length (hip to foot)  L = 2 l_s cos(rho / 2)
* leg angle (to the torso)  phi = (theta_front + theta_back) / 2   (phi = pi: leg straight down)
* global leg angle          gamma = theta + phi, theta the torso pitch (+ leans forward)

The paper writes eq. (6) as theta_f/b = phi +- arccos(l / 2 l_s); the CMU code (and this module) puts
the minus on the front segment, so that the front segment is ahead of the back one.

Every argument may be a number or an array (broadcast together); NaN and inf are refused with
:class:`~atrias_pin.model.errors.ModelInputError` naming the argument (a ``ValueError``).
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import finite_array, short_repr
from .errors import ModelInputError

DEFAULT_SEGMENT_LENGTH = 0.5  # l_s (m), both effective segments of ATRIAS' parallelogram


def _check_ls(segment_length):
    if type(segment_length) is float and segment_length > 0 and segment_length < math.inf:
        return segment_length  # fast path for the controllers' scalar calls
    ls = np.asarray(finite_array("segment_length", segment_length, unit="m", error=ModelInputError),
                    dtype=float)
    if np.any(ls <= 0):
        raise ModelInputError(f"segment_length = {short_repr(segment_length)}: must be finite and "
                              "> 0 (m)")
    return ls


def _finite(name, value, unit="rad"):
    """``value`` as a float array (0-d for a number), refusing NaN / inf (cheap for floats)."""
    if isinstance(value, float) and math.isfinite(value):
        return np.asarray(value, dtype=float)
    return np.asarray(finite_array(name, value, unit=unit, error=ModelInputError), dtype=float)


def leg_length_and_angle(theta_front, theta_back, segment_length=DEFAULT_SEGMENT_LENGTH):
    """Leg length L (m) and leg angle phi (rad, relative to the torso) from the segment angles (rad).

    Inverse of :func:`segment_angles` (eq. 6).
    """
    ls = _check_ls(segment_length)
    tf = _finite("theta_front", theta_front)
    tb = _finite("theta_back", theta_back)
    rho = tb - tf
    return 2.0 * ls * np.cos(rho / 2.0), (tf + tb) / 2.0


def segment_angles(leg_length, leg_angle, segment_length=DEFAULT_SEGMENT_LENGTH):
    """Front and back segment angles (rad) for a leg length (m) and leg angle phi (rad): eq. (6).

    theta_front = phi - arccos(L / 2 l_s), theta_back = phi + arccos(L / 2 l_s).
    Raises :class:`~atrias_pin.model.errors.ModelInputError` (a ``ValueError``) if a leg length is
    outside [0, 2 l_s] or not finite, or a leg angle is not finite.
    """
    ls = _check_ls(segment_length)
    try:
        ratio = _finite("leg_length", leg_length, "m") / (2.0 * ls)
    except ModelInputError:
        ratio = None
    if ratio is None or np.any(~np.isfinite(ratio)) or np.any(ratio < 0.0) or np.any(ratio > 1.0):
        raise ModelInputError(f"leg_length = {short_repr(leg_length)}: must lie in [0, 2 segment_length] "
                              f"= [0, {float(np.max(2 * ls))}] m")
    half = np.arccos(ratio)
    phi = _finite("leg_angle", leg_angle)
    return phi - half, phi + half


def leg_length_rate(theta_front, theta_back, dtheta_front, dtheta_back,
                    segment_length=DEFAULT_SEGMENT_LENGTH):
    """Leg-lengthening rate (m/s): Ldot = -l_s sin(rho/2) (dtheta_back - dtheta_front)."""
    ls = _check_ls(segment_length)
    rho = _finite("theta_back", theta_back) - _finite("theta_front", theta_front)
    rho_dot = _finite("dtheta_back", dtheta_back, "rad/s") - _finite("dtheta_front", dtheta_front, "rad/s")
    return -ls * np.sin(rho / 2.0) * rho_dot


def force_moment_arm(theta_front, theta_back, segment_length=DEFAULT_SEGMENT_LENGTH):
    """Moment arm w = 2 l_s sin(rho/2) (m) relating axial leg force and segment torques.

    An axial force F_l (N, positive pushing the foot away from the hip) needs segment torques
    tau_front = F_l w / 2 and tau_back = -F_l w / 2 (section III-B1).
    """
    ls = _check_ls(segment_length)
    rho = _finite("theta_back", theta_back) - _finite("theta_front", theta_front)
    return 2.0 * ls * np.sin(rho / 2.0)


def leg_force_and_hip_torque(tau_front, tau_back, theta_front, theta_back,
                             segment_length=DEFAULT_SEGMENT_LENGTH):
    """Axial leg force F_l = (tau_f - tau_b)/w (N) and hip torque tau_H = tau_f + tau_b (N m)."""
    w = force_moment_arm(theta_front, theta_back, segment_length)
    tf = _finite("tau_front", tau_front, "N m")
    tb = _finite("tau_back", tau_back, "N m")
    return (tf - tb) / w, tf + tb


def segment_torques(leg_force, hip_torque, theta_front, theta_back,
                    segment_length=DEFAULT_SEGMENT_LENGTH):
    """Segment torques (N m) from leg force (N) and hip torque (N m):
    tau_f/b = tau_H / 2 +- F_l l_s sin(rho/2) (section III-B1)."""
    w = force_moment_arm(theta_front, theta_back, segment_length)
    F = _finite("leg_force", leg_force, "N")
    tH = _finite("hip_torque", hip_torque, "N m")
    return tH / 2.0 + F * w / 2.0, tH / 2.0 - F * w / 2.0


def foot_in_hip_frame(theta_front, theta_back, segment_length=DEFAULT_SEGMENT_LENGTH):
    """Foot position relative to the hip in the torso's sagittal frame (x forward, z up), m.

    foot = l_s (sin theta_f, cos theta_f) + l_s (sin theta_b, cos theta_b). Returns (x, z).
    """
    ls = _check_ls(segment_length)
    tf = _finite("theta_front", theta_front)
    tb = _finite("theta_back", theta_back)
    return ls * (np.sin(tf) + np.sin(tb)), ls * (np.cos(tf) + np.cos(tb))


def swing_leg_targets(alpha, rest_length, torso_pitch, com_hip_distance):
    """Hip angle phi* (rad, relative to the torso) and leg length l* (m) that place the foot on the
    virtual leg of angle ``alpha`` and length ``rest_length`` from the COM: eqs. (7) and (8).

    ``alpha`` is measured at the foot from the ground ahead to the foot->COM line (alpha < pi/2: foot
    ahead of the COM); the COM lies ``com_hip_distance`` d above the hip along the torso, which is
    pitched by ``torso_pitch`` theta (positive leans forward). With
    dx = l0 cos(alpha) + d sin(theta) and dy = l0 sin(alpha) - d cos(theta):
    l* = sqrt(d^2 + l0^2 - 2 d l0 cos(theta - alpha + pi/2))  (8),
    phi* = (pi/2 - theta) + atan(dy/dx)                          (7), evaluated with atan2 so that it
    stays correct when dx <= 0.
    """
    a = _finite("alpha", alpha)
    l0 = _finite("rest_length", rest_length, "m")
    th = _finite("torso_pitch", torso_pitch)
    d = _finite("com_hip_distance", com_hip_distance, "m")
    dx = l0 * np.cos(a) + d * np.sin(th)
    dy = l0 * np.sin(a) - d * np.cos(th)
    length = np.sqrt(d**2 + l0**2 - 2.0 * d * l0 * np.cos(th - a + np.pi / 2.0))  # eq. (8)
    gamma = np.arctan2(dx, -dy)  # global leg angle: foot - hip = L (sin gamma, cos gamma)
    return gamma - th, length  # eq. (7)


def virtual_leg(leg_length, leg_angle, torso_pitch, com_hip_distance):
    """Virtual leg (foot -> COM) angle alpha (rad, from the ground ahead) and length (m).

    Inverse of :func:`swing_leg_targets` for a leg of length ``leg_length`` at relative angle
    ``leg_angle`` (phi).
    """
    L = _finite("leg_length", leg_length, "m")
    th = _finite("torso_pitch", torso_pitch)
    d = _finite("com_hip_distance", com_hip_distance, "m")
    gamma = th + _finite("leg_angle", leg_angle)
    fx = L * np.sin(gamma) - d * np.sin(th)  # foot relative to the COM
    fz = L * np.cos(gamma) - d * np.cos(th)
    return np.arctan2(-fz, fx), np.hypot(fx, fz)
