"""Layer 1 of the paper: the conceptual spring-mass model (SMM) and its time-based swing-leg policies.

Depends on numpy and scipy only (no Pinocchio), so it can be used on its own::

    from atrias_pin.smm import SMMParams, PAPER_PARAMS, PAPER_POLICY, stride, deadbeat_policy

    r = stride(PAPER_PARAMS, 1.057112, 1.5, 0.0, PAPER_POLICY)       # one apex-to-apex stride
    p = deadbeat_policy(PAPER_PARAMS, 1.057112, 1.5, (-0.2, 0.04))   # alpha*(t), "conserved" reference

Modules: :mod:`.params` (parameters, presets), :mod:`.policies` (alpha(t) protocol and built-ins),
:mod:`.flight` (closed-form flight, certified touchdown search), :mod:`.dynamics` (the exact stride and
the definitions of outcomes and energy references), :mod:`.batch` (vectorised strides),
:mod:`.synthesis` (deadbeat policies), :mod:`.family` (deadbeat policy families: deadbeat for ground
changes and stable), :mod:`.gaits` (named gaits: target + policy, ``gait("fig10")``), :mod:`.analysis` (return maps, terrain robustness, comparisons),
:mod:`.errors`.  Units are SI, angles in radians, alpha measured from the ground ahead (eq. (1)).
See docs/smm.md.
"""

from .analysis import (
    ProfileRun,
    ReturnMap,
    TerrainRun,
    apex_error_over_ground,
    apex_sequence,
    energy_angle_shift,
    profile_run,
    return_map,
    strides_to_converge,
    terrain_run,
    terrain_sequence,
    tolerated_amplitude,
    tolerated_profile_amplitude,
    tolerated_step,
)
from .batch import APEX, FELL, NO_FLIGHT, NO_TOUCHDOWN, BatchStrideResult, stride_batch
from .dynamics import (
    ENERGY_REFERENCES,
    OUTCOMES,
    STANCE_OUTCOMES,
    StanceResult,
    StrideResult,
    TakeoffState,
    Trajectory,
    stance_from_touchdown,
    stride,
)
from .errors import (
    SMMError,
    SMMGroundRangeError,
    SMMParameterError,
    SMMPolicyError,
    SMMStateError,
    SMMSynthesisError,
)
from .params import PAPER_PARAMS, SEYFARTH_2003_PARAMS, SMMParams
from .policies import (
    PAPER_POLICY,
    ConstantAnglePolicy,
    PolynomialPolicy,
    RetractionPolicy,
    ShiftedPolicy,
    SplinePolicy,
    SwingLegPolicy,
    as_policy,
    is_family,
    policy_for_apex,
)
from .synthesis import DeadbeatPolicy, apex_deadbeat_policy, deadbeat_angles, deadbeat_policy
from .family import DeadbeatFamily, deadbeat_family
from .gaits import GAITS, Gait, GaitError, gait

__all__ = [
    "DeadbeatFamily",
    "tolerated_profile_amplitude",
    "deadbeat_family",
    "GAITS",
    "Gait",
    "GaitError",
    "gait",
    "is_family",
    "policy_for_apex",
    "StanceResult",
    "STANCE_OUTCOMES",
    "stance_from_touchdown",
    "SMMParams",
    "ShiftedPolicy",
    "energy_angle_shift",
    "PAPER_PARAMS",
    "SEYFARTH_2003_PARAMS",
    "PAPER_POLICY",
    "SwingLegPolicy",
    "ConstantAnglePolicy",
    "RetractionPolicy",
    "PolynomialPolicy",
    "SplinePolicy",
    "as_policy",
    "stride",
    "StrideResult",
    "TakeoffState",
    "Trajectory",
    "OUTCOMES",
    "ENERGY_REFERENCES",
    "stride_batch",
    "BatchStrideResult",
    "APEX",
    "FELL",
    "NO_TOUCHDOWN",
    "NO_FLIGHT",
    "deadbeat_policy",
    "deadbeat_angles",
    "apex_deadbeat_policy",
    "DeadbeatPolicy",
    "return_map",
    "ReturnMap",
    "apex_sequence",
    "terrain_sequence",
    "terrain_run",
    "TerrainRun",
    "profile_run",
    "ProfileRun",
    "tolerated_amplitude",
    "tolerated_step",
    "apex_error_over_ground",
    "strides_to_converge",
    "SMMError",
    "SMMParameterError",
    "SMMStateError",
    "SMMPolicyError",
    "SMMGroundRangeError",
    "SMMSynthesisError",
]
