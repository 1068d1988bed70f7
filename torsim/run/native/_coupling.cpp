// torsim's compiled coupling: the contact forces, the train resistance and the PT2 motor torques
// of the coupling object and their analytic Jacobian, and the preStep gate of the controller, as
// functions that Exudyn's solver calls without Python (torsim/run/native/__init__.py,
// docs/performance.md); and the per-sample work of the sampler that scales with the number of
// wheelsets (sensors, PT2 set values, load factors), called from Python once per sample.
//
// How Exudyn calls them without Python: Exudyn's user-function slots are pybind11
// std::function arguments. pybind11 2.x (>= 2.10, < 3) does not wrap a *stateless* function that
// was itself bound with pybind11 and has exactly the slot's C++ signature: it passes the raw
// function pointer. Hence the signatures below are Exudyn's, with a class named MainSystem (the
// type's identity; the functions never touch it). Called from Python these functions refuse
// (TypeError: MainSystem is not a registered type) — which is how a test tells that the solver
// did not go through Python.
//
// Stateless means: the configuration lives in this module's globals, set from Python before a
// solve (configure, set_motor, set_loads, configure_sensors, configure_gate) — one compiled
// coupling per process at a time.
//
// The Jacobian slot returns a py::object: a numpy array filled here under the GIL (acquired, a
// mere check where the calling thread holds it already), which Exudyn copies into its matrix.
//
// Every formula is the one of the Python coupling (torsim/run/coupling.py, model/contact/patch.py,
// model/contact/creep_laws.py, model/resistance.py, control/motor.py), written with the same operations
// in the same order, calling the same C library functions (exp, atan, sqrt, tanh, cos, sin), so
// that the results are bit-identical (built with -ffp-contract=off: no fused multiply-adds).
// The per-contact design is an array over contacts (the flat contact table): N wheelsets are N
// motors and 2N contacts, each with its wheel coordinate, creep coordinate, track and offset.

#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

namespace py = pybind11;

class MainSystem {};  // the identity of Exudyn's type in the slot signatures; never used

namespace {

const double NaN = std::numeric_limits<double>::quiet_NaN();

enum LawKind { POLACH = 0, FASTSIM = 1, KALKER = 2 };

// One built-in contact law for one patch (load Q) and rail condition.
struct Law {
    int kind = POLACH;
    double vmin2 = 0.0;  // v_min² [m²/s²]
    // Polach (model/contact/patch.py, PolachLaw): mu0, kA, kS, A, 1 - A, B, π/4 G a b c11 / Q, 2Q/π
    double mu0 = 0.0, ka = 0.0, ks = 0.0, a_inf = 0.0, one_minus_a = 0.0, b = 0.0;
    double eps_coef = 0.0, k = 0.0;
    // Kalker's linear law and FASTSIM: the reduced Kalker stiffness C [N]
    double stiffness = 0.0;
    // FASTSIM's table (model/contact/creep_laws.py, FastsimLaw): PCHIP coefficients on a uniform grid
    std::vector<double> c0, c1, c2, c3;
    double du = 0.0, inv_du = 0.0, u_sat = 0.0, phi_sat = 0.0, mu0q = 0.0;
    long last = 0;

    double phi(double x) const {  // x >= 0
        if (x >= u_sat) return phi_sat;
        long i = static_cast<long>(x * inv_du);
        i = i > last ? last : i;
        double d = x - static_cast<double>(i) * du;
        return c0[i] + d * (c1[i] + d * (c2[i] + d * c3[i]));
    }

    double phi_prime(double x) const {  // x >= 0: the interpolant's own derivative
        if (x >= u_sat) return 0.0;
        long i = static_cast<long>(x * inv_du);
        i = i > last ? last : i;
        double d = x - static_cast<double>(i) * du;
        return c1[i] + d * (2.0 * c2[i] + d * 3.0 * c3[i]);
    }

    // fast_force(w, V, C1) [N]: the steady law at slip velocity w and speed V
    double steady(double w, double v, double c1_) const {
        switch (kind) {
            case POLACH: {
                double mu = mu0 * c1_ * (one_minus_a * std::exp(-b * (w >= 0.0 ? w : -w)) + a_inf);
                if (mu <= 0.0) return 0.0;
                double eps = eps_coef * w / (std::sqrt(v * v + vmin2) * mu);
                double ka_eps = ka * eps;
                return k * mu * (ka_eps / (1.0 + ka_eps * ka_eps) + std::atan(ks * eps));
            }
            case FASTSIM:
                return creep(w / std::sqrt(v * v + vmin2), w, c1_);
            default:  // KALKER
                return stiffness * w / std::sqrt(v * v + vmin2);
        }
    }

    // fast_creep_force(ξ, w, C1) [N]: the force at creepage (state) ξ, patch slip velocity w
    double creep(double xi, double w, double c1_) const {
        switch (kind) {
            case POLACH: {
                double mu = mu0 * c1_ * (one_minus_a * std::exp(-b * (w >= 0.0 ? w : -w)) + a_inf);
                if (mu <= 0.0) return 0.0;
                double ka_eps = ka * eps_coef * xi / mu;
                return k * mu *
                       (ka_eps / (1.0 + ka_eps * ka_eps) + std::atan(ks * eps_coef * xi / mu));
            }
            case FASTSIM: {
                double mu_q = mu0q * c1_;
                if (mu_q <= 0.0) return 0.0;
                double u = stiffness * xi / mu_q;
                return u >= 0.0 ? mu_q * phi(u) : -mu_q * phi(-u);
            }
            default:  // KALKER
                return stiffness * xi;
        }
    }

    // Polach's μ(w) and dμ/dw [s/m] (falling friction), and g(ε) = kA ε / (1 + (kA ε)²) +
    // atan(kS ε) with g'(ε): the pieces of creep_slopes, with the Python slopes' operations
    // (μ written as μ0 C1 (1 − A) e^(−B|w|) + μ0 C1 A, not as steady() and creep() do)
    double polach_mu(double w, double c1_, double& mu_w) const {
        double scale = mu0 * c1_;
        double decay = scale * one_minus_a * std::exp(-b * (w >= 0.0 ? w : -w));
        mu_w = w > 0.0 ? -b * decay : w < 0.0 ? b * decay : 0.0;
        return decay + scale * a_inf;
    }

    double polach_g(double eps, double& g_eps) const {
        double ka_eps = ka * eps, ks_eps = ks * eps;
        double den = 1.0 + ka_eps * ka_eps;
        g_eps = ka * (1.0 - ka_eps * ka_eps) / (den * den) + ks / (1.0 + ks_eps * ks_eps);
        return ka_eps / den + std::atan(ks_eps);
    }

