"""B10 on Dask: the programme's rides on a local Dask cluster of 2 workers against 2 local
workers in the same run, and the scheduler's overhead per task; the basis of the estimate for
16 and 64 workers (docs/performance.md).

    .venv/bin/python -m benchmarks.b10_dask [--rides 8] [--repeats 2]

The rides are the shipped max_torque programme's first ``--rides`` rides of each contact
model on br120_loco (B10's programme, benchmarks/b10_programme.py), each model's rides one
campaign block as ``torsim study max-torque`` runs it (``run_campaign``: ``workers=2``, or
``scheduler=`` a cluster of ``dask scheduler`` + 2 × ``dask worker --nworkers 1 --nthreads
1``, benchmarks/cluster.py, warmed up as B3 warms it); local and Dask interleaved block by
block, into fresh databases compared row by row. ``torsim study max-torque`` itself refuses
fewer than 40 rides per model (every speed level's fit): the blocks are run by the runner it
calls. The overhead per task: 200 empty tasks submitted and gathered through the same
scheduler (``client.submit``), the wall time per task.

The estimate for W workers (``estimate``): the study runs its blocks of 50 rides one after
another, each block's rides spread over the workers, a barrier at its end; a block then lasts
about max(Σ its rides' run time / W + overhead per task × 50 / W, its longest ride), from the
per-ride run times of the measured N (their mean and longest, per model) — an estimate, not a
run on 16 or 64 workers.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from pathlib import Path

from benchmarks.b10_programme import programme_file
from benchmarks.cluster import Cluster, differences
from benchmarks.trees import current_tree

BLOCK = 50  # rides per block (torsim.studies.programme.BLOCK)
WARM = ("torsim.campaigns.runner", "torsim.run.simulation", "torsim.analysis.events")


def _block(programme, model: str, rides: int, workers=None, scheduler=None) -> dict:
    """One block of ``rides`` rides of ``model`` into a fresh database: wall time and the
    workers' run time per ride."""
    from torsim.campaigns.runner import run_campaign
    from torsim.campaigns.spec import expand_cases
    from torsim.db.store import Store

    spec = programme.block_spec(model, 0, rides)
    db = Path(tempfile.mkdtemp(prefix="torsim-b10-dask-")) / "b10.db"
    store, runs = Store(str(db), create=True), []
    start = time.perf_counter()
    report = run_campaign(
        spec,
        store,
        workers=workers,
        scheduler=scheduler,
        cases=expand_cases(spec),
        on_result=lambda r: runs.append(r["wall_time_s"]),
    )
    wall = time.perf_counter() - start
    assert report.done == rides, report
    return {"wall_s": wall, "run_s": runs, "db": db}


def overhead_per_task(address: str, tasks: int = 200) -> float:
    """Wall time [s] per empty task submitted and gathered through the scheduler."""
    from dask.distributed import Client

    with Client(address, timeout=60) as client:
        client.gather([client.submit(int, i, pure=False) for i in range(20)])  # warm
        start = time.perf_counter()
        client.gather([client.submit(int, i, pure=False) for i in range(tasks)])
        return (time.perf_counter() - start) / tasks


def estimate(run_s: dict[str, list[float]], overhead: float, workers: int, rides: int) -> dict:
    """Hours for ``rides`` rides per model on ``workers`` workers (module docstring)."""
    total = 0.0
    for times in run_s.values():
        mean, longest = statistics.fmean(times), max(times)
        blocks = math.ceil(rides / BLOCK)
        per_block = max(BLOCK * (mean + overhead) / workers, longest)
        total += blocks * per_block
    return {"hours": total / 3600.0, "rides_per_hour": 2 * rides / total * 3600.0}


def b10_dask(rides: int = 8, repeats: int = 2) -> dict:
    from torsim.studies.programme import load_programme

    tree = current_tree()
    folder = Path(tempfile.mkdtemp(prefix="torsim-b10-dask-"))
    programme = load_programme(str(programme_file(tree, "br120_loco", folder)))
    models = list(programme.contact_models)
    local: dict[str, list] = {m: [] for m in models}
    dask: dict[str, list] = {m: [] for m in models}
    with Cluster() as cluster:
        cluster.set_workers(2, WARM)
        overhead = overhead_per_task(cluster.address)
        for _ in range(repeats):  # local and Dask interleaved, block by block
            for m in models:
                local[m].append(_block(programme, m, rides, workers=2))
                dask[m].append(_block(programme, m, rides, scheduler=cluster.address))
    identical = all(
        not differences(a["db"], b["db"])
        for m in models
        for a, b in zip(local[m], dask[m], strict=True)
    )

    def side(blocks: dict[str, list]) -> dict:
        wall = [sum(b["wall_s"] for b in rep) for rep in zip(*blocks.values(), strict=True)]
        runs = {m: [t for b in blocks[m] for t in b["run_s"]] for m in models}
        return {
            "wall_s_median": statistics.median(wall),
            "rides_per_hour": rides * len(models) / statistics.median(wall) * 3600.0,
            "run_s_per_ride_mean": {m: statistics.fmean(runs[m]) for m in models},
            "runs": runs,
        }

    out = {"rides_per_model": rides, "repeats": repeats, "local_2": side(local)}
    out["dask_2"] = side(dask)
    out["dask_over_local_wall"] = out["dask_2"]["wall_s_median"] / out["local_2"]["wall_s_median"]
    out["identical"] = identical
    out["scheduler_overhead_per_task_s"] = overhead
    basis = out["dask_2"]["runs"]
    out["estimate_1000_rides_per_model"] = {
        str(w): estimate(basis, overhead, w, 1000) for w in (2, 16, 64)
    }
    out["estimate_basis"] = (
        f"per-ride run times of the measured {rides} rides per model on the Dask workers "
        "(mean and longest per model), blocks of 50 rides one after another with a barrier at "
        "each end, the measured overhead per task; an estimate, not a run on 16 or 64 workers"
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rides", type=int, default=8, help="rides per contact model")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="JSON file to write")
    args = parser.parse_args()
    result = b10_dask(args.rides, args.repeats)
    for key in ("local_2", "dask_2"):
        result[key].pop("runs")
    text = json.dumps(result, indent=2, default=str)
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main()
