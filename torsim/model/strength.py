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
  d⁴ / (d⁴ − d_i⁴). τ is reported beside the check, labelled as a shear stress; it is never
  compared with a permissible stress (EN 13103-1's limits are for the normal stress σ below).
* **Combined stress** with the bending moments of a load case. EN 13103-1 / EN 13104 (axles
  with external journals) combine the two bending moments M_x, M_z of a section and the
  torsional moment M_y into a resultant M_R = √(M_x² + M_y² + M_z²) and take the stress
  σ = K · 32 M_R d / (π (d⁴ − d_i⁴)), K the section's stress-concentration factor. How sure:
  this is the rule as secondary sources quote it (e.g. Nwe and Pimsarn, Math. Model. Eng.
  Probl. 10 (2023) 897–905, who compute "in accordance with EN 13104"); the standard's text
  itself was not available here — check it against your copy. K and the permissible stresses
  (EA1N/EA1T/EA4T, per section) are the standard's and the user's inputs; K defaults to 1
  (nominal stress), which the report says.
* **The check** (always this one, with or without load cases): the equivalent stress of a
  section is the largest σ of torsion alone — M_R = M_t, σ = 32 M_t d / (π (d⁴ − d_i⁴)) = 2τ —
  and of each load case given for it; its utilisation σ / σ_perm must not exceed 1. A press fit
  passes where S = M_hold / M_t reaches the required slip safety, or 1 where none is given (below
  1 the wheel turns on its seat). A verdict resting on an input whose source is marked ``[U]``
  (a typical or uncertain value) says so (:func:`verification`'s ``uncertain_inputs``).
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

from torsim.config.strength import (  # the [strength] table's schema
    AxleSection,
    AxleStrength,
    Limit,
    LoadCase,
    PressFit,
)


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


def torsion_stress(torque: float, diameter: float, bore: float = 0.0) -> float:
    """σ = 32 M_t d / (π (d⁴ − d_i⁴)) [Pa]: EN 13103-1's stress of a section under torsion
    alone (the resultant moment M_R = M_t), twice the shear stress τ of :func:`shear_stress`.
    This, not τ, is what a permissible stress of the standard is compared with."""
    return combined_stress(torque, 0.0, 0.0, diameter, bore)


def uncertain(source: str) -> bool:
    """Whether an input's ``source`` marks it as a typical or uncertain value ("[U]")."""
    return "[U]" in source


def _section_row(sec: AxleSection, name: str, m: float, cases: list[LoadCase]) -> dict:
    """One torque's stresses and check at one section: τ beside, the equivalent σ (largest of
    torsion alone and each load case's resultant) against the permissible stress."""
    k = sec.stress_concentration
    combined = {
        lc.name: combined_stress(m, lc.bending_x, lc.bending_z, sec.diameter, sec.bore, k)
        for lc in cases
    }
    torsion = k * torsion_stress(m, sec.diameter, sec.bore)
    governing, equivalent = max([("torsion alone", torsion), *combined.items()], key=lambda c: c[1])
    limit = sec.permissible_stress
    util = equivalent / limit.si() if limit is not None else None
    if limit is None or util is None:
        passes, reason = None, "no permissible stress given: not checked"
    elif util > 1.0:
        passes = False
        reason = (
            f"{name}: σ = {equivalent / 1e6:.1f} MPa ({governing}) exceeds the permissible "
            f"{limit.si() / 1e6:.1f} MPa (utilisation {util:.2f} > 1)"
        )
    else:
        passes, reason = True, f"utilisation {util:.2f} ≤ 1"
    return {
        "torque_nm": m,
        "shear_pa": k * shear_stress(m, sec.diameter, sec.bore),
        "torsion_pa": torsion,
        "combined_pa": combined,
        "equivalent_pa": equivalent,
        "governing": governing,
        "utilisation": util,
        "passes": passes,
        "reason": reason,
    }


def _slip_row(m_hold: float, m: float, required: Limit | None) -> dict:
    """One torque's slip safety S = M_hold / M_t against the required value (1 where none is
    given: below it the wheel turns on its seat)."""
    safety = m_hold / abs(m) if m else math.inf
    need = required.value if required else 1.0
    what = "the required" if required else "1 (no required safety given: the wheel slips)"
    passes = safety >= need
    reason = (
        f"slip safety {safety:.2f} ≥ {need:g}"
        if passes
        else f"press fit: slip safety {safety:.2f} below {what} {need:g}"
    )
    return {
        "torque_nm": m,
        "slip_safety": safety,
        "meets_required": (safety >= required.value) if required and m else None,
        "passes": passes,
        "reason": reason,
    }


def verification(strength: AxleStrength, torques: dict[str, float]) -> dict:
    """Stresses, safeties and the verdict for each named torque (e.g. ``{"estimate": …,
    "low": …, "high": …}`` of a return level, or the largest simulated) [Nm].

    Returns ``sections`` (per section and torque: τ [Pa] labelled as shear, the torsion-alone σ
    and per load case the combined σ [Pa], the governing equivalent σ, its utilisation over the
    permissible stress and ``passes``/``reason``), ``press_fit`` (p [Pa], M_hold [Nm], per
    torque the slip safety and ``passes``/``reason``), and the verdict: ``passes`` (False if any
    row fails), ``failures`` (each failing row's reason, labelled by torque) and
    ``uncertain_inputs`` (the parts whose source is marked [U]: a verdict resting on them is a
    verdict on typical values, not on the vehicle's)."""
    sections = {}
    failures: list[str] = []
    uncertain_inputs: list[str] = []
    for name, sec in (("wheel_seat", strength.wheel_seat), ("body", strength.body)):
        cases = [lc for lc in strength.load_cases if lc.section == name]
        rows = {label: _section_row(sec, name, m, cases) for label, m in torques.items()}
        failures += [f"{label}: {r['reason']}" for label, r in rows.items() if r["passes"] is False]
        limit = sec.permissible_stress
        sources = [sec.source, *(lc.source for lc in cases), *([limit.source] if limit else [])]
        if any(uncertain(s) for s in sources):
            uncertain_inputs.append(name)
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
    safeties = {label: _slip_row(m_hold, m, required) for label, m in torques.items()}
    failures += [f"{label}: {r['reason']}" for label, r in safeties.items() if not r["passes"]]
    if uncertain(fit.source) or (required is not None and uncertain(required.source)):
        uncertain_inputs.append("press_fit")
    return {
        "sections": sections,
        "press_fit": {
            "pressure_pa": lame_pressure(fit),
            "holding_torque_nm": m_hold,
            "required_safety": required.model_dump() if required else None,
            "torques": safeties,
        },
        "passes": not failures,
        "failures": failures,
        "uncertain_inputs": uncertain_inputs,
    }
