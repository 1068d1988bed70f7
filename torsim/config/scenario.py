"""Scenario: what happens on the track — speed, duration, traction demand, adhesion, grade.

A scenario is a TOML file (built-in ones in ``torsim/config/data/scenarios/``) validated by
:class:`Scenario`. Adhesion enters through Polach's input function C1 (article eq. 4), per wheel:

* ``sections`` along the track (position of the vehicle [m]): each names an adhesion condition
  (``dry``, ``wet``, ``article`` or a TOML file) and/or a factor on μ — how wet/dry rail sections
  of a test ride with water spraying are described;
* ``steps`` in time: from ``time`` on, μ of ``wheel`` is multiplied by ``mu_factor`` (a unit step
  of the dynamic adhesion coefficient, article Section 4);
* ``adhesion_drop`` (0 … 1) with ``adhesion_drop_time`` and ``adhesion_drop_wheel``: shorthand
  for one step with factor 1 − drop, as in the article's study (Figs. 13–15);
* ``spraying``: water sprayed on the rail in intervals, as on torsional test rides: ``count``
  wet sections of ``wet_length`` separated by ``dry_length`` from ``start`` [m] on (or from
  where the vehicle is at ``start_time`` [s]). How wet each rail gets is its ``wetness``
  level (0 … 1, per rail, see :func:`wetness_factor`), optionally scattered from interval to
  interval by a seeded random factor (``scatter``, ``seed``); or, instead, every wet section
  carries a named ``condition``. With ``hold_speed`` and no ``duration`` the run lasts until the
  vehicle has passed the last dry gap.

Where no section applies, the vehicle's ``contact.condition`` holds with factor 1.

Numbers follow the rule of every input model (strict, finite, in a physical range: see
``torsim/config/parameters.py``). A scenario that could not finish is refused when it is
validated: more than ``MAX_STEPS`` integration steps (duration / step_size; 1e7 is 1000 s at the
default step) or more than ``MAX_OUTPUT_SAMPLES`` output samples (1e6, ~0.5 GB; set
``output_step``).
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_serializer, model_validator

from torsim.config.layout import WHEELS, Rail
from torsim.config.parameters import (
    DATA_DIR,
    ConditionFile,
    ConditionName,
    _Strict,
    builtin_conditions,
    load_toml,
    named_toml,
    names_in,
    validate,
    with_overrides,
)
from torsim.errors import TorsimInputError

SCENARIO_DIR = DATA_DIR / "scenarios"
# Limits on what cannot finish (checked when a scenario is validated, before any run):
# 10 million integration steps is 1000 s simulated at the default 1e-4 s — about 90 s of wall
# time on the reference machine (README, B1); one output sample costs ~0.5 kB in the Exudyn
# sensors and the Result, so 1 million samples is ~0.5 GB.
MAX_STEPS = 10_000_000
MAX_OUTPUT_SAMPLES = 1_000_000
TRACK = 1e7  # [m] bound on track positions (10 000 km): keeps sums of positions exact enough
Wheel = Literal["right", "left", "both"]


def _left_rail_wet() -> dict[Rail, float]:
    """Spraying's default wetness: the left rail fully wet, the right one dry."""
    return {"left": 1.0}


class Section(_Strict):
    """An adhesion section of the track between ``start`` and ``end`` [m]."""

    start: float = Field(ge=-TRACK, le=TRACK, description="start position along the track [m]")
    end: float = Field(ge=-TRACK, le=TRACK, description="end position along the track [m]")
    wheel: Wheel = Field("both", description="wheel(s) it applies to")
    condition: ConditionName | None = Field(
        None, description="adhesion condition name or TOML file"
    )
    mu_factor: float = Field(1.0, ge=0, le=10, description="factor on μ (input function C1) [-]")

    @model_validator(mode="after")
    def _ordered(self) -> Section:
        if not self.end > self.start:
            raise ValueError(f"end ({self.end} m) must be greater than start ({self.start} m)")
        return self


class Step(_Strict):
    """A unit step of μ at ``time``: μ of ``wheel`` is multiplied by ``mu_factor`` from then on."""

    time: float = Field(ge=0, le=1e6, description="time of the step [s]")
    wheel: Wheel = Field("left", description="wheel(s) it applies to")
    mu_factor: float = Field(ge=0, le=10, description="factor on μ from this time on [-]")


