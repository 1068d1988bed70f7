"""Reliability probes R1–R6 of campaigns (run on demand, not part of the suite).

    .venv/bin/python -m benchmarks.reliability [--repeat 20] [--kills 30] [--db URL]
        [--probes R1,R2,R3,R4,R5,R6]

R1  two and three ``campaign run`` processes started at the same instant on a new SQLite file
    (two different campaigns; for three, the first one twice), ``--repeat`` times each: every
    process exits 0, every case is stored once, ``pragma integrity_check`` is ok.
R3–R6 resources that run out — a full disk, a lost PostgreSQL server, killed workers, a
    MemoryError under --worker-memory — ``--repeat`` trials each (benchmarks/exhaustion.py).
    ``--probes R3,R4`` runs only those.
R2  ``--kills`` SIGKILLs of a campaign's parent process at random moments — a third of them
    the moment the new database file appears (during its first open), the rest uniformly
    within the time an uninterrupted run takes — each followed by a resume: no process of the
    campaign alive 2 s after the kill, every case stored once, the numbers identical to an
    uninterrupted run's.

The campaigns are short ``adhesion_step`` grids written to a temporary folder: six cases of
0.6 s simulated for R1, twelve of 1.0 s for R2. ``--db postgresql+psycopg://…`` runs R2 on
PostgreSQL instead (R1 is about a new SQLite file). Prints one line per trial and a summary;
exit 1 if any trial failed; the summary lands in benchmarks/results/reliability-<date>.json
(reliability-postgresql-<date>.json for PostgreSQL).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

from benchmarks.probes import (
    NUMBERS,
    count_runs,
    has_schema,
    live_processes,
    new_server_database,
    rows,
    write_campaign,
)

RESULTS = Path(__file__).parent / "results"


def run_cmd(spec: Path, db: str, workers: int) -> list[str]:
    return [sys.executable, "-m", "torsim.cli.main", "campaign", "run", str(spec), "--db", db,
            "--workers", str(workers)]  # fmt: skip


def expected_hashes(spec: Path) -> list[str]:
    from torsim.campaigns.spec import expand_cases, load_campaign

    return sorted(c.param_hash for c in expand_cases(load_campaign(str(spec))))


def session_alive(sid: int) -> list[int]:
    """Live (non-zombie) processes of session ``sid`` (Linux /proc)."""
    return live_processes(3, sid)


# ----------------------------------------------------------------------------- R1


def concurrent_trial(folder: Path, specs: list[Path]) -> str | None:
    """Start ``specs`` at once on a new SQLite file; None if all is well, else what failed."""
    db = folder / f"r1-{time.time_ns()}.db"
    procs = [
        subprocess.Popen(
            run_cmd(s, str(db), 1), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        for s in specs
    ]
    errors = []
    for p in procs:
        _, err = p.communicate(timeout=600)
        if p.returncode != 0 or "Traceback" in err:
            errors.append(f"exit {p.returncode}: {err.strip().splitlines()[-1:]}")
    if errors:
        return "; ".join(errors)
    stored = rows(
        str(db), "select c.name, r.param_hash from runs r join campaigns c on c.id = r.campaign_id"
    )
    for spec in dict.fromkeys(specs):
        got = sorted(h for n, h in stored if n == spec.stem)
        if got != expected_hashes(spec):
            return f"{spec.stem}: {len(got)} runs stored, expected each case once"
    check = rows(str(db), "pragma integrity_check")[0][0]
    return None if check == "ok" else f"integrity_check: {check}"


# ----------------------------------------------------------------------------- R2


def new_database(base: str | None, folder: Path, k: int) -> str:
    """A new, empty database: a SQLite path, or a database created on the PostgreSQL server."""
    if base is None:
        return str(folder / f"r2-{k}.db")
    return new_server_database(base, f"torsim_reliability_{os.getpid()}_{k}")


def db_exists(db: str) -> bool:
    """Whether the campaign has created its database yet: the SQLite file, or on a server the
    schema."""
    return Path(db).exists() if "://" not in db else has_schema(db)


def kill_trial(
    spec: Path, db: str, reference: list[tuple], early: bool, span_s: float, rng
) -> dict:
    proc = subprocess.Popen(
        run_cmd(spec, db, 2),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its session id names every process of the campaign
    )
    t0 = time.monotonic()
    if early:  # the moment the database appears: its first open
        while not db_exists(db) and proc.poll() is None and time.monotonic() - t0 < 60:
            time.sleep(0.001)
    else:
        time.sleep(rng.uniform(0.0, span_s))  # anywhere in an uninterrupted run's time
    finished_before = proc.poll() is not None
    if not finished_before:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = time.monotonic() - t0
    time.sleep(2.0)
    orphans = session_alive(proc.pid)
    for pid in orphans:  # do not leave them to the next trial
        os.kill(pid, signal.SIGKILL)
    stored_after_kill = count_runs(db)
    schema_after_kill = has_schema(db)  # the kill left the whole schema (else: nothing of it)
    resume = subprocess.run(run_cmd(spec, db, 2), capture_output=True, text=True, timeout=600)
    numbers = rows(db, NUMBERS) if resume.returncode == 0 else []
    hashes = sorted(r[0] for r in rows(db, "select param_hash from runs")) if numbers else []
    problems = []
    if orphans:
        problems.append(f"{len(orphans)} process(es) alive 2 s after the kill")
    if resume.returncode != 0:
        problems.append(f"resume exit {resume.returncode}: {resume.stderr.strip()[-200:]}")
    elif hashes != expected_hashes(spec):
        problems.append(f"{len(hashes)} runs after resume, expected each case once")
    elif numbers != reference:
        problems.append("numbers differ from the uninterrupted run")
    return {
        "early": early,
        "killed_at_s": round(killed_at, 3),
        "finished_before_kill": finished_before,
        "stored_after_kill": stored_after_kill,
        "schema_after_kill": schema_after_kill,
        "problems": problems,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="R1 trials per process count")
    parser.add_argument("--kills", type=int, default=30, help="R2 kills")
    parser.add_argument("--db", default=None, help="PostgreSQL URL for R2 (default SQLite)")
    parser.add_argument("--seed", type=int, default=13)
    parser.add_argument(
        "--probes", default="R1,R2,R3,R4,R5,R6", help="which probes (R3–R6: benchmarks/exhaustion)"
    )
    args = parser.parse_args()
    args.probes = set(args.probes.split(","))
    rng = random.Random(args.seed)
    folder = Path(tempfile.mkdtemp(prefix="torsim-reliability-"))
    drops = [0.1, 0.25, 0.4, 0.55, 0.7, 0.85]
    first, second = (write_campaign(folder, n, drops, 0.6) for n in ("probe_a", "probe_b"))
    # R2: twelve longer cases, so that most random moments fall while cases are computed
    killed = write_campaign(folder, "probe_kill", [round(0.075 * k, 3) for k in range(1, 13)], 1.0)
    summary: dict = {"date": datetime.now(UTC).isoformat(timespec="seconds"), "R1": {}, "R2": {}}
    failed = 0

    for n, specs in ((2, [first, second]), (3, [first, second, first])) * ("R1" in args.probes):
        bad = []
        for k in range(args.repeat):
            problem = concurrent_trial(folder, specs)
            print(f"R1 {n} processes, trial {k + 1:2d}: {problem or 'ok'}", flush=True)
            if problem:
                bad.append(problem)
        summary["R1"][f"{n}_processes"] = {"trials": args.repeat, "failed": len(bad), "why": bad}
        failed += len(bad)

    from benchmarks.exhaustion import run_probes

    failed += run_probes(args, folder, rng, summary)
    if "R2" not in args.probes:
        return _finish(args, summary, failed, 0)
    reference_db = new_database(args.db, folder, 0)
    t0 = time.monotonic()
    ref = subprocess.run(run_cmd(killed, reference_db, 2), capture_output=True, text=True)
    span_s = time.monotonic() - t0
    summary["R2"]["uninterrupted_run_s"] = round(span_s, 2)
    if ref.returncode != 0:
        print(f"R2 reference run failed: {ref.stderr.strip()}")
        return 1
    reference = rows(reference_db, NUMBERS)
    trials = []
    for k in range(args.kills):
        early = k % 3 == 0
        db = new_database(args.db, folder, k + 1)
        trial = kill_trial(killed, db, reference, early, span_s, rng)
        trials.append(trial)
        state = "; ".join(trial["problems"]) or "ok"
        print(
            f"R2 kill {k + 1:2d} at {trial['killed_at_s']:5.2f} s"
            f"{' (first open)' if early else ''}: "
            f"{'schema' if trial['schema_after_kill'] else 'no schema'}, "
            f"{trial['stored_after_kill']} stored before, "
            f"{'finished before the kill, ' if trial['finished_before_kill'] else ''}{state}",
            flush=True,
        )
    bad = [t for t in trials if t["problems"]]
    summary["R2"].update(kills=args.kills, backend="postgresql" if args.db else "sqlite",
                         failed=len(bad), trials=trials)  # fmt: skip
    failed += len(bad)

    return _finish(args, summary, failed, len(bad))


def _finish(args, summary: dict, failed: int, r2_failed: int) -> int:
    r1 = ", ".join(f"{k}: {v['failed']}/{v['trials']} failed" for k, v in summary["R1"].items())
    r2 = f"R2 {r2_failed}/{args.kills} failed" if "R2" in args.probes else "R2 not run"
    more = [f"{k} {v['failed']}/{v['trials']} failed" for k, v in summary.items() if k[:2] in
            ("R3", "R4", "R5", "R6")]  # fmt: skip
    print("; ".join([f"R1 {r1 or 'not run'}", r2, *more]))
    RESULTS.mkdir(exist_ok=True)
    backend = "-postgresql" if args.db else ""
    out = RESULTS / f"reliability{backend}-{datetime.now(UTC):%Y-%m-%d}.json"
    out.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"-> {out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
