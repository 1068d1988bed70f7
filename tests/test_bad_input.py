"""Every class of bad input the reliability issue (#13) lists ends the same way: exit code 2, one
line naming the file (or option) and the key, no traceback, nothing stored changed and no file
written. Run in process (tests/inprocess.py), except the first test, which runs the installed
``torsim`` script; the hypothesis fuzz test is tests/test_fuzz.py."""

from __future__ import annotations

import subprocess

import pytest

from torsim.campaigns.spec import MAX_CASES, CampaignSpec, expand_cases
from torsim.config.parameters import DATA_DIR, load_vehicle
from torsim.config.scenario import MAX_STEPS, SCENARIO_DIR
from torsim.errors import TorsimInputError

from .conftest import installed_script
from .inprocess import assert_clean_error, db_digest, invoke, tree

BR120 = DATA_DIR / "br120.toml"
BR120_TEXT = BR120.read_text()
ADHESION_STEP = SCENARIO_DIR / "adhesion_step.toml"

CAMPAIGN = """
name = "{name}"
scenario = "adhesion_step"
[set]
"scenario.duration" = 0.05
{grid}
"""


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A folder with a database that already holds one campaign (1 case of 0.05 s)."""
    folder = tmp_path_factory.mktemp("bad_input")
    spec = folder / "stored.toml"
    spec.write_text(CAMPAIGN.format(name="stored", grid='[grid]\n"scenario.adhesion_drop" = [0.3]'))
    result = invoke("campaign", "run", spec, "--db", folder / "t.db", "--workers", "1")
    assert result.exit_code == 0, result.stderr
    return folder


# ------------------------------------------------------------------ the real entry point


def test_installed_script_exit_code_and_stderr():
    """What the in-process tests cannot see: the console script's own exit status and streams
    for bad input — 2, one line on stderr, nothing on stdout, no traceback. (A run that fails
    for physical reasons: test_simulation.py, exit status 1.)"""
    args = ["modal", "--set", "drivetrain.nope=1"]
    proc = subprocess.run([installed_script(), *args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    (line,) = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert line.startswith("torsim: error: --set: drivetrain.nope: no key 'nope'"), line


# ------------------------------------------------------------------ numbers in vehicle and scenario

# (command and arguments, what the message must name); every value arrives by --set, the same
# validation as in a file (tests/test_fuzz.py covers the files)
SET_CASES = {
    "inf inertia": (
        ["modal", "--set", "drivetrain.inertias.rotor.inertia=inf"],
        ["drivetrain.inertias.rotor.inertia", "finite", "[kg m^2]"],
    ),
    "tiny inertia": (
        ["modal", "--set", "drivetrain.inertias.rotor.inertia=1e-9"],
        ["drivetrain.inertias.rotor.inertia", "greater than or equal to 0.001", "[kg m^2]"],
    ),
    "boolean inertia": (
        ["modal", "--set", "drivetrain.inertias.rotor.inertia=true"],
        ["drivetrain.inertias.rotor.inertia", "valid number", "True"],
    ),
    "string inertia": (
        ["modal", "--set", 'drivetrain.inertias.rotor.inertia="3"'],
        ["drivetrain.inertias.rotor.inertia", "valid number"],
    ),
    "inf stiffness": (
        ["modal", "--set", "drivetrain.springs.wheelset_axle.stiffness=inf"],
        ["drivetrain.springs.wheelset_axle.stiffness", "finite", "[Nm/rad]"],
    ),
    "inf damping": (
        ["modal", "--set", "drivetrain.springs.wheelset_axle.damping=inf"],
        ["drivetrain.springs.wheelset_axle.damping", "finite", "[Nm s/rad]"],
    ),
    "inf wheel radius": (
        ["contact", "curves", "--set", "wheel.radius=inf"],
        ["wheel.radius", "finite", "[m]"],
    ),
    "nan transverse radius": (
        ["contact", "curves", "--set", "wheel.transverse_radius=nan"],
        ["wheel.transverse_radius", "nan", "[m]"],
    ),
    "zero transverse radius": (
        ["contact", "curves", "--set", "wheel.transverse_radius=0"],
        ["wheel.transverse_radius", "greater than or equal to 0.01"],
    ),
    "inf Polach B": (
        ["contact", "curves", "--set", "contact.polach_b=inf"],
        ["contact.polach_b", "finite", "[s/m]"],
    ),
    "nan controller torque": (
        ["simulate", "adhesion_step", "--set", "control.torque=nan"],
        ["control.torque", "finite", "[Nm]"],
    ),
    "inf sample time": (
        ["simulate", "adhesion_step", "--set", "control.sample_time=inf"],
        ["control.sample_time", "finite", "[s]"],
    ),
    "overdamped motor": (
        ["simulate", "adhesion_step", "--set", "motor.t_i=1.0"],
        ["motor", "t_i", "4 t_ers"],
    ),
    "inf duration": (
        ["simulate", "adhesion_step", "--set", "scenario.duration=inf"],
        [str(ADHESION_STEP), "duration", "finite", "[s]"],
    ),
    "nan speed": (
        ["simulate", "adhesion_step", "--set", "scenario.initial_speed_kmh=nan"],
        ["initial_speed_kmh", "nan", "[km/h]"],
    ),
    "string boolean": (
        ["simulate", "adhesion_step", "--set", 'scenario.hold_speed="yes"'],
        ["hold_speed", "valid boolean", "'yes'"],
    ),
    "integer boolean": (
        ["simulate", "adhesion_step", "--set", "scenario.hold_speed=1"],
        ["hold_speed", "valid boolean"],
    ),
    "step count": (
        ["simulate", "adhesion_step", "--set", "scenario.step_size=1e-7"]
        + ["--set", "scenario.duration=100"],
        ["step_size", "1e+09 steps", f"{MAX_STEPS:.0e}"],
    ),
    "output samples": (
        ["simulate", "adhesion_step", "--set", "scenario.duration=200"],
        ["output_step", "2e+06 output samples"],
    ),
    "empty spraying": (
        ["simulate", "wet_ride", "--set", "scenario.spraying.start=1e6"]
        + ["--set", "scenario.spraying.wet_length=1e-12"],
        ["spraying", "no length", "wet_length"],
    ),
}


@pytest.mark.parametrize("case", sorted(SET_CASES))
def test_bad_value_by_set(case):
    args, needles = SET_CASES[case]
    assert_clean_error(invoke(*args), "--set", *needles)


def test_flat_tread_stays_meaningful(br120):
    """br120's own transverse radius is inf (a flat tread); inf and none mean the same."""
    from torsim.model.contact.patch import contact_patch

    assert br120.wheel.transverse_radius == float("inf")
    flat = contact_patch(br120.wheel)
    none = contact_patch(br120.wheel.model_copy(update={"transverse_radius": None}))
    assert (flat.a, flat.b) == (none.a, none.b)
    curved = contact_patch(load_vehicle("br120", [("wheel.transverse_radius", 0.5)]).wheel)
    assert curved.b < flat.b  # a curved tread narrows the ellipse laterally