def wetness_factor(wetness: float) -> float:
    """Input function C1 (article eq. 4) of a rail at wetness level ``wetness`` (0 … 1) [-].

    What a level means: how much of the adhesion loss of a fully wetted rail the sprayed water
    brings about. Fully wet (1) scales the base rail's dynamic adhesion coefficient μ0·C3 by the
    ratio of Polach's recommended wet and dry μ0 (0.30 / 0.55 = 0.545; Polach, Wear 258 (2005)
    992–1000, the ``wet`` and ``dry`` sets of conditions.toml), dry (0) leaves it unchanged, and
    levels in between interpolate μ0 linearly between the two sets:
    C1 = 1 − wetness · (1 − μ0_wet / μ0_dry).

    Why C1 on the base rail, not a switch to the wet parameter set: the article models the
    start of spraying as a unit step of the dynamic adhesion coefficient (Section 4) through C1,
    and the measured law (Fig. 14) is stated in that coefficient. Polach's wet set also lowers
    k_A and k_S (the curve's initial slope); changing those along with μ0 would mix a second,
    unmeasured effect into every level — left for a study of its own.
    """
    if not 0.0 <= wetness <= 1.0:
        raise ValueError(f"wetness must be within 0 … 1, got {wetness}")
    return 1.0 - wetness * (1.0 - _wet_dry_mu0_ratio())


@functools.cache
def _wet_dry_mu0_ratio() -> float:
    """μ0 of Polach's wet set over that of his dry set (conditions.toml) [-]."""
    conditions = builtin_conditions()
    wet, dry = (
        validate(ConditionFile, conditions[name], source="conditions.toml").mu0
        for name in ("wet", "dry")
    )
    return wet / dry


class Spraying(_Strict):
    """Water sprayed on the rail in intervals along the track (a torsional test ride).

    Two ways to say what the water does: ``wetness`` per rail (``{left = 0.6}``: the
    indirectly driven wheel's rail alone, as in the article's Section 4; ``{left = 0.8,
    right = 0.4}``: both rails, unequally — the nozzles never wet two rails alike), mapped onto
    the base rail's adhesion by :func:`wetness_factor`; or a named adhesion ``condition`` on the
    sprayed sections of ``wheel``. ``scatter`` varies each interval's wetness by a factor drawn
    uniformly from 1 ± scatter (clipped to 0 … 1), from a generator seeded with ``seed``, so a
    campaign replays exactly.
    """

    start: float = Field(5.0, ge=0, le=TRACK, description="where the first wet section begins [m]")
    start_time: float | None = Field(
        None,
        ge=0,
        le=1e6,
        description="instead of start: the first wet section begins where the vehicle is at "
        "this time [s] (the drive's state when the water arrives is then the same at every "
        "speed)",
    )
    wet_length: float = Field(gt=0, le=TRACK, description="length of each wet section [m]")
    dry_length: float = Field(gt=0, le=TRACK, description="dry gap after each wet section [m]")
    count: int = Field(3, ge=1, le=100, description="number of wet sections [-]")
    wetness: dict[Rail, float] = Field(
        default_factory=_left_rail_wet,
        description="wetness level 0 … 1 of each sprayed rail (rails not named stay dry) [-]",
    )
    scatter: float = Field(
        0.0, ge=0, le=1, description="relative random variation of each interval's wetness [-]"
    )
    seed: int = Field(0, ge=0, description="seed of the wetness scatter's random generator")
    condition: ConditionName | None = Field(
        None, description="instead of wetness: a named adhesion condition on the wet sections"
    )
    wheel: Wheel = Field("both", description="with condition: the wheel(s) whose rail is sprayed")
    nozzle_ahead: float = Field(
        0.0,
        le=100.0,
        description="distance of the nozzles ahead of wheelset 1 [m]",
    )
    rolled_over_recovery: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="share of the water's loss of adhesion each wheelset that has rolled over "
        "a wet section takes away for the wheelsets behind it [-] (0: off)",
    )

    @model_serializer(mode="wrap")
    def _dump(self, handler, info):
        # nozzle_ahead and rolled_over_recovery at their default (0) are left out of the JSON
        # dump (the one hashed), so a scenario written before the keys existed keeps its hash
        # (campaigns resume by it); the Python dump keeps them, so that --set finds the keys
        data = handler(self)
        if info.mode == "json" and isinstance(data, dict):
            for key in ("nozzle_ahead", "rolled_over_recovery"):
                if data.get(key) == 0.0:
                    data.pop(key)
        return data

    @field_validator("nozzle_ahead")
    @classmethod
    def _nozzle_outside(cls, value: float) -> float:
        if value < 0.0:
            raise ValueError(
                f"{value} m puts the nozzles behind wheelset 1, inside the vehicle; expected "
                "≥ 0 m (ahead of the leading wheelset, where the water reaches every wheelset "
                "in turn)"
            )
        return value

    @model_validator(mode="after")
    def _levels(self) -> Spraying:
        for rail, level in self.wetness.items():
            if not 0.0 <= level <= 1.0:
                raise ValueError(f"wetness.{rail} must be within 0 … 1, got {level}")
        # a length far below the positions' rounding (e.g. 1e-9 m at 1e7 m) gives end == start
        period = self.wet_length + self.dry_length
        for k in range(self.count):
            start = self.start + k * period
            if not start + self.wet_length > start:
                raise ValueError(
                    f"wet section {k + 1} at {start} m has no length: wet_length "
                    f"({self.wet_length} m) is lost in rounding"
                )
        return self

    def first_start(self, speed: float) -> float:
        """Position of the first wet section [m] at vehicle speed ``speed`` [m/s], in the
        track frame of wheelset 1 (the vehicle coordinate x): ``start``, or where the nozzles
        are at ``start_time`` — wheelset 1's position plus ``nozzle_ahead``."""
        if self.start_time is None:
            return self.start
        return self.start_time * speed + self.nozzle_ahead

    def wetness_levels(self) -> dict[Rail, list[float]]:
        """Each sprayed rail's wetness level in every interval, scatter applied [-]."""
        rng = np.random.default_rng(self.seed)
        draws = rng.uniform(-1.0, 1.0, size=(self.count, 2))  # one per interval and rail
        return {
            rail: [
                float(min(max(level * (1.0 + self.scatter * draws[k, j]), 0.0), 1.0))
                for k in range(self.count)
            ]
            for j, (rail, level) in enumerate(
                (r, self.wetness[r]) for r in WHEELS if r in self.wetness
            )
        }

    def sections(self, speed: float, rolled_over: int = 0) -> list[Section]:
        """The wet sections along the track at vehicle speed ``speed`` [m/s], as the wheelset
        finds them that ``rolled_over`` wheelsets have passed before (``rolled_over_recovery``:
        each takes that share of the remaining loss, C1 = 1 − (1 − C1_wet)(1 − ρ)^n; a named
        ``condition`` is a law of its own and stays as it is)."""
        period = self.wet_length + self.dry_length
        x0 = self.first_start(speed)
        spans = [(x0 + k * period, x0 + k * period + self.wet_length) for k in range(self.count)]
        if self.condition is not None:
            return [
                Section(start=a, end=b, wheel=self.wheel, condition=self.condition)
                for a, b in spans
            ]
        kept = (1.0 - self.rolled_over_recovery) ** rolled_over
        return [
            Section(
                start=a, end=b, wheel=rail, mu_factor=1.0 - (1.0 - wetness_factor(level)) * kept
            )
            for rail, levels in self.wetness_levels().items()
            for (a, b), level in zip(spans, levels, strict=True)
            if level > 0.0
        ]

    def end(self, speed: float) -> float:
        """Position after the last dry gap [m] at vehicle speed ``speed`` [m/s]."""
        return self.first_start(speed) + self.count * (self.wet_length + self.dry_length)


