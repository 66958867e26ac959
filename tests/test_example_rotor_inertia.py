"""examples/tiles_rotor_inertia.py's preset copies: exactly the rotor inertia and the controller's
two copies of it are scaled, and the copy loads with those values."""

import importlib.util
from pathlib import Path

import pytest

from atrias_pin.control.params import load_control_params
from atrias_pin.model import load_robot

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "tiles_rotor_inertia.py"


def _example():
    spec = importlib.util.spec_from_file_location("tiles_rotor_inertia", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("aware", [True, False])
def test_scaled_preset_changes_the_rotor_values_only(tmp_path, aware):
    ex = _example()
    text = ex.PRESET.read_text()
    out = ex.scaled_preset(text, 0.5, controller_aware=aware)
    changed = [(a, b) for a, b in zip(text.splitlines(), out.splitlines()) if a != b]
    assert len(out.splitlines()) == len(text.splitlines()) and len(changed) == (3 if aware else 1)
    path = tmp_path / "half.toml"
    path.write_text(out)
    robot, ref = load_robot(str(path)), load_robot()
    assert robot.params.transmission.sagittal_rotor_inertia == 0.5 * ref.params.transmission.sagittal_rotor_inertia
    params, ref_params = load_control_params(str(path)), load_control_params()
    factor = 0.5 if aware else 1.0
    assert params.sea.motor_inertia == factor * ref_params.sea.motor_inertia
    assert params.swing.reflected_inertia == factor * ref_params.swing.reflected_inertia
