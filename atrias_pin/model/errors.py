"""Errors of :mod:`atrias_pin.model` raised for bad arguments of its functions.

The preset and URDF errors live with their code (:class:`~atrias_pin.model.params.ParameterError`,
:class:`~atrias_pin.model.params.PresetError`, :class:`~atrias_pin.model.robot.ClosureError`,
:class:`~atrias_pin.model.mjcf.MjcfExportError`); all derive from
:class:`atrias_pin.errors.AtriasValueError` (so from ``ValueError``).
"""

from __future__ import annotations

from ..errors import AtriasValueError

__all__ = ["ModelInputError"]


class ModelInputError(AtriasValueError):
    """A bad argument of a model function: a configuration ``q`` or velocity ``v`` of the wrong
    length or with NaN / inf, an unknown side or joint name, a leg length, angle or force that is
    not finite or outside its range. The message names the argument, the value and what is
    allowed."""
