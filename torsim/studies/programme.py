"""A test-ride programme as a random experiment: N rides drawn, seeded, from stated distributions.

A programme is a TOML file (shipped: ``torsim/campaigns/programmes/``) naming a base scenario
and vehicle, overrides every ride shares (``[set]``), the contact models it runs under
(``[contact_models]``: each a set of overrides; every ride is run under each, with the same
drawn values — common random numbers, so the models' difference is not sampling noise) and
the distributions of the varied parameters (``[draws]``, in file order)::

    name = "max_torque"
    scenario = "wet_ride"
    vehicle = "br120"
    rides = 400                    # default N
    seed = 2026

    [set]
    "scenario.spraying.count" = 2

    [contact_models]
    steady = { "vehicle.contact.transient" = false }
    transient = { "vehicle.contact.transient" = true }

    [draws]
    "scenario.initial_speed_kmh" = { dist = "cycle", values = [10.0, 20.0], scatter = 0.05 }
    "scenario.spraying.wetness.left" = { dist = "uniform", low = 0.25, high = 1.0 }
    "scenario.spraying.wetness.right" = { dist = "uniform", low = 0.3, high = 0.7,
        times = "scenario.spraying.wetness.left", probability = 0.5 }   # (one line in TOML)

Distributions (:class:`Draw`): ``uniform`` (low, high), ``normal`` (mean, sd, truncated to
[low, high] where given, by the inverse CDF of a uniform draw), ``choice`` (values, optional
weights), ``cycle`` (values taken in turn: ride i gets ``values[i % n]`` — a stratified
design, equal rides per level) and ``integers`` (low ≤ k ≤ high, e.g. a scatter's seed).
Options for every kind: ``scatter`` (the value times 1 + U(−scatter, scatter)), ``times`` (the
value times an earlier key's drawn value), ``probability`` (the key is set only with this
probability, else left at the base value), ``round`` (decimals kept, default 6).

Ride i draws from ``numpy.random.default_rng([seed, i])``, each key a fixed number of draws, so
ride i is the same ride whatever N is and whichever rides ran before it. The drawn values are
the case's parameters (``runs.params``, ``run_parameters``): every ride's draws are stored.

The rides are stored as campaigns of at most ``BLOCK`` rides each,
``<name>.s<seed>.<model>.r<first>-<last>`` (a campaign name is bound to its definition); a
larger N reuses every block already stored, full or not, and runs only the rides beyond them
(:meth:`Programme.blocks`: 20 → 40 rides runs 20); each block runs on the existing campaign
runner — resumable by case, local workers or a Dask cluster.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np
from pydantic import Field, PrivateAttr, model_validator

from torsim.config.parameters import _Strict, load_toml, named_toml, names_in, validate
from torsim.errors import TorsimInputError

PROGRAMME_DIR = Path(__file__).parent.parent / "campaigns" / "programmes"
BLOCK = 50  # rides per stored campaign: small enough that a larger N reuses almost everything
MAX_RIDES = 100_000  # the campaign runner's limit on cases, per contact model


_T = TypeVar("_T")


def _given(value: _T | None, key: str) -> _T:
    """A field :meth:`Draw._complete` requires for the distribution (so never ``None`` there)."""
    if value is None:
        raise ValueError(f"the distribution needs {key}")
    return value


class Draw(_Strict):
    """The distribution of one varied parameter (see module docstring)."""

    dist: Literal["uniform", "normal", "choice", "cycle", "integers"]
    low: float | None = Field(None, description="uniform/integers: lower bound; normal: truncation")
    high: float | None = Field(
        None, description="uniform/integers: upper bound; normal: truncation"
    )
    mean: float | None = Field(None, description="normal: mean")
    sd: float | None = Field(None, ge=0, description="normal: standard deviation, ≥ 0")
    values: list[Any] | None = Field(None, min_length=1, description="choice/cycle: the values")
    weights: list[float] | None = Field(None, description="choice: probabilities (normalised)")
    scatter: float = Field(0.0, ge=0, le=1, description="relative uniform scatter, ≥ 0 [-]")
    times: str | None = Field(None, description="multiply by this earlier key's drawn value")
    probability: float = Field(1.0, ge=0, le=1, description="probability the key is set [-]")
    round: int = Field(6, ge=0, le=15, description="decimals kept")

    @model_validator(mode="after")
    def _complete(self) -> Draw:
        need = {
            "uniform": ("low", "high"),
            "integers": ("low", "high"),
            "normal": ("mean", "sd"),
            "choice": ("values",),
            "cycle": ("values",),
        }[self.dist]
        missing = [k for k in need if getattr(self, k) is None]
        if missing:
            raise ValueError(f"{self.dist} needs {', '.join(missing)}")
        if self.low is not None and self.high is not None and self.high < self.low:
            raise ValueError(
                f"negative width: high ({self.high}) is below low ({self.low}); expected high ≥ low"
            )
        if self.weights is not None:
            if self.values is None or len(self.weights) != len(self.values):
                raise ValueError("weights must have one entry per value")
            if any(w < 0 for w in self.weights) or sum(self.weights) <= 0:
                raise ValueError("weights must be ≥ 0 and not all 0")
        return self

    def sample(self, rng: np.random.Generator, ride: int, drawn: dict[str, Any]) -> Any:
        """One value for ride ``ride``; ``None`` where ``probability`` leaves the key unset.
        Always the same number of draws from ``rng`` (three), whatever the branch."""
        u_main, u_scatter, u_set = rng.random(3)
        if self.dist == "uniform":
            low, high = _given(self.low, "low"), _given(self.high, "high")
            value = low + (high - low) * u_main
        elif self.dist == "integers":
            low, high = _given(self.low, "low"), _given(self.high, "high")
            value = int(math.floor(low + (high - low + 1) * u_main))
            value = min(value, int(high))
        elif self.dist == "normal":
            from scipy.stats import truncnorm

            mean, sd = _given(self.mean, "mean"), _given(self.sd, "sd")
            if sd == 0:
                value = mean
            else:
                a = -np.inf if self.low is None else (self.low - mean) / sd
                b = np.inf if self.high is None else (self.high - mean) / sd
                value = float(truncnorm.ppf(u_main, a, b, loc=mean, scale=sd))
        elif self.dist == "cycle":
            values = _given(self.values, "values")
            value = values[ride % len(values)]
        else:  # choice
            values = _given(self.values, "values")
            p = np.ones(len(values)) if self.weights is None else np.asarray(self.weights)
            cdf = np.cumsum(p / p.sum())
            value = values[min(int(np.searchsorted(cdf, u_main, side="right")), len(cdf) - 1)]
        if self.scatter:
            value = value * (1.0 + self.scatter * (2.0 * u_scatter - 1.0))
        if self.times is not None:
            value = value * drawn[self.times]
        if u_set >= self.probability:
            return None
        if isinstance(value, float | np.floating):
            return round(float(value), self.round)  # plain floats: the parameters are JSON
        if isinstance(value, np.integer):
            return int(value)
        return value


class Programme(_Strict):
    """A validated programme definition (see module docstring)."""

    name: str = Field(min_length=1, max_length=150, pattern=r"^[A-Za-z0-9_\-]+$")
    description: str = ""
    scenario: str
    vehicle: str = "br120"
    rides: int = Field(400, ge=1, le=MAX_RIDES, description="number of rides N, ≥ 1")
    seed: int = Field(0, ge=0, description="seed of the draws")
    set: dict[str, Any] = Field(default_factory=dict)
    contact_models: dict[str, dict[str, Any]] = Field(
        default_factory=lambda: {
            "steady": {"vehicle.contact.transient": False},
            "transient": {"vehicle.contact.transient": True},
        },
        min_length=1,
    )
    draws: dict[str, Draw] = Field(min_length=1)
    reference: str | None = Field(
        None, description="a deterministic campaign run beside it under each contact model"
    )
    _source: str = PrivateAttr("")

    @model_validator(mode="after")
    def _keys(self) -> Programme:
        earlier: list[str] = []
        for key, draw in self.draws.items():
            if not key.startswith(("vehicle.", "scenario.")):
                raise ValueError(f"draws key '{key}' must start with 'vehicle.' or 'scenario.'")
            if draw.times is not None and draw.times not in earlier:
                raise ValueError(f"draws.{key}.times: '{draw.times}' is not an earlier draw")
            earlier.append(key)
        for model, overrides in self.contact_models.items():
            if not model.replace("_", "").isalnum():
                raise ValueError(f"contact_models.{model}: name must be letters, digits, _")
            for key in overrides:
                if not key.startswith(("vehicle.", "scenario.")):
                    raise ValueError(
                        f"contact_models.{model}: key '{key}' must start with "
                        "'vehicle.' or 'scenario.'"
                    )
        return self

    def ride_draws(self, ride: int) -> dict[str, Any]:
        """The drawn parameters of ride ``ride`` (0-based; dotted keys; unset keys left out)."""
        rng = np.random.default_rng([self.seed, ride])
        drawn: dict[str, Any] = {}
        for key, draw in self.draws.items():
            if draw.times is not None and drawn[draw.times] is None:
                draw.sample(rng, ride, {draw.times: 1.0})  # keep the draw count fixed
                drawn[key] = None  # a factor left unset leaves this key unset too
            else:
                drawn[key] = draw.sample(rng, ride, drawn)
        return self._merge_tables({k: v for k, v in drawn.items() if v is not None})

    def _merge_tables(self, drawn: dict[str, Any]) -> dict[str, Any]:
        """Draws of members of a table given in ``[set]`` (``scenario.spraying.wetness.left``
        under ``"scenario.spraying.wetness" = {left = 1.0, right = 0.0}``) become one value,
        a fresh copy of that table with the drawn members: each case gets its own table, and a
        member the base tree lacks (``right``) can be drawn."""
        out: dict[str, Any] = {}
        for key, value in drawn.items():
            parent, _, member = key.rpartition(".")
            if isinstance(self.set.get(parent), dict):
                table = out.setdefault(parent, dict(self.set[parent]))
                table[member] = value
            else:
                out[key] = value
        return out

    def blocks(
        self, rides: int | None = None, stored: frozenset[tuple[int, int]] = frozenset()
    ) -> list[tuple[int, int]]:
        """(first, last + 1) ride of each block covering rides 0 … N − 1 (N = ``rides``):
        the blocks already stored (``stored``, (first, stop) of one contact model) wherever one
        starts where the cover has got to and ends within N, the longest first; new blocks
        between them, each ending at the next multiple of ``BLOCK``, at N, or where the next
        stored block starts. So 20 rides stored and N = 40 runs rides 20 … 39 only."""
        n = self.rides if rides is None else rides
        out, a = [], 0
        while a < n:
            here = [stop for first, stop in stored if first == a and stop <= n]
            if here:
                out.append((a, max(here)))
            else:
                later = [first for first, _ in stored if a < first < n]
                out.append((a, min([(a // BLOCK + 1) * BLOCK, n, *later])))
            a = out[-1][1]
        return out

    def stored_blocks(self, names, model: str) -> frozenset[tuple[int, int]]:
        """(first, stop) of each block of contact model ``model`` among campaign ``names``."""
        import re

        pattern = re.compile(re.escape(f"{self.name}.s{self.seed}.{model}.r") + r"(\d+)-(\d+)$")
        found = (pattern.match(name) for name in names)
        return frozenset((int(m[1]), int(m[2]) + 1) for m in found if m)

    def block_name(self, model: str, first: int, stop: int) -> str:
        return f"{self.name}.s{self.seed}.{model}.r{first:05d}-{stop - 1:05d}"

    def block_spec(self, model: str, first: int, stop: int):
        """The campaign definition of rides first … stop − 1 under contact model ``model``."""
        from torsim.campaigns.spec import CampaignSpec

        spec = CampaignSpec(
            name=self.block_name(model, first, stop),
            description=f"programme {self.name}, contact model {model}, rides {first}–{stop - 1}"
            f" of seed {self.seed}",
            scenario=self.scenario,
            vehicle=self.vehicle,
            set={**self.set, **self.contact_models[model]},
            cases=[self.ride_draws(i) for i in range(first, stop)],
        )
        spec._source = self._source or self.name
        return spec


@dataclass
class Block:
    model: str
    first: int
    stop: int
    spec: Any  # CampaignSpec


def programme_path(name_or_path: str) -> Path:
    return named_toml(name_or_path, PROGRAMME_DIR, "programme", "programme")


def builtin_programmes() -> list[str]:
    return names_in(PROGRAMME_DIR)


def load_programme(name_or_path: str) -> Programme:
    path = programme_path(name_or_path)
    programme = load_toml(Programme, path)
    programme._source = str(path)
    return programme


def check_rides(rides: int | None) -> None:
    """Refuse N < 1 (or above the limit) with one line naming ``--rides``."""
    if rides is not None and not 1 <= rides <= MAX_RIDES:
        raise TorsimInputError(f"must be within 1 … {MAX_RIDES}, got {rides}", source="--rides")


def rides_to_fill(programme: Programme) -> int | None:
    """The fewest rides that give every speed level of a ``cycle`` speed draw the maxima one
    extreme-value fit needs (torsim.studies.extremes.MIN_SAMPLE per level); None where the
    levels are not a cycle (a ``choice`` fills them at random, a continuous draw has none)."""
    from torsim.studies.extremes import MIN_SAMPLE

    draw = programme.draws.get("scenario.initial_speed_kmh")
    if draw is None or draw.dist != "cycle" or not draw.values:
        return None
    return MIN_SAMPLE * len(draw.values)


def check_rides_fill(programme: Programme, rides: int | None) -> None:
    """Refuse, in one line naming ``--rides``, a number of rides that leaves a speed level
    without its fit (:func:`rides_to_fill`)."""
    need = rides_to_fill(programme)
    n = programme.rides if rides is None else rides
    if need is not None and n < need:
        levels = len(programme.draws["scenario.initial_speed_kmh"].values or [])
        raise TorsimInputError(
            f"{n} rides give {n // levels} per speed level ({levels} levels in turn); a "
            f"level's fit needs ≥ {need // levels}: use at least {need}",
            source="--rides",
        )


def stored_names(store) -> list[str]:
    """The names of the campaigns in ``store`` (None: no database yet, no names)."""
    if store is None:
        return []
    return list(store.query("select name from campaigns")["name"])


def programme_blocks(programme: Programme, rides: int | None = None, names=()) -> list[Block]:
    """Every block of every contact model for N = ``rides``, reusing the blocks among the
    stored campaign ``names`` (:meth:`Programme.blocks`); each case checked (runnable)
    before anything is stored (:func:`torsim.campaigns.spec.expand_cases`)."""
    check_rides(rides)
    return [
        Block(model, a, b, programme.block_spec(model, a, b))
        for model in programme.contact_models
        for a, b in programme.blocks(rides, programme.stored_blocks(names, model))
    ]


def run_programme(
    programme: Programme,
    store,
    rides: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    on_block=None,
) -> list:
    """Run every missing ride of every block (resumable; see module docstring). All blocks are
    expanded and checked first, so a bad draw refuses the programme before anything is stored.
    Returns the runner's report per block; ``on_block(block, cases)`` before each block."""
    from torsim.campaigns.runner import run_campaign
    from torsim.campaigns.spec import expand_cases

    blocks = programme_blocks(programme, rides, stored_names(store))
    expanded = [expand_cases(block.spec) for block in blocks]  # ~2 ms per case
    reports = []
    for block, cases in zip(blocks, expanded, strict=True):
        if on_block is not None:
            on_block(block, cases)
        reports.append(
            run_campaign(block.spec, store, workers=workers, scheduler=scheduler, cases=cases)
        )
    return reports