class Scenario(_Strict):
    """What happens in one simulated run: start, traction, adhesion changes, duration.

    Validated (pydantic) from a scenario file (:func:`load_scenario`); each field carries its
    description and unit (``initial_speed_kmh`` [km/h], ``traction_force`` [N],
    ``duration``, ``step_size`` and ``adhesion_drop_time`` [s], ``initial_slip`` [m/s],
    ``adhesion_drop`` [-] a fraction of μ, ``grade`` [-]); wet ``sections`` and ``spraying``
    are along the track [m], ``steps`` in time [s]. :mod:`torsim.config.scenario` says how
    adhesion changes act (C1 on μ0).
    """

    name: str = "custom"
    description: str = ""
    duration: float | None = Field(
        None, gt=0, le=1e6, description="simulated time [s]; none = to the end of the spraying"
    )
    initial_speed_kmh: float = Field(0.0, ge=0, le=600, description="vehicle speed at t = 0 [km/h]")
    hold_speed: bool = Field(
        False, description="a load vehicle holds the vehicle speed constant (test ride)"
    )
    traction_force: float = Field(
        300e3, gt=0, le=1e7, description="driver's traction set value for the locomotive [N]"
    )
    initial_utilisation: float = Field(
        0.0, ge=0, lt=1, description="initial torque as a fraction of the adhesion maximum [-]"
    )
    initial_slip: float | None = Field(
        None,
        ge=0,
        le=5,
        description="steady slip velocity of both wheels at t = 0 [m/s]; "
        "sets the initial torque instead of initial_utilisation",
    )
    initial_working_point: float | None = Field(
        None,
        gt=0,
        le=20,
        description="steady slip velocity of both wheels at t = 0 as a multiple of the slip "
        "velocity at the adhesion maximum of the starting rail [-] (< 1 left of the maximum, "
        "> 1 right of it); sets the initial torque like initial_slip, which it excludes",
    )
    grade: float = Field(0.0, ge=-0.1, le=0.1, description="track slope, positive uphill [-]")
    sections: list[Section] = Field(default_factory=list)
    spraying: Spraying | None = None
    steps: list[Step] = Field(default_factory=list)
    adhesion_drop: float | None = Field(
        None, ge=0, le=1, description="drop of μ as a fraction (0 … 1) at adhesion_drop_time"
    )
    adhesion_drop_time: float = Field(1.0, ge=0, le=1e6, description="time of the drop [s]")
    adhesion_drop_wheel: Wheel = Field("left", description="wheel whose μ drops")
    step_size: float = Field(1e-4, ge=1e-7, le=1e-3, description="integration step [s]")
    output_step: float | None = Field(
        None, gt=0, le=1e3, description="sample period of the Result [s]; none = every step"
    )

    @model_validator(mode="after")
    def _has_duration(self) -> Scenario:
        if self.initial_slip is not None and self.initial_working_point is not None:
            raise ValueError("give initial_slip or initial_working_point, not both")
        if self.duration is None and not (
            self.spraying is not None and self.hold_speed and self.initial_speed_kmh > 0
        ):
            raise ValueError("duration is required unless a held speed > 0 passes a spraying")
        if self.spraying is not None and self.spraying.start_time is not None:
            if not (self.hold_speed and self.initial_speed_kmh > 0):
                raise ValueError(
                    "spraying.start_time needs a held speed > 0 (hold_speed = true); "
                    "give spraying.start [m] otherwise"
                )
        steps = self.end_time / self.step_size
        if steps > MAX_STEPS:
            raise ValueError(
                f"{self.end_time:g} s at step_size {self.step_size:g} s is {steps:.3g} steps, "
                f"more than the limit of {MAX_STEPS:.0e}: shorten the run or enlarge the step"
            )
        samples = self.end_time / max(self.output_step or self.step_size, self.step_size)
        if samples > MAX_OUTPUT_SAMPLES:
            raise ValueError(
                f"{self.end_time:g} s sampled every {self.output_step or self.step_size:g} s is "
                f"{samples:.3g} output samples, more than the limit of {MAX_OUTPUT_SAMPLES:.0e}: "
                "set a larger output_step"
            )
        return self

    @property
    def initial_speed(self) -> float:
        """Vehicle speed at t = 0 [m/s]."""
        return self.initial_speed_kmh / 3.6

    @property
    def end_time(self) -> float:
        """Simulated time [s]: ``duration``, or until the spraying has been passed."""
        if self.duration is not None:
            return self.duration
        if self.spraying is None:  # _has_duration: no duration needs a spraying
            raise ValueError("duration is required unless a held speed > 0 passes a spraying")
        return self.spraying.end(self.initial_speed) / self.initial_speed

    def all_sections(self, rolled_over: int = 0) -> list[Section]:
        """The explicit sections plus those of the spraying (as the wheelset behind
        ``rolled_over`` others finds them, :meth:`Spraying.sections`)."""
        spraying = self.spraying.sections(self.initial_speed, rolled_over) if self.spraying else []
        return list(self.sections) + spraying

    def all_steps(self) -> list[Step]:
        """The explicit steps plus the one ``adhesion_drop`` stands for, sorted by time."""
        steps = list(self.steps)
        if self.adhesion_drop is not None:
            steps.append(
                Step(
                    time=self.adhesion_drop_time,
                    wheel=self.adhesion_drop_wheel,
                    mu_factor=1.0 - self.adhesion_drop,
                )
            )
        return sorted(steps, key=lambda s: s.time)