# ------------------------------------------------------------------ options


OPTION_CASES = {
    "nan speeds": (["contact", "curves", "--speeds", "20,nan"], ["--speeds", "nan"]),
    "negative speed": (["contact", "curves", "--speeds", "-5"], ["--speeds", ">= 0", "km/h"]),
    "no law": (["contact", "curves", "--law", ","], ["--law", "polach"]),
    "nan max slip": (["contact", "curves", "--max-slip", "nan"], ["--max-slip", "m/s"]),
    "zero response frequency": (["contact", "response", "--freqs", "0,50"], ["--freqs", "Hz"]),
    "negative response speed": (["contact", "response", "--speeds", "-5"], ["--speeds", "km/h"]),
    "nan slip amplitude": (["contact", "response", "--amplitude", "nan"], ["--amplitude", "m/s"]),
    "no patch strips": (["contact", "response", "--strips", "0"], ["--strips"]),
    "negative targets": (
        ["identify", "--targets", "-21,50.76,181.77,238.28,307.24"],
        ["--targets", "> 0", "Hz", "-21"],
    ),
    "inf targets": (
        ["identify", "--targets", "21.28,50.76,inf,238.28,307.24"],
        ["--targets", "inf"],
    ),
    "inf slip range": (["stability", "--slip-range", "0:inf:10"], ["--slip-range"]),
    "huge slip grid": (["stability", "--slip-range", "0:1:1000000000"], ["--slip-range", "5000"]),
    "zero stability speed": (["stability", "--speeds", "0"], ["--speeds", "> 0"]),
    "unknown figure format": (["modal", "--plot", "{tmp}/modes.xyz"], ["--plot", ".xyz"]),
}


