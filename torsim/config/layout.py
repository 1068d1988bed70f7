"""The layout of a whole vehicle: carbody, bogies, driven wheelsets and their controller groups.

A vehicle file's optional ``[layout]`` table (docs/locomotive.md, the class 120 in
``torsim/config/data/br120_loco.toml``). Without it a vehicle is today's one driven wheelset
(:meth:`Layout.single`, N = 1). Conventions:

* positions along the vehicle [m] from its centre, **+ = forward** in the direction of travel;
  wheelsets are listed front to rear, so the first one leads (it meets the water first);
* heights [m] above the rail top;
* a wheelset's ``load`` is the static normal load Q of *each* of its two wheels [N];
* a controller group (``[layout.drives.<name>]``) is one controller with one set value for the
  motors of its wheelsets (each wheelset keeps its own motor); no ``drives`` table = one
  controller per wheelset.

Every check that spans several entries (a wheelset naming an unknown bogie, a wheelset in two
controller groups or in none, two wheelsets at one position, wheelsets not listed front to
rear, loads that do not add up to the vehicle's weight within WEIGHT_TOLERANCE = 0.5 %, a bogie
without wheelsets) raises one ``ValueError`` whose text starts with the offending key, so the
vehicle loader's single message names file and key (parameters.describe_validation_error). A
wheelset naming an unknown drive train is checked by the vehicle (:func:`check_drivetrain_names`),
which holds the drive trains.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

if TYPE_CHECKING:
    import numpy as np

# numpy only inside the array properties: the CLI loads vehicles (parameters imports this
# module) before the numerical stack is needed (tests/test_architecture.py)
GRAVITY = 9.81  # [m/s^2], the value torsim.model.resistance uses (a test keeps them equal)
WEIGHT_TOLERANCE = 0.005  # relative: sum of 2 Q over the wheelsets vs. mass * g
DEFAULT_DRIVETRAIN = "default"  # a wheelset's name for the vehicle's top-level [drivetrain]
MIN_WHEEL_RADIUS = 0.1  # [m], the lower bound of wheel.radius: wheels closer than 2 r overlap


class _Strict(BaseModel):
    """parameters._Strict's rules (unknown keys refused, strict types, finite numbers only),
    repeated here because parameters imports this module (a test keeps the two equal)."""

    model_config = ConfigDict(
        extra="forbid", validate_assignment=True, strict=True, allow_inf_nan=False
    )


class Carbody(_Strict):
    """The carbody (sprung mass) for the pitch balance of the axle-load transfer."""

    mass: float = Field(ge=1e3, le=1e6, description="carbody mass m_c, bogies excluded [kg]")
    cg_height: float = Field(
        ge=0.3, le=5.0, description="height of the carbody's centre of gravity above rail [m]"
    )
    coupler_height: float = Field(
        ge=0.3, le=2.0, description="height of draw gear and buffers above rail h_c [m]"
    )


class Bogie(_Strict):
    """One bogie: where it carries the carbody and where it passes its traction force on."""

    pivot: float = Field(
        ge=-100, le=100, description="pivot position from the vehicle centre, + = forward [m]"
    )
    traction_height: float = Field(
        ge=0.0,
        le=3.0,
        description="height above rail of the line of action of the traction force the bogie "
        "passes to the carbody (pivot or traction rods) h_p [m]",
    )


class WheelsetPlacement(_Strict):
    """One driven wheelset: where it is, which bogie carries it, its load and its drive train."""

    bogie: str = Field(min_length=1, description="name of the bogie (a key of layout.bogies)")
    position: float = Field(
        ge=-100, le=100, description="position from the vehicle centre, + = forward [m]"
    )
    load: float = Field(ge=1e3, le=5e5, description="static wheel load Q of each wheel [N]")
    drivetrain: str = Field(
        DEFAULT_DRIVETRAIN,
        min_length=1,
        description="drive train: 'default' (the vehicle's [drivetrain]) or a key of [drivetrains]",
    )


class DriveGroup(_Strict):
    """One controller group: one slip controller and one set value for these wheelsets' motors."""

    wheelsets: list[str] = Field(
        min_length=1, description="wheelsets (keys of layout.wheelsets) whose motors it drives"
    )


class LoadTransfer(_Strict):
    """How each wheel's normal load follows the traction (torsim.model.load_transfer)."""

    model: Literal["quasi_static", "off"] = Field(
        "quasi_static",
        description="quasi_static: pitch balance of carbody and bogies; off: static loads",
    )


