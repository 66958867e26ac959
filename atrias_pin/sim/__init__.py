"""The simulator: plant (Pinocchio multibody with exact four-bar closures, ground, hard stops,
actuators: ideal sources or series-elastic actuators with motor electrics, friction and limits),
terrain, sensors, the step-by-step :class:`Simulator` (your own control loop: ``measurement()``,
``step(command)``, ``state`` / ``set_state``, an optional run directory) and :func:`simulate`, the
loop that drives a controller on it and writes run directories."""

from .ground import ContactForce, FootContact, evaluate_contact
from .params import (GroundParams, HardStopParams, SensorParams, SimParams, StepParams,
                     load_sim_params, sim_params_from_dict)
from .plant import IdealActuators, Plant, PlantError, PlantState
from .plant_errors import PlantInputError, PlantTypeError
from .batch import step_plants
from .actuator_params import (ActuatorParameterError, ActuatorParams, AmplifierParams, CurrentLimitError,
                              FrictionParams, MotorParams, SeaParams, TorqueLimit, TorqueLimitPresetError,
                              actuator_params_from_dict, available_torque_limits, load_actuator_params)
from .actuators import (ACTUATOR_MODES, ActuatorModeError, IdealSources, SeaActuators, drive_current,
                        make_actuators)
from .runner import RunResult, simulate
from .simulator import (CONTACT_MODE_CODES, STEP_STATUSES, SimulationFinishedError, SimulationInputError,
                        SimulationTypeError, Simulator, SimulatorStateError, StepResult)
from .terrain import (FlatTerrain, PiecewiseTerrain, Terrain, TerrainError, random_tiles, symmetric_tiles,
                      terrain_from_csv)

__all__ = [n for n in dir() if not n.startswith("_")]