    // fast_creep_slopes(ξ, w, C1): (∂F/∂ξ [N], ∂F/∂w at fixed ξ [N s/m])
    void creep_slopes(double xi, double w, double c1_, double& f_xi, double& f_w) const {
        switch (kind) {
            case POLACH: {
                double mu_w, g_eps;
                double mu = polach_mu(w, c1_, mu_w);
                if (mu <= 0.0) {
                    f_xi = 0.0, f_w = 0.0;
                    return;
                }
                double eps = eps_coef * xi / mu;
                double g = polach_g(eps, g_eps);
                f_xi = k * g_eps * eps_coef;
                f_w = k * mu_w * (g - eps * g_eps);
                return;
            }
            case FASTSIM: {
                double mu_q = mu0q * c1_;
                if (mu_q <= 0.0) {
                    f_xi = 0.0, f_w = 0.0;
                    return;
                }
                double u = stiffness * xi / mu_q;
                f_xi = stiffness * phi_prime(u >= 0.0 ? u : -u);  // φ' even; no μ(w)
                f_w = 0.0;
                return;
            }
            default:  // KALKER
                f_xi = stiffness, f_w = 0.0;
        }
    }
};

// The contact kernel (torsim/model/contact/kernel.py, steady_rates and creep_rates): a contact's rates
// (F_x, F_V) from its law's creep slopes at its load factors λ, κ — the same operations in the
// same order as the Python kernel; λ = κ = 1 at the law's own load (multiplying by 1.0 is exact).
// steady: F = λ F(κ w / V_reg, w, C1), x = w: (∂F/∂w, ∂F/∂V at fixed w)
void steady_rates(const Law& L, double w, double v, double c1, double lam, double kap,
                  double& f_x, double& f_v) {
    double v_reg2 = v * v + L.vmin2;
    double v_reg = std::sqrt(v_reg2);
    double s = w / v_reg, g_xi, g_w;
    L.creep_slopes(kap * s, w, c1, g_xi, g_w);
    f_x = lam * (kap * g_xi / v_reg + g_w);
    f_v = -lam * kap * g_xi * s * v / v_reg2;
}

// transient: F = λ F(κ ξ, V_reg ξ, C1), x = ξ: (dF/dξ, ∂F/∂V at fixed ξ)
void creep_rates(const Law& L, double xi, double v, double c1, double lam, double kap,
                 double& f_x, double& f_v) {
    double v_reg = std::sqrt(v * v + L.vmin2);
    double g_xi, g_w;
    L.creep_slopes(kap * xi, v_reg * xi, c1, g_xi, g_w);
    double f_xi = lam * kap * g_xi, f_w = lam * g_w;
    f_x = f_xi + f_w * v_reg;
    f_v = f_w * xi * (v / v_reg);
}

// The law and C1 of one rail along the track (scenario.py, AdhesionProfile): sections by
// position (bounds[0] = -inf) and C1 steps by time (times[0] = -inf).
struct Track {
    std::vector<double> bounds, factor, times, steps;
    std::vector<int> law;
};

struct Contact {
    int wheel, creep, track;  // coordinate indices in the coupling object; the track's index
    double offset;            // [m] along the vehicle
    int wheelset;             // its wheelset's index (the load update per wheelset)
    // its load Q as λ = Q / Q_0 on the laws' static load Q_0, and κ = λ^(-1/3) (axle-load
    // transfer, torsim/run/coupling.py WheelLoads: F(s, w; Q) = λ F(κ s, w; Q_0))
    double lam = 1.0, kap = 1.0;
};

struct Motor {  // PT2 solved exactly per sample (control/motor.py, PT2Motor)
    int rotor;
    double sigma, wd, t0, m_set, c_cos, c_sin;
    // the state (M, M') at the last controller sample (sample_motors), for set_values
    double sample_t = NaN, sample_torque = 0.0, sample_rate = 0.0;

    double torque(double t) const {  // PT2Motor.torque
        double tau = t - t0;
        double wt = wd * tau;
        return m_set + std::exp(-sigma * tau) * (c_cos * std::cos(wt) + c_sin * std::sin(wt));
    }

    // PT2Motor.state: (M [Nm], dM/dt [Nm/s]) at t; its M is torque(t) bit for bit (the same
    // operations), so one evaluation serves the measurement and the next set value
    void state(double t, double& m, double& rate) const {
        double tau = t - t0;
        double e = std::exp(-sigma * tau);
        double c = std::cos(wd * tau), s = std::sin(wd * tau);
        m = m_set + e * (c_cos * c + c_sin * s);
        rate = e * ((c_sin * wd - sigma * c_cos) * c - (c_cos * wd + sigma * c_sin) * s);
    }

    // the state at a controller sample t_k, kept for set_value at t_k; returns M(t_k) [Nm]
    double sample(double t) {
        state(t, sample_torque, sample_rate);
        sample_t = t;
        return sample_torque;
    }

