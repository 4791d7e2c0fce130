// The BLAS and LAPACK routines that numpy and scipy run, called from the compiled cores.
//
// The readable Python cores compute their small products with numpy (``A.dot(x)``, ``A @ x``,
// ``A.T.dot(B)``, ``A.dot(A.T)``) and solve with scipy (``lapack.dposv``, ``dtrcon``). numpy
// sends them to its bundled OpenBLAS (ILP64, ``scipy_cblas_*64_`` symbols), whose kernels use FMA
// and a blocked summation order chosen per CPU at run time, so no hand-written loop gives the
// same bits. NumpyBlas finds those very routines in the running process (numpy's OpenBLAS among
// the loaded libraries, scipy's LAPACK through the documented
// ``scipy.linalg.cython_lapack.__pyx_capi__`` capsules) and calls them with the arguments numpy
// passes (numpy/_core/src/common/cblasfuncs.c, umath/matmul.c.src), so the compiled cores equal
// the Python reference bit for bit. Without numpy's OpenBLAS, plain loops stand in and
// ``exact()`` is false (results then differ from numpy's in the last bits).
#pragma once

#include <pybind11/pybind11.h>

#include <dlfcn.h>
#include <link.h>

#include <cstdint>
#include <cstring>
#include <stdexcept>

namespace ksc {

class NumpyBlas {
 public:
  /// Raises (a Python error) if scipy's LAPACK capsules are missing: scipy is a requirement.
  NumpyBlas() {
    dl_iterate_phdr(&NumpyBlas::find, this);
    pybind11::dict capi = pybind11::module_::import("scipy.linalg.cython_lapack").attr("__pyx_capi__");
    dposv_ = reinterpret_cast<Dposv>(capsule_pointer(capi["dposv"]));
    dtrcon_ = reinterpret_cast<Dtrcon>(capsule_pointer(capi["dtrcon"]));
  }

  /// True when numpy's own CBLAS was found: products then equal numpy's bit for bit.
  bool exact() const { return gemv_ != nullptr && gemm_ != nullptr && syrk_ != nullptr; }

  /// y (rows) = A x, A (rows x cols) row-major with row stride lda: numpy's ``A.dot(x)``, ``A @ x``.
  void a_dot_x(const double* A, int64_t rows, int64_t cols, int64_t lda, const double* x, double* y) const {
    if (gemv_) return gemv_(kRowMajor, kNoTrans, rows, cols, 1.0, A, lda, x, 1, 0.0, y, 1);
    for (int64_t i = 0; i < rows; ++i) {
      double s = 0.0;
      for (int64_t k = 0; k < cols; ++k) s += A[i * lda + k] * x[k];
      y[i] = s;
    }
  }

  /// y (cols) = Aᵀ x, A (rows x cols) row-major with row stride lda: numpy's ``A.T.dot(x)``,
  /// ``x.dot(A)``, ``A.T @ x``.
  void at_dot_x(const double* A, int64_t rows, int64_t cols, int64_t lda, const double* x, double* y) const {
    if (gemv_) return gemv_(kRowMajor, kTrans, rows, cols, 1.0, A, lda, x, 1, 0.0, y, 1);
    for (int64_t k = 0; k < cols; ++k) y[k] = 0.0;
    for (int64_t i = 0; i < rows; ++i)
      for (int64_t k = 0; k < cols; ++k) y[k] += A[i * lda + k] * x[i];
  }

  /// C (m x n) = A B, A (m x k) row-major with row stride lda, B (k x n): numpy's ``A.dot(B)``.
  void a_dot_b(const double* A, int64_t lda, const double* B, int64_t m, int64_t k, int64_t n, double* C) const {
    if (gemm_) return gemm_(kRowMajor, kNoTrans, kNoTrans, m, n, k, 1.0, A, lda, B, n, 0.0, C, n);
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = 0; j < n; ++j) {
        double s = 0.0;
        for (int64_t l = 0; l < k; ++l) s += A[i * lda + l] * B[l * n + j];
        C[i * n + j] = s;
      }
  }

