// kinova_safe_compliance.sim._sim_core: the sim core in C++ (issue #17).
#include <pybind11/pybind11.h>

PYBIND11_MODULE(_sim_core, m) {
  m.doc() = "The sim core's per-step work, compiled.";
}
