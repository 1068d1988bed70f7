"""Axle-load transfer: each wheel's normal load under traction, from the quasi-static pitch
balance of carbody and bogies (docs/locomotive.md has the derivation and its sources).

Forces and moments act in the vertical plane along the track; x from the vehicle centre,
+ = forward (direction of travel), heights above the rail top. Moments about a transverse axis
at rail level, positive nose-down (a forward force F at height h gives +F h, an upward force P at
x gives -x P). Every quantity below is the *change* from the static state: the static loads
(``layout.wheelsets.*.load``) hold the weights, so gravity does not appear.

**Carbody** (free body; pivots b at x_b, traction heights h_b): the bogies push it forward with
F_b at h_b (F_b = sum of the tangential forces of the bogie's wheelsets), the train pulls it back
with the drawbar pull Z at the coupler height h_c, its own inertia m_c a acts backward at its
centre of gravity h_cg (d'Alembert), and each pivot pushes it up by dP_b::

    sum_b dP_b = 0,        sum_b x_b dP_b = M_c = sum_b h_b F_b - Z h_c - m_c a h_cg.

**Bogie b** (free body; wheelsets j at x_j): the wheels push it up by dQ_j (both wheels of a
wheelset together) and forward at rail level (no moment about rail level), the carbody pushes
it down by dP_b at the pivot and back by F_b at h_b::

    sum_j dQ_j = dP_b,     sum_j (x_j - x_b) dQ_j = -h_b F_b.

With two pivots and two wheelsets per bogie these are statically determinate; for a Bo'Bo'
(pivots +-L_p/2, wheelsets x_b +- a_b/2) they give the textbook result (docs/locomotive.md,
its worked case; de.wikipedia "Tiefanlenkung" for why low traction linkages reduce it)::

    dP_front = -dP_rear = -(Z h_c + m_c a h_cg - sum_b h_b F_b) / L_p
    dQ_lead,b = dP_b / 2 - h_b F_b / a_b,   dQ_trail,b = dP_b / 2 + h_b F_b / a_b

so traction (Z h_c > sum h_b F_b) unloads the front bogie and the leading wheelset of each bogie.
More than two pivots or wheelsets per bogie are statically indeterminate; torsim then takes the
load changes linear in position (a rigid carbody/bogie frame on equal springs), which is
exact for two. The wheel load is half the wheelset's change on each wheel (no roll).

Neglected, with the reason:

* **bogie inertia** m_b a at the bogie's cg: for the class 120 (~17 t per bogie [U], a ≈ 0.55
  m/s^2 with a 500 t train, cg ~0.6 m) it is ~9 kN of 140 kN per bogie and changes a wheelset's
  load by ~2 kN, inside the uncertainty of the traction height h_b;
* **wheelset inertia** (translational, and the rotational one: the drive train's own model
  carries that);
* **pitch dynamics**: carbody pitch on the secondary suspension (~1-2 Hz [U]) and bogie pitch
  on the primary (~5-10 Hz [U]) are far below the drive train's torsional modes (21-307 Hz,
  article Table 3), so they do not couple into the torsion, and a start's traction changes over
  seconds, slower than both, so there the loads follow quasi-statically. Traction changes
  faster than the pitch modes (an adhesion drop's swing-up, tens of ms) the real load follows
  with a lag and possibly an overshoot; the quasi-static value is then an approximation of a
  change that is itself small (the traction change times h/L, a few kN);
* vertical forces of the drawbar and buffers (a straight, level coupler), air drag's height.
"""

from __future__ import annotations

import numpy as np

from torsim.config.layout import Layout


def pivot_load_changes(
    layout: Layout, bogie_traction: np.ndarray, drawbar: float, acceleration: float = 0.0
) -> np.ndarray:
    """Change of each bogie's load from the carbody, dP_b [N] (bogies in table order).

    Parameters
    ----------
    bogie_traction:
        F_b per bogie [N], + = forward (the sum of its wheelsets' tangential forces).
    drawbar:
        Drawbar pull Z [N] at the coupler height, + = the train pulls the vehicle back.
    acceleration:
        Vehicle acceleration a [m/s^2], + = forward; the carbody's inertial force m_c a acts
        backward at its centre-of-gravity height.
    """
    body = layout.carbody
    if body is None:  # Layout requires it only for 'quasi_static'; the balance needs it always
        raise ValueError("the pitch balance needs the layout's carbody ([layout.carbody])")
    x = np.array([b.pivot for b in layout.bogies.values()])
    h = np.array([b.traction_height for b in layout.bogies.values()])
    moment = float(h @ bogie_traction) - drawbar * body.coupler_height
    moment -= body.mass * acceleration * body.cg_height
    dx = x - x.mean()
    return moment * dx / float(dx @ dx)  # linear in x: sum 0, first moment = moment


