"""Parameter files: validation and the one-clear-message rule."""

from __future__ import annotations

import pytest

from torsim.config.parameters import load_vehicle, parse_value
from torsim.errors import TorsimInputError

from .conftest import BR120_TEXT
from .inprocess import assert_clean_error, invoke


def write(tmp_path, text, name="veh.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_set_has_table1(br120):
    springs = br120.drivetrain.springs
    assert springs["wheelset_axle"].stiffness == 7.06e6
    assert springs["coupling_wheel_side"].damping == 11731.40
    assert br120.motor.t_i == pytest.approx(2 * br120.motor.t_ers)


def test_override_by_dotted_path(br120):
    veh = load_vehicle("br120", [("drivetrain.springs.wheelset_axle.stiffness", 8e6)])
    assert veh.drivetrain.springs["wheelset_axle"].stiffness == 8e6
    assert veh.param_hash() != br120.param_hash()


def test_override_unknown_path():
    with pytest.raises(TorsimInputError, match="no key 'stiffnes'"):
        load_vehicle("br120", [("drivetrain.springs.wheelset_axle.stiffnes", 8e6)])


def test_parse_value():
    assert parse_value("3") == 3 and parse_value("2.5e6") == 2.5e6
    assert parse_value("open_loop") == "open_loop" and parse_value("[1, 2]") == [1, 2]


BAD_FILES = {
    "unknown key": (
        BR120_TEXT.replace("gear_ratio = 4.818", "gear_ratio = 4.818\ngear_ration = 4"),
        ["drivetrain.gear_ration", "unknown key"],
    ),
    "negative stiffness": (
        BR120_TEXT.replace("stiffness = 7.06e6", "stiffness = -7.06e6"),
        ["drivetrain.springs.wheelset_axle.stiffness", "greater than or equal to 1000", "[Nm/rad]"],
    ),
    "missing inertia": (
        BR120_TEXT.replace("[drivetrain.inertias.left_wheel]\ninertia = 159.999\n", ""),
        ["left_wheel", "not an inertia"],
    ),
    "non-numeric": (
        BR120_TEXT.replace("inertia = 464.408", 'inertia = "heavy"'),
        ["drivetrain.inertias.rotor.inertia", "valid number"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_api(tmp_path, case):
    text, needles = BAD_FILES[case]
    path = write(tmp_path, text)
    with pytest.raises(TorsimInputError) as info:
        load_vehicle(str(path))
    for needle in needles:
        assert needle in str(info.value)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_cli(tmp_path, case):
    text, needles = BAD_FILES[case]
    path = write(tmp_path, text)
    assert_clean_error(invoke("modal", "--vehicle", str(path)), str(path), *needles)


def test_unknown_vehicle_name_cli():
    assert_clean_error(invoke("modal", "--vehicle", "br999"), "br999", "br120")


def test_bad_set_cli():
    assert_clean_error(invoke("modal", "--set", "drivetrain.nope=1"), "nope", "--set")


def test_missing_file_cli(tmp_path):
    assert_clean_error(invoke("modal", "--vehicle", str(tmp_path / "none.toml")), "not found")


def test_overrides_copy_the_values_they_insert():
    """A table given as a value and then changed by a later dotted key stays the caller's as
    it was: a campaign's [set] table is shared by all its cases (found by the max-torque
    programme, whose rides leaked one ride's wetness into the next)."""
    from torsim.config.parameters import load_vehicle, with_overrides

    rotor = {"inertia": 400.0}
    veh = with_overrides(
        load_vehicle("br120"),
        [("drivetrain.inertias.rotor", rotor), ("drivetrain.inertias.rotor.inertia", 300.0)],
    )
    assert veh.drivetrain.inertias["rotor"].inertia == 300.0
    assert rotor == {"inertia": 400.0}
