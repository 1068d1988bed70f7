"""Campaign definitions: a base scenario and vehicle, and the parameters to vary.

A campaign is a TOML file (built-in ones in ``torsim/campaigns/builtin/``)::

    name = "wet_intervals"
    description = "..."
    scenario = "wet_ride"          # built-in scenario name or TOML path
    vehicle = "br120"              # shipped vehicle name or TOML path
    metrics = ["summary", "events"]

    [set]                          # overrides applied to every case
    "vehicle.contact.condition" = "dry"

    [grid]                         # the product of these lists is the set of cases
    "scenario.initial_speed_kmh" = [10, 20, 40, 60]
    "scenario.spraying.wet_length" = { start = 4.0, stop = 8.0, step = 4.0 }   # inclusive

or, instead of ``[grid]``, an explicit list of cases: ``[[cases]]`` tables of the same keys.
Every key is a dotted path into the vehicle (``vehicle.…``) or scenario (``scenario.…``) tree.
Each case is identified by the SHA-256 of its full parameter tree (vehicle + scenario).

Overrides of a run (``torsim campaign run NAME --set KEY=VALUE``, :func:`with_run_overrides`)
apply to every case after ``[set]`` and are not part of the stored definition: they change
each case's parameter tree, hence its hash, so the same campaign run with and without them
holds two sets of cases side by side, each resumable. Each run records them among its varied
values (``params``), where :func:`override_finder` finds them again.
A range of integers (``{ start = 1, stop = 5, step = 1 }``) gives integers, any other range floats.

Every case is checked before anything runs or is stored (:func:`expand_cases`): its parameter
trees are validated and a simulation is set up for it (conditions resolved, the controller
built, the step checked against the controller's sample time), so a grid holding a case that
cannot run is refused as a whole. A campaign may hold at most ``MAX_CASES`` cases; the count
is the product of the grid's lengths, computed before anything is expanded.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import Discriminator, Field, PrivateAttr, Tag, field_validator, model_validator

from torsim.config.parameters import (
    _Strict,
    load_toml,
    load_vehicle,
    named_toml,
    names_in,
    stable_hash,
    with_overrides,
)
from torsim.errors import TorsimInputError
from torsim.files import files_relative_to

BUILTIN_DIR = Path(__file__).parent / "builtin"
METRICS = ("summary", "events")
# 100 000 cases of ~1–2 s each are a day on a 2-core machine: beyond that, split the campaign
MAX_CASES = 100_000


class Range(_Strict):
    """An inclusive range ``start, start + step, … ≤ stop``."""

    start: int | float = Field(description="first value")
    stop: int | float = Field(description="last value, inclusive")
    step: int | float = Field(gt=0, description="increment, > 0")

    def count(self) -> int:
        """Number of values, computed without building them."""
        n = (self.stop - self.start) / self.step  # may overflow to inf for a tiny step
        return int(math.floor(min(n, 1e300) + 1e-9)) + 1

    def values(self) -> list[float] | list[int]:
        n = self.count()
        if n < 1:
            raise ValueError(f"empty range {self.start} … {self.stop}")
        if n > MAX_CASES:
            raise ValueError(f"range of {n} values, more than the limit of {MAX_CASES} cases")
        if all(isinstance(v, int) for v in (self.start, self.stop, self.step)):
            return [self.start + k * self.step for k in range(n)]
        return [round(self.start + k * self.step, 12) for k in range(n)]


def _grid_kind(value: Any) -> str:
    return "range" if isinstance(value, dict | Range) else "list"


# a table is a Range, anything else a list of values (one error message, not one per member)
GridValue = Annotated[
    Annotated[list[Any], Tag("list")] | Annotated[Range, Tag("range")], Discriminator(_grid_kind)
]


class CampaignSpec(_Strict):
    """A validated campaign definition (see :mod:`torsim.campaigns.spec`).

    Attributes
    ----------
    name : str
        The campaign's name in the database.
    scenario, vehicle : str
        The scenario and vehicle (names or files) every case starts from.
    metrics : list of str
        What each case stores: ``summary`` and/or ``events``.
    set : dict
        Dotted overrides for every case (``"vehicle.contact.law" = "fastsim"``).
    grid : dict
        Dotted keys and their values (a list or ``{start, stop, step}``, inclusive); the
        cases are their product.
    cases : list of dict
        Explicit cases instead of a grid.
    """

    name: str = Field(min_length=1, max_length=200)
    description: str = ""
    scenario: str
    vehicle: str = "br120"
    metrics: list[str] = Field(default_factory=lambda: list(METRICS))
    set: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, GridValue] = Field(default_factory=dict)
    cases: list[dict[str, Any]] = Field(default_factory=list)
    _source: str = PrivateAttr("")  # the file it was read from, for messages
    # a run's --set overrides (dotted keys with their tree's prefix): not in the definition
    _overrides: dict[str, Any] = PrivateAttr(default_factory=dict)

    @field_validator("metrics")
    @classmethod
    def _known_metrics(cls, value: list[str]) -> list[str]:
        unknown = set(value) - set(METRICS)
        if unknown:
            raise ValueError(f"unknown metrics {sorted(unknown)}; expected some of {METRICS}")
        return value

    @model_validator(mode="after")
    def _one_source(self) -> CampaignSpec:
        if self.grid and self.cases:
            raise ValueError("give either [grid] or [[cases]], not both")
        if not self.grid and not self.cases:
            raise ValueError("the campaign varies nothing: [grid] and [[cases]] are empty")
        count = 1
        for key, value in self.grid.items():
            n = value.count() if isinstance(value, Range) else len(value)
            if n < 1:
                raise ValueError(f"grid.{key} is empty")
            count *= n
        count = max(count, len(self.cases))
        if count > MAX_CASES:
            raise ValueError(
                f"the campaign has {count:.3g} cases, more than the limit of {MAX_CASES}; "
                "split it into smaller campaigns"
            )
        for key in [*self.set, *self.grid, *(k for c in self.cases for k in c)]:
            if not key.startswith(("vehicle.", "scenario.")):
                raise ValueError(f"key '{key}' must start with 'vehicle.' or 'scenario.'")
        return self

    @property
    def overrides(self) -> dict[str, Any]:
        """A run's ``--set`` overrides of every case (:func:`with_run_overrides`; {} if none)."""
        return dict(self._overrides)

    def varied_keys(self) -> frozenset[str]:
        """The dotted keys the cases vary (the grid's, or those of the explicit cases)."""
        return _varied_keys(self.grid, self.cases)

    def case_overrides(self) -> list[dict[str, Any]]:
        """The varied values of every case, in order (dotted keys)."""
        if self.cases:
            return [dict(c) for c in self.cases]
        keys = list(self.grid)
        lists = [v.values() if isinstance(v, Range) else list(v) for v in self.grid.values()]
        return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*lists)]


