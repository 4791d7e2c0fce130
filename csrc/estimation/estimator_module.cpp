// kinova_safe_compliance.estimation._estimator_core: one estimator sample in C++ (issue #17).
//
// Eqs. (3)-(5) (momentum residual r), (6) (matched F/T high-pass), (7) (τ̂e = r + τ_filtered, exact
// complement (8)) and the equivalent wrench (Jᵀ)⁺ τ̂e, with the dynamics (1), (4) from Gen3Model:
// the state machine of ExternalTorqueEstimator (first sample anchors p_0, bumpless gain change and
// sensor switch, hold of a missing wrench, reset) and its input rules, raising the Python
// EstimationError with the messages of estimation/validation.py.
#include "estimator_core.hpp"
#include "model_spec_py.hpp"

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstring>
#include <string>
#include <vector>

namespace py = pybind11;

namespace ksc::est {
namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

/// Raise kinova_safe_compliance's EstimationError(message).
[[noreturn]] void raise_estimation_error(const py::str& message) {
  py::object cls = py::module_::import("kinova_safe_compliance.estimation.validation").attr("EstimationError");
  PyErr_SetObject(cls.ptr(), message.ptr());
  throw py::error_already_set();
}

/// check_vector(name, x, n) of validation.py: x as n finite floats, or the reference's error.
void read_vector(const char* name, py::handle x, int n, double* out) {
  Array arr = Array::ensure(x);
  if (!arr) raise_estimation_error(py::str("{} must be {} real numbers, got {!r}").format(name, n, x));
  if (arr.ndim() != 1 || arr.shape(0) != n)
    raise_estimation_error(py::str("{} must have shape ({},), got shape {}").format(name, n, arr.attr("shape")));
  std::memcpy(out, arr.data(), sizeof(double) * n);
  if (!all_finite(out, n))
    raise_estimation_error(py::str("{} must be finite, got {}").format(name, arr.attr("tolist")()));
}

py::array_t<double> to_array(const double* x, int n) {
  py::array_t<double> out(n);
  std::memcpy(out.mutable_data(), x, sizeof(double) * n);
  return out;
}

py::list to_list(const Vec7& x) {
  py::list out;
  for (int i = 0; i < NV; ++i) out.append(x[i]);
  return out;
}

/// ExternalTorqueEstimator's state and sample, compiled.
class Estimator {
 public:
  Estimator(const py::dict& model, double gain, double dt, bool use_ft, std::vector<std::string> frames,
            py::object output_type)
      : dyn_(model_spec_from_dict(model), frames), frames_(std::move(frames)), use_ft_(use_ft),
        output_type_(std::move(output_type)) {
    residual_.gain = gain, residual_.dt = dt;
    for (const std::string& f : frames_) wrench_names_.push_back(py::str("wrench at {!r} [N, N.m]").format(f));
  }

  double gain() const { return residual_.gain; }
  double dt() const { return residual_.dt; }
  bool exact() const { return dyn_.blas().exact(); }
  bool started() const { return residual_.started; }
  bool use_ft() const { return use_ft_; }

  /// The sensor switch: switched on, the filter re-bases on the next sensor sample (no step in τ̂e).
  void set_use_ft(bool value) {
    if (value && !use_ft_) rebase_pending_ = true;
    use_ft_ = value;
  }

  /// K_I of the residual and the filter (checked by the caller); bumpless (see Residual::set_gain).
  void set_gain(double gain) { residual_.set_gain(gain); }

  void reset() {
    residual_.reset();
    filter_.reset();
    rebase_pending_ = false;
  }

  py::object update(py::handle q, py::handle v, py::handle tau, py::handle wrenches) {
    return sample(q, v, tau, wrenches);
  }

  /// update() and (Jᵀ)⁺ τ̂e at the first sensor frame, in one call: (EstimatorOutput, F).
  py::tuple update_ee(py::handle q, py::handle v, py::handle tau, py::handle wrenches, double rcond) {
    py::object out = sample(q, v, tau, wrenches);
    return py::make_tuple(out, equivalent_wrench(tau_ext_, rcond));
  }

  /// (Jᵀ)⁺ τ at the first sensor frame and the last sample's kinematics, as
  /// sensor_torque.equivalent_wrench(dyn, frame, τ, "local", rcond) computes it.
  py::array_t<double> equivalent_wrench(const Vec7& tau, double rcond) const {
    if (!has_state_) raise_estimation_error(py::str("call update() before asking for the equivalent wrench"));
    if (!all_finite(tau.data(), NV))
      raise_estimation_error(py::str("tau [N.m] must be finite, got {}").format(to_list(tau)));
    Vec6 F;
    if (dyn_.equivalent_wrench(tau, kCholeskyRcond, F)) return to_array(F.data(), 6);
    // Near a singularity: numpy's SVD pseudo-inverse, exactly as the reference falls back to it.
    py::object np = py::module_::import("numpy");
    py::array_t<double> J = jacobian_local(0), t = to_array(tau.data(), NV);
    return np.attr("linalg").attr("pinv")(J.attr("T"), py::arg("rcond") = rcond).attr("dot")(t);
  }

