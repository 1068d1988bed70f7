"""Typed, validated parameter sets: vehicle (drive train, wheel, contact, motor, control, train).

A vehicle is a TOML file with the schema below; the shipped class 120 set is
``torsim/config/data/br120.toml`` (``--vehicle br120``). Every field carries its unit in its
description. Values are checked on load (unknown keys, wrong types, non-positive stiffnesses,
springs between inertias that do not exist, ...) and any failure becomes a single
:class:`~torsim.errors.TorsimInputError` that names the file, the key and what was expected
(with the field's description and unit).

One rule for every number (``config/strict.py``, the base of every model here, in scenarios and in
campaigns): pydantic's strict mode — a number must be a number (``true`` or ``"3"`` is not
read as 1 or 3, ``"yes"`` is not a boolean, ``3.0`` is not an integer), and it must be finite
(no ``inf``/``nan``). The one exception is ``wheel.transverse_radius``, where ``inf`` means a
flat (cylindrical) tread. Each field also has a range: generous sanity limits, wide enough for
any railway vehicle from a tram to a heavy-haul locomotive, narrow enough to keep out values
that only a typo produces and that break the numerics (a rotor of 1e-9 kg m^2, an infinite
axle stiffness). The bounds are in each field; the main ones:

* inertias 1e-3 … 1e5 kg m^2 (a coupling half on the motor side ~0.1 kg m^2, a locomotive
  rotor reflected to the wheels ~500 kg m^2); stiffnesses 1e3 … 1e12 Nm/rad (rubber couplings
  ~1e5, a solid axle ~1e7, a "rigid" link ~1e3 times that); dampings 0 … 1e8 Nm s/rad;
* wheel radius 0.1 … 1.0 m (330 mm small wheels to 2 m driving wheels), wheel load
  1 … 500 kN (a 50 t heavy-haul axle puts 245 kN on each wheel), moduli 1 … 1000 GPa;
* Polach's parameters: kA, kS and A = μ∞/μ0 in (0, 1] by their definition, μ0 ≤ 2,
  B ≤ 100 s/m (the article's set has 0.7 s/m, Polach's dry and wet sets 0.6 and 0.2);
* time constants and the controller's sample time up to 10 s and 1 s.

Conventions: SI units; drive-train quantities are reflected to the wheelset side unless an
entry names the gear stage it is given on: ``side = "motor"`` (the builder multiplies by
``gear_ratio**2``) or the name of one of ``drivetrain.stages`` (× that stage's ratio², for drives
with more than one reduction).
"""

from __future__ import annotations

import copy
import hashlib
import json
import tomllib
from collections.abc import Iterable, Mapping
from functools import cache
from importlib.resources import files
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    Field,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)
from pydantic_core import PydanticCustomError

from torsim.config.layout import Layout, check_drivetrain_names
from torsim.config.strength import AxleStrength
from torsim.config.strict import Strict as _Strict
from torsim.errors import TorsimInputError
from torsim.files import files_relative_to
from torsim.plugins.registry import CONTACT_LAW_REGISTRY, CONTROLLER_REGISTRY

DATA_DIR = Path(str(files("torsim.config") / "data"))
M = TypeVar("M", bound=BaseModel)
# the transient patch's grid in a coupled run (contact.model = "transient_patch"): the cheapest
# grid within 0.5 % of the finest on an adhesion step's maxima (docs/contact.md)
PATCH_STRIPS, PATCH_ELEMENTS = 20, 40

Side = Annotated[str, Field(min_length=1, max_length=64)]  # "wheel", "motor" or a stage name


def _as_tuple(value: Any) -> Any:
    """TOML and JSON give arrays as lists; strict mode wants a tuple for a fixed-length pair."""
    return tuple(value) if isinstance(value, list) else value


Pair = Annotated[tuple[float, float], BeforeValidator(_as_tuple)]
NamePair = Annotated[tuple[str, str], BeforeValidator(_as_tuple)]


@cache
def builtin_condition_names() -> tuple[str, ...]:
    """Names of the adhesion conditions shipped in ``conditions.toml``."""
    return tuple(sorted(read_toml(DATA_DIR / "conditions.toml")))


