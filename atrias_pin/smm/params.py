"""Parameters of the conceptual spring-mass model (SMM), paper section II.

The SMM is a point mass ``m`` on a massless linear leg spring of stiffness ``k0`` and rest length
``l0`` under a uniform gravity ``g``.  All quantities are SI (kg, N/m, m, m/s^2).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

from .errors import SMMParameterError

__all__ = ["SMMParams", "PAPER_PARAMS", "SEYFARTH_2003_PARAMS", "check_params"]


def _check_positive_finite(name: str, value: object, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SMMParameterError(f"{name}={value!r} is not a real number; {name} must be a finite number > 0 {unit}")
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise SMMParameterError(f"{name}={value!r} {unit} is non-physical; {name} must be finite and > 0 {unit}")
    return value


def check_params(params: object, name: str = "params") -> "SMMParams":
    """``params`` if it is an :class:`SMMParams`, else :class:`SMMParameterError`."""
    if not isinstance(params, SMMParams):
        raise SMMParameterError(f"{name}={params!r:.80} ({type(params).__name__}) is not an SMMParams; "
                                f"{name} must be an SMMParams (e.g. atrias_pin.smm.PAPER_PARAMS)")
    return params


@dataclass(frozen=True)
class SMMParams:
    """Spring-mass model parameters (frozen, validated on construction).

    Attributes:
        mass: point mass m [kg], > 0.
        stiffness: leg spring stiffness k0 [N/m], > 0 (eq. (1)).
        rest_length: leg rest length l0 [m], > 0 (eq. (1)).
        gravity: magnitude of the (effective) gravitational acceleration g [m/s^2], > 0.
        source: free text saying where the numbers come from (not compared, not validated).

    Raises:
        SMMParameterError: if mass, stiffness, rest_length or gravity is not a finite number > 0.
    """

    mass: float
    stiffness: float
    rest_length: float
    gravity: float
    source: str = field(default="", compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _check_positive_finite("mass", self.mass, "kg"))
        object.__setattr__(self, "stiffness", _check_positive_finite("stiffness", self.stiffness, "N/m"))
        object.__setattr__(self, "rest_length", _check_positive_finite("rest_length", self.rest_length, "m"))
        object.__setattr__(self, "gravity", _check_positive_finite("gravity", self.gravity, "m/s^2"))

    @property
    def natural_frequency(self) -> float:
        """Angular frequency of the leg spring, sqrt(k0/m) [rad/s]."""
        return math.sqrt(self.stiffness / self.mass)

    def apex_energy(self, apex_height: float, apex_speed: float, ground_height: float = 0.0) -> float:
        """System energy at an apex, E = m (v^2/2 + g (y - ground)) [J] (paper section III-D-2).

        ``apex_height`` and ``ground_height`` [m] are in the same frame; ``apex_speed`` in m/s.
        """
        return self.mass * (0.5 * apex_speed**2 + self.gravity * (apex_height - ground_height))

    def apex_speed_for_energy(self, energy: float, apex_height: float, ground_height: float = 0.0) -> float:
        """Forward speed [m/s] at an apex of height ``apex_height`` [m] that has energy ``energy`` [J].

        Raises:
            SMMParameterError: if the energy is below the potential energy of that apex.
        """
        kinetic = energy / self.mass - self.gravity * (apex_height - ground_height)
        if kinetic < 0.0:
            raise SMMParameterError(
                f"energy={energy!r} J is below the potential energy m g (y - ground) = "
                f"{self.mass * self.gravity * (apex_height - ground_height):.6g} J of apex_height={apex_height!r} m; "
                "the energy must be at least that"
            )
        return math.sqrt(2.0 * kinetic)


_PAPER_SOURCE = """\
The SMM behind the paper's policy alpha*(t) (paper section III-B-2; parameters sheet, "The spring-mass
model behind the paper's policy: checked", and its section 7c).

- mass 60.412 kg: ``m_total_real``, ATRIAS "measured with boom attached" (atrias-common @ 074ac04,
  ``scripts/model_params.m``); the paper rounds it to 60 kg.
- stiffness 8820 N/m: the paper's k0 (section III-B-2), ``k0_virtual`` of the authors' controller
  (atrias-controller @ b06622a, ``control_params.m``), the stiffness that keeps the motors below
  saturation while maximising ground clearance (paper Fig. 4).
- rest_length 1.037112 m: ``l0_virtual``, the foot-to-COM virtual-leg rest length of the same controller;
  the paper rounds it to 1.04 m.
- gravity 5.900428 m/s^2: g_red = (m - 24.05 kg)/m * 9.803 m/s^2, the effective gravity of the robot's
  vertical motion with the 24.05 kg boom counterweight (``g_reduced`` in ``model_params.m``).  With it the
  paper's E_sys = 445 J is m (v^2/2 + g_red y) at the apex 1.057112 m (= l0 + 0.02 m) and 1.5 m/s
  (444.778 J, the controller's ``target_energy``)."""

PAPER_PARAMS = SMMParams(
    mass=60.412, stiffness=8820.0, rest_length=1.037112, gravity=5.900428, source=_PAPER_SOURCE
)
"""The paper's SMM: 60.412 kg, 8820 N/m, 1.037112 m, g_red = 5.900428 m/s^2.

Where each number comes from is in ``PAPER_PARAMS.source`` (and in this module's docstring)."""

__doc__ += "\n``PAPER_PARAMS``\n" + _PAPER_SOURCE + "\n"

SEYFARTH_2003_PARAMS = SMMParams(
    mass=80.0,
    stiffness=20000.0,
    rest_length=1.0,
    gravity=9.81,
    source="Seyfarth, Geyer & Herr (2003), 'Swing-leg retraction: a simple control model for stable running', "
    "J. Exp. Biol. 206: 2547-2555, Figs. 2-4: m = 80 kg, l0 = 1 m, k = 20 kN/m (g = 9.81 m/s^2 assumed).",
)
"""The SMM of Seyfarth, Geyer & Herr (2003): m = 80 kg, l0 = 1 m, k = 20 kN/m, g = 9.81 m/s^2."""