def scenario_path(name_or_path: str) -> Path:
    """A built-in scenario name or a TOML file path."""
    return named_toml(name_or_path, SCENARIO_DIR, "scenario", "scenario")


def builtin_scenarios() -> list[str]:
    return names_in(SCENARIO_DIR)


def load_scenario(name_or_path: str, overrides: Iterable[tuple[str, object]] = ()) -> Scenario:
    """Load and validate a scenario, then apply dotted overrides.

    Parameters
    ----------
    name_or_path : str
        A built-in scenario's name (``acceleration``, ``adhesion_step``, ...; see
        ``torsim simulate --help``) or the path of a TOML file.
    overrides : iterable of (str, object), optional
        ``(dotted.key, value)`` pairs applied in order, e.g. ``("scenario.duration", 2.0)``
        [s]. The ``scenario.`` prefix the command line's ``--set`` requires may be given or
        left out: ``("duration", 2.0)`` is the same override.

    Returns
    -------
    Scenario
        The validated scenario (SI units: times in s, speeds in m/s unless the key says
        ``_kmh``).

    Raises
    ------
    TorsimInputError
        An unknown built-in name (the message lists the built-in ones), what
        ``config.parameters.load_toml`` refuses in the file, or an override whose
        key or value does not validate (the message names ``--set scenario``).
    """
    path = scenario_path(name_or_path)
    scenario = load_toml(Scenario, path)
    overrides = [(k.removeprefix("scenario."), v) for k, v in overrides]
    if overrides:
        scenario = with_overrides(
            scenario, overrides, source=f"{path} with --set", key_source="--set scenario"
        )
    return scenario