def _known_condition(value: str) -> str:
    """A built-in condition name or an existing TOML file (its content is checked on use)."""
    if value.endswith(".toml") or "/" in value:
        if not Path(value).is_file():
            raise ValueError(f"condition file '{value}' not found")
    elif value not in builtin_condition_names():
        raise ValueError(
            f"unknown adhesion condition '{value}'; expected one of "
            f"{list(builtin_condition_names())} or a TOML file path"
        )
    return value


ConditionName = Annotated[str, AfterValidator(_known_condition)]


class Inertia(_Strict):
    """One rotational inertia of the drive train."""

    inertia: float = Field(ge=1e-3, le=1e5, description="moment of inertia [kg m^2]")
    side: Side = Field(
        "wheel", description="gear stage it is given on: 'wheel', 'motor' or a stages name"
    )


class Spring(_Strict):
    """A torsional spring-damper between two inertias of the drive train."""

    between: NamePair = Field(description="names of the two inertias it connects")
    stiffness: float = Field(ge=1e3, le=1e12, description="torsional stiffness [Nm/rad]")
    damping: float = Field(ge=0, le=1e8, description="torsional damping rate [Nm s/rad]")
    side: Side = Field(
        "wheel", description="gear stage it is given on: 'wheel', 'motor' or a stages name"
    )


class DriveTrain(_Strict):
    """The rotational chain (or tree) from rotor to wheels.

    Any connected graph of inertias and spring-dampers; each value is given on its gear stage
    (``side``) and reflected to the wheel side by that stage's ratio squared (equal kinetic and
    strain energy: J_wheel = i² J, k_wheel = i² k, d_wheel = i² d). ``gear_ratio`` is the motor
    stage's; ``stages`` holds further ones (e.g. the intermediate shaft of a two-stage gearbox).
    """

    gear_ratio: float = Field(ge=0.1, le=30, description="motor speed / wheel speed [-]")
    stages: dict[str, Annotated[float, Field(ge=0.1, le=30)]] = Field(
        default_factory=dict,
        description="further gear stages: name -> speed of that stage / wheel speed [-]",
    )
    inertias: dict[str, Inertia] = Field(description="inertias by name, rotor first")
    springs: dict[str, Spring] = Field(description="spring-dampers by name")
    motor: str = Field("rotor", description="inertia the motor torque acts on")
    right_wheel: str = Field("right_wheel", description="directly driven wheel (contact 1)")
    left_wheel: str = Field("left_wheel", description="indirectly driven wheel (contact 2)")
    axle: str = Field("wheelset_axle", description="spring whose torque is the dynamic torque")
    axle_diameter: float = Field(
        0.2, ge=0.01, le=1.0, description="axle shaft diameter for stress [m]"
    )

    @model_validator(mode="after")
    def _check_topology(self) -> DriveTrain:
        names = set(self.inertias)
        for role in ("motor", "right_wheel", "left_wheel"):
            if getattr(self, role) not in names:
                raise ValueError(
                    f"{role} = '{getattr(self, role)}' is not an inertia; expected one of "
                    f"{sorted(names)}"
                )
        for stage in self.stages:
            if stage in ("wheel", "motor") or not stage.strip():
                raise ValueError(
                    f"stages.{stage!r}: 'wheel' and 'motor' are the built-in stages "
                    "(ratio 1 and gear_ratio) and a stage needs a name; name the further stage "
                    "otherwise, e.g. 'intermediate'"
                )
        sides = {"wheel", "motor", *self.stages}
        for kind, items in (("inertias", self.inertias), ("springs", self.springs)):
            for name, item in items.items():
                if item.side not in sides:
                    raise ValueError(
                        f"{kind}.{name}.side = '{item.side}' is not a gear stage; expected one "
                        f"of {sorted(sides)} (add it to drivetrain.stages)"
                    )
        if self.axle not in self.springs:
            raise ValueError(
                f"axle = '{self.axle}' is not a spring; expected one of {sorted(self.springs)}"
            )
        for sname, spring in self.springs.items():
            for end in spring.between:
                if end not in names:
                    raise ValueError(
                        f"springs.{sname}.between names '{end}', which is not an inertia; "
                        f"expected one of {sorted(names)}"
                    )
            if spring.between[0] == spring.between[1]:
                raise ValueError(f"springs.{sname} connects '{spring.between[0]}' to itself")
        # connected: every inertia reachable from the motor through springs
        reached, todo = {self.motor}, [self.motor]
        while todo:
            node = todo.pop()
            for spring in self.springs.values():
                if node in spring.between:
                    other = spring.between[1] if spring.between[0] == node else spring.between[0]
                    if other not in reached:
                        reached.add(other)
                        todo.append(other)
        if reached != names:
            raise ValueError(f"inertias {sorted(names - reached)} are not connected to the motor")
        return self

    def stage_ratio(self, side: str) -> float:
        """Speed of the gear stage ``side`` / wheel speed [-]."""
        if side == "wheel":
            return 1.0
        return self.gear_ratio if side == "motor" else self.stages[side]

    def reflected_inertias(self) -> dict[str, float]:
        """Inertias reflected to the wheel side [kg m^2], in chain order."""
        return {n: j.inertia * self.stage_ratio(j.side) ** 2 for n, j in self.inertias.items()}

    def reflected_springs(self) -> dict[str, tuple[str, str, float, float]]:
        """(end 1, end 2, stiffness [Nm/rad], damping [Nm s/rad]) reflected to the wheel side."""
        out = {}
        for n, s in self.springs.items():
            f = self.stage_ratio(s.side) ** 2
            out[n] = (s.between[0], s.between[1], s.stiffness * f, s.damping * f)
        return out