@dataclass
class Case:
    """One run of a campaign: what is varied, the full parameter trees and their hash."""

    index: int
    params: dict[str, Any]  # the varied values (dotted keys)
    vehicle: dict  # full vehicle tree (JSON-able)
    scenario: dict  # full scenario tree (JSON-able)
    param_hash: str


def campaign_path(name_or_path: str) -> Path:
    """A built-in campaign name or a TOML file path."""
    return named_toml(name_or_path, BUILTIN_DIR, "campaign", "campaign")


def builtin_campaigns() -> list[str]:
    return names_in(BUILTIN_DIR)


def load_campaign(name_or_path: str) -> CampaignSpec:
    """Load and validate a campaign definition.

    Parameters
    ----------
    name_or_path : str
        A built-in campaign's name (``adhesion_drop``, ``wet_intervals``, ...; ``torsim
        campaign list``) or the path of a campaign TOML file.

    Returns
    -------
    CampaignSpec
        The definition: vehicle, scenario, ``[set]`` overrides, ``[grid]`` or ``[[cases]]``.
        Its cases are checked when it is run (:func:`torsim.run_campaign`).

    Raises
    ------
    TorsimInputError
        An unknown built-in name (the message lists the built-in ones), or what
        ``config.parameters.load_toml`` refuses in the file.
    """
    path = campaign_path(name_or_path)
    spec = load_toml(CampaignSpec, path)
    spec._source = str(path)
    return spec


def _case_error(spec: CampaignSpec, index: int, varied: dict, tree: str, exc: TorsimInputError):
    """One message for a case that cannot run: the campaign file, the case, the key, why."""
    where = ": ".join(p for p in (tree, exc.key, exc.detail) if p)
    return TorsimInputError(f"case {index} {varied}: {where}", source=spec._source or spec.name)


