"""Campaigns and their database: specs, resume, kill-safety, concurrent writers, Dask, SQL."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pydantic import ValidationError

from torsim.campaigns.runner import run_campaign
from torsim.campaigns.spec import CampaignSpec, expand_cases, load_campaign
from torsim.db.store import Store
from torsim.errors import TorsimInputError

from .conftest import run_cli
from .inprocess import assert_clean_error, invoke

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


def campaign_cmd(spec, db, workers=2, *extra) -> list[str]:
    return [
        sys.executable,
        "-m",
        "torsim.cli.main",
        "campaign",
        "run",
        str(spec),
        "--db",
        str(db),
        "--workers",
        str(workers),
        *extra,
    ]


def count_runs(db) -> int:
    """Stored runs, 0 while the file or its schema does not exist yet."""
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(db, timeout=5)
        try:
            return con.execute("select count(*) from runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:
        return 0


def children_of(pid: int) -> set[int]:
    """Processes whose parent is ``pid`` (Linux /proc)."""
    kids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.add(int(stat.parent.name))
    return kids


def alive(pids: set[int]) -> set[int]:
    """Those of ``pids`` still running (zombies count as gone)."""
    out = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.add(p)
    return out


EVENT_COLUMNS = (
    "r.param_hash, r.status, r.axle_torque_peak_nm, e.wheel, e.time_s, e.d_mu, e.d_vs, "
    "e.dt_max, e.mt_first_max, e.mt_abs_max, e.frequency_hz, e.vogel_mt, e.stress_mpa"
)


def stored_numbers(db) -> list[tuple]:
    con = sqlite3.connect(db)
    rows = con.execute(
        f"select {EVENT_COLUMNS} from runs r left join events e on e.run_id = r.id "
        "order by r.param_hash, e.wheel, e.time_s"
    ).fetchall()
    con.close()
    return rows


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux /proc and prctl")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_kill_and_resume(tmp_path, sig):
    """Kill only the campaign process, mid-run: its workers die with it, and running the
    campaign again stores every case once, with the numbers of an uninterrupted run."""
    drops = "[" + ", ".join(f"{0.1 * k:.1f}" for k in range(1, 7)) + "]"
    spec = small_campaign(tmp_path, "killme", drops, duration=1.0)  # ~0.3 s per case
    db = tmp_path / "k.db"
    proc = subprocess.Popen(
        campaign_cmd(spec, db), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and count_runs(db) < 2 and proc.poll() is None:
        time.sleep(0.02)
    workers = children_of(proc.pid)
    assert proc.poll() is None and len(workers) == 2, "runner finished before it could be killed"
    os.kill(proc.pid, sig)
    _, err = proc.communicate()
    if sig == signal.SIGTERM:  # one line saying what is stored, exit 128 + 15
        assert proc.returncode == 143 and "Traceback" not in err, err
        assert "terminated (SIGTERM): " in err and " of 6 cases are stored" in err, err
    # the kernel ends the workers as their parent dies (PR_SET_PDEATHSIG); wait for it, with
    # a generous bound that only a broken implementation reaches
    deadline = time.monotonic() + 30
    while alive(workers) and time.monotonic() < deadline:
        time.sleep(0.02)
    orphans = alive(workers)
    for pid in orphans:  # a failing run leaves no orphans behind
        os.kill(pid, signal.SIGKILL)
    assert not orphans, "workers outlived their campaign process"
    assert 2 <= count_runs(db) < 6
    if sig != signal.SIGKILL:
        return  # the resume below is the same after either signal: checked once
    again = run_cli("campaign", "run", str(spec), "--db", str(db), "--workers", "2")
    assert again.returncode == 0, again.stderr
    expected = {c.param_hash for c in expand_cases(load_campaign(str(spec)))}
    con = sqlite3.connect(db)
    hashes = [h for (h,) in con.execute("select param_hash from runs where status = 'done'")]
    assert con.execute("pragma integrity_check").fetchone()[0] == "ok"
    con.close()
    assert sorted(hashes) == sorted(expected)  # every case, once
    reference = tmp_path / "ref.db"
    run_campaign(load_campaign(str(spec)), Store(str(reference)), workers=1)
    assert stored_numbers(db) == stored_numbers(reference)


def test_same_campaign_twice_at_once(tmp_path):
    """Two processes run the same campaign on one new file at the same moment: both end
    cleanly and every case is stored once."""
    spec = small_campaign(tmp_path, "twice", "[0.1, 0.3, 0.6, 0.9]")
    db = tmp_path / "twice.db"
    procs = [
        subprocess.Popen(
            campaign_cmd(spec, db, 1), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for _ in range(2)
    ]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        assert "Traceback" not in err
    con = sqlite3.connect(db)
    rows = con.execute(
        "select c.name, r.param_hash from runs r join campaigns c on c.id = r.campaign_id"
    ).fetchall()
    assert con.execute("select count(*) from campaigns").fetchone()[0] == 1
    con.close()
    expected = {c.param_hash for c in expand_cases(load_campaign(str(spec)))}
    assert sorted(h for _, h in rows) == sorted(expected)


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
            # the second case diverges: 1 MNm on the rotor, 40 times what the rail can take
            "cases": [
                {"scenario.adhesion_drop": 0.3},
                {"vehicle.control.kind": "constant_torque", "vehicle.control.torque": 1e6},
            ],
        }
    )
    store = Store(str(tmp_path / "f.db"))
    report = run_campaign(spec, store, workers=1)
    assert (report.done, report.failed) == (1, 1)
    runs = store.runs("fails")
    failed = runs[runs["status"] == "failed"]
    assert "ran away" in failed["error"].iloc[0]


@pytest.fixture(scope="module")
def one_case_db(tmp_path_factory):
    """A database holding campaign 'ok' (one case), made once for the bad-input cases."""
    folder = tmp_path_factory.mktemp("ok")
    db = folder / "ok.db"
    ok = run_cli("campaign", "run", str(small_campaign(folder, "ok", "[0.5]")), "--db", str(db))
    assert ok.returncode == 0, ok.stderr
    return db


@pytest.mark.parametrize(
    "case",
    [
        "unknown",
        "toml_key",
        "empty_grid",
        "workers",
        "db_url",
        "sql",
        "write_sql",
        "no_db",
        "definition",
        "scheduler",
    ],
)
def test_campaign_bad_input(tmp_path, case, one_case_db):
    db = tmp_path / "bad.db"
    src, dst = sqlite3.connect(one_case_db), sqlite3.connect(db)
    src.backup(dst)  # a copy of the stored campaign, WAL content included
    src.close()
    dst.close()
    before = db_digest(db)
    bad_toml = tmp_path / "bad.toml"
    if case == "unknown":
        result, needles = invoke("campaign", "run", "no_such", "--db", str(db)), ["no_such"]
    elif case == "toml_key":
        bad_toml.write_text("speeed = 3\n" + SMALL.format(name="b", drops="[0.5]", duration=0.4))
        result = invoke("campaign", "run", str(bad_toml), "--db", str(db))
        needles = [str(bad_toml), "speeed", "unknown key"]
    elif case == "empty_grid":
        bad_toml.write_text(SMALL.format(name="b", drops="[]", duration=0.4))
        result = invoke("campaign", "run", str(bad_toml), "--db", str(db))
        needles = [str(bad_toml), "empty"]
    elif case == "workers":
        result = invoke("campaign", "run", "adhesion_drop", "--db", str(db), "--workers", "0")
        needles = ["--workers", "at least 1"]
    elif case == "db_url":
        result = invoke("campaign", "run", "adhesion_drop", "--db", "nosuchdb://x/y")
        needles = ["--db", "nosuchdb"]
    elif case == "sql":
        result = invoke("db", "query", "select nope from runs", "--db", str(db))
        needles = ["SQL failed", "nope"]
    elif case == "write_sql":
        result = invoke("db", "query", "delete from runs", "--db", str(db))
        needles = ["db query", "read-only", "DELETE"]
    elif case == "definition":  # same name, other grid: refused without --fresh
        spec = small_campaign(tmp_path, "ok", "[0.5, 0.7]")
        result = invoke("campaign", "run", str(spec), "--db", str(db))
        needles = ["campaign 'ok'", "another definition", "grid", "--fresh"]
    elif case == "scheduler":
        spec = small_campaign(tmp_path, "ok", "[0.5]")
        result = invoke("campaign", "run", str(spec), "--db", str(db), "--scheduler", "garbage")
        needles = ["--scheduler", "garbage"]
    else:
        result = invoke("db", "query", "select 1", "--db", str(tmp_path / "none.db"))
        needles = ["no database"]
    assert_clean_error(result, *needles)
    assert db_digest(db) == before


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_killed_dask_scheduler_is_one_clean_line_and_resumes(tmp_path):
    """A real scheduler and worker (``dask scheduler``, ``dask worker``); the scheduler is
    killed mid-run: the command ends with one error line saying how many cases are stored, exit
    1 (a lost resource), and the next run stores the rest."""
    pytest.importorskip("dask.distributed")
    dask_cli = Path(sys.executable).parent / "dask"
    if not dask_cli.exists():
        pytest.skip(f"no dask command next to {sys.executable}")
    address = f"tcp://127.0.0.1:{free_port()}"
    drops = "[" + ", ".join(f"{0.1 * k:.1f}" for k in range(1, 9)) + "]"
    spec = small_campaign(tmp_path, "dasked", drops, duration=1.0)
    db = tmp_path / "dask.db"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
    port = address.rsplit(":", 1)[1]
    scheduler = subprocess.Popen(
        [dask_cli, "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"], **quiet
    )
    worker = subprocess.Popen(
        [dask_cli, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
        **quiet,
    )
    try:
        run = subprocess.Popen(
            campaign_cmd(spec, db, 1, "--scheduler", address),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and count_runs(db) < 1 and run.poll() is None:
            time.sleep(0.02)
        os.killpg(scheduler.pid, signal.SIGKILL)
        _, err = run.communicate(timeout=120)
    finally:
        for proc in (scheduler, worker):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    stored = count_runs(db)
    assert 1 <= stored < 8, "the campaign finished before the scheduler was killed"
    assert run.returncode == 1, err  # a resource that went away, as a lost database server
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and "lost the Dask cluster" in errors[0], errors
    assert f"{stored} of 8 cases are stored — run the campaign again" in errors[0], errors
    again = run_cli("campaign", "run", str(spec), "--db", str(db), "--workers", "2")
    assert again.returncode == 0, again.stderr
    assert f"{stored} already stored" in again.stdout
    con = sqlite3.connect(db)
    hashes = [h for (h,) in con.execute("select param_hash from runs where status = 'done'")]
    con.close()
    assert sorted(hashes) == sorted(c.param_hash for c in expand_cases(load_campaign(str(spec))))


def test_bad_grid_creates_no_database_and_says_one_line(tmp_path):
    """Every case is checked before the database is opened: a bad grid value on a new --db
    path leaves no file behind, and the message is the only line on stderr."""
    spec = tmp_path / "laws.toml"
    spec.write_text(
        SMALL.format(name="laws", drops="[0.5]", duration=0.4)
        + '"vehicle.contact.law" = ["polach", "foo"]\n'
    )
    db = tmp_path / "new.db"
    result = invoke("campaign", "run", str(spec), "--db", str(db))
    assert_clean_error(result, str(spec), "contact.law", "foo")
    assert not db.exists()
