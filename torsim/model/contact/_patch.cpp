// The transient patch's accepted-step update in C++: the arithmetic of
// torsim/model/contact/transient_patch.py (step_numpy), element by element. Physics, discretisation
// and the meaning of every argument are documented there; this file only loops.
//
// State (updated in place): u [strips x (elements + 1)] element displacements [m],
// phase [strips] the strips' phases [-]. Friction: Polach's C3, mu(w_s) =
// mu0 c1 ((1 - A) exp(-B w_s) + A) (model/contact.py, PolachLaw.mu), applied to each sliding
// element's sliding velocity w_s, the root of g(w_s) = |u_trial| - L p_z mu(w_s) - tau w_s
// (Newton with its exact derivative, safeguarded by bisection in [0, |u_trial|/tau]).

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <stdexcept>
#include <vector>

namespace py = pybind11;

namespace {

struct Grid {
    int elements;
    int strips;
    const double* element_length;
    const double* edge_shape;
    double strip_width, flexibility, pressure_peak;
    bool hertzian;
    double mu0, a_inf, b;
};

double sliding_velocity(double mag, double lp, double tau, double mu_scale, double a_inf,
                        double b, double mu_rigid) {
    const double one_minus_a = 1.0 - a_inf;
    double lo = 0.0, hi = mag / tau;
    double ws = (mag - lp * mu_rigid) / tau;  // start: mu at the rigid slip (full sliding: w)
    ws = ws > lo ? (ws < hi ? ws : hi) : 0.5 * hi;
    for (int it = 0; it < 30; ++it) {
        double decay = mu_scale * one_minus_a * std::exp(-b * ws);
        double mu = decay + mu_scale * a_inf;
        double g = mag - lp * mu - tau * ws;
        if (g > 0) lo = ws; else hi = ws;
        double dg = lp * b * decay - tau;  // d/dw_s of g: -L p_z mu'(w_s) - tau
        double next = 0.5 * (lo + hi);
        if (dg < 0) {
            double newton = ws - g / dg;
            if (newton >= lo && newton <= hi) next = newton;
        }
        if (std::fabs(next - ws) <= 1e-12 + 1e-10 * ws) return next;
        ws = next;
    }
    return ws;
}

double step(const Grid& G, double* u, double* phase, double w, double speed, double h,
            double c1, std::vector<double>& buf) {
    const int n = G.elements, slots = n + 1;
    const double v = speed > 0.0 ? speed : 0.0;
    const double mu_scale = G.mu0 * c1;  // mu(0) = mu0 c1: static friction
    const double mu_rigid =
        mu_scale * ((1.0 - G.a_inf) * std::exp(-G.b * (w >= 0 ? w : -w)) + G.a_inf);
    double force = 0.0;
    for (int j = 0; j < G.strips; ++j) {
        double* uj = u + static_cast<long>(j) * slots;
        const double advance = v * h / G.element_length[j];
        double ph = phase[j] + advance;
        const double shift_d = std::floor(ph);
        ph -= shift_d;
        const long shift = static_cast<long>(shift_d);
        for (int m = 0; m < slots; ++m) buf[m] = (m - shift >= 0) ? uj[m - shift] : 0.0;
        const double weight_scale = G.element_length[j] * G.strip_width / G.flexibility;
        double strip_force = 0.0;
        for (int m = 0; m < slots; ++m) {
            const double zeta = m + ph - 0.5;
            double tau = 0.0;
            if (zeta > 0) {
                double frac = advance > 0 ? zeta / advance : 1.0;
                tau = h * (frac < 1.0 ? frac : 1.0);
            }
            const double ut = buf[m] + w * tau;
            // the bound at the centre of the cell's part inside the patch (transient_patch.py)
            const double zeta_b = 0.5 * (zeta - 0.5 + n) < zeta ? 0.5 * (zeta - 0.5 + n) : zeta;
            double r = zeta_b / n;
            r = r < 0.0 ? 0.0 : (r > 1.0 ? 1.0 : r);
            const double shape = G.edge_shape[j] * 4.0 * r * (1.0 - r);
            const double lp =
                G.flexibility * G.pressure_peak * (G.hertzian ? std::sqrt(shape) : shape);
            double mag = std::fabs(ut);
            if (mag > lp * mu_scale) {
                double ws = sliding_velocity(mag, lp, tau > 1e-300 ? tau : 1e-300, mu_scale,
                                             G.a_inf, G.b, mu_rigid);
                mag = lp * mu_scale * ((1.0 - G.a_inf) * std::exp(-G.b * ws) + G.a_inf);
            }
            const double un = ut > 0 ? mag : (ut < 0 ? -mag : 0.0);
            uj[m] = un;
            double hi_c = zeta + 0.5, lo_c = zeta - 0.5;
            hi_c = hi_c < 0.0 ? 0.0 : (hi_c > n ? n : hi_c);
            lo_c = lo_c < 0.0 ? 0.0 : (lo_c > n ? n : lo_c);
            strip_force += un * (hi_c - lo_c);
        }
        phase[j] = ph;
        force += strip_force * weight_scale;
    }
    return force;
}

using Arr = py::array_t<double, py::array::c_style>;

Grid make_grid(Arr& u, Arr& phase, int elements, const Arr& element_length,
               const Arr& edge_shape, double strip_width, double flexibility,
               double pressure_peak, bool hertzian, double mu0, double a_inf, double b) {
    const long strips = phase.shape(0);
    if (u.ndim() != 2 || u.shape(0) != strips || u.shape(1) != elements + 1 ||
        element_length.shape(0) != strips || edge_shape.shape(0) != strips)
        throw std::invalid_argument("patch arrays of inconsistent shapes");
    return Grid{elements, static_cast<int>(strips), element_length.data(), edge_shape.data(),
                strip_width, flexibility, pressure_peak, hertzian, mu0, a_inf, b};
}

Arr py_run(Arr u, Arr phase, int elements, Arr element_length, Arr edge_shape,
           double strip_width, double flexibility, double pressure_peak, bool hertzian,
           double mu0, double a_inf, double b, Arr w, Arr speed, double h, double c1) {
    Grid G = make_grid(u, phase, elements, element_length, edge_shape, strip_width, flexibility,
                       pressure_peak, hertzian, mu0, a_inf, b);
    if (w.shape(0) != speed.shape(0)) throw std::invalid_argument("w and V of unequal length");
    const long steps = w.shape(0);
    Arr out(steps);
    std::vector<double> buf(elements + 1);
    double* uu = u.mutable_data();
    double* ph = phase.mutable_data();
    const double* ww = w.data();
    const double* vv = speed.data();
    double* o = out.mutable_data();
    for (long k = 0; k < steps; ++k) o[k] = step(G, uu, ph, ww[k], vv[k], h, c1, buf);
    return out;
}

}  // namespace

PYBIND11_MODULE(_patch, m) {
    m.doc() = "torsim's transient contact patch: the accepted-step update (transient_patch.py)";
    m.def("run", &py_run, "steps over histories of w and V; forces [N] after each step");
}
