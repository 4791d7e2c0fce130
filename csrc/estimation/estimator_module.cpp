// kinova_safe_compliance.estimation._estimator_core: the estimation core in C++ (issue #17).
#include <pybind11/pybind11.h>

PYBIND11_MODULE(_estimator_core, m) {
  m.doc() = "The estimation core's per-step work, compiled.";
}