@pytest.mark.parametrize("case", sorted(OPTION_CASES))
def test_bad_option(tmp_path, case):
    args, needles = OPTION_CASES[case]
    assert_clean_error(invoke(*[a.format(tmp=tmp_path) for a in args]), *needles)
    assert tree(tmp_path) == []


# ------------------------------------------------------------------ files


def bad_files(tmp_path):
    """name → (path, what the message says)."""
    (tmp_path / "folder.toml").mkdir()
    (tmp_path / "latin1.toml").write_bytes(BR120_TEXT.replace("# DB", "# \xe9").encode("latin-1"))
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "nul.toml").write_bytes(b"name = 'x'\x00\n")
    (tmp_path / "broken.toml").write_text("name = 'x'\n[drivetrain\n")
    return {
        "directory": (tmp_path / "folder.toml", "is a directory"),
        "non-UTF-8": (tmp_path / "latin1.toml", "not UTF-8"),
        "binary": (tmp_path / "binary.toml", "not UTF-8"),
        "NUL byte": (tmp_path / "nul.toml", "not valid TOML"),
        "broken TOML": (tmp_path / "broken.toml", "not valid TOML"),
        "missing": (tmp_path / "none.toml", "not found"),
    }


KINDS = {
    "vehicle": lambda f, db: ["modal", "--vehicle", f],
    "scenario": lambda f, db: ["simulate", f],
    "condition": lambda f, db: ["contact", "curves", "--condition", f],
    "campaign": lambda f, db: ["campaign", "run", f, "--db", db],
}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_bad_file(work, tmp_path, kind):
    db = work / "t.db"
    before = db_digest(db)
    for name, (path, says) in bad_files(tmp_path).items():
        result = invoke(*KINDS[kind](path, db))
        line = assert_clean_error(result, str(path), says)
        assert name and line
    assert db_digest(db) == before


# ------------------------------------------------------------------ output paths


def test_output_paths(work, tmp_path):
    """A directory where a file is expected, a file where a directory is expected, a folder that
    does not exist: refused before any work, nothing written."""
    (tmp_path / "a_file").write_text("keep")
    (tmp_path / "a_dir").mkdir()
    f, d, missing = tmp_path / "a_file", tmp_path / "a_dir", tmp_path / "no" / "such"
    before = tree(tmp_path)
    cases = [
        (["modal", "--plot", d], "is a directory"),
        (["modal", "--plot", missing / "m.png"], "does not exist"),
        (["contact", "curves", "--plot", d], "is a directory"),
        (["contact", "curves", "--csv", d], "is a directory"),
        (["contact", "curves", "--csv", missing / "c.csv"], "does not exist"),
        (["contact", "curves", "--csv", f / "c.csv"], "is not a directory"),
        (["stability", "--plot", d], "is a directory"),
        (["simulate", "adhesion_step", "--out", f], "not a directory"),
        (["simulate", "adhesion_step", "--out", missing], "does not exist"),
        (["campaign", "plot", "stored", "--db", work / "t.db", "--out", f], "not a directory"),
        (["campaign", "plot", "stored", "--db", work / "t.db", "--out", missing], "not exist"),
    ]
    for args, says in cases:
        option = next(a for a in args if str(a).startswith("--") and a != "--db")
        assert_clean_error(invoke(*args), option, says)
    assert tree(tmp_path) == before
    assert f.read_text() == "keep"