  py::array_t<double> jacobian_local(size_t l) const {
    if (l >= frames_.size()) throw py::index_error("sensor frame index out of range");
    py::array_t<double> J({6, NV});
    std::memcpy(J.mutable_data(), dyn_.jacobian_local(l).data(), sizeof(double) * 6 * NV);
    return J;
  }

  /// (q, q̇) of the kinematics in the model (the last sample that passed the input checks), or None.
  py::object last_state() const {
    if (!has_state_) return py::none();
    return py::make_tuple(to_array(q_.data(), NV), to_array(v_.data(), NV));
  }

  /// The last sample's dynamics terms (M_link, C, g, p, CTv), for the tests.
  py::dict terms() const {
    py::dict d;
    py::array_t<double> M({NV, NV}), C({NV, NV});
    std::memcpy(M.mutable_data(), dyn_.M_link().data(), sizeof(double) * NV * NV);
    std::memcpy(C.mutable_data(), dyn_.C().data(), sizeof(double) * NV * NV);
    const SampleTerms& t = dyn_.terms();
    d["M_link"] = M, d["C"] = C, d["g"] = to_array(t.g.data(), NV);
    d["p"] = to_array(t.p.data(), NV), d["CTv"] = to_array(t.CTv.data(), NV);
    return d;
  }

  /// The internal state, for the tests that hold it against the reference classes.
  py::dict state() const {
    py::dict d;
    d["p0"] = to_array(residual_.p0.data(), NV), d["integral"] = to_array(residual_.integral.data(), NV);
    d["r"] = to_array(residual_.r.data(), NV), d["low_pass"] = to_array(filter_.low.data(), NV);
    d["tau_filtered"] = to_array(filter_.out.data(), NV), d["filter_started"] = filter_.started;
    d["rebase_pending"] = rebase_pending_;
    return d;
  }

 private:
  static constexpr double kCholeskyRcond = 1e-4;  // sensor_torque._CHOLESKY_RCOND

  /// One tick: checks, dynamics, τ_sensor, residual, filter; the state changes only on success.
  py::object sample(py::handle q_in, py::handle v_in, py::handle tau_in, py::handle wrenches) {
    Vec7 q, v, tau;
    read_vector("q [rad]", q_in, NV, q.data());
    read_vector("v [rad/s]", v_in, NV, v.data());
    read_vector("tau_measured [N.m]", tau_in, NV, tau.data());
    const bool with_wrench = !wrenches.is_none();
    std::vector<double> w;
    if (with_wrench) read_wrenches(wrenches, w);
    const SampleTerms& terms = dyn_.compute(q, v);
    q_ = q, v_ = v, has_state_ = true;  // the kinematics now in the model, even if refused below
    Vec7 tau_sensor = with_wrench ? dyn_.sensor_torque(w.data()) : Vec7::Zero();
    const bool first = !residual_.started, used = use_ft_ && with_wrench;
    Vec7 integral = residual_.integral, r = residual_.r;
    if (first) {
      if (!all_finite(terms.p.data(), NV))
        raise_estimation_error(py::str("p [N.m.s] must be finite, got {}").format(to_list(terms.p)));
    } else {
      residual_.step(tau, terms.p, terms.CTv, terms.g, integral, r);
      if (!all_finite(r.data(), NV) || !all_finite(integral.data(), NV)) raise_residual_error(r, tau, terms);
    }
    HighPass filter = filter_;
    advance_filter(filter, used, first, tau_sensor);
    // commit: every value is finite
    if (first) residual_.p0 = terms.p, residual_.started = true;
    residual_.integral = integral, residual_.r = r, residual_.p_last = terms.p;
    filter_ = filter;
    if (used) rebase_pending_ = false;
    for (int i = 0; i < NV; ++i) tau_ext_[i] = r[i] + filter.out[i];
    return make_output(r, filter.out, tau_sensor, used);
  }

  /// The filter input of this tick (ExternalTorqueEstimator._filter_input) and its step.
  void advance_filter(HighPass& filter, bool used, bool first, const Vec7& tau_sensor) const {
    const double a = residual_.gain * residual_.dt;
    Vec7 low, out;
    if (!used) {  // hold: τ_filtered decays with the residual's pole (nothing before any input)
      if (!filter.started) return;
      filter.step(filter.input, a, low, out);
      filter.low = low, filter.out = out;
      return;
    }
    if (!all_finite(tau_sensor.data(), NV))
      raise_estimation_error(py::str("tau_sensor [N.m] must be finite, got {}").format(to_list(tau_sensor)));
    if (!first && (rebase_pending_ || !filter.started)) filter.rebase(tau_sensor);
    filter.step(tau_sensor, a, low, out);
    filter.low = low, filter.out = out, filter.input = tau_sensor, filter.started = true;
  }