class Wheel(_Strict):
    """Wheel and rail geometry and material at the contact."""

    radius: float = Field(ge=0.1, le=1.0, description="rolling radius r_w [m]")
    load: float = Field(ge=1e3, le=5e5, description="static wheel load Q [N]")
    transverse_radius: float | None = Field(
        None,
        ge=0.01,
        allow_inf_nan=True,  # inf is meaningful here: no transverse curvature (flat tread)
        description="wheel tread transverse radius [m], >= 0.01; inf or none = flat tread",
    )
    rail_head_radius: float = Field(ge=0.01, le=100, description="rail head transverse radius [m]")
    youngs_modulus: float = Field(
        ge=1e9, le=1e12, description="Young's modulus E of wheel and rail [Pa]"
    )
    poisson: float = Field(ge=0, le=0.5, description="Poisson's ratio nu [-]")


class Contact(_Strict):
    """Tangential contact law and adhesion condition."""

    law: str = Field(
        "polach",
        description="contact law: polach | fastsim | kalker, or a name registered with "
        "torsim.model.contact.laws.register_contact_law (docs/contact.md)",
    )
    condition: ConditionName = Field(
        "article", description="adhesion condition: a built-in name or a TOML file path"
    )
    mu0: float | None = Field(None, gt=0, le=2, description="override of the condition's mu0 [-]")
    k_a: float | None = Field(None, gt=0, le=1, description="override: Polach kA [-]")
    k_s: float | None = Field(None, gt=0, le=1, description="override: Polach kS [-]")
    polach_a: float | None = Field(None, gt=0, le=1, description="override: Polach A [-]")
    polach_b: float | None = Field(None, ge=0, le=100, description="override: Polach B [s/m]")
    v_min: float = Field(
        0.1,
        gt=0,
        le=10,
        description="creepage regularisation speed [m/s]: s = w / sqrt(V^2 + v_min^2)",
    )
    transient: bool = Field(
        False,
        description="transient (relaxation) creep: the creepages are states that follow the "
        "steady creepage over the relaxation length (docs/contact.md)",
    )
    relaxation_length: float | None = Field(
        None,
        gt=0,
        le=10,
        description="override of the relaxation length [m]; default G a b c11 / k_t of the patch",
    )
    fastsim_grid: int = Field(24, ge=4, le=200, description="FASTSIM strips and elements per strip")
    fastsim_pressure: Literal["parabolic", "hertz"] = Field(
        "parabolic", description="FASTSIM traction bound: Kalker's parabolic or Hertzian pressure"
    )
    # The contact model of the coupled run: "law" is the steady law (``law``) or, with
    # ``transient``, its first-order relaxation; "transient_patch" replaces both by the
    # transient distributed patch (docs/contact.md, "The transient patch"). Named ``model``
    # (the spelling): it chooses what computes the force, beside ``law`` (which
    # formula) — the patch uses the rail's condition, not the law.
    model: Literal["law", "transient_patch"] = Field(
        "law",
        description="contact model of the run: law (the steady law, or its relaxation with "
        "transient = true) | transient_patch (the transient distributed patch, docs/contact.md)",
    )
    patch_strips: int = Field(
        PATCH_STRIPS, ge=2, le=200, description="transient patch: lateral strips [-]"
    )
    patch_elements: int = Field(
        PATCH_ELEMENTS,
        ge=4,
        le=400,
        description="transient patch: elements per strip along the rolling direction [-]",
    )

    @field_validator("law")
    @classmethod
    def _known_law(cls, value: str) -> str:
        return CONTACT_LAW_REGISTRY.check(value)

    @field_validator("model")
    @classmethod
    def _one_transient_model(cls, value: str, info) -> str:
        if value == "transient_patch" and info.data.get("transient"):
            raise ValueError(
                "the transient patch has its own contact dynamics and replaces the relaxation "
                "model; expected contact.transient = false with contact.model = "
                "'transient_patch'"
            )
        return value

    @model_serializer(mode="wrap")
    def _dump(self, handler, info):
        # the patch's keys are left out of the JSON dump (the one hashed) unless the patch is
        # the model: a vehicle written before the keys existed keeps its parameter hash (and
        # campaigns resume by it); the Python dump keeps them, so that --set finds the keys
        data = handler(self)
        if info.mode == "json" and isinstance(data, dict) and data.get("model") == "law":
            for key in ("model", "patch_strips", "patch_elements"):
                data.pop(key, None)
        return data


