"""The one registry of names a vehicle file may write: contact laws and controllers.

A name stands for an object — a contact-law factory ``(patch, condition, contact) -> law``, or
a controller factory, or a tuple ``(factory, parameter model)`` of a controller that owns a
``[control.params.<kind>]`` block. Three kinds of names, found in this order:

* **registered in this process** by :func:`torsim.register_contact_law` or
  :func:`torsim.register_controller` (a script's own);
* **built in**: declared here as ``"module:object"`` strings and imported on first use, the
  way an installed package's entry point is — so the configuration layer (torsim/config/)
  checks a name, and fills a controller's block, without importing the model or the control
  layer above it (docs/internals.md, "Imports point down");
* **from an installed package's entry point** of the group (:mod:`torsim.plugins`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from importlib import import_module
from typing import Any

from torsim.plugins import CONTACT_LAWS, CONTROLLERS, WHAT, load, names

Declaration = str | tuple[str, ...]  # "module:object", or a tuple of them (factory, params)


def _imported(declaration: Declaration) -> Any:
    """The object a declaration names (a tuple of them for a tuple)."""
    if isinstance(declaration, tuple):
        return tuple(_imported(d) for d in declaration)
    module, _, name = declaration.partition(":")
    return getattr(import_module(module), name)


class Registry:
    """Names → objects of one entry-point group (``torsim.contact_laws``,
    ``torsim.controllers``): a script's registrations, the built-ins, the installed plug-ins.

    Parameters
    ----------
    group : str
        The entry-point group (:data:`torsim.plugins.CONTACT_LAWS` or ``CONTROLLERS``).
    builtin : mapping of str to declaration
        The built-in names and where their objects are (``"module:object"``).
    """

    def __init__(self, group: str, builtin: Mapping[str, Declaration]) -> None:
        self.group = group
        self.what = WHAT[group]
        self.builtin = dict(builtin)
        self.objects: dict[str, Any] = {}  # every name looked up or registered, with its object
        self.from_plugin: set[str] = set()

    def register(self, name: str, obj: Any) -> None:
        """Make ``name`` stand for ``obj`` in this process (a built-in's name as well)."""
        self.objects[name] = obj
        self.from_plugin.discard(name)

    def lookup(self, name: str) -> Any | None:
        """The object of ``name`` — registered, else built in, else an installed plug-in's
        (imported now, once) — or None."""
        if name not in self.objects:
            if name in self.builtin:
                self.objects[name] = _imported(self.builtin[name])
            else:
                obj = load(self.group, name)
                if obj is not None:
                    self.objects[name] = obj
                    self.from_plugin.add(name)
        return self.objects.get(name)

    def loaded(self) -> dict[str, Any]:
        """Every built-in name with its object, and every other name looked up so far."""
        for name in self.builtin:
            self.lookup(name)
        return dict(self.objects)

    def names(self) -> list[str]:
        """Every known name: registered, built in, declared by installed plug-ins."""
        return sorted(set(self.objects) | set(self.builtin) | set(names(self.group)))

    def in_script(self, name: str) -> bool:
        """Whether ``name`` was registered by a call in this process — neither built in nor
        from an entry point — which other processes (a campaign's workers) do not know."""
        return name in self.objects and name not in self.builtin and name not in self.from_plugin

    def check(self, name: str) -> str:
        """``name`` if it is known, else a ValueError naming the known ones (a vehicle's
        validation reports it under its key)."""
        if self.lookup(name) is None:
            raise ValueError(f"unknown {self.what} '{name}'; expected one of {self.names()}")
        return name


_LAWS = "torsim.model.contact.laws"
CONTACT_LAW_REGISTRY = Registry(
    CONTACT_LAWS,
    {"polach": f"{_LAWS}:_polach", "fastsim": f"{_LAWS}:_fastsim", "kalker": f"{_LAWS}:_kalker"},
)
_SLIP, _PROTECTION, _FMU = "torsim.control.slip", "torsim.control.protection", "torsim.control.fmu"
CONTROLLER_REGISTRY = Registry(
    CONTROLLERS,
    {
        "schwartz": f"{_SLIP}:schwartz_factory",
        "constant_torque": f"{_SLIP}:constant_torque_factory",
        "open_loop": f"{_SLIP}:open_loop_factory",
        "speed_hold": f"{_SLIP}:speed_hold_factory",
        "vibration_protection": (
            f"{_PROTECTION}:protection_factory",
            f"{_PROTECTION}:ProtectionParams",
        ),
        "fmu": (f"{_FMU}:fmu_factory", f"{_FMU}:FmuParams"),  # fmpy imported only when used
    },
)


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
    registry = {CONTACT_LAWS: CONTACT_LAW_REGISTRY, CONTROLLERS: CONTROLLER_REGISTRY}
    return [
        (WHAT[group], name, key)
        for group, name, key in _named(vehicle)
        if registry[group].in_script(name)
    ]
