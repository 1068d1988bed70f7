"""Property-based fuzzing (hypothesis) of the vehicle, scenario, condition and campaign files and
of ``--set``: every malformed input must end with exit code 2, one message line naming the file
(or ``--set``) and the key, no traceback, and the database unchanged.

Inputs are valid files edited the way a user might break them — one value replaced by a value of
the wrong type, a non-finite or out-of-range number; an unknown key; a line of broken TOML; bytes
that are not UTF-8 — so that every generated input is certainly invalid (a value that happens to
be valid is never drawn: every number of these files has a finite physical range on both sides,
see torsim/config/parameters.py). Runs the CLI in process; derandomized, so every run draws the
same examples (reproducible), and bounded by ``max_examples``.
"""

from __future__ import annotations

import re
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from torsim.config.parameters import DATA_DIR

from .inprocess import assert_clean_error, db_digest, invoke

FUZZ = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

SCENARIO = """
name = "fuzz"
description = "every kind of scenario key, 0.05 s"
duration = 0.05
initial_speed_kmh = 20.0
hold_speed = true
traction_force = 300.0e3
initial_utilisation = 0.9
adhesion_drop = 0.3
adhesion_drop_time = 0.02
adhesion_drop_wheel = "left"
grade = 0.001
step_size = 1.0e-4
output_step = 1.0e-3

[spraying]
start = 0.05
wet_length = 0.1
dry_length = 0.1
count = 1
condition = "wet"
wheel = "both"

[[steps]]
time = 0.03
wheel = "right"
mu_factor = 0.9

[[sections]]
start = 1.0
end = 2.0
wheel = "left"
condition = "dry"
mu_factor = 1.0
"""

CONDITION = """
description = "a user's condition"
mu0 = 0.30
k_a = 0.30
k_s = 0.10
polach_a = 0.40
polach_b = 0.20
"""

CAMPAIGN = """
name = "fuzz"
description = "fuzzed campaign"
scenario = "{scenario}"
vehicle = "br120"
metrics = ["summary", "events"]

[set]
"scenario.duration" = 0.05
"vehicle.train.mass" = 500.0e3

[grid]
"scenario.adhesion_drop" = [0.2, 0.4]
"""

# bad replacements by the kind of the value they replace (TOML literals)
BAD_NUMBERS = ["inf", "-inf", "nan", "1e300", "-1e300", '"text"', "true", "[1.0]", "{ x = 1 }"]
BAD_STRINGS = ["1", "1.5", "false", "[1]", "{ x = 1 }", "inf"]
BAD_BOOLS = ["1", "0", '"yes"', '"true"', "1.5", "[true]"]
BAD_LISTS = ["[inf]", "[true]", '["text"]', "[[1]]", "1", '"text"', "{ x = 1 }"]
# where inf (and a huge finite radius) is meaningful: a flat tread
MAY_BE_INFINITE = {"transverse_radius"}

BROKEN_LINES = ["= 1", "[unclosed", 'key = "open', "x = [1, 2", "a = 1 = 2", "[[", "k = 'a' 'b'"]
NOT_UTF8 = [b"\xff", b"\xfe", b"\x80", b"\xc3\x28"]

ASSIGNMENT = re.compile(
    r'^(?P<key>"[^"]+"|[A-Za-z_][A-Za-z0-9_]*)\s*=\s*(?P<value>[^#]+?)\s*(#.*)?$'
)


def leaves(text: str) -> list[tuple[int, str, object]]:
    """(line number, key, value) of every ``key = value`` line."""
    out = []
    for i, line in enumerate(text.splitlines()):
        m = ASSIGNMENT.match(line.strip())
        if m:
            value = tomllib.loads(f"v = {m['value']}")["v"]
            out.append((i, m["key"].strip('"'), value))
    return out


def bad_values_for(key: str, value: object) -> list[str]:
    if isinstance(value, bool):
        return BAD_BOOLS
    if isinstance(value, int | float):
        if key.rsplit(".", 1)[-1] in MAY_BE_INFINITE:
            return [v for v in BAD_NUMBERS if v not in ("inf", "1e300")]
        return BAD_NUMBERS
    if isinstance(value, str):
        return BAD_STRINGS
    return BAD_LISTS


