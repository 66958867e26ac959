"""SMM parameters: validation and the paper preset (numbers from the paper and the parameters sheet)."""

import math

import pytest

from atrias_pin.smm import PAPER_PARAMS, SMMParameterError, SMMParams


def test_paper_params_values():
    # The sheet's numbers, exactly (they are data, not results).
    assert PAPER_PARAMS.mass == 60.412
    assert PAPER_PARAMS.stiffness == 8820.0
    assert PAPER_PARAMS.rest_length == 1.037112
    assert PAPER_PARAMS.gravity == 5.900428
    assert "g_red" in PAPER_PARAMS.source and "60.412" in PAPER_PARAMS.source


def test_paper_system_energy_is_445_joule():
    # Independent number: the authors' controller target_energy = 444.778054 J (sheet 7c).  g_red is
    # given to 7 digits (rounding up to 5e-7 m/s^2, i.e. m y 5e-7 = 3.2e-5 J), so compare to 1e-4 J.
    e = PAPER_PARAMS.apex_energy(1.057112, 1.5)
    assert e == pytest.approx(444.778054, abs=1e-4)
    # and back: the apex speed of that energy at that height is 1.5 m/s (round-trip, float precision)
    assert PAPER_PARAMS.apex_speed_for_energy(e, 1.057112) == pytest.approx(1.5, abs=1e-12)


def test_reduced_gravity_from_counterweight():
    # g_red = (m - 24.05)/m * 9.803 (sheet section 2), to the 7 digits given.
    assert (60.412 - 24.05) / 60.412 * 9.803 == pytest.approx(PAPER_PARAMS.gravity, abs=5e-7)


@pytest.mark.parametrize(
    "field, value",
    [
        ("mass", 0.0),
        ("mass", -60.0),
        ("stiffness", -1.0),
        ("rest_length", math.nan),
        ("gravity", math.inf),
        ("stiffness", "8820"),
        ("mass", True),
    ],
)
def test_non_physical_parameters_raise_named_error(field, value):
    kwargs = dict(mass=60.0, stiffness=8820.0, rest_length=1.0, gravity=9.81)
    kwargs[field] = value
    with pytest.raises(SMMParameterError) as err:
        SMMParams(**kwargs)
    msg = str(err.value)
    assert field in msg  # names the parameter
    assert repr(value) in msg or repr(float(value)) in msg  # the value
    assert "> 0" in msg  # and what is allowed


def test_params_are_frozen_and_comparable():
    p = SMMParams(60.412, 8820.0, 1.037112, 5.900428)
    assert p == PAPER_PARAMS  # `source` is not compared
    with pytest.raises(AttributeError):
        p.mass = 1.0  # type: ignore[misc]


def test_energy_below_potential_raises():
    with pytest.raises(SMMParameterError, match="energy"):
        PAPER_PARAMS.apex_speed_for_energy(100.0, 1.057112)
