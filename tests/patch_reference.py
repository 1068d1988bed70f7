"""An independent transient patch for the tests: plain Python, one material point at a time.

Written apart from torsim/model/contact/transient_patch.py (and _patch.cpp) from the same physics
(docs/contact.md, "The transient patch"), but with other bookkeeping and other numerics:

* each material point is named by an integer k and located by the rolled distance s: it sits
  ζ = s/Δx − k − ½ element lengths behind the leading edge (no phases, no slot shifting);
* its geometry (x, y, the pressure) from the ellipse's equation directly;
* the time it spent in contact during a step from where the step's straight path crossed the
  leading edge;
* a sliding point's sliding velocity by SciPy's brentq on the scalar PolachLaw.mu (no Newton).

Slow (seconds for a few hundred steps on a coarse grid): a check, not a model.
"""

from __future__ import annotations

import math

from scipy.optimize import brentq


class ReferencePatch:
    def __init__(self, patch, law, strips, elements, reduction=1.0, pressure="hertz"):
        self.a, self.b, self.n = patch.a, patch.b, elements
        self.law = law
        self.flex = 8.0 * patch.a / (3.0 * patch.shear_modulus * patch.c11 * reduction)
        self.hertz = pressure == "hertz"
        self.p_peak = (1.5 if self.hertz else 2.0) * patch.load / (math.pi * patch.a * patch.b)
        self.dy = 2.0 * patch.b / strips
        self.strips = []
        for j in range(strips):
            y = -patch.b + self.dy * (j + 0.5)
            half = patch.a * math.sqrt(max(0.0, 1.0 - (y / patch.b) ** 2))
            self.strips.append({"y": y, "half": half, "dx": 2.0 * half / elements, "u": {}})
        self.rolled = 0.0

    def _pz(self, strip, zeta):
        x = strip["half"] - zeta * strip["dx"]
        shape = 1.0 - (x / self.a) ** 2 - (strip["y"] / self.b) ** 2
        if zeta <= 0.0 or zeta >= self.n or shape <= 0.0:
            return 0.0
        return self.p_peak * (math.sqrt(shape) if self.hertz else shape)

    def step(self, w, speed, h, c1=1.0):
        v = max(speed, 0.0)
        old, new = self.rolled, self.rolled + v * h
        self.rolled = new
        force = 0.0
        for st in self.strips:
            dx, n = st["dx"], self.n
            # the points whose ζ lies in [−½, n + ½) after the step
            k_lo = math.ceil(new / dx - n - 1.0)
            k_hi = math.floor(new / dx)
            keep = {}
            for k in range(k_lo, k_hi + 1):
                z1 = new / dx - k - 0.5
                if not -0.5 <= z1 < n + 0.5:
                    continue
                z0 = old / dx - k - 0.5
                if z1 <= 0.0:
                    tau = 0.0
                elif z0 >= 0.0:
                    tau = h
                else:  # crossed the leading edge during the step
                    tau = h * (1.0 - (0.0 - z0) / (z1 - z0))
                u = st["u"].get(k, 0.0) + w * tau
                # bound at the centre of the cell's part inside the patch
                centre = min(z1, 0.5 * ((z1 - 0.5) + n))
                lp = self.flex * self._pz(st, centre)
                static = self.law.mu(0.0, c1)
                if abs(u) > lp * static:
                    mag = abs(u)

                    def g(ws, mag=mag, lp=lp, tau=tau):
                        return mag - lp * self.law.mu(ws, c1) - tau * ws

                    ws = brentq(g, 0.0, mag / tau, xtol=1e-14, rtol=1e-13)
                    u = math.copysign(lp * self.law.mu(ws, c1), u)
                keep[k] = u
                inside = min(z1 + 0.5, n) - max(z1 - 0.5, 0.0)
                force += u / self.flex * max(inside, 0.0) * dx * self.dy
            st["u"] = keep
        return force