@st.composite
def broken_file(draw, text: str):
    """(bytes of the broken file, a word the message must contain besides the file name)."""
    lines = text.splitlines()
    kind = draw(st.sampled_from(["value", "value", "value", "unknown key", "toml", "utf8", "nul"]))
    if kind == "value":
        i, key, value = draw(st.sampled_from(leaves(text)))
        bad = draw(st.sampled_from(bad_values_for(key, value)))
        indent = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
        raw_key = lines[i].strip().split("=", 1)[0].strip()
        lines[i] = f"{indent}{raw_key} = {bad}"
        return ("\n".join(lines) + "\n").encode(), key.rsplit(".", 1)[-1]
    if kind == "unknown key":
        tables = [0] + [i + 1 for i, ln in enumerate(lines) if ln.startswith("[")]
        at = draw(st.sampled_from(tables))
        lines.insert(at, "zz_unknown = 1")
        return ("\n".join(lines) + "\n").encode(), "zz_unknown"
    if kind == "toml":
        at = draw(st.integers(0, len(lines)))
        lines.insert(at, draw(st.sampled_from(BROKEN_LINES)))
        return ("\n".join(lines) + "\n").encode(), "not valid TOML"
    data = text.encode()
    at = draw(st.integers(0, len(data)))
    if kind == "utf8":
        return data[:at] + draw(st.sampled_from(NOT_UTF8)) + data[at:], "not UTF-8"
    return data[:at] + b"\x00" + data[at:], "not valid TOML"


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A folder with the fuzz scenario and a database that holds one stored campaign."""
    folder = tmp_path_factory.mktemp("fuzz")
    (folder / "scenario.toml").write_text(SCENARIO)
    good = folder / "good.toml"
    good.write_text(CAMPAIGN.format(scenario=folder / "scenario.toml").replace("0.2, 0.4", "0.5"))
    result = invoke("campaign", "run", good, "--db", folder / "t.db", "--workers", "1")
    assert result.exit_code == 0, result.stderr
    return folder


def test_fuzz_bases_are_valid(work):
    """The unbroken files run: so what the fuzzer breaks is what makes them fail."""
    (work / "condition.toml").write_text(CONDITION)
    assert invoke("modal", "--vehicle", DATA_DIR / "br120.toml", "--json").exit_code == 0
    assert invoke("simulate", work / "scenario.toml", "--json").exit_code == 0
    args = ["contact", "curves", "--condition", work / "condition.toml", "--speeds", "20"]
    assert invoke(*args, "--json").exit_code == 0


def check_file(work, kind: str, data: bytes, word: str) -> None:
    path = work / f"fuzzed_{kind}.toml"
    path.write_bytes(data)
    db = work / "t.db"
    before = db_digest(db)
    commands = {
        "vehicle": ["modal", "--vehicle", path],
        "scenario": ["simulate", path, "--json"],
        "condition": ["contact", "curves", "--condition", path, "--speeds", "20"],
        "campaign": ["campaign", "run", path, "--db", db, "--workers", "1"],
    }
    assert_clean_error(invoke(*commands[kind]), str(path), word)
    assert db_digest(db) == before


VEHICLE_TEXT = (DATA_DIR / "br120.toml").read_text()


@FUZZ
@given(broken=broken_file(VEHICLE_TEXT))
def test_fuzz_vehicle_file(work, broken):
    check_file(work, "vehicle", *broken)


@FUZZ
@given(broken=broken_file(SCENARIO))
def test_fuzz_scenario_file(work, broken):
    check_file(work, "scenario", *broken)


@FUZZ
@given(broken=broken_file(CONDITION))
def test_fuzz_condition_file(work, broken):
    check_file(work, "condition", *broken)


@FUZZ
@given(data=st.data())
def test_fuzz_campaign_file(work, data):
    text = CAMPAIGN.format(scenario=work / "scenario.toml")
    check_file(work, "campaign", *data.draw(broken_file(text)))


def flat(tree: dict, prefix: str = "") -> list[tuple[str, object]]:
    """(dotted key, value) of every leaf that has a value."""
    out = []
    for k, v in tree.items():
        if isinstance(v, dict) and v:
            out += flat(v, f"{prefix}{k}.")
        elif v is not None:
            out.append((f"{prefix}{k}", v))
    return out


def set_keys():
    from torsim.config.parameters import load_vehicle
    from torsim.config.scenario import Scenario

    vehicle = flat(load_vehicle("br120").model_dump(mode="python"))
    scenario = flat(Scenario.model_validate(tomllib.loads(SCENARIO)).model_dump(mode="python"))
    return vehicle + [
        (f"scenario.{k}", v) for k, v in scenario if not k.startswith(("steps", "sections"))
    ]


SET_KEYS = set_keys()


@FUZZ
@given(data=st.data())
def test_fuzz_set(work, data):
    if data.draw(st.booleans(), label="unknown key"):
        key, _ = data.draw(st.sampled_from(SET_KEYS))
        key = key.rsplit(".", 1)[0] + ".zz_unknown" if "." in key else "zz_unknown"
        bad = "1"
        word = "zz_unknown"
    else:
        key, value = data.draw(st.sampled_from(SET_KEYS))
        bad = data.draw(st.sampled_from(bad_values_for(key, value)))
        word = key.rsplit(".", 1)[-1]
    result = invoke("simulate", work / "scenario.toml", "--set", f"{key}={bad}", "--json")
    assert_clean_error(result, "--set", word)