class AdhesionProfile:
    """Per wheel: which contact law and which C1 factor hold at time t and position x.

    ``default_law`` holds on the vehicle's rail (``contact.condition``); a section naming an
    adhesion condition gets ``law_for_condition(name)`` — a law of the same kind
    (``contact.law``, torsim/model/contact/laws.py) for that condition, built once per name here.
    ``lookup`` is called in the Exudyn user function (twice per evaluation): ``bisect`` only.
    """

    def __init__(self, scenario: Scenario, default_law, law_for_condition, rolled_over: int = 0):
        """``rolled_over``: the sprayed rail as the wheelset finds it that this many wheelsets
        have rolled over before (``Spraying.rolled_over_recovery``)."""
        self.laws_by_condition: dict[str, object] = {}

        def law_for(name: str):
            if name not in self.laws_by_condition:
                self.laws_by_condition[name] = law_for_condition(name)
            return self.laws_by_condition[name]

        self.wheels = []
        for wheel in WHEELS:
            secs = sorted(
                (s for s in scenario.all_sections(rolled_over) if s.wheel in (wheel, "both")),
                key=lambda s: s.start,
            )
            for a, b in zip(secs, secs[1:], strict=False):
                if b.start < a.end:
                    raise TorsimInputError(
                        f"sections overlap on the {wheel} wheel: {a.start}–{a.end} m and "
                        f"{b.start}–{b.end} m",
                        key="scenario.sections",
                    )
            # boundaries and the (law, factor) of each interval between them
            bounds, items = [-math.inf], [(default_law, 1.0)]
            for s in secs:
                law = default_law if s.condition is None else law_for(s.condition)
                if s.start > bounds[-1]:  # a stretch of default rail before this section
                    bounds.append(s.start)
                    items.append((law, s.mu_factor))
                else:  # adjacent to the previous section: replace the default placeholder
                    items[-1] = (law, s.mu_factor)
                bounds.append(s.end)
                items.append((default_law, 1.0))
            steps = [s for s in scenario.all_steps() if s.wheel in (wheel, "both")]
            times, factors, f = [-math.inf], [1.0], 1.0
            for step in steps:
                f *= step.mu_factor
                times.append(step.time)
                factors.append(f)
            self.wheels.append((bounds, items, times, factors))

    def lookup(self, wheel: int, t: float, x: float):
        """(contact law, C1 factor) for wheel 0 (right) or 1 (left) at time t [s] and
        position x [m]."""
        bounds, items, times, factors = self.wheels[wheel]
        law, factor = items[bisect.bisect_right(bounds, x) - 1]
        return law, factor * factors[bisect.bisect_right(times, t) - 1]

    def lookup_arrays(self, wheel: int, t: np.ndarray, x: np.ndarray):
        """:meth:`lookup` over arrays of t [s] and x [m] (post-processing):
        (laws, index, C1) — the i-th sample's law is ``laws[index[i]]``, its factor ``C1[i]``."""
        bounds, items, times, factors = self.wheels[wheel]
        section = np.searchsorted(bounds, x, side="right") - 1
        step = np.searchsorted(times, t, side="right") - 1
        c1 = np.array([f for _, f in items])[section] * np.array(factors)[step]
        return [law for law, _ in items], section, c1

    def is_static(self) -> bool:
        """True if neither wheel has a section or a step: the same law and C1 everywhere."""
        return all(len(bounds) == 1 and len(times) == 1 for bounds, _, times, _ in self.wheels)

    def changes(self, wheel: int) -> tuple[list[float], list[float]]:
        """(step times [s], section boundary positions [m]) where adhesion changes."""
        bounds, _, times, _ = self.wheels[wheel]
        return times[1:], bounds[1:]