class ConditionFile(_Strict):
    """A named adhesion condition: Polach's five parameters (article eqs. 2-5), as in
    ``conditions.toml`` or a user's condition file."""

    description: str = ""
    mu0: float = Field(gt=0, le=2, description="maximum friction coefficient mu0 [-]")
    k_a: float = Field(gt=0, le=1, description="Polach kA, reduction in the adhesion area [-]")
    k_s: float = Field(gt=0, le=1, description="Polach kS, reduction in the slip area [-]")
    polach_a: float = Field(gt=0, le=1, description="Polach A = mu_inf / mu0 [-]")
    polach_b: float = Field(ge=0, le=100, description="Polach B, friction decay [s/m]")

    @model_validator(mode="after")
    def _ks_below_ka(self) -> ConditionFile:
        if not self.k_s <= self.k_a:
            raise ValueError(f"Polach requires k_s <= k_a, got k_s = {self.k_s}, k_a = {self.k_a}")
        return self


class Motor(_Strict):
    """Torque-controlled traction motor as a PT2 element (article eq. 8)."""

    t_ers: float = Field(gt=0, le=10, description="substitute time constant T_ers [s]")
    t_i: float = Field(gt=0, le=10, description="time constant T_I [s]")

    @model_validator(mode="after")
    def _underdamped(self) -> Motor:
        # control/motor.py solves the PT2 in closed form for the underdamped case only
        # (the article's set: T_I = 2 T_ers)
        if not self.t_i < 4 * self.t_ers:
            raise ValueError(
                f"t_i ({self.t_i} s) must be below 4 t_ers ({4 * self.t_ers} s): torsim's PT2 "
                "motor is underdamped"
            )
        return self


PARAMS_ERROR = "controller_params"  # pydantic error type of a bad [control.params.<kind>] block


def _params_model(kind: str) -> type[BaseModel] | None:
    """The parameter model of the controller ``kind`` (None: it owns no block, or unknown)."""
    obj = CONTROLLER_REGISTRY.lookup(kind)
    return obj[1] if isinstance(obj, tuple) else None


def open_block(kind: str) -> bool:
    """Whether the block ``[control.params.<kind>]`` has required keys (the FMU's file): such a
    block is not filled with defaults, so ``--set`` and a campaign may build it key by key
    (:func:`set_dotted`); other blocks' keys exist and are overridden."""
    params = _params_model(kind)
    return params is not None and any(f.is_required() for f in params.model_fields.values())


