"""The ATRIAS model: URDF, Pinocchio loading with loop closures, four-bar kinematics, eq. (4) terms."""

from .errors import ModelInputError
from .fourbar import (force_moment_arm, foot_in_hip_frame, leg_force_and_hip_torque,
                      leg_length_and_angle, leg_length_rate, segment_angles, segment_torques,
                      swing_leg_targets, virtual_leg)
from .mjcf import (MjcfExportError, apply_counterweight, load_mujoco_model, mujoco_joint_map,
                   pinocchio_state, set_mujoco_state, to_mjcf)
from .params import (ParameterError, PresetError, RobotParams, available_presets,
                     load_preset_dict, load_robot_params, robot_params_from_dict)
from .robot import (INDEPENDENT_JOINTS, SEA_ACTUATORS, Closure, ClosureError, Robot, Transmission,
                    find_closures, load_robot, robot_from_dict)
from .stance import (STANCE_COORDINATES, StanceSolution, StanceTerms, solve_stance_inverse_dynamics,
                     stance_terms)
from .urdf import SIDES, generate_urdf
from .wholebody import (ComState, EffectivePointMass, RunningStart, running_start, com_jacobian, com_state, counterweight_force,
                        effective_point_mass, foot_bottom_heights, frame_sagittal, full_configuration,
                        full_velocity, generalized_gravity, independent_coordinates,
                        leg_configuration, mechanical_energy, nonlinear_effects, potential_energy,
                        random_configuration, robot_mass, sagittal_point, smm_energy,
                        standing_configuration)

__all__ = [n for n in dir() if not n.startswith("_")]