  /// sensor_joint_torque's checks: one wrench per sensor frame, each 6 finite values.
  void read_wrenches(py::handle wrenches, std::vector<double>& w) const {
    py::sequence seq = py::isinstance<py::list>(wrenches) || py::isinstance<py::tuple>(wrenches)
                           ? py::reinterpret_borrow<py::sequence>(wrenches)
                           : py::sequence(py::list(py::reinterpret_borrow<py::object>(wrenches)));
    const size_t n = py::len(seq);
    if (n != frames_.size()) {
      py::tuple names = py::cast(frames_);
      raise_estimation_error(py::str("expected {} wrench(es), one per sensor frame {}, got {}")
                                 .format(frames_.size(), names, n));
    }
    w.resize(6 * n);
    for (size_t l = 0; l < n; ++l) {
      std::string name = wrench_names_[l];
      read_vector(name.c_str(), seq[l], 6, w.data() + 6 * l);
    }
  }

  [[noreturn]] void raise_residual_error(const Vec7& r, const Vec7& tau, const SampleTerms& t) const {
    raise_estimation_error(py::str("the residual step is not finite (r = {}); inputs: tau {}, p {}, CTv {}, g {}")
                               .format(to_list(r), to_list(tau), to_list(t.p), to_list(t.CTv), to_list(t.g)));
  }

  /// EstimatorOutput(τ̂e, r, τ_filtered, τ_sensor, sensor_used), built as tuple.__new__ does.
  py::object make_output(const Vec7& r, const Vec7& tau_filtered, const Vec7& tau_sensor, bool used) const {
    py::tuple values = py::make_tuple(to_array(tau_ext_.data(), NV), to_array(r.data(), NV),
                                      to_array(tau_filtered.data(), NV), to_array(tau_sensor.data(), NV),
                                      py::bool_(used));
    py::tuple args = py::make_tuple(values);
    PyObject* out = PyTuple_Type.tp_new(reinterpret_cast<PyTypeObject*>(output_type_.ptr()), args.ptr(), nullptr);
    if (out == nullptr) throw py::error_already_set();
    return py::reinterpret_steal<py::object>(out);
  }

  SampleDynamics dyn_;
  std::vector<std::string> frames_, wrench_names_;
  Residual residual_;
  HighPass filter_;
  bool use_ft_, rebase_pending_ = false, has_state_ = false;
  Vec7 q_ = Vec7::Zero(), v_ = Vec7::Zero(), tau_ext_ = Vec7::Zero();
  py::object output_type_;
};

}  // namespace
}  // namespace ksc::est

PYBIND11_MODULE(_estimator_core, m) {
  using ksc::est::Estimator;
  m.doc() = "One external-torque estimator sample (eqs. (3)-(8) and (J^T)^+ tau_hat_e), compiled.";
  py::class_<Estimator>(m, "Estimator")
      .def(py::init<const py::dict&, double, double, bool, std::vector<std::string>, py::object>(),
           py::arg("model"), py::arg("gain"), py::arg("dt"), py::arg("use_ft_sensor"), py::arg("sensor_frames"),
           py::arg("output_type"))
      .def_property_readonly("gain", &Estimator::gain)
      .def_property_readonly("dt", &Estimator::dt)
      .def_property_readonly("exact", &Estimator::exact, "numpy's own BLAS in use (bit for bit with numpy)")
      .def_property_readonly("started", &Estimator::started)
      .def_property("use_ft_sensor", &Estimator::use_ft, &Estimator::set_use_ft)
      .def("set_gain", &Estimator::set_gain, py::arg("gain"))
      .def("reset", &Estimator::reset)
      .def("update", &Estimator::update, py::arg("q"), py::arg("v"), py::arg("tau"), py::arg("wrenches"))
      .def("update_ee", &Estimator::update_ee, py::arg("q"), py::arg("v"), py::arg("tau"), py::arg("wrenches"),
           py::arg("rcond"))
      .def("equivalent_wrench",
           [](const Estimator& e, py::handle tau, double rcond) {
             ksc::Vec7 t;
             ksc::est::read_vector("tau [N.m]", tau, ksc::NV, t.data());
             return e.equivalent_wrench(t, rcond);
           },
           py::arg("tau"), py::arg("rcond"))
      .def("jacobian_local", &Estimator::jacobian_local, py::arg("index"))
      .def("last_state", &Estimator::last_state)
      .def("state", &Estimator::state)
      .def("terms", &Estimator::terms);
}