def expand_cases(spec: CampaignSpec, check_runnable: bool = True) -> list[Case]:
    """Every case with its full, validated parameter trees. Bad keys fail here, before any run.

    With ``check_runnable`` each case's simulation is also set up (not run), so that a case
    that cannot start — an unknown condition or controller, a step that does not divide the
    controller's sample time, overlapping sections — refuses the campaign before anything is
    stored (~2 ms per case)."""
    from torsim.config.scenario import load_scenario  # here: numpy only where cases are built

    if check_runnable:
        from torsim.run.simulation import Simulation  # here: Exudyn and scipy only when needed
    base_vehicle = load_vehicle(spec.vehicle)
    base_scenario = load_scenario(spec.scenario)
    cases = []
    for index, varied in enumerate(spec.case_overrides()):
        values = {**spec.set, **varied, **spec._overrides}
        veh_over = {
            k.removeprefix("vehicle."): v for k, v in values.items() if k.startswith("vehicle.")
        }
        sc_over = {
            k.removeprefix("scenario."): v for k, v in values.items() if k.startswith("scenario.")
        }
        try:
            with files_relative_to(Path(spec._source).parent if spec._source else Path.cwd()):
                vehicle = with_overrides(base_vehicle, veh_over) if veh_over else base_vehicle
        except TorsimInputError as exc:
            raise _case_error(spec, index, varied, "vehicle", exc) from None
        try:
            scenario = with_overrides(base_scenario, sc_over, "scenario", key_source="scenario")
        except TorsimInputError as exc:
            raise _case_error(spec, index, varied, "scenario", exc) from None
        if check_runnable:
            try:
                Simulation(vehicle, scenario)
            except TorsimInputError as exc:
                raise _case_error(spec, index, varied, "", exc) from None
        v_dump, s_dump = vehicle.model_dump(mode="json"), scenario.model_dump(mode="json")
        cases.append(
            Case(
                index=index,
                params={**varied, **spec._overrides},  # a run's overrides recorded with it
                vehicle=v_dump,
                scenario=s_dump,
                param_hash=stable_hash({"vehicle": v_dump, "scenario": s_dump}),
            )
        )
    hashes = [c.param_hash for c in cases]
    if len(set(hashes)) != len(hashes):
        raise TorsimInputError(
            "two cases have the same parameters", source=spec._source or spec.name
        )
    return cases


def with_run_overrides(spec: CampaignSpec, items: list[tuple[str, Any]]) -> CampaignSpec:
    """``spec`` with a run's ``--set`` overrides for every case (a copy; see the module doc).

    ``items`` are ``(dotted key, value)`` pairs as ``torsim simulate --set`` takes them: a key
    ``scenario.…`` sets the scenario, ``vehicle.…`` or a bare key (``contact.transient``) the
    vehicle. Each is checked against the campaign's vehicle and scenario as ``simulate --set``
    checks it (an unknown key or a bad value names ``--set``); a key the campaign varies is
    refused (every case would be the same).
    """
    from torsim.config.scenario import load_scenario

    overrides: dict[str, Any] = {}
    for key, value in items:
        full = key if key.startswith(("vehicle.", "scenario.")) else f"vehicle.{key}"
        if full in spec.varied_keys():
            raise TorsimInputError(
                f"the campaign varies '{full}' from case to case; an override would make "
                "every case the same",
                source="--set",
                key=key,
            )
        overrides[full] = value
    vehicle = {
        k.removeprefix("vehicle."): v for k, v in overrides.items() if k.startswith("vehicle.")
    }
    scenario = {
        k.removeprefix("scenario."): v for k, v in overrides.items() if k.startswith("scenario.")
    }
    if vehicle:  # checked on the campaign's own vehicle, the grid's values come later
        with files_relative_to(Path(spec._source).parent if spec._source else Path.cwd()):
            with_overrides(load_vehicle(spec.vehicle), vehicle, f"{spec.vehicle} with --set")
    if scenario:
        with_overrides(load_scenario(spec.scenario), scenario, f"{spec.scenario} with --set")
    copy = spec.model_copy()
    copy._source, copy._overrides = spec._source, overrides
    return copy


def override_finder(definition: dict | None) -> Callable[[dict[str, Any]], dict[str, Any]]:
    """For a campaign's stored ``definition``: a function giving the ``--set`` overrides a run
    was made with from its varied values (``params``) — the keys the definition does not vary.
    A measured ride's campaign (``{"origin": "measured"}``: params of the file, not of a grid)
    has none."""
    if not definition or definition.get("origin") == "measured":
        return lambda params: {}
    # from the stored dict as it is: a definition stored by an older torsim need not validate
    varied = _varied_keys(definition.get("grid") or {}, definition.get("cases") or [])
    return lambda params: {k: v for k, v in params.items() if k not in varied}


def _varied_keys(grid: dict, cases: list[dict]) -> frozenset[str]:
    return frozenset(grid) | {k for c in cases for k in c}


def overrides_text(overrides: dict[str, Any]) -> str:
    """``{"vehicle.contact.transient": True}`` → ``vehicle.contact.transient=true`` (as
    typed after ``--set``; several joined by spaces); "" for none."""
    import json

    return " ".join(
        f"{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in sorted(overrides.items())
    )
