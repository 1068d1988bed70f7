"""Campaigns and their database: specs, resume, kill-safety, concurrent writers, Dask, SQL."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest
from pydantic import ValidationError

from torsim.campaigns.runner import run_campaign
from torsim.campaigns.spec import CampaignSpec, expand_cases, load_campaign
from torsim.db.store import Store
from torsim.errors import TorsimInputError

from .conftest import assert_clean_error, run_cli

SMALL = """
name = "{name}"
description = "short adhesion steps for tests"
scenario = "adhesion_step"
[set]
"scenario.duration" = {duration}
"scenario.output_step" = 2.0e-4
[grid]
"scenario.adhesion_drop" = {drops}
"""


def small_campaign(tmp_path, name="small", drops="[0.2, 0.5, 0.8]", duration=0.4):
    path = tmp_path / f"{name}.toml"
    path.write_text(SMALL.format(name=name, drops=drops, duration=duration))
    return path


def db_digest(path) -> str:
    """Content of the tables (not the file bytes: WAL checkpoints may rewrite pages)."""
    con = sqlite3.connect(path)
    rows = [
        con.execute(f"select * from {t} order by 1").fetchall()
        for t in ("campaigns", "runs", "events", "run_parameters")
    ]
    con.close()
    return hashlib.sha256(repr(rows).encode()).hexdigest()


def test_spec_grid_ranges_and_cases():
    spec = load_campaign("adhesion_drop")
    cases = expand_cases(spec)
    assert len(cases) == 20
    assert cases[0].params == {"scenario.adhesion_drop": 0.05}
    assert cases[-1].params == {"scenario.adhesion_drop": 1.0}
    assert len({c.param_hash for c in cases}) == 20
    grid = CampaignSpec.model_validate(
        {
            "name": "g",
            "scenario": "wet_ride",
            "grid": {"scenario.initial_speed_kmh": [10, 20], "vehicle.train.mass": [4e5, 5e5, 6e5]},
        }
    )
    assert len(expand_cases(grid)) == 6
    listed = CampaignSpec.model_validate(
        {
            "name": "l",
            "scenario": "wet_ride",
            "cases": [{"scenario.initial_speed_kmh": 10}, {"scenario.initial_speed_kmh": 30}],
        }
    )
    assert [c.params for c in expand_cases(listed)] == listed.cases
    assert len(expand_cases(load_campaign("wet_intervals"))) == 32


def test_spec_errors(tmp_path):
    with pytest.raises(ValidationError, match="varies nothing"):
        CampaignSpec.model_validate({"name": "e", "scenario": "wet_ride"})
    bad = CampaignSpec.model_validate(
        {"name": "b", "scenario": "wet_ride", "grid": {"scenario.speed": [1, 2]}}
    )
    with pytest.raises(TorsimInputError, match="no key 'speed'"):
        expand_cases(bad)


def test_adhesion_drop_campaign_cli(tmp_path):
    db = tmp_path / "t.db"
    proc = run_cli("campaign", "run", "adhesion_drop", "--db", str(db), "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli(
        "db",
        "query",
        "select count(*) as n from runs where status='done'",
        "--db",
        str(db),
        "--format",
        "json",
    )
    assert json.loads(proc.stdout) == [{"n": 20}]
    proc = run_cli("campaign", "report", "adhesion_drop", "--db", str(db), "--json")
    report = json.loads(proc.stdout)
    assert report["d_mu_over_d_vs"]["r2"] >= 0.95 and report["d_mu_over_d_vs"]["n"] == 20
    # resume: nothing is run twice
    before = db_digest(db)
    proc = run_cli("campaign", "run", "adhesion_drop", "--db", str(db), "--workers", "2")
    assert proc.returncode == 0 and "20 already stored" in proc.stdout
    assert db_digest(db) == before
    out = tmp_path / "figs"
    proc = run_cli("campaign", "plot", "adhesion_drop", "--db", str(db), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for name in ("adhesion_drop_fig14_dmu_over_dvs.png", "adhesion_drop_fig15_mt_over_dtmax.png"):
        assert (out / name).stat().st_size > 10_000
    status = json.loads(
        run_cli("campaign", "status", "adhesion_drop", "--db", str(db), "--json").stdout
    )
    assert status == {"campaign": "adhesion_drop", "cases": 20, "done": 20, "missing": 0}


def test_kill_and_resume(tmp_path):
    drops = "[" + ", ".join(f"{0.05 * k:.2f}" for k in range(1, 13)) + "]"
    spec = small_campaign(tmp_path, "killme", drops, duration=1.5)  # ~0.4 s per case
    db = tmp_path / "k.db"
    cmd = [
        sys.executable,
        "-m",
        "torsim.cli.main",
        "campaign",
        "run",
        str(spec),
        "--db",
        str(db),
        "--workers",
        "1",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.time() + 120
    done = 0
    while time.time() < deadline and done < 3:
        time.sleep(0.05)
        if db.exists():
            try:
                con = sqlite3.connect(db)
                done = con.execute("select count(*) from runs").fetchone()[0]
                con.close()
            except sqlite3.OperationalError:
                pass
    assert done >= 3 and proc.poll() is None, "runner finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    con = sqlite3.connect(db)
    stored_after_kill = con.execute("select count(*) from runs").fetchone()[0]
    con.close()
    assert 3 <= stored_after_kill < 12
    again = run_cli("campaign", "run", str(spec), "--db", str(db), "--workers", "2")
    assert again.returncode == 0, again.stderr
    con = sqlite3.connect(db)
    rows = con.execute("select param_hash, status from runs").fetchall()
    con.close()
    assert len(rows) == 12 and len({h for h, _ in rows}) == 12
    assert all(s == "done" for _, s in rows)
    expected = {c.param_hash for c in expand_cases(load_campaign(str(spec)))}
    assert {h for h, _ in rows} == expected


def test_two_campaigns_share_one_sqlite_file(tmp_path):
    db = tmp_path / "shared.db"
    specs = [small_campaign(tmp_path, f"c{k}", "[0.1, 0.3, 0.6, 0.9]") for k in (1, 2)]
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "torsim.cli.main",
                "campaign",
                "run",
                str(s),
                "--db",
                str(db),
                "--workers",
                "1",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for s in specs
    ]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    con = sqlite3.connect(db)
    counts = dict(
        con.execute(
            "select c.name, count(*) from runs r join campaigns c "
            "on c.id = r.campaign_id where r.status = 'done' group by c.name"
        )
    )
    assert counts == {"c1": 4, "c2": 4}
    assert con.execute("pragma integrity_check").fetchone()[0] == "ok"
    con.close()


def test_dask_path_matches_local(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    spec = load_campaign(str(small_campaign(tmp_path, "dask", "[0.25, 0.75]")))
    local = Store(str(tmp_path / "local.db"))
    run_campaign(spec, local, workers=1)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address=None, processes=True
    ) as cluster:
        remote = Store(str(tmp_path / "dask.db"))
        report = run_campaign(spec, remote, scheduler=cluster.scheduler_address)
    assert report.done == 2
    cols = (
        "r.param_hash, e.wheel, e.time_s, e.d_mu, e.d_vs, e.dt_max, e.mt_first_max, "
        "e.mt_abs_max, e.frequency_hz, e.vogel_mt, e.stress_mpa"
    )
    sql = f"select {cols} from events e join runs r on r.id = e.run_id order by r.param_hash"
    a, b = local.query(sql), remote.query(sql)
    assert len(a) == 2
    assert a.equals(b)


def test_failed_case_is_stored_and_campaign_goes_on(tmp_path):
    spec = CampaignSpec.model_validate(
        {
            "name": "fails",
            "scenario": "adhesion_step",
            "set": {"scenario.duration": 0.3},
            # the second case cannot run (a sample time that is no multiple of the step):
            "cases": [
                {"scenario.adhesion_drop": 0.3},
                {"scenario.adhesion_drop": 0.3, "vehicle.control.sample_time": 3.3e-4},
            ],
        }
    )
    store = Store(str(tmp_path / "f.db"))
    report = run_campaign(spec, store, workers=1)
    assert (report.done, report.failed) == (1, 1)
    runs = store.runs("fails")
    failed = runs[runs["status"] == "failed"]
    assert "whole multiple" in failed["error"].iloc[0]


@pytest.mark.parametrize(
    "case", ["unknown", "toml_key", "empty_grid", "workers", "db_url", "sql", "write_sql", "no_db"]
)
def test_campaign_bad_input(tmp_path, case):
    db = tmp_path / "bad.db"
    ok = run_cli("campaign", "run", str(small_campaign(tmp_path, "ok", "[0.5]")), "--db", str(db))
    assert ok.returncode == 0, ok.stderr
    before = db_digest(db)
    bad_toml = tmp_path / "bad.toml"
    if case == "unknown":
        proc, needles = run_cli("campaign", "run", "no_such", "--db", str(db)), ["no_such"]
    elif case == "toml_key":
        bad_toml.write_text("speeed = 3\n" + SMALL.format(name="b", drops="[0.5]", duration=0.4))
        proc = run_cli("campaign", "run", str(bad_toml), "--db", str(db))
        needles = [str(bad_toml), "speeed", "unknown key"]
    elif case == "empty_grid":
        bad_toml.write_text(SMALL.format(name="b", drops="[]", duration=0.4))
        proc = run_cli("campaign", "run", str(bad_toml), "--db", str(db))
        needles = [str(bad_toml), "empty"]
    elif case == "workers":
        proc = run_cli("campaign", "run", "adhesion_drop", "--db", str(db), "--workers", "0")
        needles = ["--workers", "at least 1"]
    elif case == "db_url":
        proc = run_cli("campaign", "run", "adhesion_drop", "--db", "nosuchdb://x/y")
        needles = ["--db", "nosuchdb"]
    elif case == "sql":
        proc = run_cli("db", "query", "select nope from runs", "--db", str(db))
        needles = ["SQL failed", "nope"]
    elif case == "write_sql":
        proc = run_cli("db", "query", "delete from runs", "--db", str(db))
        needles = ["SQL failed", "readonly"]
    else:
        proc = run_cli("db", "query", "select 1", "--db", str(tmp_path / "none.db"))
        needles = ["no database"]
    assert_clean_error(proc, *needles)
    assert db_digest(db) == before
