"""The command line as people use it (issue 33): ``campaign run --set`` (an override of every
case, its own resumable set of cases beside the others, told apart by ``campaign report``),
and the plain progress lines when stderr is not a terminal."""

from __future__ import annotations

import json
import re

from torsim.cli.progress import LINE_EVERY_S, Progress, clock_text

from .inprocess import assert_clean_error, invoke
from .test_campaigns import small_campaign

TRANSIENT = "vehicle.contact.transient=true"


def _runs(db) -> list[dict]:
    sql = "select params, param_hash from runs"
    out = invoke("db", "query", sql, "--db", db, "--format", "json")
    assert out.exit_code == 0, out.stderr
    return [{**r, "params": json.loads(r["params"])} for r in json.loads(out.stdout)]


def test_campaign_run_set_is_a_set_of_cases_of_its_own(tmp_path):
    camp, db = small_campaign(tmp_path, drops="[0.3, 0.6]", duration=0.35), str(tmp_path / "t.db")
    steady = invoke("campaign", "run", camp, "--db", db, "--workers", "1")
    assert steady.exit_code == 0, steady.stderr
    transient = invoke("campaign", "run", camp, "--db", db, "--workers", "1", "--set", TRANSIENT)
    assert transient.exit_code == 0, transient.stderr
    assert "2 cases, 0 already stored, 2 done" in transient.stdout  # beside, not instead
    runs = _runs(db)
    assert len(runs) == 4 and len({r["param_hash"] for r in runs}) == 4
    carried = [r["params"].get("vehicle.contact.transient") for r in runs]
    assert sorted(map(str, carried)) == ["None", "None", "True", "True"]
    # resumable: the same overrides again run nothing; the bare key (as simulate --set takes
    # it) is the same override
    again = invoke("campaign", "run", camp, "--db", db, "--set", "contact.transient=true")
    assert again.exit_code == 0 and "2 already stored, 0 done" in again.stdout
    report = invoke("campaign", "report", "small", "--db", db, "--json")
    groups = json.loads(report.stdout)["groups"]
    assert sorted(g["overrides"] for g in groups) == ["", TRANSIENT]
    assert all(g["n_events"] == 2 for g in groups)  # each set's own events, not mixed
    table = invoke("campaign", "report", "small", "--db", db).stdout
    rows = [ln for ln in table.splitlines() if "dry->wet" in ln]
    assert len(rows) == 2 and any(TRANSIENT in r for r in rows)
    assert "--set: the overrides" in table
    status = invoke("campaign", "status", "small", "--db", db, "--set", TRANSIENT, "--json")
    assert json.loads(status.stdout) == {
        "campaign": "small",
        "cases": 2,
        "done": 2,
        "missing": 0,
        "set": TRANSIENT,
        "other_overrides": {"none": 2},
    }


def test_campaign_run_set_is_checked_like_simulate_set(tmp_path):
    camp, db = small_campaign(tmp_path), tmp_path / "t.db"
    assert_clean_error(invoke("campaign", "run", camp, "--db", db, "--set", "contact.nope=1"),
                       "--set", "nope")  # fmt: skip
    bad = invoke("campaign", "run", camp, "--db", db, "--set", "contact.transient=maybe")
    assert_clean_error(bad, "--set", "contact.transient")
    varied = invoke("campaign", "run", camp, "--db", db, "--set", "scenario.adhesion_drop=0.1")
    assert_clean_error(varied, "--set", "scenario.adhesion_drop")
    assert not db.exists()  # refused before the database is created


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_plain_progress_lines_every_5_percent_or_interval():
    clock, lines = _Clock(), []
    with Progress("camp", plain=True, clock=clock, write=lines.append) as p:
        p.start(100, skipped=3)
        assert lines[0] == "camp: 3 cases already stored: skipped"
        first = "camp: 0/100 cases, failed: 0, elapsed 0:00, left: estimated after the first"
        assert lines[1] == first
        for k in range(1, 11):  # 10 cases in 10 s: a line at the 5th and the 10th (5 % each)
            clock.now = float(k)
            p.advance(failed=k == 7)
        assert [ln.split(",")[0] for ln in lines[2:]] == ["camp: 5/100 cases", "camp: 10/100 cases"]
        assert lines[-1] == "camp: 10/100 cases, failed: 1, elapsed 0:10, left about 1:30"
        clock.now = 10.0 + LINE_EVERY_S + 1
        p.advance()  # one case after a long wait: the interval has passed
        assert lines[-1].startswith("camp: 11/100 cases, failed: 1, elapsed 0:19")
    assert len(lines) == 5  # nothing new since the last line: no line at the end


def test_progress_says_whole_lines_between_its_own():
    lines = []
    with Progress("camp", plain=True, write=lines.append) as p:
        p.start(2)
        p.case_finished({"case_index": 4, "status": "failed", "error": "Boom: why\nmore"})
        p.case_finished({"case_index": 5, "status": "done"})
    assert "case 4 failed: Boom: why" in lines
    assert lines[-1].startswith("camp: 2/2 cases, failed: 1,") and lines[-1].endswith("finished")


def test_clock_text():
    assert [clock_text(s) for s in (0.4, 75, 3725)] == ["0:00", "1:15", "1:02:05"]


def test_result_lines_are_not_wrapped_when_piped(tmp_path):
    """Piped output (CliRunner's is no terminal) is not broken at 80 columns."""
    camp = small_campaign(tmp_path, name="a_campaign_with_a_rather_long_name_for_the_line")
    db = tmp_path / ("a_folder_name_long_enough_to_pass_eighty_columns" * 2) / "t.db"
    db.parent.mkdir()
    out = invoke("campaign", "run", camp, "--db", db, "--workers", "1")
    assert out.exit_code == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    assert len(last) > 80 and re.search(r"failed in [\d.]+ s -> sqlite:///.*t\.db$", last)
    progress = [ln for ln in out.stderr.splitlines() if "/3 cases" in ln]
    assert progress and progress[-1].endswith("finished")
