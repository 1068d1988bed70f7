"""The vehicle file's optional ``[strength]`` table: the axle's sections, the wheel's press fit
and the bending moments of the load cases, every value with its unit and source (inputs only;
the formulas that use them are in torsim/model/strength.py, docs/strength.md)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from torsim.config.strict import Strict as _Strict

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