# ------------------------------------------------------------------ campaigns


GRID_CASES = {
    "inf in a grid": ('"vehicle.drivetrain.springs.wheelset_axle.stiffness" = [7e6, inf]',
                      ["case 1", "stiffness", "finite"]),
    "inf range": ('"scenario.adhesion_drop" = { start = 0.1, stop = inf, step = 0.1 }',
                  ["grid.scenario.adhesion_drop.stop", "finite"]),
    "unknown condition": ('"vehicle.contact.condition" = ["article", "moist"]',
                          ["case 1", "contact.condition", "moist"]),
    "step and sample time": ('"vehicle.control.sample_time" = [1e-3, 3.3e-4]',
                             ["case 1", "sample_time", "whole multiple"]),
    "string boolean": ('"scenario.hold_speed" = ["yes"]', ["case 0", "hold_speed", "boolean"]),
    "subnormal step": ('"scenario.adhesion_drop" = { start = 0.0, stop = 1.0, step = 1e-320 }',
                       ["1e+300 cases"]),
    "1e9 cases": ('"scenario.adhesion_drop" = { start = 0.0, stop = 1.0, step = 1e-9 }',
                  ["1e+09 cases", str(MAX_CASES)]),
    "product of lists": (
        "\n".join(f'"scenario.{k}" = [{", ".join(str(0.01 * i) for i in range(1, 21))}]'
                  for k in ("adhesion_drop", "adhesion_drop_time", "initial_utilisation",
                            "grade")),
        ["1.6e+05 cases"],
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(GRID_CASES))
def test_grid_refused_before_any_run(work, case):
    """A grid with a case that cannot run is refused as a whole: no run stored, exit 2."""
    grid, needles = GRID_CASES[case]
    path = work / "grid.toml"
    path.write_text(CAMPAIGN.format(name="grid", grid=f"[grid]\n{grid}"))
    db = work / "t.db"
    before = db_digest(db)
    assert_clean_error(invoke("campaign", "run", path, "--db", db), str(path), *needles)
    assert db_digest(db) == before


def test_case_count_before_expansion():
    """The count is the product of the grid's lengths: ~1e12 cases refused at once."""
    grid = {f"scenario.{k}": {"start": 0.0, "stop": 1.0, "step": 1e-3} for k in ("grade", "a")}
    grid["scenario.adhesion_drop"] = {"start": 0.0, "stop": 1.0, "step": 1e-6}
    with pytest.raises(ValueError, match="1e\\+12 cases"):
        CampaignSpec.model_validate({"name": "big", "scenario": "adhesion_step", "grid": grid})


def test_integer_range_gives_integers():
    spec = CampaignSpec.model_validate(
        {
            "name": "count",
            "scenario": "wet_ride",
            "grid": {"scenario.spraying.count": {"start": 1, "stop": 3, "step": 1}},
        }
    )
    cases = expand_cases(spec, check_runnable=False)
    assert [c.scenario["spraying"]["count"] for c in cases] == [1, 2, 3]


def test_preflight_error_is_input_error():
    spec = CampaignSpec.model_validate(
        {
            "name": "overlap",
            "scenario": "adhesion_step",
            "set": {"scenario.sections": [{"start": 0.0, "end": 10.0}, {"start": 5.0, "end": 8.0}]},
            "cases": [{"scenario.adhesion_drop": 0.3}],
        }
    )
    assert expand_cases(spec, check_runnable=False)  # the trees alone are valid
    with pytest.raises(TorsimInputError, match="case 0 .*overlap"):
        expand_cases(spec)