class Layout(_Strict):
    """A vehicle as a set of driven wheelsets on bogies under one carbody."""

    # from 100 kg: Layout.single's 2 Q / g for the smallest wheel load allowed (1 kN)
    mass: float = Field(ge=100, le=1e6, description="vehicle service mass m [kg]")
    carbody: Carbody | None = Field(
        None, description="carbody; required for load_transfer.model = 'quasi_static'"
    )
    bogies: dict[str, Bogie] = Field(min_length=1, description="bogies by name")
    wheelsets: dict[str, WheelsetPlacement] = Field(
        min_length=1, description="driven wheelsets by name, front to rear (the first leads)"
    )
    drives: dict[str, DriveGroup] = Field(
        default_factory=dict,
        description="controller groups by name; none = one controller per wheelset",
    )
    load_transfer: LoadTransfer = LoadTransfer()

    @model_validator(mode="after")
    def _check(self) -> Layout:
        _check_bogies(self)
        _check_positions(self)
        _check_weight(self)
        _check_groups(self)
        _check_load_transfer(self)
        return self

    # ------------------------------------------------------------------ what `loco` reads

    @property
    def wheelset_names(self) -> list[str]:
        """Wheelset names, front to rear (the first leads)."""
        return list(self.wheelsets)

    @property
    def positions(self) -> np.ndarray:
        """Position of each wheelset from the vehicle centre, + = forward [m]."""
        import numpy as np

        return np.array([w.position for w in self.wheelsets.values()], dtype=float)

    @property
    def static_loads(self) -> np.ndarray:
        """Static wheel load Q of each wheel, per wheelset [N]."""
        import numpy as np

        return np.array([w.load for w in self.wheelsets.values()], dtype=float)

    @property
    def bogie_index(self) -> np.ndarray:
        """Index (into ``bogies``, in table order) of each wheelset's bogie."""
        import numpy as np

        names = list(self.bogies)
        return np.array([names.index(w.bogie) for w in self.wheelsets.values()], dtype=int)

    @property
    def groups(self) -> list[list[int]]:
        """Wheelset indices per controller group, groups in table order (one per wheelset
        without a ``drives`` table)."""
        if not self.drives:
            return [[i] for i in range(len(self.wheelsets))]
        index = {name: i for i, name in enumerate(self.wheelsets)}
        return [[index[w] for w in g.wheelsets] for g in self.drives.values()]

    @property
    def group_names(self) -> list[str]:
        """Controller-group names, in the order of :attr:`groups`."""
        return list(self.drives) if self.drives else self.wheelset_names

    @property
    def drivetrain_names(self) -> list[str]:
        """Drive-train name of each wheelset ('default' = the vehicle's [drivetrain])."""
        return [w.drivetrain for w in self.wheelsets.values()]

    @classmethod
    def single(cls, load: float) -> Layout:
        """The layout a vehicle without ``[layout]`` implies: one wheelset at position 0 with
        static wheel load ``load`` [N], one bogie, one controller, load transfer off (one
        wheelset cannot carry a pitch moment), the mass that the load carries (2 Q / g)."""
        return cls(
            mass=2.0 * load / GRAVITY,
            bogies={"bogie": Bogie(pivot=0.0, traction_height=0.0)},
            wheelsets={"ws1": WheelsetPlacement(bogie="bogie", position=0.0, load=load)},
            load_transfer=LoadTransfer(model="off"),
        )


# ----------------------------------------------------------------------------- checks


def _check_bogies(layout: Layout) -> None:
    """Every wheelset on a known bogie; every bogie with at least one wheelset."""
    for name, ws in layout.wheelsets.items():
        if ws.bogie not in layout.bogies:
            raise ValueError(
                f"wheelsets.{name}.bogie = '{ws.bogie}' is not a bogie; expected one of "
                f"{sorted(layout.bogies)}"
            )
    carried = {ws.bogie for ws in layout.wheelsets.values()}
    for name in layout.bogies:
        if name not in carried:
            raise ValueError(
                f"bogies.{name} carries no wheelset; name it in a wheelset's 'bogie' or remove it"
            )


