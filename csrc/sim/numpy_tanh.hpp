// np.tanh as numpy computes it, for the friction model's tanh(q̇ / v_s), bit for bit.
//
// numpy's SIMD loop (loops_hyperbolic) differs from libm's tanh in the last bit for about a
// quarter of the inputs. UnaryUfunc takes the ufunc's own 1-D loop for 'd->d' (the first match,
// as numpy's type resolution picks it) from the PyUFuncObject and calls it without the ufunc
// machinery. (numpy's matrix products: csrc/common/numpy_blas.hpp.)
//
// Source: numpy 2.x numpy/_core/include/numpy/ufuncobject.h (leading fields of PyUFuncObject,
// unchanged since numpy 1.x). test/sim/test_compiled_core.py checks it against numpy on random
// inputs.
#pragma once

#include <pybind11/pybind11.h>

#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

namespace ksc::sim {

namespace py = pybind11;

/// One numpy ufunc's inner loop for float64 → float64, called without the ufunc machinery.
class UnaryUfunc {
 public:
  using Loop = void (*)(char**, const Py_ssize_t*, const Py_ssize_t*, void*);

  UnaryUfunc(py::handle ufunc, const char* name) : owner_(py::reinterpret_borrow<py::object>(ufunc)) {
    // The leading fields of PyUFuncObject (numpy/ufuncobject.h).
    struct Head {
      PyObject_HEAD
      int nin, nout, nargs, identity;
      Loop* functions;
      void* const* data;
      int ntypes, reserved1;
      const char* name;
      const char* types;
    };
    const auto* head = reinterpret_cast<const Head*>(ufunc.ptr());
    if (head->nin != 1 || head->nout != 1 || head->name == nullptr || std::strcmp(head->name, name) != 0 ||
        static_cast<size_t>(head->ntypes) != py::len(ufunc.attr("types"))) {
      throw std::runtime_error(std::string("numpy ufunc layout not recognised for ") + name);
    }
    constexpr char kDouble = 12;  // NPY_DOUBLE
    for (int i = 0; i < head->ntypes; ++i) {
      if (head->types[2 * i] == kDouble && head->types[2 * i + 1] == kDouble) {
        loop_ = head->functions[i];
        data_ = head->data[i];
        return;
      }
    }
    throw std::runtime_error(std::string("numpy ufunc without a float64 loop: ") + name);
  }

  /// out[i] = f(in[i]) for n contiguous values, as np.<name>(in, out=out) computes them.
  void operator()(const double* in, double* out, Py_ssize_t n) const {
    char* args[2] = {reinterpret_cast<char*>(const_cast<double*>(in)), reinterpret_cast<char*>(out)};
    const Py_ssize_t steps[2] = {sizeof(double), sizeof(double)};
    loop_(args, &n, steps, data_);
  }

 private:
  py::object owner_;  // keeps the ufunc (and its loop tables) alive
  Loop loop_ = nullptr;
  void* data_ = nullptr;
};

}  // namespace ksc::sim