def wheel_loads(
    layout: Layout,
    wheelset_traction: np.ndarray,
    drawbar: float,
    acceleration: float = 0.0,
) -> np.ndarray:
    """Normal load Q of each wheel, per wheelset (both wheels of a wheelset equal) [N].

    Parameters
    ----------
    layout:
        The vehicle; ``layout.load_transfer.model = 'off'`` returns the static loads.
    wheelset_traction:
        Tangential force of each wheelset on the vehicle [N] (sum of its two wheels),
        + = forward (traction), in wheelset order.
    drawbar:
        Drawbar pull Z [N] at the coupler height, + = the train pulls the vehicle back
        (:func:`drawbar_pull`); negative when the vehicle pushes the train (the buffers' force,
        at the same height).
    acceleration:
        Vehicle acceleration a [m/s^2], + = forward.

    Returns
    -------
    numpy.ndarray
        Q per wheelset [N]; their sum equals the static sum (the transfer only moves load).
    """
    static = layout.static_loads
    if layout.load_transfer.model == "off":
        return static.copy()
    return static + load_changes(layout, wheelset_traction, drawbar, acceleration)


def load_changes(
    layout: Layout,
    wheelset_traction: np.ndarray,
    drawbar: float,
    acceleration: float = 0.0,
) -> np.ndarray:
    """Change of each wheel's load from the static one, per wheelset [N], by the quasi-static
    pitch balance (whatever ``layout.load_transfer.model`` says); arguments as
    :func:`wheel_loads`."""
    traction = np.asarray(wheelset_traction, dtype=float)
    n = len(layout.wheelsets)
    if traction.shape != (n,):
        raise ValueError(f"wheelset_traction has shape {traction.shape}; expected ({n},)")
    bogie = layout.bogie_index
    n_bogies = len(layout.bogies)
    f_bogie = np.bincount(bogie, weights=traction, minlength=n_bogies)
    d_pivot = pivot_load_changes(layout, f_bogie, drawbar, acceleration)
    x = layout.positions
    d_wheelset = np.empty(n)
    for b, spec in enumerate(layout.bogies.values()):
        on = bogie == b
        xj = x[on]
        dx = xj - xj.mean()
        # sum dQ = dP_b, sum (x_j - x_b) dQ_j = -h_b F_b, dQ linear in x_j
        slope = -(spec.traction_height * f_bogie[b] + d_pivot[b] * (xj.mean() - spec.pivot))
        d_wheelset[on] = d_pivot[b] / on.sum() + slope * dx / float(dx @ dx)
    return 0.5 * d_wheelset


def transfer_matrix(layout: Layout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The load transfer as a linear map: Q = static + A @ F + b Z + c a [N].

    For a caller that evaluates it at every controller sample (the balance is linear in the
    forces). ``A`` [-] is N x N, ``b`` [-] and ``c`` [kg] have N entries; all zero with the
    model 'off'."""
    n = len(layout.wheelsets)
    if layout.load_transfer.model == "off":
        return np.zeros((n, n)), np.zeros(n), np.zeros(n)
    zero = np.zeros(n)
    a_matrix = np.column_stack([load_changes(layout, np.eye(n)[j], 0.0) for j in range(n)])
    return a_matrix, load_changes(layout, zero, 1.0), load_changes(layout, zero, 0.0, 1.0)


def drawbar_pull(
    total_traction: float,
    acceleration: float,
    layout: Layout,
    train_mass: float,
    train_resistance: float,
) -> float:
    """Drawbar pull Z on the vehicle's coupler [N], + = the trailing train pulls it back.

    The vehicle's momentum balance: Z = sum F - m a - R_vehicle, with the vehicle's share of
    the train's resistance by mass, R_vehicle = R m / m_train (torsim's rolling and air
    resistance are both proportional to m g, article eqs. 6-7, so the share by mass is theirs).

    Parameters
    ----------
    total_traction:
        Sum of the tangential forces of all the vehicle's wheelsets [N].
    acceleration:
        Vehicle (= train) acceleration [m/s^2].
    layout:
        The vehicle (its ``mass`` m).
    train_mass:
        The whole train's mass, vehicle included [kg] (``train.mass``).
    train_resistance:
        The whole train's resistance, grade included [N] (+ = opposing forward motion).
    """
    if not train_mass >= layout.mass:
        raise ValueError(f"train_mass {train_mass} kg is below the vehicle's {layout.mass} kg")
    share = layout.mass / train_mass
    return total_traction - layout.mass * acceleration - train_resistance * share