    // PT2Motor.set_value: a new set value [Nm] from t on, the state at t carried over
    void set_value(double t, double value) {
        double m, rate;
        if (t == sample_t) {
            m = sample_torque, rate = sample_rate;
        } else {
            state(t, m, rate);
        }
        double delta = m - value;
        t0 = t, m_set = value;
        c_cos = delta;
        c_sin = (rate + sigma * delta) / wd;
        sample_t = NaN;
    }
};

struct Coupling {
    bool ready = false, hold = false, transient = false, is_static = true;
    bool loaded = false;  // the laws scaled to each contact's load (set_loads)
    int size = 0, vehicle = -1;
    double v0 = 0.0, r = 0.0, f_roll = 0.0, c_air = 0.0, f_grade = 0.0, v_eps = 0.01;
    double scale = 0.0, vmin2 = 0.0;  // transient creep: C [N], v_min² [m²/s²]
    std::vector<Law> laws;
    std::vector<Track> tracks;
    std::vector<Contact> contacts;
    std::vector<Motor> motors;
    // the per-step cache (torsim/run/coupling.py): time of the cached step, torques, law, C1
    double stamp = NaN;
    std::vector<double> torques, c1s;
    std::vector<int> law_of;
    std::vector<double> last;  // F_k [N] of the last evaluation (the load transfer reads it)
    long evaluations = 0, jacobians = 0;  // calls of the force and the Jacobian function
};

Coupling C;

std::size_t bisect_right(const std::vector<double>& a, double x) {
    return static_cast<std::size_t>(std::upper_bound(a.begin(), a.end(), x) - a.begin());
}

void lookup_laws(double t, double x) {
    for (std::size_t k = 0; k < C.contacts.size(); ++k) {
        const Track& tr = C.tracks[C.contacts[k].track];
        std::size_t s = bisect_right(tr.bounds, x + C.contacts[k].offset) - 1;
        C.law_of[k] = tr.law[s];
        C.c1s[k] = tr.factor[s] * tr.steps[bisect_right(tr.times, t) - 1];
    }
}

void refresh(double t, double x) {
    C.stamp = t;
    for (std::size_t j = 0; j < C.motors.size(); ++j) C.torques[j] = C.motors[j].torque(t);
    if (!C.is_static) lookup_laws(t, x);
}

double resistance(double speed) {
    return C.f_roll * std::tanh(speed / C.v_eps) + C.c_air * speed * std::abs(speed) + C.f_grade;
}

std::vector<double> evaluate(double t, const std::vector<double>& q, const std::vector<double>& q_t) {
    ++C.evaluations;
    double speed = C.hold ? C.v0 : q_t[C.vehicle];
    if (t != C.stamp) refresh(t, C.hold ? C.v0 * t : q[C.vehicle]);
    std::vector<double> out(C.size, 0.0);
    for (std::size_t j = 0; j < C.motors.size(); ++j) out[C.motors[j].rotor] = C.torques[j];
    double total = 0.0, r = C.r;
    if (C.transient) {
        double v_reg = std::sqrt(speed * speed + C.vmin2);
        for (std::size_t k = 0; k < C.contacts.size(); ++k) {
            const Contact& ct = C.contacts[k];
            int i = ct.wheel, c = ct.creep;
            double xi = q_t[c];
            double slide = v_reg * xi;  // the patch's slip velocity V_reg ξ
            double f = C.loaded ? ct.lam * C.laws[C.law_of[k]].creep(ct.kap * xi, slide, C.c1s[k])
                                : C.laws[C.law_of[k]].creep(xi, slide, C.c1s[k]);
            out[i] = -f * r;
            out[c] = C.scale * (q_t[i] * r - speed - slide);
            C.last[k] = f;
            total += f;
        }
    } else {
        for (std::size_t k = 0; k < C.contacts.size(); ++k) {
            const Contact& ct = C.contacts[k];
            int i = ct.wheel;
            double w = q_t[i] * r - speed, f;
            if (C.loaded) {  // λ F(κ w / V_reg, w): the law's creep form at the scaled creepage
                const Law& L = C.laws[C.law_of[k]];
                f = ct.lam * L.creep(ct.kap * w / std::sqrt(speed * speed + L.vmin2), w, C.c1s[k]);
            } else {
                f = C.laws[C.law_of[k]].steady(w, speed, C.c1s[k]);
            }
            out[i] = -f * r;
            C.last[k] = f;
            total += f;
        }
    }
    if (!C.hold) out[C.vehicle] = total - resistance(speed);
    return out;
}

// ∂F_res/∂V [N s/m] (coupling.py, _resistance_slope). cosh(arg)**2 in Python is libm's pow:
// called through a volatile exponent so that the compiler does not turn it into a product.
volatile double two = 2.0;
volatile double third = -1.0 / 3.0;  // κ = λ^(-1/3): libm's pow, as Python's ** calls it

double resistance_slope(double speed) {
    double arg = (speed >= 0.0 ? speed : -speed) / C.v_eps;
    double sech2 = arg > 30.0 ? 0.0 : 1.0 / std::pow(std::cosh(arg), two);
    return C.f_roll / C.v_eps * sech2 + 2.0 * C.c_air * std::abs(speed);
}

// The analytic Jacobian −∂f/∂q_t · f_qt (coupling.py, ``jacobian`` of coupling_functions):
// the kernel's rates of each contact placed as there, the same operations in the same order,
// written into ``jac`` (size × size, row-major, zeroed by the caller). The forces depend on q
// only through the piecewise constant track sections: no f_q term.
void jacobian_into(double t, const std::vector<double>& q, const std::vector<double>& q_t,
                   double f_qt, double* jac) {
    ++C.jacobians;
    const int n = C.size, iv = C.vehicle;
    const bool hold = C.hold, tr = C.transient;
    double speed = hold ? C.v0 : q_t[iv];
    if (t != C.stamp) refresh(t, hold ? C.v0 * t : q[iv]);
    double r = C.r, dsum = 0.0, fr = f_qt * r;
    auto at = [jac, n](int row, int col) -> double& { return jac[row * n + col]; };
    // the wheel row's and the vehicle row's factors on F_x: r ∂x/∂q_t and ∂x/∂q_t
    double k_wheel = tr ? fr : f_qt * (r * r), k_vehicle = tr ? f_qt : fr;
    for (std::size_t k = 0; k < C.contacts.size(); ++k) {
        const Contact& ct = C.contacts[k];
        const Law& L = C.laws[C.law_of[k]];
        int i = ct.wheel, u = tr ? ct.creep : ct.wheel;
        double f_x, f_v;
        if (tr)
            creep_rates(L, q_t[u], speed, C.c1s[k], ct.lam, ct.kap, f_x, f_v);
        else
            steady_rates(L, q_t[u] * r - speed, speed, C.c1s[k], ct.lam, ct.kap, f_x, f_v);
        at(i, u) = k_wheel * f_x;
        if (!hold) {
            double d = tr ? f_v : f_v - f_x;  // d/dV at fixed q_t[u] (w = ω r − V)
            at(i, iv) = fr * d;
            at(iv, u) = -k_vehicle * f_x;
            dsum += d;
        }
    }
    if (tr) {  // the relaxation's rows (coupling.py, _relaxation_rows)
        double v_reg = std::sqrt(speed * speed + C.vmin2);
        double dvreg = speed / v_reg;  // ∂V_reg/∂V
        double kv = f_qt * C.scale;
        for (const Contact& ct : C.contacts) {
            at(ct.creep, ct.wheel) = -kv * r;
            at(ct.creep, ct.creep) = kv * v_reg;
            if (!hold) at(ct.creep, iv) = kv * (1.0 + dvreg * q_t[ct.creep]);
        }
    }
    if (!hold) at(iv, iv) = -f_qt * (dsum - resistance_slope(speed));
}

py::array_t<double> jacobian_array(double t, const std::vector<double>& q,
                                   const std::vector<double>& q_t, double f_qt) {
    const py::ssize_t n = C.size;
    py::array_t<double> out({n, n});
    double* data = out.mutable_data();
    std::fill(data, data + n * n, 0.0);
    jacobian_into(t, q, q_t, f_qt, data);
    return out;
}

// Exudyn's ObjectGenericODE2.jacobianUserFunction: (mbs, t, itemNumber, q, q_t, fODE2,
// fODE2_t) -> the matrix, here a numpy array filled in C++ (no Python frame; the GIL is held
// for the array, as Exudyn holds it for a Python user function)
py::object coupling_jacobian(const MainSystem&, double t, int, std::vector<double> q,
                             std::vector<double> q_t, double, double f_qt) {
    py::gil_scoped_acquire gil;
    return jacobian_array(t, q, q_t, f_qt);
}

// Exudyn's ObjectGenericODE2.forceUserFunction: (mbs, t, itemNumber, q, q_t) -> forces
std::vector<double> coupling_forces(const MainSystem&, double t, int, std::vector<double> q,
                                    std::vector<double> q_t) {
    return evaluate(t, q, q_t);
}

// The preStep gate (sampler.py, _ControlSampler): the step bookkeeping of every step in C++,
// the Python controller only at its samples t_k = k T_s (and the progress report every 0.1 s).
struct Gate {
    bool ready = false;
    long sample = 0, reductions = 0;
    double t_s = 1e-3, tol = 0.0, t0 = 0.0, t_end = 0.0, next_report = 0.1;
    py::object on_sample, on_progress;  // on_sample(t_k, t0) -> bool; on_progress(t)
};

Gate G;

bool gate_pre_step(const MainSystem&, double t) {
    if (t <= G.t_end) {
        G.reductions += 1;  // a retry from the same start: the last try failed
    } else {
        G.t0 = G.t_end;
    }
    G.t_end = t;
    double t_k = static_cast<double>(G.sample) * G.t_s;
    if (G.t0 >= t_k - G.tol) {
        G.sample += 1;
        py::gil_scoped_acquire gil;
        if (!G.on_sample(t_k, G.t0).cast<bool>()) return false;
    }
    if (!G.on_progress.is_none() && t >= G.next_report) {
        G.next_report += 0.1;
        py::gil_scoped_acquire gil;
        G.on_progress(t);
    }
    return true;
}

void require_ready();

// The sensors of a controller sample (sampler.py, _Sensors.fill and the run-away check) for
// every wheelset in one call, with the PT2s' torques at t_k (Motor::state, kept for
// set_values): read from Exudyn's state views (numpy arrays, no copy), written into each
// wheelset's Measurement (control/base.py) in place, as _Sensors.fill writes it.
struct WheelsetSensors {
    py::object m, speeds, torques;  // its Measurement and that Measurement's two lists
    int rotor, wheels[2], axle;
    std::vector<int> a, b;           // each spring's two coordinates
    std::vector<double> k, d;        // its stiffness [Nm/rad] and damping [Nm s/rad]
};

struct Sensors {
    std::vector<WheelsetSensors> ws;
    int vehicle = -1;
    double v0 = 0.0, r = 0.0, runaway = 0.0;
};

Sensors S;

// the Measurement's attribute names, interned once (kept for the process's life)
PyObject *TIME = nullptr, *ROTOR_SPEED, *MOTOR_TORQUE, *AXLE_TORQUE, *VEHICLE_SPEED;

void set_float(py::handle obj, PyObject* name, double value) {
    PyObject* f = PyFloat_FromDouble(value);
    int failed = f == nullptr || PyObject_SetAttr(obj.ptr(), name, f) != 0;
    Py_XDECREF(f);
    if (failed) throw py::error_already_set();
}

void set_item(py::handle list, Py_ssize_t i, double value) {
    // PyList_SetItem steals the new float and releases the old item (a slice assignment of
    // the same length in Python: the list itself stays the one the controller holds)
    if (PyList_SetItem(list.ptr(), i, PyFloat_FromDouble(value)) != 0) throw py::error_already_set();
}

// measure(t_k, lag, q, v, a) -> (V [m/s], the vehicle's acceleration [m/s²] (0 if a is None or
// the speed is held), None or (wheelset, side, slip [m/s]) of the first wheel that ran away)
py::tuple measure(double t, double lag, py::array_t<double> q_arr, py::array_t<double> v_arr,
                  py::object a_obj) {
    require_ready();
    auto q = q_arr.unchecked<1>();
    auto v = v_arr.unchecked<1>();
    py::array_t<double> a_arr;
    bool has_a = !a_obj.is_none();
    if (has_a) a_arr = a_obj.cast<py::array_t<double>>();
    if (lag > 0.0 && !has_a) throw std::invalid_argument("a lag needs the accelerations");
    double speed = 0.0;
    for (std::size_t j = 0; j < S.ws.size(); ++j) {
        const WheelsetSensors& w = S.ws[j];
        double motor_torque = C.motors[j].sample(t);
        double rotor_speed = v(w.rotor);
        if (lag > 0.0) rotor_speed -= lag * a_arr.at(w.rotor);
        set_float(w.m, TIME, t);
        set_float(w.m, ROTOR_SPEED, rotor_speed);
        set_float(w.m, MOTOR_TORQUE, motor_torque);
        set_item(w.speeds, 0, v(w.wheels[0]));
        set_item(w.speeds, 1, v(w.wheels[1]));
        double axle = 0.0;
        for (std::size_t i = 0; i < w.a.size(); ++i) {
            int a = w.a[i], b = w.b[i];
            double torque = w.k[i] * (q(a) - q(b)) + w.d[i] * (v(a) - v(b));
            set_item(w.torques, static_cast<Py_ssize_t>(i), torque);
            if (static_cast<int>(i) == w.axle) axle = torque;
        }
        set_float(w.m, AXLE_TORQUE, axle);
        speed = S.vehicle < 0 ? S.v0 : v(S.vehicle);
        set_float(w.m, VEHICLE_SPEED, speed);
    }
    double accel = has_a && S.vehicle >= 0 ? a_arr.at(S.vehicle) : 0.0;
    py::object runaway = py::none();
    for (std::size_t j = 0; j < S.ws.size() && runaway.is_none(); ++j) {
        for (int side = 0; side < 2; ++side) {
            double slip = v(S.ws[j].wheels[side]) * S.r - speed;
            if (std::abs(slip) > S.runaway) {
                runaway = py::make_tuple(j, side, slip);
                break;
            }
        }
    }
    return py::make_tuple(speed, accel, runaway);
}

void configure_sensors(const std::vector<py::tuple>& wheelsets, int vehicle, double v0,
                       double radius, double runaway) {
    require_ready();
    if (wheelsets.size() != C.motors.size())
        throw std::invalid_argument("one wheelset's sensors per motor");
    if (TIME == nullptr) {
        TIME = PyUnicode_InternFromString("time");
        ROTOR_SPEED = PyUnicode_InternFromString("rotor_speed");
        MOTOR_TORQUE = PyUnicode_InternFromString("motor_torque");
        AXLE_TORQUE = PyUnicode_InternFromString("axle_torque");
        VEHICLE_SPEED = PyUnicode_InternFromString("vehicle_speed");
    }
    Sensors s;
    s.vehicle = vehicle, s.v0 = v0, s.r = radius, s.runaway = runaway;
    for (const auto& t : wheelsets) {
        WheelsetSensors w;
        w.m = t[0];
        w.speeds = w.m.attr("wheel_speeds");
        w.torques = w.m.attr("spring_torques");
        w.rotor = t[1].cast<int>();
        auto wheels = t[2].cast<std::vector<int>>();
        if (wheels.size() != 2) throw std::invalid_argument("two wheels per wheelset");
        w.wheels[0] = wheels[0], w.wheels[1] = wheels[1];
        for (const auto& spring : t[3].cast<std::vector<py::tuple>>()) {
            w.a.push_back(spring[0].cast<int>());
            w.b.push_back(spring[1].cast<int>());
            w.k.push_back(spring[2].cast<double>());
            w.d.push_back(spring[3].cast<double>());
        }
        w.axle = t[4].cast<int>();
        if (!PyList_Check(w.speeds.ptr()) || PyList_Size(w.speeds.ptr()) != 2 ||
            !PyList_Check(w.torques.ptr()) ||
            PyList_Size(w.torques.ptr()) != static_cast<Py_ssize_t>(w.a.size()))
            throw std::invalid_argument("a Measurement's lists do not fit its sensors");
        s.ws.push_back(std::move(w));
    }
    S = std::move(s);
}

// The probe of torsim.run.native.check(): one spring-damper coordinate, counted.
long probe_count = 0;
std::vector<double> probe_force(const MainSystem&, double, int, std::vector<double> q,
                                std::vector<double> q_t) {
    ++probe_count;
    return {-1000.0 * q[0] - 10.0 * q_t[0]};
}

// ... and its Jacobian −∂f/∂q f_q − ∂f/∂q_t f_qt as a numpy array filled in C++, counted
long probe_jacobian_count = 0;
py::object probe_jacobian(const MainSystem&, double, int, std::vector<double>,
                          std::vector<double>, double f_q, double f_qt) {
    ++probe_jacobian_count;
    py::gil_scoped_acquire gil;
    py::array_t<double> out({py::ssize_t(1), py::ssize_t(1)});
    out.mutable_data()[0] = 1000.0 * f_q + 10.0 * f_qt;
    return out;
}

// a law's parameters from its dict (torsim/run/native/coupling.py, law_spec): each member
// read under its key, numbers and coefficient arrays alike
template <typename T>
void read(const py::dict& d, Law& L, std::initializer_list<std::pair<const char*, T Law::*>> keys) {
    for (const auto& [key, member] : keys) L.*member = d[key].template cast<T>();
}

Law make_law(const py::dict& d) {
    Law L;
    std::string kind = d["kind"].cast<std::string>();
    L.vmin2 = d["vmin2"].cast<double>();
    if (kind == "polach") {
        L.kind = POLACH;
        read<double>(d, L, {{"mu0", &Law::mu0}, {"ka", &Law::ka}, {"ks", &Law::ks},
                            {"a_inf", &Law::a_inf}, {"one_minus_a", &Law::one_minus_a},
                            {"b", &Law::b}, {"eps_coef", &Law::eps_coef}, {"k", &Law::k}});
    } else if (kind == "kalker") {
        L.kind = KALKER;
        read<double>(d, L, {{"stiffness", &Law::stiffness}});
    } else if (kind == "fastsim") {
        L.kind = FASTSIM;
        read<double>(d, L, {{"stiffness", &Law::stiffness}, {"du", &Law::du},
                            {"inv_du", &Law::inv_du}, {"u_sat", &Law::u_sat},
                            {"phi_sat", &Law::phi_sat}, {"mu0q", &Law::mu0q}});
        read<std::vector<double>>(
            d, L, {{"c0", &Law::c0}, {"c1", &Law::c1}, {"c2", &Law::c2}, {"c3", &Law::c3}});
        L.last = d["last"].cast<long>();
        std::size_t n = L.c0.size();
        if (n == 0 || L.c1.size() != n || L.c2.size() != n || L.c3.size() != n ||
            L.last < 0 || static_cast<std::size_t>(L.last) >= n)
            throw std::invalid_argument("FASTSIM table: inconsistent coefficient arrays");
    } else {
        throw std::invalid_argument("unknown law kind '" + kind + "'");
    }
    return L;
}

void check_index(int i, int size, const char* what) {
    if (i < 0 || i >= size) throw std::invalid_argument(std::string(what) + " index out of range");
}

// The built-in controllers and the axle-load balance of a controller sample (sampler.py,
// _compiled_control_sample): for a run whose every group has a built-in controller, the whole
// sample — the sensors' rotor speeds, the wheel loads, each group's step, the PT2s' new set
// values and the records — in one call, without Python. Each formula is the Python one with
// the same operations in the same order: SchwartzSlipControl, SpeedHold and ConstantTorque
// (control/slip.py), group_measurement (sampler.py: the group's fastest rotor),
// AxleLoads.sample_loads (model/axle_loads.py) and resistance_force (model/resistance.py).
enum ControllerKind { SCHWARTZ = 0, SPEED_HOLD = 1, CONSTANT_TORQUE = 2 };

struct GroupController {
    int kind = CONSTANT_TORQUE;
    std::vector<int> members;  // its motors (wheelsets)
    // SchwartzSlipControl's parameters (alpha, beta as its __init__ computes them)
    double r = 0.0, k_p = 0.0, delta_a = 0.0, delta_m = 0.0, limit = 0.0, ts = 0.0;
    double alpha = 0.0, beta = 0.0, accel_limit = 0.0;
    // its state (branch and switches as floats: state() gives them so); SpeedHold's torque0,
    // speed_set; ConstantTorque's torque
    double branch = 1.0, switches = 0.0, speed_set = 0.0, accel = 0.0, accel_stored = 0.0;
    double peak = 0.0, prev_speed = 0.0, smooth = 0.0, torque0 = 0.0, torque = 0.0;

