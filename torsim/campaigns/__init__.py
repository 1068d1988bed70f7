"""Parameterised campaigns that mirror torsional test rides; results land in the store."""

from __future__ import annotations

from collections.abc import Iterable

from torsim.errors import TorsimInputError
from torsim.plugins import CONTACT_LAWS, CONTROLLERS
from torsim.plugins.registry import script_only

# the smallest --worker-memory: a forked worker starts at ~0.6 GiB of address space (the
# parent's imports), so less than this fails every case at once
MIN_WORKER_MEMORY = 256 << 20


def worker_count(workers: int | None) -> int:
    """The local worker processes a campaign runs on: ``workers``, default the number of
    cores."""
    import os

    return workers or os.cpu_count() or 1


def check_worker_options(
    workers: int | None, worker_memory: int | None, scheduler: str | None, shown: str = ""
) -> None:
    """Refuse what cannot run: fewer than one worker, a memory cap [bytes] with a Dask
    scheduler (a Dask worker's memory is its own) or below ``MIN_WORKER_MEMORY``. Called by
    the command line before it opens anything and by ``run_campaign`` for API callers;
    ``shown``: the cap as the user wrote it, for the message."""
    if workers is not None and workers < 1:
        raise TorsimInputError(f"must be at least 1, got {workers}", source="--workers")
    if worker_memory is not None and scheduler:
        raise TorsimInputError(
            "caps local worker processes; a Dask worker's memory is its own "
            "(dask worker --memory-limit)",
            source="--worker-memory",
        )
    if worker_memory is not None and worker_memory < MIN_WORKER_MEMORY:
        got = shown or f"{worker_memory} bytes"
        raise TorsimInputError(
            f"must be at least {MIN_WORKER_MEMORY >> 20} MiB, got {got}",
            source="--worker-memory",
        )


def check_reach_workers(
    vehicles: Iterable[dict], workers: int | None, scheduler: str | None
) -> None:
    """Refuse a campaign on more than one process (``workers`` > 1, default the number of
    cores, or a Dask ``scheduler``) whose vehicles name a law or controller registered only in
    this script: the workers would not know it. One line: what, where, and how to fix it."""
    if scheduler is None and worker_count(workers) <= 1:
        return
    for vehicle in vehicles:
        for what, name, key in script_only(vehicle):
            group = CONTACT_LAWS if what == "contact law" else CONTROLLERS
            where = (
                "the workers of the Dask cluster"
                if scheduler
                else f"the campaign's {worker_count(workers)} worker processes"
            )
            raise TorsimInputError(
                f"the {what} '{name}' is registered only in this script; {where} do not know "
                f"it: make it a plug-in (an entry point "
                f'[project.entry-points."{group}"] {name} = "module:object" in an installed '
                "package) or run with --workers 1",
                source="campaign",
                key=key,
            )
