"""What the axle and the wheel press fit carry: torsional and combined stress, press-fit holding.

Inputs are the vehicle TOML's optional ``[strength]`` table (:class:`AxleStrength`), every
value with its source; torsim computes the torsion and takes everything a standard or a
drawing fixes — the bending moments of the load cases, the permissible values — as the user's
inputs. It invents no limit: a section without ``permissible_stress`` is reported as "no limit
given".

Formulas (SI units: m, Nm, Pa):

* **Torsional shear stress** of a circular axle section, outer diameter d, bore d_i (0: solid)
  — elementary torsion of a circular tube, τ = M_t r / I_p with I_p = π (d⁴ − d_i⁴)/32:
  τ = 16 M_t d / (π (d⁴ − d_i⁴)). A hollow axle's τ exceeds a solid one's of the same d by
  d⁴ / (d⁴ − d_i⁴).
* **Combined stress** with the bending moments of a load case. EN 13103-1 / EN 13104 (axles
  with external journals) combine the two bending moments M_x, M_z of a section and the
  torsional moment M_y into a resultant M_R = √(M_x² + M_y² + M_z²) and take the stress
  σ = K · 32 M_R d / (π (d⁴ − d_i⁴)), K the section's stress-concentration factor. How sure:
  this is the rule as secondary sources quote it (e.g. Nwe and Pimsarn, Math. Model. Eng.
  Probl. 10 (2023) 897–905, who compute "in accordance with EN 13104"); the standard's text
  itself was not available here — check it against your copy. K and the permissible stresses
  (EA1N/EA1T/EA4T, per section) are the standard's and the user's inputs; K defaults to 1
  (nominal stress), which the report says.
* **Press fit** (Lamé, thick-walled cylinders; e.g. Shigley's Mechanical Engineering Design,
  "Press and shrink fits"): the interface pressure of a hub (outer diameter D, modulus E_o,
  Poisson ν_o) on a shaft seat (diameter d, bore d_i, E_i, ν_i) with diametral interference δ:
  p = (δ/2) / [ R/E_o ((D² + d²)/(D² − d²) + ν_o) + R/E_i ((d² + d_i²)/(d² − d_i²) − ν_i) ],
  R = d/2. For one steel (E_o = E_i = E, ν cancels) it is
  p = (E δ / (2 d)) (1 − (d_i/d)²)(1 − (d/D)²) / (1 − (d_i/D)²).
  Holding torque, friction μ over the seat area π d L at lever d/2: M_hold = (π/2) μ p d² L;
  slip safety S = M_hold / M_t,max. A wheel disc is no uniform thick ring: D is the diameter
  of an equivalent ring — the hub's outer diameter where the disc's web joins it (the web
  stiffens the hub, so the equivalent D is somewhat larger and this p a lower bound); say in
  ``hub_outer_meaning`` which D you give.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Strict(BaseModel):
    """The input models' rule (torsim.config.parameters._Strict, which imports this module):
    unknown keys refused, strict types, finite numbers only."""

    model_config = ConfigDict(
        extra="forbid", validate_assignment=True, strict=True, allow_inf_nan=False
    )


STRESS_UNITS = {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "N/mm2": 1e6, "N/mm^2": 1e6, "GPa": 1e9}


class Limit(_Strict):
    """A permissible value, with its unit and where it comes from (standard, drawing)."""

    value: float = Field(gt=0, description="the permissible value, in ``unit``")
    unit: str = Field(min_length=1, description="its unit: Pa, kPa, MPa, N/mm2, GPa, or '-'")
    source: str = Field(min_length=1, description="the standard, drawing or report it is from")

    @model_validator(mode="after")
    def _known_unit(self) -> Limit:
        if self.unit != "-" and self.unit not in STRESS_UNITS:
            raise ValueError(f"unit '{self.unit}' unknown; expected one of {[*STRESS_UNITS, '-']}")
        return self

    def si(self) -> float:
        """The value in SI (Pa for a stress, as is for '-')."""
        return self.value * STRESS_UNITS.get(self.unit, 1.0)


class LoadCase(_Strict):
    """Bending moments of one load case at one section (EN 13103-1's load cases; inputs)."""

    name: str = Field(min_length=1)
    section: Literal["wheel_seat", "body"] = Field(description="the section it acts on")
    bending_x: float = Field(ge=0, le=1e8, description="bending moment M_x [Nm]")
    bending_z: float = Field(ge=0, le=1e8, description="bending moment M_z [Nm]")
    source: str = Field(min_length=1, description="where the moments come from")


class AxleSection(_Strict):
    """A circular section of the axle."""

    diameter: float = Field(gt=0.01, le=1.0, description="outer diameter d [m]")
    bore: float = Field(0.0, ge=0, le=1.0, description="bore d_i [m]; 0: solid")
    stress_concentration: float = Field(
        1.0, ge=1, le=10, description="stress-concentration factor K of the section [-]"
    )
    permissible_stress: Limit | None = Field(None, description="the section's limit")
    source: str = Field(min_length=1, description="where the diameters come from")

    @model_validator(mode="after")
    def _bore_inside(self) -> AxleSection:
        if not self.bore < self.diameter:
            raise ValueError(f"bore ({self.bore} m) must be below diameter ({self.diameter} m)")
        return self


class PressFit(_Strict):
    """The wheel's press fit on the wheel seat (see module docstring)."""

    seat_diameter: float = Field(gt=0.01, le=1.0, description="seat diameter d [m]")
    bore: float = Field(0.0, ge=0, le=1.0, description="axle bore at the seat d_i [m]")
    hub_outer_diameter: float = Field(gt=0.01, le=3.0, description="hub outer diameter D [m]")
    hub_outer_meaning: str = Field(min_length=1, description="what D stands for on the disc")
    seat_length: float = Field(gt=0.005, le=1.0, description="seat length L [m]")
    interference: float = Field(gt=0, le=0.01, description="diametral interference δ [m]")
    friction: float = Field(gt=0, le=1.0, description="friction coefficient μ_pf [-]")
    youngs_modulus_hub: float = Field(210e9, ge=1e9, le=1e12, description="E_o [Pa]")
    youngs_modulus_shaft: float = Field(210e9, ge=1e9, le=1e12, description="E_i [Pa]")
    poisson_hub: float = Field(0.3, ge=0, le=0.5, description="ν_o [-]")
    poisson_shaft: float = Field(0.3, ge=0, le=0.5, description="ν_i [-]")
    required_safety: Limit | None = Field(None, description="required slip safety [-]")
    source: str = Field(min_length=1, description="where the press-fit values come from")

    @model_validator(mode="after")
    def _ordered(self) -> PressFit:
        if not self.bore < self.seat_diameter < self.hub_outer_diameter:
            raise ValueError("expected bore < seat_diameter < hub_outer_diameter")
        return self


class AxleStrength(_Strict):
    """The vehicle's ``[strength]`` table: sections, press fit, load cases (inputs)."""

    wheel_seat: AxleSection
    body: AxleSection
    press_fit: PressFit
    load_cases: list[LoadCase] = Field(default_factory=list)


def shear_stress(torque: float, diameter: float, bore: float = 0.0) -> float:
    """τ = 16 M_t d / (π (d⁴ − d_i⁴)) [Pa] of a circular (tube) section; M_t [Nm], d, d_i [m]."""
    return 16.0 * abs(torque) * diameter / (math.pi * (diameter**4 - bore**4))


def combined_stress(
    torque: float,
    bending_x: float,
    bending_z: float,
    diameter: float,
    bore: float = 0.0,
    concentration: float = 1.0,
) -> float:
    """σ = K · 32 M_R d / (π (d⁴ − d_i⁴)), M_R = √(M_x² + M_y² + M_z²) [Pa] (EN 13103-1 /
    EN 13104 as quoted, see module docstring); moments [Nm], torsion M_y = ``torque``."""
    resultant = math.sqrt(bending_x**2 + torque**2 + bending_z**2)
    return concentration * 32.0 * resultant * diameter / (math.pi * (diameter**4 - bore**4))


def lame_pressure(fit: PressFit) -> float:
    """Interface pressure p [Pa] of the press fit, Lamé with hub and shaft materials apart."""
    d, di, big_d, delta = fit.seat_diameter, fit.bore, fit.hub_outer_diameter, fit.interference
    r = d / 2.0
    hub = r / fit.youngs_modulus_hub * ((big_d**2 + d**2) / (big_d**2 - d**2) + fit.poisson_hub)
    shaft = r / fit.youngs_modulus_shaft * ((d**2 + di**2) / (d**2 - di**2) - fit.poisson_shaft)
    return (delta / 2.0) / (hub + shaft)


def lame_pressure_same_steel(
    youngs_modulus: float, interference: float, d: float, d_inner: float, d_outer: float
) -> float:
    """p = (E δ / (2 d)) (1 − (d_i/d)²)(1 − (d/D)²) / (1 − (d_i/D)²) [Pa]: hub and shaft of one
    material (the closed form :func:`lame_pressure` reduces to)."""
    return (
        youngs_modulus
        * interference
        / (2.0 * d)
        * (1.0 - (d_inner / d) ** 2)
        * (1.0 - (d / d_outer) ** 2)
        / (1.0 - (d_inner / d_outer) ** 2)
    )


def holding_torque(fit: PressFit) -> float:
    """M_hold = (π/2) μ p d² L [Nm]."""
    return (
        0.5 * math.pi * fit.friction * lame_pressure(fit) * fit.seat_diameter**2 * fit.seat_length
    )


def verification(strength: AxleStrength, torques: dict[str, float]) -> dict:
    """Stresses and safeties for each named torque (e.g. ``{"estimate": …, "low": …,
    "high": …}`` of a return level, or the largest simulated) [Nm].

    Returns ``sections`` (per section and torque: τ [Pa], the limit if one is given, and per
    load case the combined σ), ``press_fit`` (p [Pa], M_hold [Nm], per torque the slip safety
    and whether it meets a required safety if one is given)."""
    sections = {}
    for name, sec in (("wheel_seat", strength.wheel_seat), ("body", strength.body)):
        limit = sec.permissible_stress
        rows = {}
        for label, m in torques.items():
            tau = sec.stress_concentration * shear_stress(m, sec.diameter, sec.bore)
            cases = {
                lc.name: combined_stress(
                    m, lc.bending_x, lc.bending_z, sec.diameter, sec.bore, sec.stress_concentration
                )
                for lc in strength.load_cases
                if lc.section == name
            }
            worst = max([tau, *cases.values()])
            rows[label] = {
                "torque_nm": m,
                "shear_pa": tau,
                "combined_pa": cases,
                "utilisation": worst / limit.si() if limit else None,
            }
        sections[name] = {
            "diameter_m": sec.diameter,
            "bore_m": sec.bore,
            "stress_concentration": sec.stress_concentration,
            "hollow_factor": sec.diameter**4 / (sec.diameter**4 - sec.bore**4),
            "limit": limit.model_dump() if limit else None,
            "torques": rows,
        }
    fit = strength.press_fit
    m_hold = holding_torque(fit)
    required = fit.required_safety
    safeties = {
        label: {
            "torque_nm": m,
            "slip_safety": m_hold / abs(m) if m else math.inf,
            "meets_required": (m_hold / abs(m) >= required.value) if required and m else None,
        }
        for label, m in torques.items()
    }
    return {
        "sections": sections,
        "press_fit": {
            "pressure_pa": lame_pressure(fit),
            "holding_torque_nm": m_hold,
            "required_safety": required.model_dump() if required else None,
            "torques": safeties,
        },
    }