    int states() const { return kind == SCHWARTZ ? 5 : 0; }

    double step(double speed) {
        if (kind == SPEED_HOLD) return torque0 + k_p * (speed_set - speed);
        if (kind == CONSTANT_TORQUE) return torque;
        double a_meas = r * (speed - prev_speed) / ts;
        accel += alpha * (a_meas - accel);
        double lim = accel_limit;
        accel = accel < -lim ? -lim : (accel > lim ? lim : accel);
        double a_set = branch == 1.0 ? accel + delta_a : accel_stored - delta_a;
        prev_speed = speed;
        speed_set += a_set / r * ts;
        double m_set = k_p * (speed_set - speed);
        if (m_set > limit) {  // driver limit reached: no further speed increase released
            m_set = limit;
            speed_set = speed + m_set / k_p;
        } else if (m_set < 0.0) {  // traction only: never wind below zero torque
            m_set = 0.0;
            speed_set = speed;
        }
        smooth += beta * (m_set - smooth);
        double m_smooth = smooth;
        if (branch == 1.0) {
            if (m_smooth > peak) {
                peak = m_smooth, accel_stored = accel;
            } else if (m_smooth < peak - delta_m) {  // past the adhesion maximum
                branch = 0.0, peak = m_smooth;
                switches += 1.0;
            }
        } else {
            if (m_smooth < peak) peak = m_smooth;
            if (m_smooth > peak + delta_m || m_set == 0.0) {  // regained / no torque
                branch = 1.0, peak = m_smooth;
                switches += 1.0;
            }
        }
        return m_set;
    }
};

struct LoadBalance {  // AxleLoads.sample_loads' constants; on = false: no load transfer
    bool on = false;
    std::size_t n = 0;
    std::vector<double> matrix, stat, drawbar_gain, accel_gain;  // A (n × n, row-major), ...
    double f_roll = 0.0, c_air = 0.0, f_grade = 0.0, v_eps = 0.01, axles = 0.0;
    double mass = 0.0, share = 0.0, q0 = 0.0;  // vehicle mass [kg], its share, Q_0 [N]
};

struct Control {
    bool ready = false;
    std::vector<GroupController> groups;
    LoadBalance loads;
    std::vector<std::vector<double>> records;  // per motor: rows (t_k, M_set, c_cos, c_sin, state)
    std::vector<double> load_records;           // rows (t_k, Q per wheelset)
    std::vector<double> values, loads_now;      // M_set per motor, Q per wheelset
};

Control K;

// AxleLoads.sample_loads into K.loads_now from the coupling's last contact forces
void sample_loads(double accel, double speed) {
    const LoadBalance& L = K.loads;
    std::vector<double> traction(L.n);
    double total = 0.0;
    for (std::size_t j = 0; j < L.n; ++j) {
        traction[j] = C.last[2 * j] + C.last[2 * j + 1];
        total += traction[j];
    }
    double res = (L.f_roll * std::tanh(speed / L.v_eps) + L.c_air * speed * std::abs(speed) +
                  L.f_grade) * L.axles;
    double z = total - L.mass * accel - res * L.share;
    for (std::size_t i = 0; i < L.n; ++i) {  // A F: even and odd j apart, then added
        double even = 0.0, odd = 0.0;
        for (std::size_t j = 0; j < L.n; j += 2) even += L.matrix[i * L.n + j] * traction[j];
        for (std::size_t j = 1; j < L.n; j += 2) odd += L.matrix[i * L.n + j] * traction[j];
        K.loads_now[i] = L.stat[i] + (even + odd) + L.drawbar_gain[i] * z + L.accel_gain[i] * accel;
    }
}

// control_sample(t_k, lag, v, a) -> None (go on), (wheelset, side, slip) of the first wheel
// that ran away (the sample is taken and recorded, then the solve stops), or the list of Q
// per wheelset [N] when one is not > 0 (a wheel off the rail: nothing set, WheelLoads.set
// raises in Python, naming it)
py::object control_sample(double t, double lag, py::array_t<double> v_arr, py::object a_obj) {
    require_ready();
    if (!K.ready) throw std::runtime_error("torsim.run.native: configure_control() first");
    auto v = v_arr.unchecked<1>();
    py::array_t<double> a_arr;
    bool has_a = !a_obj.is_none();
    if (has_a) a_arr = a_obj.cast<py::array_t<double>>();
    if ((lag > 0.0 || K.loads.on) && !has_a) throw std::invalid_argument("accelerations needed");
    std::size_t n = C.motors.size();
    std::vector<double> rotor(n);
    for (std::size_t j = 0; j < n; ++j) {
        C.motors[j].sample(t);  // the PT2's state at t_k, for set_value
        rotor[j] = v(S.ws[j].rotor);
        if (lag > 0.0) rotor[j] -= lag * a_arr.at(S.ws[j].rotor);
    }
    double speed = S.vehicle < 0 ? S.v0 : v(S.vehicle);
    double accel = has_a && S.vehicle >= 0 ? a_arr.at(S.vehicle) : 0.0;
    py::object runaway = py::none();
    for (std::size_t j = 0; j < n && runaway.is_none(); ++j) {
        for (int side = 0; side < 2; ++side) {
            double slip = v(S.ws[j].wheels[side]) * S.r - speed;
            if (std::abs(slip) > S.runaway) {
                runaway = py::make_tuple(j, side, slip);
                break;
            }
        }
    }
    if (K.loads.on) {
        sample_loads(accel, speed);
        double q0 = K.loads.q0;
        for (double qj : K.loads_now)
            if (!(qj / q0 > 0.0)) return py::cast(K.loads_now);
        for (Contact& ct : C.contacts) {
            ct.lam = K.loads_now[ct.wheelset] / q0;
            ct.kap = std::pow(ct.lam, third);
        }
        C.loaded = true;
        K.load_records.push_back(t);
        K.load_records.insert(K.load_records.end(), K.loads_now.begin(), K.loads_now.end());
    }
    for (GroupController& g : K.groups) {
        int fastest = g.members[0];  // group_measurement: the first of the fastest rotors
        for (int j : g.members)
            if (rotor[j] > rotor[fastest]) fastest = j;
        double m_set = g.step(rotor[fastest]);
        for (int j : g.members) K.values[j] = m_set;
    }
    for (std::size_t j = 0; j < n; ++j) C.motors[j].set_value(t, K.values[j]);
    C.stamp = NaN;  // the torques are recomputed at the next step
    for (const GroupController& g : K.groups) {
        double state[5] = {g.branch, g.speed_set, g.accel, g.peak, g.switches};
        for (int j : g.members) {
            const Motor& mo = C.motors[j];
            std::vector<double>& rec = K.records[j];
            rec.insert(rec.end(), {t, K.values[j], mo.c_cos, mo.c_sin});
            rec.insert(rec.end(), state, state + g.states());
        }
    }
    return runaway;
}

// configure_control(groups, loads): per group (kind, members, parameters, state) as
// torsim/run/native/control.py builds them; loads: None or the load balance's constants
void configure_control(const std::vector<py::tuple>& groups, py::object loads) {
    require_ready();
    Control k;
    std::size_t n = C.motors.size();
    std::vector<int> seen(n, 0);
    for (const auto& gt : groups) {
        GroupController g;
        g.kind = gt[0].cast<int>();
        g.members = gt[1].cast<std::vector<int>>();
        auto p = gt[2].cast<std::vector<double>>();
        if (g.members.empty()) throw std::invalid_argument("a group without motors");
        for (int j : g.members) check_index(j, static_cast<int>(n), "motor"), ++seen[j];
        if (g.kind == SCHWARTZ) {
            if (p.size() != 16) throw std::invalid_argument("Schwartz: 16 numbers");
            g.r = p[0], g.k_p = p[1], g.delta_a = p[2], g.delta_m = p[3], g.limit = p[4];
            g.ts = p[5], g.alpha = p[6], g.beta = p[7], g.accel_limit = p[8];
            g.branch = p[9], g.speed_set = p[10], g.accel = p[11], g.accel_stored = p[12];
            g.peak = p[13], g.prev_speed = p[14], g.smooth = p[15];
        } else if (g.kind == SPEED_HOLD) {
            if (p.size() != 3) throw std::invalid_argument("speed hold: 3 numbers");
            g.k_p = p[0], g.torque0 = p[1], g.speed_set = p[2];
        } else if (g.kind == CONSTANT_TORQUE) {
            if (p.size() != 1) throw std::invalid_argument("constant torque: 1 number");
            g.torque = p[0];
        } else {
            throw std::invalid_argument("unknown controller kind");
        }
        k.groups.push_back(g);
    }
    if (std::any_of(seen.begin(), seen.end(), [](int c) { return c != 1; }))
        throw std::invalid_argument("every motor in exactly one group");
    if (!loads.is_none()) {
        py::tuple lt = loads.cast<py::tuple>();
        LoadBalance& L = k.loads;
        L.on = true, L.n = n;
        L.matrix = lt[0].cast<std::vector<double>>();
        L.stat = lt[1].cast<std::vector<double>>();
        L.drawbar_gain = lt[2].cast<std::vector<double>>();
        L.accel_gain = lt[3].cast<std::vector<double>>();
        auto c = lt[4].cast<std::vector<double>>();
        if (L.matrix.size() != n * n || L.stat.size() != n || L.drawbar_gain.size() != n ||
            L.accel_gain.size() != n || c.size() != 8 || C.contacts.size() != 2 * n)
            throw std::invalid_argument("load balance: sizes do not fit the coupling");
        L.f_roll = c[0], L.c_air = c[1], L.f_grade = c[2], L.v_eps = c[3], L.axles = c[4];
        L.mass = c[5], L.share = c[6], L.q0 = c[7];
    }
    k.records.assign(n, {});
    k.values.assign(n, 0.0);
    k.loads_now.assign(n, 0.0);
    k.ready = true;
    K = std::move(k);
}

// the records as numpy arrays (rows), and each group's state (for its Python controller)
py::tuple control_results() {
    if (!K.ready) throw std::runtime_error("torsim.run.native: configure_control() first");
    auto rows = [](const std::vector<double>& flat, std::size_t width) {
        py::array_t<double> out({static_cast<py::ssize_t>(flat.size() / width),
                                 static_cast<py::ssize_t>(width)});
        std::copy(flat.begin(), flat.end(), out.mutable_data());
        return out;
    };
    py::list records, states;
    for (std::size_t j = 0; j < K.records.size(); ++j) {
        std::size_t width = 4;
        for (const GroupController& g : K.groups)
            for (int m : g.members)
                if (m == static_cast<int>(j)) width += g.states();
        records.append(rows(K.records[j], width));
    }
    for (const GroupController& g : K.groups)
        states.append(py::make_tuple(g.branch, g.speed_set, g.accel, g.accel_stored, g.peak,
                                     g.prev_speed, g.smooth, g.switches));
    return py::make_tuple(records, rows(K.load_records, K.loads.n + 1), states);
}

// configure(...): the whole coupling of one run (torsim/run/native/coupling.py builds the arguments)
void configure(int size, int vehicle, double hold_speed, double radius, py::tuple res,
               double v_eps, py::object creep, const std::vector<py::dict>& laws,
               const std::vector<py::tuple>& tracks, const std::vector<py::tuple>& contacts,
               const std::vector<py::tuple>& motors) {
    Coupling c;
    c.size = size;
    c.hold = std::isfinite(hold_speed);
    c.v0 = c.hold ? hold_speed : 0.0;
    c.vehicle = vehicle;
    if (!c.hold) check_index(vehicle, size, "vehicle");
    c.r = radius;
    c.f_roll = res[0].cast<double>();
    c.c_air = res[1].cast<double>();
    c.f_grade = res[2].cast<double>();
    c.v_eps = v_eps;
    c.transient = !creep.is_none();
    if (c.transient) {
        py::tuple cr = creep.cast<py::tuple>();
        c.scale = cr[0].cast<double>();
        c.vmin2 = cr[1].cast<double>();
    }
    for (const auto& d : laws) c.laws.push_back(make_law(d));
    for (const auto& tt : tracks) {
        Track tr;
        tr.bounds = tt[0].cast<std::vector<double>>();
        tr.law = tt[1].cast<std::vector<int>>();
        tr.factor = tt[2].cast<std::vector<double>>();
        tr.times = tt[3].cast<std::vector<double>>();
        tr.steps = tt[4].cast<std::vector<double>>();
        if (tr.bounds.empty() || tr.law.size() != tr.bounds.size() ||
            tr.factor.size() != tr.bounds.size() || tr.times.empty() ||
            tr.steps.size() != tr.times.size())
            throw std::invalid_argument("track: inconsistent section or step arrays");
        for (int i : tr.law) check_index(i, static_cast<int>(c.laws.size()), "law");
        if (tr.bounds.size() > 1 || tr.times.size() > 1) c.is_static = false;
        c.tracks.push_back(tr);
    }
    for (const auto& ct : contacts) {
        Contact k{ct[0].cast<int>(), ct[1].cast<int>(), ct[2].cast<int>(), ct[3].cast<double>(),
                  ct[4].cast<int>()};
        check_index(k.wheel, size, "wheel");
        check_index(k.wheelset, static_cast<int>(motors.size()), "wheelset");
        if (c.transient) check_index(k.creep, size, "creep");
        check_index(k.track, static_cast<int>(c.tracks.size()), "track");
        c.contacts.push_back(k);
    }
    for (const auto& mt : motors) {
        Motor m{mt[0].cast<int>(), mt[1].cast<double>(), mt[2].cast<double>(), 0.0, 0.0, 0.0, 0.0};
        check_index(m.rotor, size, "rotor");
        c.motors.push_back(m);
    }
    c.torques.assign(c.motors.size(), 0.0);
    c.c1s.assign(c.contacts.size(), 0.0);
    c.law_of.assign(c.contacts.size(), 0);
    c.last.assign(c.contacts.size(), 0.0);
    C = std::move(c);
    lookup_laws(0.0, 0.0);  // as the Python cache starts: the laws at (0, 0)
    C.ready = true;
}

void require_ready() {
    if (!C.ready) throw std::runtime_error("torsim.run.native: configure() first");
}

// forces() and jacobian() called from Python: configured, q and q_t of the coupling's size
void require_state(const std::vector<double>& q, const std::vector<double>& q_t) {
    require_ready();
    if (static_cast<int>(q.size()) != C.size || static_cast<int>(q_t.size()) != C.size)
        throw std::invalid_argument("q and q_t must have the coupling's size");
}

}  // namespace

