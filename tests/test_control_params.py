"""Control parameters: the preset's [control.*] tables load, carry the sheet's numbers, and refuse
non-physical values with a named error."""

import math

import pytest

from atrias_pin.control.params import ControlParameterError, control_params_from_dict, load_control_params
from atrias_pin.errors import AtriasValueError
from atrias_pin.model.params import ParameterError, load_preset_dict


def test_paper_preset_values():
    p = load_control_params("paper")
    assert p.timing.control_dt == 0.001
    assert p.stance.stiffness == 8820.0 and p.stance.rest_length == 1.037112
    assert p.energy.target_energy == pytest.approx(444.778054)
    # E_sys is the SMM energy at the policy's fixed point (sheet 7c): m (v^2/2 + g_red y) at
    # v = 1.5 m/s, y = l0 + 0.02 with the preset's mass and gravity, to the sheet's 6 digits
    y = p.stance.rest_length + 0.02
    assert p.energy.mass * (0.5 * 1.5**2 + p.energy.gravity * y) == pytest.approx(444.778054, abs=1e-3)
    assert p.contact.body_weight == pytest.approx(60.412 * 9.803, rel=1e-6)
    assert math.degrees(p.stance.friction_angle) == pytest.approx(51.08, abs=0.01)  # sheet 7d
    assert p.sea.torque_threshold == 80.0 and p.distribution.hip_weight == 10.0
    # trunk PD tuned on our plant (CTRL-0315: 150 / 22.05, damping ratio 0.9): 300 / 35, ratio 1.01
    zeta = p.stance.trunk_kd / (2 * math.sqrt(p.stance.trunk_kp))
    assert p.stance.trunk_kp == 300.0 and 0.9 <= zeta <= 1.1


def test_torque_limit_override():
    assert load_control_params("paper", torque_limit=700.0).distribution.torque_limit == 700.0


@pytest.mark.parametrize("table, key, value, allowed", [
    ("sea", "kp_max", -1.0, "[0, inf)"),
    ("swing", "kd", float("nan"), "finite"),
    ("stance", "stiffness", 0.0, "(0, inf)"),
    ("contact", "touchdown_fraction", 1.2, "(0, 1)"),
    ("filters", "notch_zeta", 0.0, "(0, inf)"),
    ("stance", "friction_margin", 1.5, "(0, 1]"),
    ("stance", "energy_sign", "minus", "adds"),
    ("energy", "height_reference", "ground", "takeoff_foot"),
    ("filters", "load_observer_gain", 0.0, "(0, inf)"),
    ("swing", "ideal_kp", -5.0, "[0, inf)"),
    ("swing", "segment_inertia", 0.0, "(0, inf)"),
    ("swing", "leg_length_limits", [0.9, 0.4], "lower < upper"),
    ("sea", "friction_sensitivity", {"left_front": 0.0, "left_back": 1.0, "right_front": 1.0,
                                     "right_back": 1.0}, "(0, inf]"),
])
def test_non_physical_values_name_key_value_and_range(table, key, value, allowed):
    preset = load_preset_dict("paper")
    preset["control"][table][key] = value
    with pytest.raises(ControlParameterError) as info:
        control_params_from_dict(preset)
    msg = str(info.value)
    assert f"control.{table}.{key}" in msg and allowed in msg, msg
    assert isinstance(info.value, AtriasValueError) and isinstance(info.value, ParameterError)


def test_cross_checks_and_unknown_keys():
    p = load_control_params()
    with pytest.raises(ControlParameterError, match="loaded_fraction"):
        p.with_(contact={"touchdown_fraction": 0.6})
    with pytest.raises(ControlParameterError, match="Nyquist"):
        p.with_(filters={"notch_hz": 600.0})
    with pytest.raises(ControlParameterError, match="must contain 1"):
        p.with_(stance={"stiffness_bounds": [1.1, 1.3]})
    preset = load_preset_dict("paper")
    preset["control"]["stance"]["stifness"] = 1.0
    with pytest.raises(ControlParameterError, match="unknown key"):
        control_params_from_dict(preset)
    del preset["control"]["stance"]
    with pytest.raises(ControlParameterError, match="control.stance: missing"):
        control_params_from_dict(preset)
    assert p.to_dict()["sea"]["friction_coulomb"]["left_front"] == 31.8
