"""Plug-ins: contact laws and controllers that installed packages provide, found by every process.

A name registered with :func:`torsim.register_contact_law` or :func:`torsim.register_controller`
exists only in the process whose script made the call. A campaign's workers — processes of a
pool, or the workers of a Dask cluster on other machines — validate each case's vehicle again
and build its law and controller themselves; they never ran that script. A package that
declares its objects as entry points (the :mod:`importlib.metadata` mechanism of pytest,
Sphinx, pvlib) is found by every process in which it is installed::

    # pyproject.toml of the package that provides them
    [project.entry-points."torsim.contact_laws"]
    tanh = "my_laws:TanhLaw"           # a factory (patch, condition, contact) -> law

    [project.entry-points."torsim.controllers"]
    mine = "my_control:factory"        # factory(vehicle, scenario), or (factory, ParamsModel)

An entry point is loaded the first time its name is looked up (a vehicle naming it is
validated, or a run builds it), not when torsim is imported. A plug-in controller's parameter
block ``[control.params.<kind>]`` is validated when given; its defaults are not filled into
vehicles that do not give it (they apply when the controller is built), so that a vehicle's
tree — and its parameter hash — does not depend on which plug-ins a process has loaded.

:func:`check_reach_workers` refuses a campaign on more than one process whose vehicles name a
law or controller registered in the script only, with one line saying how to make it a
plug-in.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Iterator
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from torsim.errors import TorsimInputError

CONTACT_LAWS = "torsim.contact_laws"  # entry-point group of contact-law factories
CONTROLLERS = "torsim.controllers"  # entry-point group of controller factories
WHAT = {CONTACT_LAWS: "contact law", CONTROLLERS: "controller"}

_loaded: dict[str, dict[str, Any]] = {CONTACT_LAWS: {}, CONTROLLERS: {}}


@functools.cache
def _entry_points(group: str) -> dict[str, EntryPoint]:
    """The installed entry points of ``group`` by name (the first of a duplicated name).
    Read once per process: scanning the installed distributions costs milliseconds, and a
    vehicle's validation asks for the controllers' names every time."""
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=group):
        found.setdefault(ep.name, ep)
    return found


def names(group: str) -> list[str]:
    """The names installed packages declare in ``group`` (nothing is loaded)."""
    return sorted(_entry_points(group))


def load(group: str, name: str) -> Any | None:
    """The object the entry point ``name`` of ``group`` names, loaded once; None if no
    installed package declares it. A plug-in that fails to import is a
    :class:`~torsim.errors.TorsimInputError` naming the entry point and the error."""
    if name in _loaded[group]:
        return _loaded[group][name]
    ep = _entry_points(group).get(name)
    if ep is None:
        return None
    try:
        obj = ep.load()
    except Exception as exc:  # the plug-in's own import failed: say which and why
        raise TorsimInputError(
            f"the {WHAT[group]} plug-in '{name}' ({ep.value}) could not be loaded: "
            f"{type(exc).__name__}: {exc}",
            source=f"entry point {group}",
        ) from None
    _loaded[group][name] = obj
    return obj


def load_all(group: str) -> dict[str, Any]:
    """Every entry point of ``group``, loaded: name → object."""
    return {name: load(group, name) for name in names(group)}


def is_plugin(group: str, name: str, obj: Any) -> bool:
    """Whether ``obj`` registered as ``name`` came from an entry point of ``group``."""
    return name in _loaded[group] and _loaded[group][name] is obj


def _named(tree: Any, path: tuple[str, ...] = ()) -> Iterator[tuple[str, str, str]]:
    """(group, name, dotted key) of every contact law and controller a vehicle tree names:
    the ``law`` of a ``contact`` block and the ``kind`` (or a wrapper's ``inner``) of a
    ``control`` block, wherever they are in the tree (one wheelset or a whole locomotive)."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            here = (*path, str(key))
            if isinstance(value, str):
                if key == "law" and "contact" in path:
                    yield CONTACT_LAWS, value, ".".join(here)
                elif key in ("kind", "inner") and "control" in path:
                    yield CONTROLLERS, value, ".".join(here)
            else:
                yield from _named(value, here)
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            yield from _named(value, (*path, str(i)))


def script_only(vehicle: dict) -> list[tuple[str, str, str]]:
    """(what, name, key) of each law and controller the vehicle tree names that is registered
    in this process only — neither built into torsim nor provided by an entry point."""
    from torsim.control.base import registered_in_script as controller_in_script
    from torsim.model.contact.laws import registered_in_script as law_in_script

    in_script = {CONTACT_LAWS: law_in_script, CONTROLLERS: controller_in_script}
    return [
        (WHAT[group], name, key) for group, name, key in _named(vehicle) if in_script[group](name)
    ]


def check_reach_workers(
    vehicles: Iterable[dict], workers: int | None, scheduler: str | None
) -> None:
    """Refuse a campaign on more than one process (``workers`` > 1, default the number of
    cores, or a Dask ``scheduler``) whose vehicles name a law or controller registered only in
    this script: the workers would not know it. One line: what, where, and how to fix it."""
    from torsim.campaigns import worker_count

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