def _check_positions(layout: Layout) -> None:
    """Wheelsets front to rear, no two closer than two wheel radii (they would overlap)."""
    names = layout.wheelset_names
    pos = [w.position for w in layout.wheelsets.values()]
    for i in range(1, len(names)):
        gap = pos[i - 1] - pos[i]
        if abs(gap) < 2 * MIN_WHEEL_RADIUS:
            raise ValueError(
                f"wheelsets.{names[i]}.position = {pos[i]} m: wheelset '{names[i - 1]}' is at "
                f"{pos[i - 1]} m; two wheelsets cannot stand at one position (at least "
                f"{2 * MIN_WHEEL_RADIUS} m apart)"
            )
        if gap < 0:
            raise ValueError(
                f"wheelsets.{names[i]}.position = {pos[i]} m is ahead of '{names[i - 1]}' "
                f"({pos[i - 1]} m); list the wheelsets front to rear (+ = forward, the first "
                "leads)"
            )


def _check_weight(layout: Layout) -> None:
    """Sum of the static wheel loads = the vehicle's weight m g, within WEIGHT_TOLERANCE."""
    weight = layout.mass * GRAVITY
    carried = 2.0 * sum(w.load for w in layout.wheelsets.values())
    if abs(carried - weight) > WEIGHT_TOLERANCE * weight:
        raise ValueError(
            f"wheelsets.*.load: the wheels carry 2 x sum(load) = {carried / 1e3:.2f} kN, but "
            f"layout.mass * g = {layout.mass:g} kg x {GRAVITY} m/s^2 = {weight / 1e3:.2f} kN; "
            f"expected equal within {WEIGHT_TOLERANCE:.1%}"
        )
    if layout.carbody is not None and not layout.carbody.mass < layout.mass:
        raise ValueError(
            f"carbody.mass = {layout.carbody.mass:g} kg is not below layout.mass = "
            f"{layout.mass:g} kg (the vehicle's mass includes the bogies)"
        )


def _check_groups(layout: Layout) -> None:
    """Each wheelset in exactly one controller group (if groups are given)."""
    if not layout.drives:
        return
    owner: dict[str, str] = {}
    for gname, group in layout.drives.items():
        for ws in group.wheelsets:
            if ws not in layout.wheelsets:
                raise ValueError(
                    f"drives.{gname}.wheelsets names '{ws}', which is not a wheelset; expected "
                    f"one of {layout.wheelset_names}"
                )
            if ws in owner:
                where = "twice" if owner[ws] == gname else f"also in drives.{owner[ws]}"
                raise ValueError(
                    f"drives.{gname}.wheelsets: wheelset '{ws}' is {where}; each wheelset's "
                    "motor belongs to exactly one controller group"
                )
            owner[ws] = gname
    missing = [ws for ws in layout.wheelsets if ws not in owner]
    if missing:
        raise ValueError(
            f"drives: wheelset(s) {missing} in no controller group; each wheelset's motor "
            "belongs to exactly one group (or leave out [layout.drives]: one per wheelset)"
        )


def _check_load_transfer(layout: Layout) -> None:
    """The quasi-static pitch balance needs a carbody, two pivots and two wheelsets per bogie."""
    if layout.load_transfer.model != "quasi_static":
        return
    key = "load_transfer.model = 'quasi_static'"
    if layout.carbody is None:
        raise ValueError(f"{key} needs a [layout.carbody] table (mass, cg_height, coupler_height)")
    pivots = [b.pivot for b in layout.bogies.values()]
    if len(pivots) < 2 or max(pivots) - min(pivots) < 2 * MIN_WHEEL_RADIUS:
        raise ValueError(
            f"{key} needs at least two bogies at different pivots (bogies.*.pivot) to carry the "
            "carbody's pitch moment; set it to 'off'"
        )
    for bname in layout.bogies:
        count = sum(ws.bogie == bname for ws in layout.wheelsets.values())
        if count < 2:
            raise ValueError(
                f"{key}: bogies.{bname} has {count} wheelset; the bogie's pitch balance needs at "
                "least two; set the model to 'off'"
            )


def check_drivetrain_names(layout: Layout, named: list[str]) -> None:
    """Every wheelset's drive train is 'default' or one of ``named`` (the vehicle's
    [drivetrains]); raises ValueError naming the key."""
    for name, ws in layout.wheelsets.items():
        if ws.drivetrain != DEFAULT_DRIVETRAIN and ws.drivetrain not in named:
            raise ValueError(
                f"layout.wheelsets.{name}.drivetrain = '{ws.drivetrain}' is not a drive train; "
                f"expected '{DEFAULT_DRIVETRAIN}' (the vehicle's [drivetrain]) or one of "
                f"{sorted(named)} ([drivetrains])"
            )
