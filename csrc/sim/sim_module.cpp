// kinova_safe_compliance.sim._sim_core: the simulated Gen3's per-step work in C++ (issue #17).
//
// Binds SimCore (sim_core.hpp: actuator torque, MuJoCo step, friction, sensors, Kortex's
// threshold test), the POSITION loop on its mass matrix (position_loop.hpp) and the command
// check of Gen3Simulation.step's fast path.
#include "position_loop.hpp"
#include "sim_core.hpp"

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <string>
#include <type_traits>
#include <vector>

namespace py = pybind11;
using ksc::sim::SimCore;

namespace {

/// True if ``x`` is a float64 numpy array of 7 finite values (any strides).
bool finite7(py::handle x) {
  if (!py::isinstance<py::array_t<double>>(x)) return false;
  auto a = py::reinterpret_borrow<py::array>(x);
  if (a.ndim() != 1 || a.shape(0) != 7) return false;
  const char* p = static_cast<const char*>(a.data());
  const py::ssize_t stride = a.strides(0);
  for (int j = 0; j < 7; ++j) {
    if (!std::isfinite(*reinterpret_cast<const double*>(p + j * stride))) return false;
  }
  return true;
}

/// The data of a C-contiguous float64 (or bool) array of 7 values, never a converted copy.
template <typename T>
T* data7(py::handle x, const char* name, bool written = false) {
  const bool ok = std::is_same_v<T, bool> ? py::isinstance<py::array_t<bool>>(x) : py::isinstance<py::array_t<double>>(x);
  auto a = py::reinterpret_borrow<py::array>(x);
  if (!ok || a.ndim() != 1 || a.shape(0) != 7 || !(a.flags() & py::array::c_style) || (written && !a.writeable())) {
    throw py::value_error(std::string("PositionLoop: ") + name + " must be a C-contiguous array of 7 values");
  }
  return written ? static_cast<T*>(a.mutable_data()) : const_cast<T*>(static_cast<const T*>(a.data()));
}

/// PositionLoop.torque's interface on the core's mass matrix (Kortex's loop in production).
class CorePositionLoop {
 public:
  CorePositionLoop(py::object core, double kp, double kd, const std::vector<double>& tau_max)
      : core_obj_(core), core_(core.cast<SimCore*>()), kp(kp), kd(kd), tau_max(tau_max),
        loop_(kp, kd, check7(tau_max)) {}

  /// As PositionLoop.torque; mass_matrix must be None: M(q) is MuJoCo's at the core's state.
  py::handle torque(py::handle target, py::handle measured, py::handle velocity, py::handle mass_matrix,
                    py::handle active, py::handle out, py::handle hold) {
    if (!mass_matrix.is_none()) throw py::value_error("PositionLoop: M(q) is the core's; pass None");
    const double* h = hold.is_none() ? nullptr : data7<double>(hold, "hold");
    loop_.torque(data7<double>(target, "target"), data7<double>(measured, "measured"),
                 data7<double>(velocity, "velocity"), core_->mass_matrix(), core_->nv(),
                 data7<bool>(active, "active"), h, core_->blas(), data7<double>(out, "out", true));
    return out;
  }

  py::object core_obj_;
  SimCore* core_;
  double kp, kd;
  std::vector<double> tau_max;

 private:
  static const double* check7(const std::vector<double>& v) {
    if (v.size() != 7) throw py::value_error("PositionLoop: tau_max must have 7 values");
    return v.data();
  }
  ksc::sim::PositionLoop loop_;
};

}  // namespace

PYBIND11_MODULE(_sim_core, m) {
  m.doc() = "The simulated Gen3's per-step work (actuators, MuJoCo step, sensors, Kortex checks), compiled.";
  m.def("finite7", [](py::handle torque, py::handle position) { return finite7(torque) && finite7(position); },
        py::arg("torque"), py::arg("position"),
        "True if both are float64 numpy arrays of 7 finite values (the command check's fast path).");
  py::class_<SimCore>(m, "SimCore")
      .def(py::init<py::object, py::object, const py::dict&, const py::dict&, py::object, py::object>(),
           py::arg("model"), py::arg("data"), py::arg("params"), py::arg("shared"), py::arg("tanh"),
           py::arg("refill"))
      .def("bind_kortex", &SimCore::bind_kortex, py::arg("shared"))
      .def("integrate", &SimCore::integrate, py::arg("apply_command"))
      .def("forward", &SimCore::forward)
      .def("read_sensors", &SimCore::read_sensors)
      .def("check", &SimCore::check)
      .def("step", &SimCore::step, py::arg("apply_command"), py::arg("wrenches"))
      .def_property_readonly("exact", &SimCore::exact,
                             "True if numpy's own BLAS is used (matmul bit for bit with the reference)")
      .def_property_readonly("noise_next", &SimCore::noise_next, "index of the next noise row");
  py::class_<CorePositionLoop>(m, "PositionLoop")
      .def(py::init<py::object, double, double, const std::vector<double>&>(), py::arg("core"), py::arg("kp"),
           py::arg("kd"), py::arg("tau_max"))
      .def("torque", &CorePositionLoop::torque, py::arg("target"), py::arg("measured"), py::arg("velocity"),
           py::arg("mass_matrix"), py::arg("active"), py::arg("out"), py::arg("hold") = py::none())
      .def_readonly("kp", &CorePositionLoop::kp)
      .def_readonly("kd", &CorePositionLoop::kd)
      .def_property_readonly("tau_max", [](const CorePositionLoop& l) { return l.tau_max; })
      .def("__repr__", [](const CorePositionLoop& l) {
        return "PositionLoop(kp=" + std::to_string(l.kp) + " 1/s^2, kd=" + std::to_string(l.kd) + " 1/s, compiled)";
      });
}
