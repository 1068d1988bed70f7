"""The whole-vehicle layout (torsim/config/layout.py): the shipped class 120, the N = 1 layout,
and bad layouts refused with one line naming the file and the key (exit 2) through the CLI."""

from __future__ import annotations

import pytest
from hypothesis import given

from torsim.config import layout as layout_module
from torsim.config.layout import Layout
from torsim.config.parameters import DATA_DIR, _Strict, load_vehicle

from .inprocess import assert_clean_error, invoke
from .test_fuzz import FUZZ, broken_file

LOCO_TEXT = (DATA_DIR / "br120_loco.toml").read_text()
BR120_TEXT = (DATA_DIR / "br120.toml").read_text()


def test_strict_rules_are_parameters_rules():
    assert layout_module._Strict.model_config == _Strict.model_config


def test_shipped_locomotive():
    veh = load_vehicle("br120_loco")
    lay = veh.layout
    assert lay.wheelset_names == ["ws1", "ws2", "ws3", "ws4"]
    assert list(lay.positions) == [6.5, 3.7, -3.7, -6.5]
    assert lay.positions[0] - lay.positions[-1] == pytest.approx(13.0)  # Gesamtradstand
    assert lay.groups == [[0], [1], [2], [3]]
    assert lay.drivetrain_names == ["default"] * 4
    assert list(lay.bogie_index) == [0, 0, 1, 1]
    # the drive train, wheel, contact, motor, control and train are the class 120's
    br120 = load_vehicle("br120")
    for part in ("drivetrain", "wheel", "contact", "motor", "control", "train"):
        assert getattr(veh, part) == getattr(br120, part), part


def test_files_without_layout_dump_and_hash_as_before():
    """No layout: the dump has no new keys, so param_hash (stored in every database) stays."""
    for name in ("br120", "nose_suspended"):
        veh = load_vehicle(name)
        assert veh.layout is None and veh.drivetrains == {}
        assert "layout" not in veh.model_dump() and "drivetrains" not in veh.model_dump()
    assert (
        load_vehicle("br120").param_hash()
        == "81c696574ceabf63da16e4d1f51be39909de4ab90ccfcffc53f51a8eefa69692"
    )


def test_single_layout():
    single = Layout.single(103e3)
    assert single.wheelset_names == ["ws1"] and list(single.positions) == [0.0]
    assert list(single.static_loads) == [103e3] and single.groups == [[0]]
    assert single.load_transfer.model == "off"
    for load in (1e3, 5e5):  # the range of wheel.load
        assert 2 * Layout.single(load).static_loads.sum() == pytest.approx(
            Layout.single(load).mass * 9.81
        )


def test_groups_per_bogie_and_default_per_axle(tmp_path):
    text = (
        LOCO_TEXT[: LOCO_TEXT.index("[layout.drives.ws1]")]
        + LOCO_TEXT[LOCO_TEXT.index("[layout.load_transfer]") :]
    )
    path = tmp_path / "no_drives.toml"
    path.write_text(text)
    assert load_vehicle(str(path)).layout.groups == [[0], [1], [2], [3]]
    per_bogie = text.replace(
        "[layout.load_transfer]",
        '[layout.drives.front]\nwheelsets = ["ws1", "ws2"]\n'
        '[layout.drives.rear]\nwheelsets = ["ws3", "ws4"]\n\n[layout.load_transfer]',
    )
    path.write_text(per_bogie)
    lay = load_vehicle(str(path)).layout
    assert lay.groups == [[0, 1], [2, 3]] and lay.group_names == ["front", "rear"]


def test_own_drive_train_per_wheelset(tmp_path):
    """A wheelset may name a drive train of [drivetrains] (here a copy of the default)."""
    dt = BR120_TEXT[BR120_TEXT.index("[drivetrain]") : BR120_TEXT.index("[wheel]")]
    extra = dt.replace("[drivetrain", "[drivetrains.stiff_axle").replace(
        "stiffness = 7.06e6", "stiffness = 8.0e6"
    )
    text = LOCO_TEXT.replace(
        'position = -6.5           # [C] -5.1 - 1.4\nload = 103.0e3\ndrivetrain = "default"',
        'position = -6.5\nload = 103.0e3\ndrivetrain = "stiff_axle"',
    )
    path = tmp_path / "own.toml"
    path.write_text(text + "\n" + extra)
    veh = load_vehicle(str(path))
    assert veh.layout.drivetrain_names == ["default"] * 3 + ["stiff_axle"]
    assert veh.drivetrains["stiff_axle"].springs["wheelset_axle"].stiffness == 8.0e6