def ride_table(programme: Programme, store, rides: int | None = None):
    """One row per stored ride and contact model: ``model``, ``ride``, ``speed_kmh``, the drawn
    parameters (``params``), ``peak_total_nm`` (largest |M_t| of the ride), ``peak_dynamic_nm``
    (the largest swing: |M_t|max − |M_t before| over the ride's events), ``vogel_nm`` (the
    largest Vogel amplitude of its events), ``events``, the first event's ``mt_first_max``
    and ``status``. Rides not stored are left out."""
    import json

    import pandas as pd

    rows = []
    for block in programme_blocks(programme, rides, stored_names(store)):
        name = block.spec.name
        if not store.has_campaign(name):
            continue
        runs = store.runs(name)
        events = store.events(name)
        if len(events):
            events = events.assign(
                swing=events["mt_abs_max"] - events["mt_before"].abs(),
            )
            per_run = events.groupby("run_id").agg(
                peak_dynamic_nm=("swing", "max"),
                vogel_nm=("vogel_mt", "max"),
                events=("swing", "size"),
            )
        else:
            per_run = pd.DataFrame(columns=["peak_dynamic_nm", "vogel_nm", "events"])
        flow = [c for c in runs.columns if c.startswith("axle_torque_rainflow.")]
        spectra = {
            rid: {c.split(".", 1)[1]: float(v) for c, v in zip(flow, vals, strict=True) if v == v}
            for rid, *vals in runs[["id", *flow]].itertuples(index=False)
        }
        for r in runs.itertuples():
            params = json.loads(r.params) if isinstance(r.params, str) else r.params
            got = per_run.loc[r.id] if r.id in per_run.index else None
            rows.append(
                {
                    "model": block.model,
                    "ride": block.first + int(r.case_index),
                    "status": r.status,
                    "speed_kmh": float(r.speed_kmh),
                    "params": params,
                    "peak_total_nm": float(r.axle_torque_peak_nm)
                    if r.axle_torque_peak_nm is not None
                    else float("nan"),
                    "peak_dynamic_nm": float(got["peak_dynamic_nm"]) if got is not None else 0.0,
                    "vogel_nm": float(got["vogel_nm"]) if got is not None else 0.0,
                    "events": int(got["events"]) if got is not None else 0,
                    "rainflow": spectra.get(r.id) or None,  # None: stored before the metric
                }
            )
    frame = pd.DataFrame(rows)
    if len(frame):
        frame = frame.sort_values(["model", "ride"], ignore_index=True)
    return frame


def with_seed(programme: Programme, seed: int) -> Programme:
    """The programme with another seed (``--seed``): other draws, other stored campaigns."""
    data = programme.model_dump()
    data["seed"] = seed
    new = validate(Programme, data, source="--seed")
    new._source = programme._source
    return new
