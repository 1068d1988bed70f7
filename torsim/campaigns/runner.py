"""Runs a campaign's cases in parallel and stores each as it finishes.

Local processes (``workers``, default the number of cores; forked on Linux, see ``_context``)
or a Dask cluster (``scheduler`` address). Cases already stored under the same
campaign and parameter hash are skipped, so a campaign that was killed or interrupted resumes
where it stopped; ``fresh`` deletes the campaign's runs first and stores its new definition (a
campaign name is bound to its definition: a different one under a stored name is refused
without ``fresh``). Workers die with the campaign process (``die_with_parent``). The parent
process is the only writer: each finished case is committed in its own transaction. A case that
diverges or raises is stored as ``failed`` with its reason, and the others go on.

Resources that run out (see README "Database"):

* A worker process that dies (SIGKILL of the out-of-memory killer, a segfault in native code)
  breaks the local pool. Each worker writes the index of the case it runs into shared memory
  before it starts it (``_SLOTS``), so the cases in flight are known; the pool is made anew
  for the cases not yet started, and each case that was in flight runs alone in a fresh
  process (:func:`_run_alone`): one that kills that process too (``MAX_DEATHS_PER_CASE``
  deaths in all) is stored as ``failed`` with what killed it; a case that was merely in flight
  beside it completes. ``MAX_DEAD_CASES_IN_A_ROW`` such cases in a row, or pools that keep
  breaking with no case in flight, stop the campaign with one line.
* ``worker_memory`` caps each worker's address space (``RLIMIT_AS``): a case that needs more
  gets a ``MemoryError`` in its worker, stored as ``failed``, instead of the kernel's
  out-of-memory killer picking a process.
* A store that cannot write (a full disk, a lost database server after the store's retry
  window ``retry_for``) stops the workers and ends the campaign with one line saying how many
  cases are stored; running it again completes the rest. So does a lost Dask cluster.
* Failed cases are of two kinds (``torsim.errors.OUTSIDE_FAILURES``): one that failed for
  a reason outside it (its worker died, the memory cap) runs again when the campaign is run
  again; one that failed by its own physics or input only with ``retry_failed``.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import multiprocessing
import os
import pickle
import signal
import sys
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from torsim.campaigns import check_reach_workers, check_worker_options, worker_count
from torsim.campaigns.spec import CampaignSpec, Case, expand_cases
from torsim.errors import ResourceExhausted, SimulationFailed, TorsimInputError, failed_outside

if TYPE_CHECKING:  # the store is the caller's: SQLAlchemy is imported where it is opened
    from torsim.db.store import Store

MAX_DEATHS_PER_CASE = 2  # worker deaths while a case runs (the last alone): stored as failed
MAX_DEAD_CASES_IN_A_ROW = 3  # such cases one after the other, none done between: stop
MAX_IDLE_BREAKS = 3  # pools broken in a row with no case in flight (a failing initializer)
IDLE = -1  # a worker's slot while it runs no case

# In a worker: its slot in the pool's shared array of running case indices, and its memory cap
_SLOTS = None
_SLOT = 0
_MEMORY_LIMIT: int | None = None


def _query_columns(vehicle, scenario) -> dict:
    """The run's columns that queries group by (speed [km/h], drop, train mass [t], …);
    ``simulated_s`` is the scenario's end time until the run is built (``run_case``: then the
    time it integrates, ``Simulation.end_time``)."""
    return dict(
        speed_kmh=scenario.initial_speed_kmh,
        adhesion_drop=scenario.adhesion_drop,
        train_mass_t=vehicle.train.mass / 1e3,
        condition=vehicle.contact.condition,
        seed=scenario.spraying.seed if scenario.spraying else None,
        simulated_s=scenario.end_time,
    )


def run_case(payload: dict) -> dict:
    """Simulate and analyse one case (runs in a worker). Never raises: failures are results."""
    import exudyn

    import torsim
    from torsim.analysis.events import torsional_events
    from torsim.config.parameters import Vehicle
    from torsim.config.scenario import Scenario
    from torsim.run.simulation import Simulation

    start = time.perf_counter()
    out = {k: payload[k] for k in ("case_index", "param_hash", "params")}
    out.update(torsim_version=torsim.__version__, exudyn_version=exudyn.config.Version())
    try:
        vehicle = Vehicle.model_validate(payload["vehicle"])
        scenario = Scenario.model_validate(payload["scenario"])
        out.update(_query_columns(vehicle, scenario))
        simulation = Simulation(vehicle, scenario)
        # what is integrated: a ride runs until its last wheelset has passed the water
        out["simulated_s"] = simulation.end_time
        result = simulation.run()
        if "summary" in payload["metrics"]:
            out["summary"] = result.summary()
        if "events" in payload["metrics"]:
            out["events"] = [e.to_dict() for e in torsional_events(result)]
        out["status"] = "done"
    except Exception as exc:  # a failed case is data, not a crash of the campaign
        out["status"] = "failed"
        if _out_of_memory(exc):  # the worker's memory cap (worker_memory) or the machine's
            cap = f"--worker-memory {_size_text(_MEMORY_LIMIT)}" if _MEMORY_LIMIT else "none set"
            out["error"] = (
                f"MemoryError: the case needs more memory than its worker may use ({cap})"
            )
        else:
            out["error"] = f"{type(exc).__name__}: {exc}".strip()
            if not isinstance(exc, TorsimInputError | SimulationFailed):  # a bug: locate it
                out["error"] += "\n" + traceback.format_exc(limit=3)
    out["wall_time_s"] = time.perf_counter() - start
    return out


def _out_of_memory(exc: BaseException) -> bool:
    """A refused allocation, whichever layer raised it, also as the cause or context of
    another error: a MemoryError (numpy's ``_ArrayMemoryError`` is one, but pybind11 turns it
    into a ``TypeError`` "Unable to convert function return value" when a user function
    returned it), Exudyn's "MatrixBase::Allocation failed" (wrapped in SimulationFailed),
    C++'s ``std::bad_alloc``, a library imported lazily whose segments cannot be mapped
    (ImportError "failed to map segment from shared object"), an OSError ENOMEM."""
    import errno

    seen: set[int] = set()
    link: BaseException | None = exc
    while link is not None and id(link) not in seen:
        seen.add(id(link))
        text = str(link)
        if isinstance(link, MemoryError) or any(m in text for m in _MEMORY_TEXTS):
            return True
        if isinstance(link, ImportError) and "failed to map segment" in text:
            return True
        if isinstance(link, OSError) and link.errno == errno.ENOMEM:
            return True
        link = link.__cause__ or link.__context__
    return False


# what a refused allocation says where it is not a MemoryError (see _out_of_memory)
_MEMORY_TEXTS = ("Allocation failed", "_ArrayMemoryError", "bad_alloc", "Unable to allocate")


@dataclass
class CampaignReport:
    """What a campaign run did: case counts and the wall time ``wall_time_s`` [s].

    ``skipped`` cases were stored already; ``stored_elsewhere`` finished here but were stored
    first by another run of the same campaign.
    """

    name: str
    total: int
    skipped: int  # already stored
    done: int
    failed: int
    wall_time_s: float
    stored_elsewhere: int = 0  # finished here, but stored first by another run of the campaign

    def to_dict(self) -> dict:
        return asdict(self)


def _payload(case: Case, spec: CampaignSpec) -> dict:
    return {
        "case_index": case.index,
        "param_hash": case.param_hash,
        "params": case.params,
        "vehicle": case.vehicle,
        "scenario": case.scenario,
        "metrics": spec.metrics,
    }


def run_campaign(
    spec: CampaignSpec,
    store: Store,
    workers: int | None = None,
    scheduler: str | None = None,
    fresh: bool = False,
    on_start: Callable[[int, int], None] | None = None,
    on_result: Callable[[dict], None] | None = None,
    cases: list[Case] | None = None,
    worker_memory: int | None = None,
    pool: LocalPool | None = None,
    retry_failed: bool = False,
) -> CampaignReport:
    """Run every case of ``spec`` that is not stored yet, in parallel, and store each.

    A case stored as failed for a reason outside it (a worker that died, the memory cap:
    ``torsim.errors.OUTSIDE_FAILURES``) is run again, and its row replaced; one that
    failed by its own physics or input only with ``retry_failed``.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign (:func:`torsim.load_campaign`).
    store : Store
        The database the results go to (:class:`torsim.Store`).
    workers : int, optional
        Local worker processes; default the number of cores; 1 runs in this process.
    scheduler : str, optional
        A Dask scheduler's address (``tcp://host:8786``) instead of local workers.
    fresh : bool, default False
        Delete the campaign's stored runs first and store its new definition.
    on_start, on_result : callable, optional
        Progress: ``on_start(todo, skipped)`` once, ``on_result(result_dict)`` per case.
    cases : list of Case, optional
        ``expand_cases(spec)`` if the caller has it already (it checked the campaign before
        opening the store).
    worker_memory : int, optional
        The address space of each local worker process [bytes] (then even one worker is a
        process of its own).
    pool : LocalPool, optional
        Local workers started already (:func:`local_workers`, with the same ``workers`` and
        ``worker_memory``), used for the first cases.
    retry_failed : bool, default False
        Run every case stored as failed again, also those that failed by their own physics.

    Returns
    -------
    CampaignReport
        Counts of the cases (total, skipped, done, failed) and the wall time [s].

    Raises
    ------
    TorsimInputError
        Bad cases, an unreachable scheduler, or a contact law or controller registered only
        in this script for a campaign on more than one process (:mod:`torsim.plugins`).
    ResourceExhausted
        The store cannot write (a full disk, a lost server) or every worker keeps dying; the
        message says how many cases are stored.
    """
    check_worker_options(workers, worker_memory, scheduler)
    if cases is None:
        cases = expand_cases(spec)  # validates every case before anything is stored
    check_reach_workers([c.vehicle for c in cases], workers, scheduler)  # campaigns/__init__.py
    t0 = time.perf_counter()
    client = _dask_client(scheduler) if scheduler else None  # a bad address: nothing stored
    quiet = _quiet_dask_logs() if client is not None else contextlib.nullcontext()
    counts = {"done": 0, "failed": 0, "elsewhere": 0}
    todo: list[Case] | None = None
    with quiet:
        try:
            campaign_id = store.campaign_id(
                spec.name, spec.description, spec.model_dump(mode="json"), fresh=fresh
            )
            failed = store.failed_hashes(campaign_id)
            again = {h for h, e in failed.items() if retry_failed or failed_outside(e)}
            stored = store.stored_hashes(campaign_id) - again
            todo = [c for c in cases if c.param_hash not in stored]
            if on_start is not None:
                on_start(len(todo), len(cases) - len(todo))

            def keep(result: dict) -> None:
                if store.add_result(campaign_id, result, replace=again):
                    counts[result["status"]] += 1
                else:
                    counts["elsewhere"] += 1
                if on_result is not None:
                    on_result(result)

            payloads = sorted((_payload(c, spec) for c in todo), key=_longest_first)
            if client is not None:
                _run_dask(payloads, client, keep)
            elif payloads:
                n = worker_count(workers)
                _run_local(payloads, n, keep, worker_memory, store.release_connections, pool)
        except ResourceExhausted as exc:  # the workers are stopped: say what is stored
            if todo is None:  # before any case: nothing stored by this run
                raise ResourceExhausted(
                    f"{exc}; no case stored by this run — run the campaign again to finish it"
                ) from None
            n_stored = len(cases) - len(todo) + counts["done"] + counts["failed"]
            raise ResourceExhausted(
                f"{exc}; {n_stored} of {len(cases)} cases are stored — run the campaign again "
                "to finish it"
            ) from None
        finally:
            if client is not None:
                _close(client)
            with contextlib.suppress(Exception):  # closed, its WAL checkpointed (SQLite)
                store.release_connections()
    return CampaignReport(
        spec.name,
        len(cases),
        len(cases) - len(todo),
        counts["done"],
        counts["failed"],
        time.perf_counter() - t0,
        counts["elsewhere"],
    )


def _longest_first(payload: dict) -> tuple[float, int]:
    """Sort key: the case with the most integration steps first, then by case index. The
    longest cases start first, so that no long case starts last while the other workers
    idle (longest-processing-time-first scheduling; at 10 km/h a test ride of the same track
    lasts six times longer than at 60 km/h). The order of storing does not change results."""
    from torsim.config.scenario import Scenario

    scenario = Scenario.model_validate(payload["scenario"])
    return -scenario.end_time / scenario.step_size, payload["case_index"]


def _run_local(
    payloads: list[dict],
    workers: int,
    keep: Callable[[dict], None],
    memory: int | None = None,
    before_fork: Callable[[], None] = lambda: None,
    pool: LocalPool | None = None,
) -> None:
    """Run ``payloads`` in pools of ``workers`` processes (in this one if 1 and no memory
    cap), a case that breaks a pool alone; the first pool ``pool`` if started already;
    ``before_fork()`` before each fork (the store closes its connections)."""
    if workers == 1 and memory is None and pool is None:
        for p in payloads:
            keep(run_case(p))
        return
    dead_in_a_row = [0]  # cases that killed their workers, none done since

    def kept(result: dict) -> None:
        dead_in_a_row[0] = dead_in_a_row[0] + 1 if result.get("worker_died") else 0
        keep(result)
        if dead_in_a_row[0] >= MAX_DEAD_CASES_IN_A_ROW:
            raise ResourceExhausted(
                f"worker processes keep dying: {dead_in_a_row[0]} cases in a row each killed "
                f"{MAX_DEATHS_PER_CASE} worker processes (the last, case "
                f"{result['case_index']}: {result['worker_died']}); campaign stopped"
            )

    from torsim.run import native

    native.use_compiled(True)  # checked (and said, if unusable) once here: the forks inherit it
    queue, idle_breaks = payloads, 0
    while queue:
        queue, in_flight = _run_pool(queue, workers, kept, memory, before_fork, pool)
        pool = None  # used up: a pool that broke is made anew
        if in_flight is None:  # the pool finished
            return
        idle_breaks = 0 if in_flight else idle_breaks + 1
        if idle_breaks >= MAX_IDLE_BREAKS:
            raise ResourceExhausted(
                f"worker processes keep dying before they run a case ({idle_breaks} pools in a "
                "row); campaign stopped"
            )
        for payload in in_flight:  # alone, so that the one that kills its worker is known
            deaths = 1 if len(in_flight) == 1 else 0
            kept(_run_alone(payload, memory, deaths, before_fork))


@dataclass
class LocalPool:
    """Local worker processes, forked and importing what a case needs: the executor and the
    shared array of the case index each worker runs (``IDLE`` between cases)."""

    executor: ProcessPoolExecutor
    slots: Any


def start_pool(workers: int, memory: int | None = None) -> LocalPool:
    """Fork ``workers`` worker processes now (capped at ``memory`` bytes each). Each imports
    what a case needs beyond this process's imports (:func:`_warm_up`) at once, so that the
    command line can open the store meanwhile (:func:`local_workers`)."""
    if memory is not None:
        # whether the compiled coupling loads is checked here, not in each worker, where the
        # cap can refuse mapping it and the check would blame the build (the forks inherit it)
        from torsim.run import native

        native.use_compiled(True)
    ctx = _context()
    slots = ctx.Array("q", [IDLE] * workers, lock=False)
    counter = ctx.Value("i", 0)  # hands out the slots
    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(os.getpid(), slots, counter, memory),
    )
    with frozen_for_fork():  # the first submit forks the workers (all of them, with fork)
        executor.submit(int)  # a no-op task: its only purpose is that fork
    return LocalPool(executor, slots)


@contextlib.contextmanager
def local_workers(
    workers: int | None, memory: int | None, cases: int, scheduler: str | None = None
):
    """The local worker pool of a campaign of ``cases`` cases, started before the store is
    opened — or None where the campaign needs none (a Dask ``scheduler``, one worker without
    a memory cap, no cases). Pass it to :func:`run_campaign` (``pool``); it is ended here if
    the campaign did not use it up (a refused store, Ctrl-C, every case stored already).

    Why (the command line, measured on 2 cores): the workers' own imports (SciPy's signal
    module for the analysis, ~0.3 s each) then run while this process imports SQLAlchemy
    and opens the database, instead of after it.
    """
    n = min(worker_count(workers), cases)
    if scheduler or n < 1 or (n == 1 and memory is None):
        yield None
        return
    pool = start_pool(n, memory)
    try:
        yield pool
    finally:  # workers left unused hold nothing: ended at once (nothing to do if used up)
        _stop_workers(pool.executor)


def _warm_up() -> None:
    """In a new worker: import what a case needs that the parent may not have imported (the
    analysis and SciPy's signal module, whose import parses docstrings for ~0.3 s). Errors
    are left for the case to meet (a memory cap too small: the case's MemoryError)."""
    with contextlib.suppress(Exception):
        import scipy.signal  # noqa: F401

        import torsim.analysis.events  # noqa: F401


def _run_pool(
    payloads: list[dict],
    workers: int,
    keep: Callable[[dict], None],
    memory: int | None,
    before_fork: Callable[[], None],
    pool: LocalPool | None = None,
) -> tuple[list[dict], list[dict] | None]:
    """Run ``payloads`` in ``pool`` (or a new pool of ``workers`` processes) until done or a
    worker dies. Returns ([], None) when all are done, else (the cases not started, the
    cases in flight when the pool broke)."""
    if pool is None:
        before_fork()
        pool = start_pool(min(workers, len(payloads)), memory)
    futures: dict = {}
    pending, done = set(), set()
    try:
        for p in payloads:
            futures[pool.executor.submit(_run_tracked, p)] = p
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                result = fut.result()
                done.add(result["case_index"])
                keep(result)
        pool.executor.shutdown()
        return [], None
    except BrokenProcessPool:
        # a worker died: the executor has ended the others; the slots say what ran
        pool.executor.shutdown(wait=True, cancel_futures=True)
        running = {i for i in pool.slots if i != IDLE} - done
        in_flight = [p for p in payloads if p["case_index"] in running]
        rest = [p for p in payloads if p["case_index"] not in running | done]
        return rest, in_flight
    except BaseException:  # Ctrl-C, a store that cannot write: the cases in flight are lost
        for fut in pending:
            fut.cancel()
        _stop_workers(pool.executor)
        raise


def _run_tracked(payload: dict) -> dict:
    """:func:`run_case` in a pool worker, its case index in the worker's slot meanwhile."""
    if _SLOTS is not None:
        _SLOTS[_SLOT] = payload["case_index"]
    try:
        return run_case(payload)
    finally:
        if _SLOTS is not None:
            _SLOTS[_SLOT] = IDLE


def _init_worker(parent_pid: int, slots, counter, memory: int | None) -> None:
    """Worker initializer: die with the parent, cap the memory, take a slot; the garbage
    collector on (see :func:`frozen_for_fork`)."""
    global _SLOTS, _SLOT
    gc.enable()
    die_with_parent(parent_pid)
    limit_memory(memory)
    _warm_up()
    if slots is not None:
        with counter.get_lock():
            _SLOT = counter.value
            counter.value += 1
        _SLOTS = slots


def _run_alone(
    payload: dict,
    memory: int | None,
    deaths: int = 0,
    before_fork: Callable[[], None] = lambda: None,
) -> dict:
    """Run one case in a fresh process of its own, again if that dies, until it returns or
    ``MAX_DEATHS_PER_CASE`` deaths (``deaths`` already counted) — then its result is a
    failure saying what killed the process (``worker_died``)."""
    t0 = time.perf_counter()
    reason = "died in a pool"
    while deaths < MAX_DEATHS_PER_CASE:
        before_fork()
        outcome = _one_process(payload, memory)
        if isinstance(outcome, dict):
            return outcome
        deaths, reason = deaths + 1, outcome
    return _died(payload, deaths, reason, time.perf_counter() - t0)


def _one_process(payload: dict, memory: int | None) -> dict | str:
    """The result of ``payload`` run in a new process, or what ended the process."""
    ctx = _context()
    reader, writer = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_alone_main, args=(os.getpid(), writer, payload, memory))
    with frozen_for_fork():
        proc.start()
    writer.close()  # the child's copy remains: EOF once the child is gone
    try:
        try:
            result = reader.recv()
        except (EOFError, OSError, pickle.UnpicklingError):  # died before it had sent it all
            result = None
        proc.join()
    except BaseException:  # Ctrl-C: end the child too
        proc.kill()
        proc.join()
        raise
    finally:
        reader.close()
    return result if result is not None else _exit_text(proc.exitcode)


def _alone_main(parent_pid: int, writer, payload: dict, memory: int | None) -> None:
    _init_worker(parent_pid, None, None, memory)
    writer.send(run_case(payload))
    writer.close()


def _exit_text(code: int | None) -> str:
    """What ended a worker process, from its exit code, with a hint at the likely cause."""

    if code is None or code >= 0:
        return f"exited with code {code} before returning a result"
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = f"signal {-code}"
    why = {
        "SIGKILL": " (the kernel's out-of-memory killer sends it, see dmesg; with "
        "--worker-memory an overrun is a MemoryError instead)",
        "SIGSEGV": " (a crash in native code)",
        "SIGBUS": " (a crash in native code, or a full disk under a mapped file)",
        "SIGABRT": " (native code aborted, e.g. a failed allocation)",
    }
    return f"killed by {name}{why.get(name, '')}"


def _died(payload: dict, deaths: int, reason: str, wall_time_s: float) -> dict:
    """The stored result of a case that killed its worker processes."""
    import exudyn

    import torsim

    out = {k: payload[k] for k in ("case_index", "param_hash", "params")}
    out.update(torsim_version=torsim.__version__, exudyn_version=exudyn.config.Version())
    with contextlib.suppress(Exception):  # the query columns, as run_case fills them
        from torsim.config.parameters import Vehicle
        from torsim.config.scenario import Scenario

        vehicle = Vehicle.model_validate(payload["vehicle"])
        scenario = Scenario.model_validate(payload["scenario"])
        out.update(_query_columns(vehicle, scenario))
    out.update(
        status="failed",
        error=f"WorkerDied: its worker process was {reason}; {deaths} worker processes died "
        "running this case, the last one running it alone",
        wall_time_s=wall_time_s,
        worker_died=reason.split(" (")[0],  # for the campaign's last line
    )
    return out


def limit_memory(limit: int | None) -> None:
    """Cap this process's address space at ``limit`` bytes (``RLIMIT_AS``; None: no cap).

    The address space, not the resident memory: Linux enforces no limit on the resident set
    (``RLIMIT_RSS`` is ignored), and ``RLIMIT_AS`` makes an allocation beyond it fail at once
    — a ``MemoryError`` in Python and numpy — rather than the kernel's out-of-memory killer
    ending a process later. A forked worker's address space starts at the parent's.
    """
    global _MEMORY_LIMIT
    if limit is None:
        return
    import resource

    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    _MEMORY_LIMIT = limit


def _size_text(n: int | None) -> str:
    from torsim.files import size_text

    return size_text(n or 0)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """End the pool's workers now (an interrupted campaign): they hold nothing worth saving —
    the parent is the only writer — and a clean shutdown would wait for the cases in flight.
    ``_processes`` is the executor's own table of its worker processes (no public accessor)."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            process.kill()
    pool.shutdown(wait=False, cancel_futures=True)


def die_with_parent(parent_pid: int) -> None:
    """Worker initializer: end this worker when the campaign process ends, however it ends.

    On SIGKILL (or SIGTERM, whose default action ends the parent at once) the parent has no
    chance to stop its pool, and the workers would compute on as orphans. Linux's
    ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` has the kernel kill the worker the moment its parent
    dies — no watchdog thread, no polling, and the worker holds nothing worth saving (the
    parent is the only writer). The pool forks its workers from the parent's main thread
    (``ProcessPoolExecutor`` with fork starts them in ``submit``), so the signal is tied to the
    life of the process. If the parent died before the prctl took effect, exit now. Elsewhere
    (macOS, Windows) this is a no-op: the pool's own management ends the workers on a clean
    exit, not on a kill.
    """
    # Ctrl-C reaches the whole process group; the campaign process handles it (stops the pool,
    # keeps what is stored). A worker interrupted inside the pool's queue would print a
    # traceback and could leave the pool waiting for it at exit.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # the command line's SIGTERM handler (say what is stored) is the parent's business; the
    # fork happened with both blocked (frozen_for_fork)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    pr_set_pdeathsig = 1  # <linux/prctl.h>
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)


@contextlib.contextmanager
def frozen_for_fork():
    """Processes forked inside see the parent's objects as frozen (``gc.freeze``): a worker's
    garbage collections do not traverse the ~0.3 million objects of the imported numerical
    stack — each collection would touch them all and copy their memory pages (copy-on-write)
    — as Python's documentation of ``gc.freeze`` advises before ``fork()``. The parent's objects
    are unfrozen again after the fork unless the caller had frozen them (the command line
    does: its process ends with the campaign)."""
    frozen_before = gc.get_freeze_count() > 0
    # Ctrl-C or SIGTERM during a fork would raise inside the interpreter's at-fork callbacks
    # (logging's lock release), where Python ignores the exception ("Exception ignored in
    # _releaseLock") and the campaign runs on: the signals wait until the fork is done
    # (the workers unblock them, :func:`die_with_parent`)
    old_mask = _block(_STOP_SIGNALS)
    gc.freeze()
    try:
        yield
    finally:
        if not frozen_before:
            gc.unfreeze()
        _set_mask(old_mask)  # a signal that came meanwhile is raised here


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _block(signals: set[signal.Signals]) -> set[int | signal.Signals] | None:
    """Block ``signals`` in this thread; returns the mask before (None where there are no
    POSIX signal masks)."""
    if not hasattr(signal, "pthread_sigmask"):
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, signals)


def _set_mask(mask: set[int | signal.Signals] | None) -> None:
    if mask is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def _context():
    """Worker start method. On Linux, fork: workers start at once with torsim already imported
    (measured on 2 cores, adhesion_drop: 2 workers 2.1× faster than 1 with fork, 1.4–1.5× with
    forkserver, ~1.3× with spawn, whose imports cost about a second per worker). The parent
    holds no Exudyn system when the pool forks, and no thread that holds a lock then (the CLI's
    progress ticker writes only under a lock a fork takes first: torsim/cli/progress.py).
    Elsewhere spawn, the safe default."""
    if sys.platform.startswith("linux"):
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def _dask_client(address: str):
    """A client of the Dask scheduler at ``address``; clean errors for what cannot connect."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise TorsimInputError(
            "Dask is not installed: pip install 'torsim[dask]'", source="--scheduler"
        ) from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        # ValueError/TypeError: an address Dask cannot parse ("garbage", "tcp://")
        raise TorsimInputError(
            f"cannot reach the Dask scheduler at '{address}': {_first_line(exc)}",
            source="--scheduler",
        ) from None
    return client


def _run_dask(payloads: list[dict], client, keep: Callable[[dict], None]) -> None:
    from dask.distributed import as_completed

    address = client.scheduler.address
    futures = client.map(run_case, payloads, pure=False)
    try:
        for fut in as_completed(futures):
            try:
                result = fut.result()
            except Exception as exc:  # run_case never raises: the cluster itself failed
                # a resource that went away, not bad input: exit 1, run_campaign adds the count
                raise ResourceExhausted(
                    f"lost the Dask cluster at {address} ({type(exc).__name__}: {_first_line(exc)})"
                ) from None
            keep(result)
    except BaseException:
        # pending futures would run on; a client whose scheduler is gone may fail to close
        with contextlib.suppress(Exception):
            client.cancel(futures)
        raise


def _close(client) -> None:
    with contextlib.suppress(Exception):  # a client whose scheduler is gone
        client.close(timeout=5)


@contextlib.contextmanager
def _quiet_dask_logs():
    """distributed logs a lost scheduler as tracebacks on stderr while it tries to reconnect
    and when the client closes; the one clean line of ``_run_dask`` says what happened."""
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] == "distributed"]
    logs = [logging.getLogger(n) for n in ["distributed", *names]]
    levels = [log.level for log in logs]  # distributed's config sets some child loggers' levels
    for log in logs:
        log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for log, level in zip(logs, levels, strict=True):
            log.setLevel(level)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
