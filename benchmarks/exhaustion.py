"""Reliability probes R3–R6: resources that run out (run by ``python -m benchmarks.reliability``).

R3  a full disk, ``--repeat`` trials cycling through three writers on a 300 KiB tmpfs (root
    only): ``campaign run`` with two cases stored and 0–60 KiB left (random), ``simulate
    --out`` on an 850 KiB tmpfs, ``campaign plot --out`` on a 64 KiB one. Each: exit 1 and one
    error line saying the disk is full (or exit 0 if it fitted), no file under its final name
    that is not complete; the campaign after freeing space: every case once, ``pragma
    integrity_check`` ok.
R4  a PostgreSQL server of the probe's own, stopped (fast shutdown) once a case of a campaign
    is stored, started again 10 s later: exit 1 with one line saying the server was lost and
    how many cases are stored (exit 0 if no commit fell into the outage); run again, every
    case once, the numbers of an uninterrupted run.
R5  a worker process SIGKILLed from outside at a random moment (as the out-of-memory killer
    does): the campaign goes on (exit 0), every case done, the numbers of an uninterrupted
    run; and a case that kills its worker every time (a test hook): stored failed with
    SIGKILL, the others done.
R6  a case that allocates 4 GiB under ``--worker-memory 1.5GiB``: stored failed with the
    MemoryError, the others done, exit 0.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.probes import (
    NUMBERS,
    count_runs,
    live_processes,
    new_server_database,
    rows,
    write_campaign,
)

NOTE: list[str] = []  # what the last trial saw (printed with its outcome)


def _cli(*args: str, hook: str | None = None) -> list[str]:
    if hook is None:
        return [sys.executable, "-m", "torsim.cli.main", *args]
    from tests.faults import FAULTY_CLI  # a fault in the cases of drop 0.4

    return [sys.executable, "-c", FAULTY_CLI, hook, *args]


def _error_lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith("torsim: error: ")]


def _one_line(proc, *needles: str) -> str | None:
    """None if stderr holds exactly one error line naming ``needles`` and no traceback."""
    if "Traceback" in proc.stderr:
        return "a traceback"
    lines = _error_lines(proc.stderr)
    if len(lines) != 1:
        return f"{len(lines)} error lines: {proc.stderr.strip()[-300:]}"
    missing = [n for n in needles if n not in lines[0]]
    return f"line lacks {missing}: {lines[0]}" if missing else None


# ----------------------------------------------------------------------------- R3


def _whole_outputs(folder: Path) -> str | None:
    """None if every file under ``folder`` is complete and no partial one is left."""
    import matplotlib.image
    import pandas as pd

    for p in folder.iterdir():
        if p.name.startswith("."):
            return f"partial file left: {p.name}"
        try:
            if p.suffix == ".png":
                matplotlib.image.imread(p)
            elif p.suffix == ".parquet":
                pd.read_parquet(p)
        except Exception as exc:  # noqa: BLE001 — an incomplete file
            return f"{p.name} incomplete: {exc}"
    return None


def full_disk_trial(k: int, folder: Path, spec: Path, figures_db: Path, rng) -> str | None:
    from tests.faults import fill, tiny_filesystem

    kind = ("campaign", "simulate", "plot")[k % 3]
    size = {"campaign": 300, "simulate": 850, "plot": 64}[kind]
    with tiny_filesystem(folder / f"fs{k}", size_kib=size) as fs:
        if kind == "simulate":
            out = fs / "run"
            proc = subprocess.run(
                _cli("simulate", "adhesion_step", "--set", "scenario.duration=0.3", "--out",
                     str(out)), capture_output=True, text=True)  # fmt: skip
            if proc.returncode != 1:
                return f"simulate exit {proc.returncode}"
            return _one_line(proc, "the disk is full") or _whole_outputs(out)
        if kind == "plot":
            proc = subprocess.run(
                _cli("campaign", "plot", "probe_full", "--db", str(figures_db), "--out", str(fs)),
                capture_output=True, text=True)  # fmt: skip
            if proc.returncode != 1:
                return f"plot exit {proc.returncode}"
            return _one_line(proc, "the disk is full") or _whole_outputs(fs)
        db = fs / "t.db"
        from torsim.campaigns.runner import run_campaign
        from torsim.campaigns.spec import expand_cases, load_campaign
        from torsim.db.store import Store

        cases = expand_cases(load_campaign(str(spec)))
        run_campaign(load_campaign(str(spec)), Store(str(db)), workers=1, cases=cases[:2])
        filler = fill(fs, rng.randint(0, 60))
        proc = subprocess.run(_cli("campaign", "run", str(spec), "--db", str(db), "--workers",
                                   "2"), capture_output=True, text=True)  # fmt: skip
        filler.unlink()  # also for reading: SQLite must create the WAL's shared memory file
        stored = rows(db, "select count(*) from runs")[0][0]
        NOTE.append(f"exit {proc.returncode}, {stored} stored")
        if proc.returncode == 1:  # at the first write, or already at the open (no room for -shm)
            at_open = "nothing in it changed: no case stored by this run" in proc.stderr
            count = "" if at_open else f"{stored} of {len(cases)} cases are stored"
            problem = _one_line(proc, "the disk is full", count)
            if problem:
                return problem
        elif proc.returncode != 0:
            return f"campaign exit {proc.returncode}: {proc.stderr.strip()[-200:]}"
        again = subprocess.run(_cli("campaign", "run", str(spec), "--db", str(db)),
                               capture_output=True, text=True)  # fmt: skip
        if again.returncode != 0:
            return f"resume exit {again.returncode}: {again.stderr.strip()[-200:]}"
        hashes = sorted(h for (h,) in rows(db, "select param_hash from runs"))
        if hashes != sorted(c.param_hash for c in cases):
            return f"{len(hashes)} runs after the resume, expected each case once"
        check = rows(db, "pragma integrity_check")[0][0]
        return None if check == "ok" else f"integrity_check: {check}"


# ----------------------------------------------------------------------------- R4


def lost_server_trial(server, k: int, spec: Path, reference: list[tuple]) -> str | None:
    url = new_server_database(server.url, f"probe_{k}")
    proc = subprocess.Popen(_cli("campaign", "run", str(spec), "--db", url, "--workers", "2"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 300
    while count_runs(url) < 1 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    if proc.poll() is not None:
        return "the campaign finished before the server could be stopped"
    server.stop()
    time.sleep(10.0)  # the outage
    server.start()
    _, err = proc.communicate(timeout=600)
    stored = count_runs(url)
    lines = _error_lines(err)
    NOTE.append(f"exit {proc.returncode}" + (f": {lines[0][15:]}" if lines else ""))
    if proc.returncode == 1:
        problem = _one_line(
            subprocess.CompletedProcess([], 1, "", err), "lost the database server",
            f"{stored} of ",
        )  # fmt: skip
        if problem:
            return problem
    elif proc.returncode != 0:
        return f"exit {proc.returncode}: {err.strip()[-200:]}"
    again = subprocess.run(_cli("campaign", "run", str(spec), "--db", url, "--workers", "2"),
                           capture_output=True, text=True)  # fmt: skip
    if again.returncode != 0:
        return f"resume exit {again.returncode}: {again.stderr.strip()[-200:]}"
    numbers = rows(url, NUMBERS)
    return None if numbers == reference else "numbers differ from the uninterrupted run"


# ----------------------------------------------------------------------------- R5, R6


def _count(db: Path) -> int:
    if not db.exists():  # sqlite3.connect would create it
        return 0
    return count_runs(str(db))


def killed_worker_trial(folder: Path, k: int, spec: Path, reference, span_s: float, rng):
    """SIGKILL one worker of a running campaign from outside, at a random moment
    (``span_s``: an uninterrupted run's time)."""
    db = folder / f"r5-{k}.db"
    proc = subprocess.Popen(_cli("campaign", "run", str(spec), "--db", str(db), "--workers",
                                 "2"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    # a random moment: once 1 … 6 of the 10 cases are stored, a random time within a case
    stored = rng.randint(1, 6)
    while _count(db) < stored and proc.poll() is None:
        time.sleep(0.005)
    time.sleep(rng.uniform(0.0, span_s / 20))
    workers = live_processes(1, proc.pid)  # its children
    if not workers or proc.poll() is not None:
        proc.communicate()
        return "no worker to kill (finished early)"
    os.kill(rng.choice(workers), signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    if proc.returncode != 0:
        return f"exit {proc.returncode}: {err.strip()[-200:]}"
    if rows(db, "select count(*) from runs where status <> 'done'")[0][0]:
        return "a case stored as failed"
    return None if rows(db, NUMBERS) == reference else "numbers differ"


def dying_case_trial(folder: Path, k: int, spec: Path, fault: str) -> str | None:
    """The case of drop 0.4 kills its worker (``sigkill``) or needs 4 GiB (``memory``)."""
    db = folder / f"r56-{fault}-{k}.db"
    extra = ["--worker-memory", "1.5GiB"] if fault == "memory" else []
    proc = subprocess.run(
        _cli("campaign", "run", str(spec), "--db", str(db), "--workers", "2", *extra, hook=fault),
        capture_output=True, text=True)  # fmt: skip
    if proc.returncode != 0 or "Traceback" in proc.stderr:
        return f"exit {proc.returncode}: {proc.stderr.strip()[-300:]}"
    stored = rows(db, "select adhesion_drop, status, error from runs order by case_index")
    failed = [(d, e) for d, s, e in stored if s != "done"]
    want = "killed by SIGKILL" if fault == "sigkill" else "MemoryError: the case needs more"
    if len(failed) != 1 or failed[0][0] != 0.4 or want not in failed[0][1]:
        return f"failed cases: {failed}"
    return None


def run_probes(args, folder: Path, rng, summary: dict) -> int:
    """R3–R6, ``args.repeat`` trials each; returns the number of failed trials."""
    failed = 0
    spec = write_campaign(folder, "probe_full", [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8], 0.3)

    def record(name: str, trials: list[str | None]) -> None:
        nonlocal failed
        bad = [t for t in trials if t]
        summary[name] = {"trials": len(trials), "failed": len(bad), "why": bad}
        failed += len(bad)

    def trial(name: str, k: int, problem: str | None) -> str | None:
        note = f" ({NOTE.pop()})" if NOTE else ""
        print(f"{name} trial {k + 1:2d}: {problem or 'ok'}{note}", flush=True)
        NOTE.clear()
        return problem

    if "R3" in args.probes:
        import pytest

        from torsim.campaigns.runner import run_campaign
        from torsim.campaigns.spec import load_campaign
        from torsim.db.store import Store

        figures_db = folder / "figures.db"
        run_campaign(load_campaign(str(spec)), Store(str(figures_db)), workers=2)
        trials = []
        for k in range(args.repeat):
            try:
                problem = full_disk_trial(k, folder, spec, figures_db, rng)
            except pytest.skip.Exception as exc:
                print(f"R3 skipped: {exc}")
                break
            trials.append(trial("R3 full disk", k, problem))
        record("R3_full_disk", trials)

    lost = write_campaign(folder, "probe_lost", [round(0.075 * k, 3) for k in range(1, 11)], 0.8)
    if "R4" in args.probes:
        import pytest

        from tests.faults import OwnPostgres

        pg_folder = Path(tempfile.mkdtemp(prefix="torsim-probe-pg-"))
        try:
            server = OwnPostgres(pg_folder)
        except pytest.skip.Exception as exc:
            print(f"R4 skipped: {exc}")
            server = None
        if server is not None:
            try:
                ref_db = folder / "r4-ref.db"
                subprocess.run(_cli("campaign", "run", str(lost), "--db", str(ref_db)),
                               check=True, capture_output=True)  # fmt: skip
                reference = rows(ref_db, NUMBERS)
                record("R4_lost_server", [
                    trial("R4 lost server", k, lost_server_trial(server, k, lost, reference))
                    for k in range(args.repeat)
                ])  # fmt: skip
            finally:
                server.close()

    if "R5" in args.probes:
        ref_db = folder / "r5-ref.db"
        t0 = time.monotonic()
        subprocess.run(_cli("campaign", "run", str(lost), "--db", str(ref_db), "--workers", "2"),
                       check=True, capture_output=True)  # fmt: skip
        span_s = time.monotonic() - t0
        reference = rows(ref_db, NUMBERS)
        record("R5_worker_killed_from_outside", [
            trial("R5 worker SIGKILLed", k,
                  killed_worker_trial(folder, k, lost, reference, span_s, rng))
            for k in range(args.repeat)
        ])  # fmt: skip
        record("R5_case_kills_its_worker", [
            trial("R5 case kills its worker", k, dying_case_trial(folder, k, spec, "sigkill"))
            for k in range(args.repeat)
        ])  # fmt: skip
    if "R6" in args.probes:
        record("R6_memory_error", [
            trial("R6 MemoryError", k, dying_case_trial(folder, k, spec, "memory"))
            for k in range(args.repeat)
        ])  # fmt: skip
    return failed
