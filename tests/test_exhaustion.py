"""Resources that run out, made to on purpose: a full disk (a tmpfs of a few hundred KiB; root
only, else those tests skip — the fault injected at the write runs everywhere), workers that
die (SIGKILL, a segfault, a MemoryError under --worker-memory), and a check done before work.

Each asserts the one line, the exit code, what is stored (or written) and the resume."""

from __future__ import annotations

import errno
import re
import sqlite3
import sys
from pathlib import Path

import matplotlib.image
import pandas as pd
import pytest

from benchmarks.probes import NUMBERS
from benchmarks.probes import count_runs as pg_count
from benchmarks.probes import rows as pg_rows
from torsim.campaigns.runner import run_campaign
from torsim.campaigns.spec import expand_cases, load_campaign
from torsim.db.store import Store
from torsim.errors import ResourceExhausted
from torsim.files import DiskFull, atomic_path
from torsim.run.simulation import Simulation

from .conftest import run_cli
from .faults import FAULTY_CLI, OwnPostgres, dying_run, fill, tiny_filesystem, wait_for
from .inprocess import error_lines, invoke
from .test_campaigns import count_runs, small_campaign, stored_numbers

DROPS = "[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]"
linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux tmpfs, fork")


def one_error_line(stderr: str) -> str:
    """The single error line, no traceback; the other lines of stderr are the campaign's
    progress (cases already stored, cases that failed, the bar's last frame)."""
    assert "Traceback" not in stderr, stderr
    lines = error_lines(stderr)
    errors = [ln for ln in lines if ln.startswith("torsim: error: ")]
    assert len(errors) == 1, stderr
    progress = ("already stored: skipped", " failed: ")
    assert all(ln in errors or any(p in ln for p in progress) for ln in lines), stderr
    return errors[0]


def integrity(db) -> str:
    con = sqlite3.connect(db)
    try:
        return con.execute("pragma integrity_check").fetchone()[0]
    finally:
        con.close()


# ----------------------------------------------------------------------------- a full disk