def controller_params(blocks: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Every known kind's parameter block, validated, and with its defaults filled in where it
    is not given and has defaults for every key (``control.params``). A bad block raises a
    pydantic error naming ``<kind>.<key>``."""
    for kind in blocks:  # a plug-in's block names it: load it to validate the block
        CONTROLLER_REGISTRY.lookup(kind)
    models = {k: _params_model(k) for k in CONTROLLER_REGISTRY.loaded()}
    unknown = sorted(k for k in blocks if models.get(k) is None)
    if unknown:
        owners = sorted(k for k, m in models.items() if m is not None)
        raise PydanticCustomError(
            PARAMS_ERROR, f"no controller owns the block(s) {unknown}; expected one of {owners}"
        )
    out = {}
    for kind, model in sorted(models.items()):
        if model is None:
            continue
        if kind not in blocks:  # filled with its defaults, if it has them all
            # not a plug-in's: whether it has been loaded in this process (a run looked it up)
            # must not change a vehicle's tree and so its parameter hash; its defaults apply
            # when the controller is built
            if kind in CONTROLLER_REGISTRY.from_plugin:
                continue
            try:
                out[kind] = model().model_dump(mode="json")
            except ValidationError:
                pass  # a block with required keys: checked when the controller is built
            continue
        try:
            out[kind] = model.model_validate(blocks[kind]).model_dump(mode="json")
        except ValidationError as exc:
            detail = describe_validation_error(exc).replace("; ", f"; {kind}.")
            raise PydanticCustomError(PARAMS_ERROR, f"{kind}.{detail}") from None
    return out


class Control(_Strict):
    """Drive/slip controller, chosen by ``kind``."""

    kind: str = Field(
        "schwartz",
        description="schwartz | constant_torque | open_loop | speed_hold | vibration_protection"
        " | fmu",
    )
    sample_time: float = Field(1e-3, ge=1e-5, le=1, description="controller sample time [s]")
    delta_a: float = Field(0.275, gt=0, le=100, description="Schwartz acceleration offset [m/s^2]")
    delta_m: float = Field(
        100.0, gt=0, le=1e6, description="Schwartz torque deviation, motor side [Nm]"
    )
    k_p: float = Field(
        13.3e3, gt=0, le=1e9, description="speed controller gain, wheel side [Nm s/rad]"
    )
    accel_filter_time: float = Field(
        0.2, gt=0, le=100, description="time constant of the vehicle-acceleration estimate [s]"
    )
    torque_filter_time: float = Field(
        0.025, ge=0, le=100, description="smoothing of M_set for the peak storage [s]; 0 = none"
    )
    torque: float = Field(
        0.0, ge=-1e7, le=1e7, description="constant_torque: set value, wheel side [Nm]"
    )
    table: list[Pair] = Field(
        default_factory=list, description="open_loop: [time s, torque Nm wheel side] pairs"
    )
    params: dict[str, dict[str, Any]] = Field(
        default_factory=dict,
        validate_default=True,
        description="parameter blocks of the controllers that own their parameters, by kind "
        "([control.params.<kind>], e.g. vibration_protection); each validated by its "
        "controller's model, defaults filled in (torsim/control/base.py)",
    )

    @field_validator("params")
    @classmethod
    def _controller_params(cls, value: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        return controller_params(value)


class Train(_Strict):
    """The train the locomotive pulls, for resistance and inertia (quarter model per axle)."""

    mass: float = Field(ge=1e3, le=1e8, description="total train mass, locomotive included [kg]")
    driven_axles: int = Field(4, ge=1, le=1000, description="driven axles sharing the train [-]")
    kind: Literal["passenger", "cargo"] = Field("passenger", description="for k_air")
    k_roll: float = Field(1.5e-3, ge=0, le=0.1, description="rolling resistance factor [-] (eq. 6)")
    k_air: float | None = Field(
        None, ge=0, le=1e-3, description="air resistance factor [(km/h)^-2] (eq. 7); none = by kind"
    )

    @property
    def mass_per_axle(self) -> float:
        """Translational mass carried by one drive train [kg]."""
        return self.mass / self.driven_axles


class Vehicle(_Strict):
    """A complete parameter set: one driven wheelset and its share of the train, or with a
    ``layout`` the whole vehicle (its wheelsets use ``drivetrain`` or one of ``drivetrains``).

    Validated (pydantic) from a vehicle file (:func:`load_vehicle`); every field is in SI
    units and carries its description (``torsim model params``).

    Attributes
    ----------
    name, description : str
        Identification.
    drivetrain : DriveTrain
        Inertias [kg m²], springs [N m/rad] and dampers [N m s/rad], gear ratio [-], axle
        diameter [m].
    wheel : Wheel
        Wheel radius [m] and the contact geometry.
    contact : Contact
        Contact law (``polach``, ``fastsim``, ``kalker`` or a plug-in), rail condition,
        regularisation speed ``v_min`` [m/s], transient creep.
    motor : Motor
        The PT2 traction motor's dynamics.
    control : Control
        The controller (``kind``) and its parameters; sample time [s].
    train : Train
        Train mass [kg] and driven axles [-].
    layout : Layout, optional
        The whole vehicle: carbody, bogies, wheelsets, controller groups, axle-load transfer
        (docs/locomotive.md); None = one driven wheelset.
    drivetrains : dict of str to DriveTrain
        Further named drive trains a layout's wheelset may use.
    strength : AxleStrength, optional
        Axle and press-fit verification inputs (torsim/model/strength.py), not part of the hash.
    """

    name: str
    description: str = ""
    drivetrain: DriveTrain
    wheel: Wheel
    contact: Contact = Contact()
    motor: Motor
    control: Control = Control()
    train: Train
    # exclude_if: a vehicle without a layout dumps (and hashes) exactly as before these fields
    drivetrains: dict[str, DriveTrain] = Field(
        default_factory=dict,
        exclude_if=lambda value: not value,
        description="further named drive trains a layout's wheelset may use ('default' is "
        "the [drivetrain] above)",
    )
    # the whole vehicle: carbody, bogies, wheelsets, controller groups (docs/locomotive.md);
    # none = one driven wheelset. No description: a layout's cross-check names its own key.
    layout: Layout | None = Field(None, exclude_if=lambda value: value is None)
    # axle and press-fit verification inputs (torsim/model/strength.py); no part of the simulation,
    # so excluded from the dump: a case's hash and stored tree do not change with it (and a
    # copy made by with_overrides/--set carries none: read it from the loaded file)
    strength: AxleStrength | None = Field(None, exclude=True)

    @model_validator(mode="after")
    def _check_layout(self) -> Vehicle:
        if "default" in self.drivetrains:
            raise ValueError("drivetrains.default: 'default' names the [drivetrain] table")
        if self.layout is not None:
            check_drivetrain_names(self.layout, list(self.drivetrains))
            if self.train.mass < self.layout.mass:
                raise ValueError(
                    f"train.mass = {self.train.mass:g} kg is below layout.mass = "
                    f"{self.layout.mass:g} kg; train.mass is the whole train, locomotive included"
                )
            if self.train.driven_axles < len(self.layout.wheelsets):
                raise ValueError(
                    f"train.driven_axles = {self.train.driven_axles} is below the layout's "
                    f"{len(self.layout.wheelsets)} driven wheelsets (the axles sharing the train)"
                )
        return self

    def param_hash(self) -> str:
        """SHA-256 of the canonical JSON of the whole tree."""
        return stable_hash(self.model_dump(mode="json"))


def stable_hash(data: Any) -> str:
    """SHA-256 hex digest of ``data`` as canonical JSON (sorted keys)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


# ----------------------------------------------------------------------------- loading


def read_toml(path: Path) -> dict:
    """Read a TOML file (UTF-8, as TOML requires); a missing, unreadable, non-UTF-8 or malformed
    file is a TorsimInputError naming it."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
        return tomllib.loads(text)
    except FileNotFoundError:
        raise TorsimInputError("file not found", source=str(path)) from None
    except IsADirectoryError:
        raise TorsimInputError("is a directory; expected a TOML file", source=str(path)) from None
    except UnicodeDecodeError as exc:
        raise TorsimInputError(
            f"not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}); "
            "expected a TOML file",
            source=str(path),
        ) from None
    except OSError as exc:
        raise TorsimInputError(f"cannot be read ({exc.strerror})", source=str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise TorsimInputError(f"not valid TOML ({exc})", source=str(path)) from None


def builtin_conditions() -> dict[str, dict]:
    """The shipped named conditions (article, dry, wet) as raw dicts (data/conditions.toml)."""
    return read_toml(DATA_DIR / "conditions.toml")


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML literal (number, bool, array, quoted string) or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def set_dotted(data: dict, path: str, value: Any, source: str = "--set") -> None:
    """Set ``data[a][b][c] = value`` for ``path = 'a.b.c'``; the path must already exist —
    except within the block ``control.params.<kind>`` of a controller whose block has required
    keys (base.py ``open_block``: the FMU's file), which is not in a tree until it is given:
    there a missing table or key is added, and the controller's model then refuses what it
    does not know (naming ``control.params.<kind>.<key>``)."""
    keys = path.split(".")
    node = data
    for i, k in enumerate(keys):
        if isinstance(node, dict) and k not in node and _in_open_block(keys[: i + 1]):
            node[k] = copy.deepcopy(value) if i == len(keys) - 1 else {}
        if not isinstance(node, dict) or k not in node:
            where = ".".join(keys[:i]) or "the top level"
            options = sorted(node) if isinstance(node, dict) else []
            raise TorsimInputError(
                f"no key '{k}' under {where}; expected one of {options}", source=source, key=path
            )
        if i == len(keys) - 1:
            # a copy: a later dotted key into this value must not change the caller's object
            # (a campaign's [set] table is shared by all its cases)
            node[k] = copy.deepcopy(value)
        else:
            node = node[k]


def _in_open_block(keys: list[str]) -> bool:
    """``keys`` lie in ``control.params.<kind>`` (of a vehicle tree, or ``vehicle.…``) of a
    controller whose block has required keys."""
    tail = keys[1:] if keys[:1] == ["vehicle"] else keys
    return len(tail) >= 3 and tail[:2] == ["control", "params"] and open_block(tail[2])


def split_override(item: str) -> tuple[str, Any]:
    """``'a.b=3'`` → ``('a.b', 3)``."""
    if "=" not in item:
        raise TorsimInputError("expected KEY=VALUE", source="--set", key=item)
    key, _, value = item.partition("=")
    return key.strip(), parse_value(value.strip())


def validate(model: type[BaseModel], data: dict, source: str) -> Any:
    """Validate ``data`` as ``model``; any failure becomes one TorsimInputError."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise TorsimInputError(describe_validation_error(exc, model), source=source) from None


def load_toml(model: type[M], path: str | Path) -> M:
    """The TOML file ``path`` validated as ``model``; a missing or malformed file, an unknown key
    or a bad value is one TorsimInputError naming the file."""
    return validate(model, read_toml(Path(path)), source=str(path))


def describe_validation_error(exc: ValidationError, model: type[BaseModel] | None = None) -> str:
    """All pydantic errors on one line: 'key: what was expected (got …) — description [unit]'.

    ``model`` (the validated class) lets each error quote its field's description, which
    carries the unit."""
    parts: dict[str, str] = {}  # by key: the members of a union report one key twice
    for err in exc.errors(include_url=False):
        loc = [p for p in err["loc"] if not _is_union_tag(p)]
        key = ".".join(str(p) for p in loc)
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "missing":
            msg = "required key is missing"
        got = err.get("input")
        got_txt = "" if err["type"] in ("missing", "extra_forbidden") else f" (got {got!r})"
        if isinstance(got, dict):  # an error of a whole table (a model validator): no echo
            got_txt = ""
        elif isinstance(got, list) and len(repr(got)) > 80:
            got_txt = " (got a list)"
        about = field_description(model, loc) if model is not None else None
        about_txt = f" — {about}" if about else ""
        text = f"{msg}{got_txt}{about_txt}"
        parts[key] = f"{key}: {text}" if key else text
    return " ".join("; ".join(parts.values()).split())  # one line, whatever the messages hold


def _is_union_tag(part: Any) -> bool:
    """pydantic puts the tried member of a union into ``loc`` ('float', 'list[...]', 'Range')."""
    return isinstance(part, str) and (part[:1].isupper() or "[" in part or part in _TYPE_TAGS)


_TYPE_TAGS = {
    "float",
    "int",
    "str",
    "bool",
    "none",
    "list",
    "range",
    "function-after",
    "function-before",
}


def field_description(model: type[BaseModel], loc: list) -> str | None:
    """The ``description`` of the field at ``loc`` (dict keys and list indices followed)."""
    info = None
    typ: Any = model  # a model, then the annotation of each part of ``loc``
    for part in loc:
        typ = _model_in(typ)
        if isinstance(typ, type) and issubclass(typ, BaseModel):
            if part not in typ.model_fields:
                return None
            info = typ.model_fields[part]
            typ = info.annotation
        else:  # a dict value, a list or tuple item
            args = get_args(_unwrap(typ))
            typ = args[-1] if args else None
    return info.description if info is not None else None


def _unwrap(typ: Any) -> Any:
    """``Annotated[X, ...]`` → X."""
    while get_origin(typ) is Annotated:
        typ = get_args(typ)[0]
    return typ


def _model_in(typ: Any) -> Any:
    """The model class in ``X | None`` or ``Annotated[X, ...]``, else the type itself."""
    typ = _unwrap(typ)
    if get_origin(typ) in (Union, UnionType):
        for arg in get_args(typ):
            arg = _unwrap(arg)
            if isinstance(arg, type) and issubclass(arg, BaseModel):
                return arg
        members = [a for a in get_args(typ) if a is not type(None)]
        return members[0] if len(members) == 1 else typ
    return typ


def names_in(folder: Path, exclude: tuple[str, ...] = ()) -> list[str]:
    """Stems of the TOML files shipped in ``folder``."""
    return sorted(p.stem for p in folder.glob("*.toml") if p.stem not in exclude)


def named_toml(
    name_or_path: str, folder: Path, kind: str, source: str, exclude: tuple[str, ...] = ()
) -> Path:
    """A shipped name (a TOML file in ``folder``) or a TOML file path; unknown names are a
    TorsimInputError listing the shipped ones."""
    if name_or_path.endswith(".toml") or "/" in name_or_path:
        return Path(name_or_path)
    path = folder / f"{name_or_path}.toml"
    if name_or_path in exclude or not path.exists():
        raise TorsimInputError(
            f"unknown {kind} '{name_or_path}'; expected one of {names_in(folder, exclude)} or a "
            "TOML file path",
            source=source,
        )
    return path


def vehicle_path(name_or_path: str) -> Path:
    """Resolve ``--vehicle``: a shipped name (``br120``) or a TOML file path."""
    return named_toml(name_or_path, DATA_DIR, "vehicle", "--vehicle", exclude=("conditions",))


def load_vehicle(name_or_path: str = "br120", overrides: Iterable[tuple[str, Any]] = ()) -> Vehicle:
    """Load and validate a vehicle, then apply dotted overrides.

    Parameters
    ----------
    name_or_path : str, default "br120"
        A shipped vehicle's name (``br120``, the article's class 120 locomotive) or the path
        of a TOML file.
    overrides : iterable of (str, object), optional
        ``(dotted.key, value)`` pairs, e.g. ``("drivetrain.springs.wheelset_axle.stiffness",
        8e6)`` [N m/rad], applied in order and validated with the whole tree.

    Returns
    -------
    Vehicle
        The validated vehicle (SI units).

    Raises
    ------
    TorsimInputError
        Naming the file and the key on a missing file, an unknown key or a bad value.
    """
    path = vehicle_path(name_or_path)
    with files_relative_to(path.parent):  # e.g. an FMU file named in the vehicle file
        vehicle = load_toml(Vehicle, path)
    if overrides:
        vehicle = with_overrides(vehicle, overrides, source=f"{path} with --set")
    return vehicle


def with_overrides(
    model: M,
    overrides: Mapping[str, Any] | Iterable[tuple[str, Any]],
    source: str | None = None,
    key_source: str = "--set",
) -> M:
    """A copy of ``model`` with dotted-path overrides applied to its full tree and the result
    validated as a whole — the one override path of ``--set``, of a campaign's
    ``[set]``/``[grid]`` and of the API.

    Parameters
    ----------
    model : Vehicle or Scenario
        Any parameter model of torsim; it is left unchanged.
    overrides : mapping or iterable of (str, object)
        ``{"a.b": value}`` or ``[("a.b", value), ...]``, applied in order; values in the
        key's SI unit (e.g. ``("drivetrain.springs.wheelset_axle.stiffness", 8e6)`` [N m/rad]).
    source : str, optional
        Where the values came from, for messages (default: the model's name "with
        overrides").
    key_source : str, default "--set"
        What an unknown key is reported under.

    Returns
    -------
    Vehicle or Scenario
        A new, validated model of the same type.

    Raises
    ------
    TorsimInputError
        A key that is not in the tree (naming ``key_source`` and the key), or a value the
        model refuses (naming ``source``)."""
    items = overrides.items() if isinstance(overrides, Mapping) else overrides
    # deep copy: the dump may share mutable values with ``model``, which must stay unchanged
    tree = copy.deepcopy(model.model_dump(mode="python"))
    for key, value in items:
        set_dotted(tree, key, value, source=key_source)
    if source is None:
        source = f"{getattr(model, 'name', type(model).__name__)} with overrides"
    return validate(type(model), tree, source=source)