  /// C (m x n) = Aᵀ B, A (k x m) and B (k x n) row-major: numpy's ``A.T.dot(B)``.
  void at_dot_b(const double* A, const double* B, int64_t k, int64_t m, int64_t n, double* C) const {
    if (gemm_) return gemm_(kRowMajor, kTrans, kNoTrans, m, n, k, 1.0, A, m, B, n, 0.0, C, n);
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = 0; j < n; ++j) {
        double s = 0.0;
        for (int64_t l = 0; l < k; ++l) s += A[l * m + i] * B[l * n + j];
        C[i * n + j] = s;
      }
  }

  /// R (rows x rows) = A Aᵀ, A (rows x cols) row-major: numpy's ``A.dot(A.T)`` (dsyrk on the
  /// upper triangle, then mirrored, as numpy does).
  void a_dot_at(const double* A, int64_t rows, int64_t cols, double* R) const {
    if (syrk_) {
      syrk_(kRowMajor, kUpper, kNoTrans, rows, cols, 1.0, A, cols, 0.0, R, rows);
    } else {
      for (int64_t i = 0; i < rows; ++i)
        for (int64_t j = i; j < rows; ++j) {
          double s = 0.0;
          for (int64_t k = 0; k < cols; ++k) s += A[i * cols + k] * A[j * cols + k];
          R[i * rows + j] = s;
        }
    }
    for (int64_t i = 0; i < rows; ++i)
      for (int64_t j = i + 1; j < rows; ++j) R[j * rows + i] = R[i * rows + j];
  }

  /// scipy's ``lapack.dposv(A, b)`` (uplo "U", one right-hand side): A (n x n, Fortran order;
  /// a symmetric A reads the same in C order) becomes its Cholesky factor U, b the solution;
  /// returns LAPACK's info (0: solved).
  int dposv(int n, double* A, double* b) const {
    char uplo = 'U';
    int nrhs = 1, lda = n, info = 0;
    dposv_(&uplo, &n, &nrhs, A, &lda, b, &lda, &info);
    return info;
  }

  /// scipy's ``lapack.dtrcon(U)[0]``: the reciprocal 1-norm condition estimate of the upper
  /// triangular U (n ≤ 7: the work arrays are fixed).
  double dtrcon(int n, double* U) const {
    char norm = '1', uplo = 'U', diag = 'N';
    int lda = n, info = 0, iwork[7];
    double rcond = 0.0, work[21];
    if (n > 7) throw std::invalid_argument("dtrcon: n > 7");
    dtrcon_(&norm, &uplo, &diag, &n, U, &lda, &rcond, work, iwork, &info);
    return rcond;
  }

 private:
  using Gemv = void (*)(int, int, int64_t, int64_t, double, const double*, int64_t, const double*, int64_t,
                        double, double*, int64_t);
  using Gemm = void (*)(int, int, int, int64_t, int64_t, int64_t, double, const double*, int64_t,
                        const double*, int64_t, double, double*, int64_t);
  using Syrk = void (*)(int, int, int, int64_t, int64_t, double, const double*, int64_t, double, double*,
                        int64_t);
  using Dposv = void (*)(char*, int*, int*, double*, int*, double*, int*, int*);
  using Dtrcon = void (*)(char*, char*, char*, int*, double*, int*, double*, double*, int*, int*);
  static constexpr int kRowMajor = 101, kNoTrans = 111, kTrans = 112, kUpper = 121;  // CBLAS enums

  static void* capsule_pointer(pybind11::handle capsule) {
    void* p = PyCapsule_GetPointer(capsule.ptr(), PyCapsule_GetName(capsule.ptr()));
    if (p == nullptr) throw pybind11::error_already_set();
    return p;
  }

  /// numpy's OpenBLAS among the loaded libraries: the one exporting the ILP64 "scipy_" CBLAS.
  static int find(dl_phdr_info* info, size_t, void* self) {
    const char* path = info->dlpi_name;
    if (path == nullptr || std::strstr(path, "openblas") == nullptr) return 0;
    void* lib = dlopen(path, RTLD_NOW | RTLD_NOLOAD);
    if (lib == nullptr) return 0;
    void* gemv = dlsym(lib, "scipy_cblas_dgemv64_");
    void* gemm = dlsym(lib, "scipy_cblas_dgemm64_");
    void* syrk = dlsym(lib, "scipy_cblas_dsyrk64_");
    dlclose(lib);  // numpy keeps it loaded; this drops only the reference taken here
    if (gemv == nullptr || gemm == nullptr || syrk == nullptr) return 0;
    auto* blas = static_cast<NumpyBlas*>(self);
    blas->gemv_ = reinterpret_cast<Gemv>(gemv);
    blas->gemm_ = reinterpret_cast<Gemm>(gemm);
    blas->syrk_ = reinterpret_cast<Syrk>(syrk);
    return 1;
  }

  Gemv gemv_ = nullptr;
  Gemm gemm_ = nullptr;
  Syrk syrk_ = nullptr;
  Dposv dposv_ = nullptr;
  Dtrcon dtrcon_ = nullptr;
};

}  // namespace ksc
