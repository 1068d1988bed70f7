"""The driven wheelsets of one vehicle as the simulation sees them.

A vehicle file without ``[layout]`` is one driven wheelset under its share of the train
(N = 1: position 0, one controller group); a vehicle with a layout (torsim/config/layout.py,
docs/locomotive.md) has N wheelsets along the vehicle, each with its own drive train and PT2
motor, grouped onto controllers. :class:`Wheelsets` is that information flattened into what
the coupling (torsim/run/coupling.py) and the control sampler (torsim/run/simulation.py) need.

Positions: ``offsets[j]`` is wheelset j's position along the vehicle minus wheelset 1's (the
leading one, index 0) [m], ≤ 0 for the wheelsets behind it. The vehicle coordinate x is
wheelset 1's track position; wheelset j is at x + offsets[j].

Train share: the vehicle node carries N × ``train.mass_per_axle`` and N × the per-axle
resistance — the same share per driven axle as the single-wheelset model, so N identical
wheelsets under identical conditions move exactly as one (the consistency case, a test).
"""

from __future__ import annotations

from dataclasses import dataclass

from torsim.config.parameters import DriveTrain, Vehicle


@dataclass(frozen=True)
class Wheelsets:
    """N driven wheelsets: names, offsets [m], static wheel loads [N], drive trains, groups."""

    names: tuple[str, ...]
    offsets: tuple[float, ...]  # [m] position − wheelset 1's position (≤ 0 behind it)
    loads: tuple[float, ...]  # [N] static load Q of each wheel of the wheelset
    drivetrains: tuple[DriveTrain, ...]
    groups: tuple[tuple[int, ...], ...]  # wheelset indices per controller group, in order
    group_names: tuple[str, ...] = ()  # the groups' names (layout.drives), else group<k>

    def __post_init__(self):
        n = len(self.names)
        if not (len(self.offsets) == len(self.loads) == len(self.drivetrains) == n) or n < 1:
            raise ValueError("names, offsets, loads and drivetrains need one entry per wheelset")
        members = sorted(j for g in self.groups for j in g)
        if members != list(range(n)):
            raise ValueError(f"every wheelset in exactly one group; got groups {self.groups}")

    @property
    def count(self) -> int:
        """N, the number of driven wheelsets."""
        return len(self.names)

    @property
    def single(self) -> bool:
        """True for today's one-wheelset vehicle (its columns keep their N = 1 names)."""
        return self.count == 1

    def group_name(self, group: int) -> str:
        """The name of controller group ``group`` (index)."""
        return self.group_names[group] if self.group_names else f"group{group + 1}"

    def group_of(self, wheelset: int) -> int:
        """Index of the controller group driving ``wheelset``."""
        return next(g for g, members in enumerate(self.groups) if wheelset in members)

    def prefix(self, wheelset: int) -> str:
        """Prefix of the wheelset's Exudyn item names ('' for N = 1: today's names)."""
        return "" if self.single else f"{self.names[wheelset]}."

    def suffix(self, wheelset: int) -> str:
        """Suffix of the wheelset's Result columns ('' for N = 1: today's columns)."""
        return "" if self.single else f".{self.names[wheelset]}"

    @classmethod
    def uniform(
        cls,
        vehicle: Vehicle,
        offsets: tuple[float, ...],
        groups: tuple[tuple[int, ...], ...] | None = None,
        names: tuple[str, ...] | None = None,
    ) -> Wheelsets:
        """N copies of the vehicle's drive train and wheel load at ``offsets`` [m]; one group
        per wheelset unless ``groups`` is given (tests, studies of a layout's effect)."""
        n = len(offsets)
        return cls(
            names=names or tuple(f"ws{j + 1}" for j in range(n)),
            offsets=tuple(float(o) for o in offsets),
            loads=(vehicle.wheel.load,) * n,
            drivetrains=(vehicle.drivetrain,) * n,
            groups=groups or tuple((j,) for j in range(n)),
        )


def vehicle_wheelsets(vehicle: Vehicle) -> Wheelsets:
    """The vehicle's wheelsets: from its ``layout`` if it has one, else the single wheelset."""
    layout = getattr(vehicle, "layout", None)
    if layout is None:
        return Wheelsets.uniform(vehicle, (0.0,))
    positions = [float(p) for p in layout.positions]
    drivetrains = getattr(vehicle, "drivetrains", {}) or {}
    trains = tuple(
        vehicle.drivetrain if p.drivetrain == "default" else drivetrains[p.drivetrain]
        for p in layout.wheelsets.values()
    )
    return Wheelsets(
        names=tuple(layout.wheelset_names),
        offsets=tuple(p - positions[0] for p in positions),
        loads=tuple(float(q) for q in layout.static_loads),
        drivetrains=trains,
        groups=tuple(tuple(g) for g in layout.groups),
        group_names=tuple(layout.group_names),
    )
