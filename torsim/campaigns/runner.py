"""Runs a campaign's cases in parallel and stores each as it finishes.

Local processes (``workers``, default the number of cores; forked on Linux, see ``_context``)
or a Dask cluster (``scheduler`` address). Cases already stored under the same
campaign and parameter hash are skipped, so a campaign that was killed or interrupted resumes
where it stopped; ``fresh`` deletes the campaign's runs first. The parent process is the only
writer: each finished case is committed in its own transaction. A case that diverges or raises
is stored as ``failed`` with its reason, and the others go on.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass

from torsim.campaigns.spec import CampaignSpec, Case, expand_cases
from torsim.db.store import Store
from torsim.errors import TorsimInputError


def run_case(payload: dict) -> dict:
    """Simulate and analyse one case (runs in a worker). Never raises: failures are results."""
    import exudyn

    import torsim
    from torsim.analysis import torsional_events
    from torsim.model.parameters import Vehicle
    from torsim.scenario import Scenario
    from torsim.simulation import Simulation

    start = time.perf_counter()
    out = {k: payload[k] for k in ("case_index", "param_hash", "params")}
    out.update(torsim_version=torsim.__version__, exudyn_version=exudyn.config.Version())
    try:
        vehicle = Vehicle.model_validate(payload["vehicle"])
        scenario = Scenario.model_validate(payload["scenario"])
        out.update(
            speed_kmh=scenario.initial_speed_kmh,
            adhesion_drop=scenario.adhesion_drop,
            train_mass_t=vehicle.train.mass / 1e3,
            condition=vehicle.contact.condition,
            seed=scenario.spraying.seed if scenario.spraying else None,
            simulated_s=scenario.end_time,
        )
        result = Simulation(vehicle, scenario).run()
        if "summary" in payload["metrics"]:
            out["summary"] = result.summary()
        if "events" in payload["metrics"]:
            out["events"] = [e.to_dict() for e in torsional_events(result)]
        out["status"] = "done"
    except Exception as exc:  # a failed case is data, not a crash of the campaign
        out["status"] = "failed"
        out["error"] = f"{type(exc).__name__}: {exc}".strip()
        if not isinstance(exc, TorsimInputError) and type(exc).__name__ != "SimulationFailed":
            out["error"] += "\n" + traceback.format_exc(limit=3)
    out["wall_time_s"] = time.perf_counter() - start
    return out


@dataclass
class CampaignReport:
    """What a campaign run did."""

    name: str
    total: int
    skipped: int  # already stored
    done: int
    failed: int
    wall_time_s: float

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
) -> CampaignReport:
    """Run every missing case of ``spec`` and store it. ``on_start(todo, skipped)`` and
    ``on_result(result)`` report progress."""
    if workers is not None and workers < 1:
        raise TorsimInputError(f"must be at least 1, got {workers}", source="--workers")
    cases = expand_cases(spec)  # validates every case before anything is stored
    t0 = time.perf_counter()
    if fresh:
        store.delete_runs(spec.name)
    campaign_id = store.campaign_id(spec.name, spec.description, spec.model_dump(mode="json"))
    stored = store.stored_hashes(campaign_id)
    todo = [c for c in cases if c.param_hash not in stored]
    if on_start is not None:
        on_start(len(todo), len(cases) - len(todo))
    counts = {"done": 0, "failed": 0}

    def keep(result: dict) -> None:
        if store.add_result(campaign_id, result):
            counts[result["status"]] += 1
        if on_result is not None:
            on_result(result)

    payloads = [_payload(c, spec) for c in todo]
    if scheduler:
        _run_dask(payloads, scheduler, keep)
    elif payloads:
        _run_local(payloads, workers or os.cpu_count() or 1, keep)
    return CampaignReport(
        spec.name,
        len(cases),
        len(cases) - len(todo),
        counts["done"],
        counts["failed"],
        time.perf_counter() - t0,
    )


def _run_local(payloads: list[dict], workers: int, keep: Callable[[dict], None]) -> None:
    if workers == 1:
        for p in payloads:
            keep(run_case(p))
        return
    ctx = _context()
    with ProcessPoolExecutor(max_workers=min(workers, len(payloads)), mp_context=ctx) as pool:
        pending = {pool.submit(run_case, p) for p in payloads}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    keep(fut.result())
        except BrokenProcessPool:
            # a worker died (killed, or crashed in native code): the cases in flight are not
            # stored, so running the campaign again retries them
            raise TorsimInputError(
                "a worker process died; the cases in flight were not stored "
                "— run the campaign again to finish it",
                source="campaign",
            ) from None
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def _context():
    """Worker start method. On Linux, fork: workers start at once with torsim already imported
    (measured on 2 cores, adhesion_drop: 2 workers 2.1× faster than 1 with fork, 1.4–1.5× with
    forkserver, ~1.3× with spawn, whose imports cost about a second per worker). The parent
    holds no Exudyn system and no other thread when the pool forks (the CLI's progress bar does
    not auto-refresh). Elsewhere spawn, the safe default."""
    if sys.platform.startswith("linux"):
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def _run_dask(payloads: list[dict], address: str, keep: Callable[[dict], None]) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise TorsimInputError(
            "Dask is not installed: pip install 'torsim[dask]'", source="--scheduler"
        ) from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise TorsimInputError(
            f"cannot reach the Dask scheduler at {address}: {exc}", source="--scheduler"
        ) from None
    try:
        futures = client.map(run_case, payloads, pure=False)
        for fut in as_completed(futures):
            keep(fut.result())
    finally:
        client.close()