def test_atomic_path_leaves_the_old_file_or_none_never_a_part(tmp_path):
    """The fault injected at the write (runs without root): ENOSPC half-way through."""
    target = tmp_path / "timeseries.parquet"
    target.write_bytes(b"complete old content")

    def write_half_then_fail(path):
        path.write_bytes(b"half")
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    with pytest.raises(DiskFull, match=r"cannot write .*timeseries.parquet: the disk is full"):
        with atomic_path(target) as tmp:
            write_half_then_fail(tmp)
    assert target.read_bytes() == b"complete old content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["timeseries.parquet"]
    with pytest.raises(PermissionError) as info:  # other errors name the file, not the temp
        with atomic_path(tmp_path / "new.png") as tmp:
            raise PermissionError(errno.EACCES, "Permission denied", str(tmp))
    assert info.value.filename == str(tmp_path / "new.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["timeseries.parquet"]


@linux
def test_campaign_on_a_full_disk_is_one_line_and_resumes(tmp_path):
    spec = small_campaign(tmp_path, "full", DROPS, duration=0.3)
    with tiny_filesystem(tmp_path / "fs") as fs:
        db = fs / "t.db"
        # two cases stored, then next to no room for the others
        cases = expand_cases(load_campaign(str(spec)))
        run_campaign(load_campaign(str(spec)), Store(str(db)), workers=1, cases=cases[:2])
        filler = fill(fs, 40)
        proc = run_cli("campaign", "run", str(spec), "--db", str(db), "--workers", "2")
        assert proc.returncode == 1, (proc.stdout, proc.stderr)
        line = one_error_line(proc.stderr)
        assert f"cannot write the database {db}: the disk is full" in line
        filler.unlink()  # space freed (reading a WAL database needs room for its -shm too)
        stored = count_runs(db)
        assert stored >= 2 and f"{stored} of 8 cases are stored" in line
        assert integrity(db) == "ok"
        # the run again completes what is missing
        again = run_cli("campaign", "run", str(spec), "--db", str(db), "--workers", "2")
        assert again.returncode == 0, again.stderr
        assert f"{stored} already stored, {8 - stored} done" in again.stdout
        assert integrity(db) == "ok"
        reference = tmp_path / "ref.db"
        run_campaign(load_campaign(str(spec)), Store(str(reference)), workers=2)
        assert stored_numbers(db) == stored_numbers(reference)


@linux
def test_new_database_on_a_full_disk_is_one_line(tmp_path):
    spec = small_campaign(tmp_path, "full", "[0.5]", duration=0.3)
    with tiny_filesystem(tmp_path / "fs") as fs:
        fill(fs, 8)
        proc = run_cli("campaign", "run", str(spec), "--db", str(fs / "t.db"))
        assert proc.returncode == 1, (proc.stdout, proc.stderr)
        line = one_error_line(proc.stderr)
        assert "the disk is full" in line and str(fs / "t.db") in line, line


@linux
def test_simulate_out_on_a_full_disk_leaves_only_complete_files(tmp_path):
    with tiny_filesystem(tmp_path / "fs", size_kib=850) as fs:
        out = fs / "run"
        proc = run_cli(
            "simulate", "adhesion_step", "--set", "scenario.duration=0.3", "--out", str(out)
        )
        assert proc.returncode == 1, (proc.stdout, proc.stderr)
        line = one_error_line(proc.stderr)
        assert f"cannot write {out}/" in line and "the disk is full" in line, line
        files = sorted(p.name for p in out.iterdir())
        assert not [f for f in files if f.startswith(".")], files  # no partial file left
        assert "timeseries.parquet" in files  # 650 KiB: fits, the figures then do not all
        assert len(pd.read_parquet(out / "timeseries.parquet")) > 100
        for name in files:
            if name.endswith(".png"):
                assert matplotlib.image.imread(out / name).size > 0  # a whole PNG
        assert f"written before it: {', '.join(f for f in _order(files))}" in line, line
        failed = line.split(f"cannot write {out}/")[1].split(":")[0]
        assert failed not in files


def _order(files: list[str]) -> list[str]:
    """The order write_outputs writes in."""
    order = ["timeseries.parquet", "fig10_speeds.png", "fig11_mu_over_slip.png"]
    order += ["fig12_forces.png", "fig13_adhesion_step.png"]
    return [f for f in order if f in files]


@linux
def test_campaign_plot_on_a_full_disk_is_one_line(tmp_path):
    spec = small_campaign(tmp_path, "figs", "[0.3, 0.6]", duration=0.3)
    db = tmp_path / "f.db"
    run_campaign(load_campaign(str(spec)), Store(str(db)), workers=1)
    with tiny_filesystem(tmp_path / "fs", size_kib=64) as fs:
        proc = run_cli("campaign", "plot", "figs", "--db", str(db), "--out", str(fs))
        assert proc.returncode == 1, (proc.stdout, proc.stderr)
        line = one_error_line(proc.stderr)
        assert "the disk is full" in line, line
        files = sorted(p.name for p in fs.iterdir())
        failed = line.split(f"cannot write {fs}/")[1].split(":")[0]
        assert failed.endswith(".png") and failed not in files
        assert f"written before it: {', '.join(files) or 'nothing'}" in line, line
        for name in files:  # the figures written before are whole; no partial file is left
            assert matplotlib.image.imread(fs / name).size > 0


# ----------------------------------------------------------------------------- dying workers


@linux
@pytest.mark.parametrize(
    ("fault", "reason"),
    [("sigkill", "killed by SIGKILL"), ("segv", "killed by SIGSEGV (a crash in native code)")],
)
def test_a_worker_that_dies_fails_its_case_and_the_campaign_goes_on(
    tmp_path, monkeypatch, fault, reason
):
    monkeypatch.setattr(Simulation, "run", dying_run(fault, (0.4,)))
    spec = load_campaign(str(small_campaign(tmp_path, "dies", DROPS, duration=0.3)))
    store = Store(str(tmp_path / "d.db"))
    report = run_campaign(spec, store, workers=2)
    assert (report.done, report.failed) == (7, 1)
    runs = store.runs("dies").set_index("adhesion_drop")
    assert runs.loc[0.4, "status"] == "failed"
    error = runs.loc[0.4, "error"]
    assert error.startswith(f"WorkerDied: its worker process was {reason}"), error
    assert error.endswith(
        "2 worker processes died running this case, the last one running it alone"
    )
    assert (runs.drop(index=0.4)["status"] == "done").all()
    # failed for an outside reason: run again by a plain rerun (and dies again), its row
    # replaced, once
    again = run_campaign(spec, store, workers=2)
    assert (again.skipped, again.done, again.failed) == (7, 0, 1)
    assert len(store.runs("dies")) == 8


@linux
def test_memory_error_under_worker_memory_fails_its_case(tmp_path, monkeypatch):
    """4 GiB in one case under a 1.5 GiB cap: a MemoryError in the worker, stored as failed;
    the other cases fit (a short case peaks near 0.9 GiB of address space)."""
    monkeypatch.setattr(Simulation, "run", dying_run("memory", (0.4,)))
    spec = small_campaign(tmp_path, "mem", "[0.2, 0.4, 0.6]", duration=0.3)
    db = tmp_path / "m.db"
    result = invoke(
        "campaign", "run", spec, "--db", db, "--workers", "2", "--worker-memory", "1.5GiB"
    )
    assert result.exit_code == 0, result.stderr
    runs = Store(str(db), readonly=True).runs("mem").set_index("adhesion_drop")
    assert runs.loc[0.4, "error"] == (
        "MemoryError: the case needs more memory than its worker may use (--worker-memory 1.5 GiB)"
    )
    assert runs["status"].tolist() == ["done", "failed", "done"]
    assert "case 1 failed: MemoryError" in result.stderr


def test_what_counts_as_out_of_memory():
    from torsim.campaigns.runner import _out_of_memory

    assert _out_of_memory(MemoryError())
    assert _out_of_memory(ImportError("x.so: failed to map segment from shared object"))
    assert _out_of_memory(OSError(errno.ENOMEM, "Cannot allocate memory"))
    assert not _out_of_memory(ImportError("No module named 'x'"))
    assert not _out_of_memory(OSError(errno.ENOENT, "No such file"))


@linux
def test_workers_that_keep_dying_stop_the_campaign_with_one_line(tmp_path, monkeypatch):
    monkeypatch.setattr(Simulation, "run", dying_run("sigkill", None))
    spec = small_campaign(tmp_path, "doomed", DROPS, duration=0.3)
    db = tmp_path / "x.db"
    result = invoke("campaign", "run", spec, "--db", db, "--workers", "2")
    assert result.exit_code == 1, result.stderr
    lines = [ln for ln in error_lines(result.stderr) if not ln.startswith("case ")]
    assert len(lines) == 1 and lines[0].startswith("torsim: error: worker processes keep dying")
    assert "3 of 8 cases are stored" in lines[0]
    runs = Store(str(db), readonly=True).runs("doomed")
    assert len(runs) == 3 and (runs["status"] == "failed").all()
    assert runs["error"].str.contains("killed by SIGKILL").all()


def test_every_case_accounted_for_when_the_store_fails(tmp_path, monkeypatch):
    """A store that cannot write mid-campaign: ResourceExhausted says how many are stored."""
    spec = load_campaign(str(small_campaign(tmp_path, "stop", "[0.2, 0.4, 0.6]", 0.3)))
    store = Store(str(tmp_path / "s.db"))
    real = Store.add_result
    calls = []

    def add_then_fail(self, campaign_id, result, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise DiskFull(tmp_path / "s.db", "the database")
        return real(self, campaign_id, result, **kwargs)

    monkeypatch.setattr(Store, "add_result", add_then_fail)
    with pytest.raises(ResourceExhausted, match=r"the disk is full .*; 1 of 3 cases are stored"):
        run_campaign(spec, store, workers=2)
    monkeypatch.setattr(Store, "add_result", real)
    assert count_runs(tmp_path / "s.db") == 1
    assert run_campaign(spec, store, workers=2).done == 2


# ----------------------------------------------------------------------------- checks first


def test_ride_example_checks_the_rate_before_simulating(tmp_path, monkeypatch):
    from torsim.config.scenario import load_scenario
    from torsim.rides.synthetic import output_rate_hz

    assert output_rate_hz(load_scenario("acceleration")) == 1000  # its output_step: 1 ms

    def never(self, *args, **kwargs):
        raise AssertionError("simulated before the options were checked")

    monkeypatch.setattr(Simulation, "run", never)
    result = invoke(
        "ride", "example", tmp_path / "r", "--scenario", "acceleration", "--rate-hz", "2000"
    )
    assert result.exit_code == 2, result.stderr
    assert "--rate-hz: must be a whole number of Hz up to the run's 1000 Hz, got 2000" in (
        result.stderr
    )
    assert not (tmp_path / "r").exists()


def test_ride_example_default_rate_fits_the_run(tmp_path, monkeypatch):
    """The default rate is 2000 Hz or the run's own if lower (acceleration: 1000 Hz)."""
    seen = {}
    import torsim.rides.synthetic as synthetic

    def capture(result, rate_hz, seed):
        seen["rate"] = rate_hz
        raise SystemExit(0)

    monkeypatch.setattr(synthetic, "synthetic_ride", capture)
    monkeypatch.setattr(Simulation, "run", lambda self, *a, **k: None)
    invoke("ride", "example", tmp_path / "r", "--scenario", "acceleration")
    assert seen == {"rate": 1000}
    invoke("ride", "example", tmp_path / "r")  # wet_ride samples at 5000 Hz
    assert seen == {"rate": 2000}


def test_worker_memory_option_is_checked(tmp_path):
    spec = small_campaign(tmp_path, "opt", "[0.5]", 0.3)
    for bad, needle, extra in (
        ("lots", "expected a size", []),
        ("1MiB", "must be at least 256 MiB", []),
        ("1GiB", "caps local worker processes", ["--scheduler", "tcp://127.0.0.1:1"]),
    ):
        result = invoke(
            "campaign", "run", spec, "--db", tmp_path / "o.db", "--worker-memory", bad, *extra
        )
        assert result.exit_code == 2, result.stderr
        assert f"--worker-memory: {needle}" in result.stderr
    assert not (tmp_path / "o.db").exists()
    assert len(expand_cases(load_campaign(str(spec)))) == 1


# ----------------------------------------------------------------------------- a lost server


@pytest.fixture(scope="module")
def own_postgres(tmp_path_factory):
    """A PostgreSQL server of this module's own, which its tests stop and start."""
    pytest.importorskip("psycopg", reason="psycopg not installed: pip install torsim[postgres]")
    import shutil
    import tempfile

    # not under pytest's tmp_path: its folders are private to root, and the server runs as
    # the user 'postgres' when the tests run as root
    folder = Path(tempfile.mkdtemp(prefix="torsim-test-pg-"))
    try:
        server = OwnPostgres(folder)
        yield server
        server.close()
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@linux
def test_postgres_server_stopped_mid_campaign_is_one_line_and_resumes(own_postgres, tmp_path):
    """The server is stopped (an administrator's fast shutdown) once a case is stored, while
    the case of drop 0.4 waits at a gate the test opens once the server is down (so that a
    commit falls into the outage, however fast the machine); the server is started again
    after the campaign has ended: one line naming the lost server and the cases stored, exit
    1; run again, every case once, the numbers of an uninterrupted run."""
    import os
    import subprocess

    url = own_postgres.url
    spec = small_campaign(tmp_path, "lost", "[0.2, 0.4, 0.6, 0.8]", duration=0.3)
    gate = tmp_path / "gate"
    proc = subprocess.Popen(
        [sys.executable, "-c", FAULTY_CLI, "gate", "campaign", "run", str(spec), "--db", url,
         "--workers", "2", "--retry-for", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "TORSIM_TEST_GATE": str(gate)},
    )  # fmt: skip
    try:
        wait_for(lambda: pg_count(url) >= 1 or proc.poll() is not None, what="a stored case")
        assert proc.poll() is None, proc.communicate()
        own_postgres.stop()
        gate.touch()  # the waiting case finishes while the server is down
        _, err = proc.communicate(timeout=300)
    finally:
        gate.touch()
        if proc.poll() is None:
            proc.kill()
    own_postgres.start()
    assert proc.returncode == 1, err
    line = one_error_line(err)
    stored = pg_count(url)
    assert f"lost the database server 127.0.0.1:{own_postgres.port}/torsim" in line, line
    assert re.search(r"after \d+ attempts over [0-9.]+ s", line), line
    assert 1 <= stored < 4 and f"{stored} of 4 cases are stored" in line, line
    assert pg_rows(url, "select count(*) from runs where status <> 'done'") == [(0,)]
    again = run_cli("campaign", "run", str(spec), "--db", url, "--workers", "2")
    assert again.returncode == 0, again.stderr
    assert f"{stored} already stored, {4 - stored} done" in again.stdout
    hashes = sorted(h for (h,) in pg_rows(url, "select param_hash from runs"))
    assert hashes == sorted(c.param_hash for c in expand_cases(load_campaign(str(spec))))
    reference = tmp_path / "ref.db"
    run_campaign(load_campaign(str(spec)), Store(str(reference)), workers=2)
    assert pg_rows(url, NUMBERS) == stored_numbers(reference)


def test_a_retried_commit_that_had_reached_the_server_stores_the_case_once(
    own_postgres, tmp_path, monkeypatch
):
    """The connection is lost right after a case's commit reached the server (the answer
    never came): the retry finds the row it stored itself, reports it stored, and the case
    is there once."""
    import psycopg
    from sqlalchemy.exc import OperationalError

    import torsim.db.store as store_module

    url = own_postgres.url
    spec = load_campaign(str(small_campaign(tmp_path, "retry", "[0.3, 0.6]", 0.3)))
    store = Store(url)
    real = Store._add_result
    lost = []

    def commit_then_lose_connection(self, campaign_id, result, retry, replace):
        stored = real(self, campaign_id, result, retry, replace)
        if not lost:
            lost.append(result["case_index"])
            raise OperationalError(
                "COMMIT", {}, psycopg.OperationalError("server closed the connection"), True
            )
        return stored

    monkeypatch.setattr(Store, "_add_result", commit_then_lose_connection)
    monkeypatch.setattr(store_module, "RETRY_FIRST_WAIT_S", 0.0)
    report = run_campaign(spec, store, workers=1)
    assert (report.done, report.stored_elsewhere) == (2, 0)
    rows = pg_rows(url, "select c.name, count(*) from runs r join campaigns c on c.id = "
                   "r.campaign_id where c.name = 'retry' group by c.name")  # fmt: skip
    assert rows == [("retry", 2)] and lost == [0]
