"""Layers 2 and 3 of the paper's control (sections II-III) and the controllers that drive the plant
through :mod:`atrias_pin.interface`. One concept per module (docs/control.md):

* :mod:`~atrias_pin.control.params`: :class:`ControlParams` from the preset's ``[control.*]`` tables;
* :mod:`~atrias_pin.control.filters`: low-pass, velocity estimator, notch, moving average;
* :mod:`~atrias_pin.control.estimation`: :class:`StateEstimator` (encoders only), :class:`TakeoffEnergy`;
* :mod:`~atrias_pin.control.contact`: the state machine of Fig. 8;
* :mod:`~atrias_pin.control.stance`: eqs. (1)-(4); :mod:`~atrias_pin.control.distribution`: the torque
  distribution (closed form and ProxSuite QP);
* :mod:`~atrias_pin.control.swing`: eqs. (6)-(8), cubics, mirroring, the position PD;
* :mod:`~atrias_pin.control.sea`: the SEA torque loop of eq. (5);
* :mod:`~atrias_pin.control.running`: :class:`RunningController` composing them;
  :mod:`~atrias_pin.control.standing`: :class:`StandingController`.
"""

from .contact import ContactEvent, ContactPhase, ContactStateMachine
from .distribution import StanceQP, distribute_segment_torques, distribute_torques
from .estimation import Estimate, LegEstimate, StateEstimator, TakeoffEnergy
from .filters import LowPass, MovingAverage, Notch, VelocityEstimator
from .params import ControlParameterError, ControlParams, load_control_params
from .running import RunningController
from .sea import SeaTorqueLoop
from .stance import StanceController
from .standing import StandingController
from .swing import CubicTrajectory, SwingPD

__all__ = ["LowPass", "VelocityEstimator", "Notch", "MovingAverage", "StandingController",
           "ControlParams", "ControlParameterError", "load_control_params", "StateEstimator", "Estimate",
           "LegEstimate", "TakeoffEnergy", "ContactPhase", "ContactEvent", "ContactStateMachine",
           "StanceController", "StanceQP", "distribute_torques", "distribute_segment_torques",
           "SeaTorqueLoop", "SwingPD", "CubicTrajectory", "RunningController"]
