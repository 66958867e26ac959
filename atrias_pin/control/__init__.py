"""Layers 2 and 3 of the paper's control (the running controller comes in a later issue) and the
controllers that drive the plant through :mod:`atrias_pin.interface`."""

from .filters import LowPass, VelocityEstimator
from .standing import StandingController

__all__ = ["LowPass", "VelocityEstimator", "StandingController"]
