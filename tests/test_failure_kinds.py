"""Failed cases of two kinds (issue 36): an outside reason (a dead worker, the memory cap) runs
again on a plain rerun, a case's own physics only with ``retry_failed``; memory errors from
every layer are one kind, naming the cap."""

from __future__ import annotations

import pytest

from torsim.campaigns.runner import _out_of_memory, run_campaign
from torsim.campaigns.spec import CampaignSpec, expand_cases
from torsim.db.store import Store
from torsim.errors import SimulationFailed, failed_outside

from .inprocess import invoke

# a case that diverges by its physics: 1 MNm on the rotor, 40 times what the rail can take
RUNS_AWAY = {"vehicle.control.kind": "constant_torque", "vehicle.control.torque": 1e6}
SPEC = {"name": "kinds", "scenario": "adhesion_step", "set": {"scenario.duration": 0.2}}
SPEC["cases"] = [{"scenario.adhesion_drop": 0.3}, RUNS_AWAY]


def _numpy_memory_error() -> BaseException:
    """What pybind11 makes of numpy's _ArrayMemoryError returned by a user function."""
    return TypeError(
        "Unable to convert function return value to a Python type! The signature was "
        "(...) -> numpy._core._exceptions._ArrayMemoryError"
    )


def _wrapped_memory_error() -> BaseException:
    try:
        try:
            raise MemoryError()
        except MemoryError as inner:
            raise SimulationFailed("the solver stopped") from inner
    except SimulationFailed as outer:
        return outer


@pytest.mark.parametrize(
    "exc, memory",
    [
        (MemoryError(), True),
        (_numpy_memory_error(), True),
        (SimulationFailed("Exudyn: MatrixBase::Allocation failed"), True),
        (RuntimeError("std::bad_alloc"), True),
        (ImportError("libx.so: failed to map segment from shared object"), True),
        (_wrapped_memory_error(), True),
        (SimulationFailed("left wheel ran away at t = 0.3 s"), False),
        (TypeError("unsupported operand"), False),
    ],
)
def test_a_refused_allocation_is_a_memory_error_whatever_layer_raised_it(exc, memory):
    assert _out_of_memory(exc) is memory


def test_the_kinds_of_stored_errors():
    assert failed_outside("WorkerDied: its worker process was killed by SIGKILL")
    assert failed_outside("MemoryError: the case needs more memory (--worker-memory 256 MiB)")
    assert not failed_outside("SimulationFailed: left wheel ran away at t = 0.2 s")
    assert not failed_outside(None)


def test_outside_failures_run_again_own_ones_only_when_asked(tmp_path):
    """A stored WorkerDied case is run again by a plain rerun and its row replaced; a case
    that diverged stays failed on a plain rerun and runs again with retry_failed."""
    spec = CampaignSpec.model_validate(SPEC)
    db = str(tmp_path / "kinds.db")
    store = Store(db)
    report = run_campaign(spec, store, workers=1)
    assert (report.done, report.failed) == (1, 1)
    # the good case as if its worker had been killed twice: stored failed, outside reason
    ok = expand_cases(spec)[0]
    with store.engine.begin() as conn:
        conn.exec_driver_sql(
            "update runs set status = 'failed', error = 'WorkerDied: killed by SIGKILL' "
            "where param_hash = ?",
            (ok.param_hash,),
        )
    assert store.failure_kinds("kinds") == {"outside": 1, "own": 1}
    status = invoke("campaign", "status", "kinds", "--db", db, "--json")
    assert '"failed_outside": 1' in status.stdout and '"failed_own": 1' in status.stdout

    again = run_campaign(spec, Store(db), workers=1)  # plain rerun: only the dead worker's
    assert (again.skipped, again.done, again.failed) == (1, 1, 0)
    runs = store.runs("kinds")
    assert len(runs) == 2 and sorted(runs["status"]) == ["done", "failed"]
    assert store.failure_kinds("kinds") == {"outside": 0, "own": 1}

    plain = run_campaign(spec, Store(db), workers=1)
    assert (plain.skipped, plain.done, plain.failed) == (2, 0, 0)  # the diverged one stays
    retried = run_campaign(spec, Store(db), workers=1, retry_failed=True)
    assert (retried.skipped, retried.failed) == (1, 1)  # run again, and diverged again
    runs = store.runs("kinds")
    assert len(runs) == 2 and "ran away" in runs.loc[runs["status"] == "failed", "error"].iloc[0]