WS4 = 'bogie = "rear"\nposition = -6.5           # [C] -5.1 - 1.4\nload = 103.0e3\n'
BAD = {
    "unknown bogie": (
        LOCO_TEXT.replace(WS4, WS4.replace('"rear"', '"middle"')),
        ["layout", "wheelsets.ws4.bogie = 'middle' is not a bogie", "['front', 'rear']"],
    ),
    "unknown drive train": (
        LOCO_TEXT.replace(WS4 + 'drivetrain = "default"', WS4 + 'drivetrain = "nose"'),
        ["layout.wheelsets.ws4.drivetrain = 'nose' is not a drive train", "'default'"],
    ),
    "wheelset in two groups": (
        LOCO_TEXT.replace(
            '[layout.drives.ws2]\nwheelsets = ["ws2"]',
            '[layout.drives.ws2]\nwheelsets = ["ws2", "ws1"]',
        ),
        ["layout", "drives.ws2.wheelsets: wheelset 'ws1' is also in drives.ws1"],
    ),
    "wheelset in no group": (
        LOCO_TEXT.replace('[layout.drives.ws3]\nwheelsets = ["ws3"]\n', ""),
        ["layout", "drives: wheelset(s) ['ws3'] in no controller group"],
    ),
    "two wheelsets at one position": (
        LOCO_TEXT.replace("position = -3.7 ", "position = 3.7 "),
        ["layout", "wheelsets.ws3.position = 3.7 m", "cannot stand at one position"],
    ),
    "wheelsets not front to rear": (
        LOCO_TEXT.replace("position = -3.7 ", "position = 5.0 "),
        ["layout", "wheelsets.ws3.position = 5.0 m is ahead of 'ws2'", "front to rear"],
    ),
    "loads do not add up": (
        LOCO_TEXT.replace(WS4, WS4.replace("load = 103.0e3", "load = 93.0e3")),
        ["layout", "wheelsets.*.load", "804.00 kN", "824.04 kN", "within 0.5%"],
    ),
    "bogie without wheelsets": (
        LOCO_TEXT.replace(
            "[layout.bogies.rear]",
            "[layout.bogies.spare]\npivot = 0.0\ntraction_height = 0.5\n[layout.bogies.rear]",
        ),
        ["layout", "bogies.spare carries no wheelset"],
    ),
    "load transfer without carbody": (
        LOCO_TEXT.replace("[layout.carbody]", "[layout.carbody_]"),
        ["layout.carbody_", "unknown key"],
    ),
    "wheelset load out of range": (
        LOCO_TEXT.replace(WS4, WS4.replace("load = 103.0e3", "load = -1.0")),
        ["layout.wheelsets.ws4.load", "greater than or equal to 1000", "[N]"],
    ),
    "train lighter than the locomotive": (
        LOCO_TEXT.replace("mass = 500.0e3 ", "mass = 60.0e3 "),
        ["train.mass = 60000 kg is below layout.mass = 84000 kg"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_layout_one_line_exit_2(tmp_path, case):
    text, needles = BAD[case]
    assert text != LOCO_TEXT, "the replacement did not apply"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    line = assert_clean_error(invoke("modal", "--vehicle", str(path)), str(path), *needles)
    print(line)


def test_one_bogie_cannot_carry_the_pitch_balance():
    data = Layout.single(103e3).model_dump()
    data["carbody"] = {"mass": 5e3, "cg_height": 1.5, "coupler_height": 1.06}
    data["load_transfer"] = {"model": "quasi_static"}
    with pytest.raises(ValueError, match="at least two bogies at different pivots"):
        Layout.model_validate(data)
    data["load_transfer"] = {"model": "off"}
    Layout.model_validate(data)  # fine without the balance


def test_bad_layout_by_set_one_line_exit_2():
    """The same checks on a --set override of the shipped locomotive."""
    result = invoke("modal", "--vehicle", "br120_loco", "--set", 'layout.wheelsets.ws2.bogie="x"')
    assert_clean_error(result, "br120_loco.toml with --set", "wheelsets.ws2.bogie = 'x'")
    result = invoke("modal", "--vehicle", "br120_loco", "--set", "layout.wheelsets.ws2.load=9e4")
    assert_clean_error(result, "wheelsets.*.load", "within 0.5%")
    result = invoke(
        "modal", "--vehicle", "br120_loco", "--set", 'layout.drives.ws1.wheelsets=["ws9"]'
    )
    assert_clean_error(result, "drives.ws1.wheelsets names 'ws9', which is not a wheelset")


def test_a_drive_train_named_default_is_refused(tmp_path):
    dt = BR120_TEXT[BR120_TEXT.index("[drivetrain]") : BR120_TEXT.index("[wheel]")]
    path = tmp_path / "bad.toml"
    path.write_text(LOCO_TEXT + "\n" + dt.replace("[drivetrain", "[drivetrains.default"))
    assert_clean_error(
        invoke("modal", "--vehicle", str(path)), str(path), "drivetrains.default: 'default' names"
    )


@FUZZ
@given(broken=broken_file(LOCO_TEXT))
def test_fuzz_locomotive_file(tmp_path_factory, broken):
    """The fuzzer of tests/test_fuzz.py on the locomotive file (its layout tables included):
    every broken value, unknown key, broken TOML line or non-UTF-8 byte is one line naming the
    file and the key, exit 2."""
    data, word = broken
    path = tmp_path_factory.mktemp("fuzz_loco") / "loco.toml"
    path.write_bytes(data)
    assert_clean_error(invoke("modal", "--vehicle", path), str(path), word)
