// kinova_safe_compliance.control._controller_core: the control core in C++ (issue #17).
#include <pybind11/pybind11.h>

PYBIND11_MODULE(_controller_core, m) {
  m.doc() = "The control core's per-step work, compiled.";
}