PYBIND11_MODULE(_coupling, m) {
    m.doc() = "torsim's compiled coupling (torsim/run/native/__init__.py)";
    m.attr("PYBIND11_VERSION") = py::str(std::to_string(PYBIND11_VERSION_MAJOR) + "." +
                                         std::to_string(PYBIND11_VERSION_MINOR) + "." +
                                         std::to_string(PYBIND11_VERSION_PATCH));
    // the slot functions: Exudyn calls them without Python; from Python they raise TypeError
    m.def("coupling_forces", &coupling_forces);
    m.def("coupling_jacobian", &coupling_jacobian);
    m.def("gate_pre_step", &gate_pre_step);
    m.def("probe_force", &probe_force);
    m.def("probe_count", [] { return probe_count; });
    m.def("probe_jacobian", &probe_jacobian);
    m.def("probe_jacobian_count", [] { return probe_jacobian_count; });

    m.def("configure", &configure);
    m.def("configure_sensors", &configure_sensors);
    m.def("configure_control", &configure_control);
    m.def("control_sample", &control_sample);
    m.def("control_results", &control_results);
    m.def("measure", &measure);
    m.def("release", [] {
        C = Coupling();
        S = Sensors();
        K = Control();
        G.on_sample = py::none();
        G.on_progress = py::none();
        G.ready = false;
    });
    m.def("set_motor", [](std::size_t j, double t0, double m_set, double c_cos, double c_sin) {
        require_ready();
        if (j >= C.motors.size()) throw std::out_of_range("motor index");
        Motor& mo = C.motors[j];
        mo.t0 = t0, mo.m_set = m_set, mo.c_cos = c_cos, mo.c_sin = c_sin;
        C.stamp = NaN;  // the cache's invalidate: the torque is recomputed at the next step
    });
    // the controller sample's PT2 work for every motor in one call each (sampler.py):
    // sample_motors(t_k) -> M_j(t_k) per motor (the measurement), its state kept;
    // set_values(t_k, M_set per motor) -> [c_cos_0, c_sin_0, c_cos_1, ...] (the records)
    m.def("sample_motors", [](double t) {
        require_ready();
        std::vector<double> out(C.motors.size());
        for (std::size_t j = 0; j < C.motors.size(); ++j) out[j] = C.motors[j].sample(t);
        return out;
    });
    m.def("set_values", [](double t, const std::vector<double>& values) {
        require_ready();
        if (values.size() != C.motors.size())
            throw std::invalid_argument("one set value per motor");
        std::vector<double> out(2 * C.motors.size());
        for (std::size_t j = 0; j < C.motors.size(); ++j) {
            Motor& mo = C.motors[j];
            mo.set_value(t, values[j]);
            out[2 * j] = mo.c_cos, out[2 * j + 1] = mo.c_sin;
        }
        C.stamp = NaN;  // the torques are recomputed at the next step
        return out;
    });
    m.def("motor_states", [] {
        require_ready();
        std::vector<py::tuple> out;
        for (const Motor& mo : C.motors) out.push_back(py::make_tuple(mo.t0, mo.m_set, mo.c_cos, mo.c_sin));
        return out;
    });
    m.def("motor_torque", [](std::size_t j, double t) {
        require_ready();
        if (j >= C.motors.size()) throw std::out_of_range("motor index");
        return C.motors[j].torque(t);
    });
    // the same evaluation as coupling_forces, callable from Python (tests)
    m.def("forces", [](double t, const std::vector<double>& q, const std::vector<double>& q_t) {
        require_state(q, q_t);
        return evaluate(t, q, q_t);
    });
    // the same Jacobian as coupling_jacobian, callable from Python (tests)
    m.def("jacobian", [](double t, const std::vector<double>& q, const std::vector<double>& q_t,
                         double f_qt) {
        require_state(q, q_t);
        return jacobian_array(t, q, q_t, f_qt);
    });
    m.def("invalidate", [] { C.stamp = NaN; });
    // each contact's load factors λ_k, κ_k (read at every evaluation, as the Python closures do)
    m.def("set_loads", [](const std::vector<double>& lam, const std::vector<double>& kap) {
        require_ready();
        if (lam.size() != C.contacts.size() || kap.size() != C.contacts.size())
            throw std::invalid_argument("one load factor per contact");
        for (std::size_t k = 0; k < C.contacts.size(); ++k)
            C.contacts[k].lam = lam[k], C.contacts[k].kap = kap[k];
        C.loaded = true;
    });
    // the axle-load update of a sample (sampler.py, _load_update): Q per wheelset [N] over the
    // laws' static load Q_0 [N] -> λ = Q / Q_0, κ = λ^(-1/3) of each of its contacts, as
    // WheelLoads.set computes them; False (nothing changed) if a λ is not > 0
    m.def("set_wheelset_loads", [](const std::vector<double>& q, double q0) {
        require_ready();
        if (q.size() != C.motors.size()) throw std::invalid_argument("one load per wheelset");
        for (double qj : q)
            if (!(qj / q0 > 0.0)) return false;
        for (Contact& ct : C.contacts) {
            ct.lam = q[ct.wheelset] / q0;
            ct.kap = std::pow(ct.lam, third);
        }
        C.loaded = true;
        return true;
    });
    m.def("contact_forces", [] { return C.last; });
    m.def("evaluations", [] { return C.evaluations; });
    m.def("jacobians", [] { return C.jacobians; });
    m.def("law_steady", [](std::size_t i, double w, double v, double c1) {
        require_ready();
        if (i >= C.laws.size()) throw std::out_of_range("law index");
        return C.laws[i].steady(w, v, c1);
    });
    m.def("law_creep", [](std::size_t i, double xi, double w, double c1) {
        require_ready();
        if (i >= C.laws.size()) throw std::out_of_range("law index");
        return C.laws[i].creep(xi, w, c1);
    });
    m.def("resistance", [](double speed) {
        require_ready();
        return resistance(speed);
    });

    m.def("configure_gate", [](double t_s, double tol, py::object on_sample, py::object on_progress) {
        G = Gate();
        G.t_s = t_s, G.tol = tol, G.on_sample = on_sample, G.on_progress = on_progress;
        G.ready = true;
    });
    m.def("gate_state", [] {
        return py::dict(py::arg("sample") = G.sample, py::arg("t0") = G.t0,
                        py::arg("t_end") = G.t_end, py::arg("reductions") = G.reductions);
    });
}
