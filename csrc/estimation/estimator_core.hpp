// One sample of the external-torque estimator: the momentum residual (3)-(5), the matched F/T
// high-pass (6), the fusion (7) (exact complement, (8)) and the equivalent wrench (Jᵀ)⁺ τ̂e.
//
// The arithmetic follows the Python reference (kinova_safe_compliance/estimation/reference.py)
// operation by operation, so that the compiled sample equals it bit for bit:
//
//   residual (3), explicit Euler with the previous r:  I_k = I_{k-1} + dt (((τ + Cᵀq̇) − g) + r_{k-1}),
//                                                      r_k = K_I ((p_k − p_0) − I_k),  r_0 = 0;
//   high-pass (6), pole 1 − a with a = K_I dt:         l_k = (1 − a) l_{k-1} + a τs_k,  l_0 = 0,
//                                                      τ_filtered,k = τs_k − l_k;
//   fusion (7):                                        τ̂e = r + τ_filtered.
//
// Each step is computed into locals and committed only when every value is finite, so a refused
// sample leaves the state as it was. Elementwise operations are plain loops: setup.py compiles
// with -O2 and no -march, so no FMA contraction can change a rounding (numpy never fuses either);
// the matrix products go through NumpyBlas (the routines numpy and scipy call).
#pragma once

#include "gen3_model.hpp"
#include "numpy_blas.hpp"

#include <Eigen/Core>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace ksc::est {

using RowMat7 = Eigen::Matrix<double, NV, NV, Eigen::RowMajor>;
using RowMat6x7 = Eigen::Matrix<double, 6, NV, Eigen::RowMajor>;

inline bool all_finite(const double* x, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) return false;
  return true;
}

/// The residual r of eq. (3): p_0, the integral I, the last r and p (for a bumpless gain change).
struct Residual {
  double gain = 0.0, dt = 0.0;
  bool started = false;
  Vec7 p0 = Vec7::Zero(), p_last = Vec7::Zero(), integral = Vec7::Zero(), r = Vec7::Zero();

  void reset() {
    started = false;
    p0.setZero(), p_last.setZero(), integral.setZero(), r.setZero();
  }

  /// Bumpless K_I change: I ← (p_{k-1} − p_0) − r_{k-1}/K_I', so K_I'((p − p_0) − I) is still r.
  void set_gain(double new_gain) {
    if (started)
      for (int i = 0; i < NV; ++i) integral[i] = (p_last[i] - p0[i]) - r[i] / new_gain;
    gain = new_gain;
  }

  /// The next (I, r) after sample k ≥ 1, not committed.
  void step(const Vec7& tau, const Vec7& p, const Vec7& CTv, const Vec7& g, Vec7& integral_next,
            Vec7& r_next) const {
    for (int i = 0; i < NV; ++i) {
      integral_next[i] = integral[i] + dt * (((tau[i] + CTv[i]) - g[i]) + r[i]);
      r_next[i] = gain * ((p[i] - p0[i]) - integral_next[i]);
    }
  }
};

/// The high-pass s/(K_I + s) of eq. (6) on τ_sensor: the held input, the low-pass l, the output.
struct HighPass {
  bool started = false;  // an input has been fed since the last reset
  Vec7 input = Vec7::Zero(), low = Vec7::Zero(), out = Vec7::Zero();

  void reset() {
    started = false;
    input.setZero(), low.setZero(), out.setZero();
  }

  /// Re-base on x: l ← x − τ_filtered, so the next step with x continues τ_filtered without a step.
  void rebase(const Vec7& x) {
    for (int i = 0; i < NV; ++i) low[i] = x[i] - out[i];
    input = x;
    started = true;
  }

  /// The next (l, τ_filtered) for input x at a = K_I dt, not committed (l_0 = 0 on the first input).
  void step(const Vec7& x, double a, Vec7& low_next, Vec7& out_next) const {
    for (int i = 0; i < NV; ++i) {
      low_next[i] = started ? (1.0 - a) * low[i] + a * x[i] : 0.0;
      out_next[i] = x[i] - low_next[i];
    }
  }
};

/// The link-side terms and sensor-frame Jacobians of one sample, in numpy's memory layout.
struct SampleTerms {
  Vec7 p, CTv, g;
  std::vector<RowMat6x7> J_local;  // one per sensor frame, C order as numpy holds J
};

/// Gen3Model + NumpyBlas: the dynamics the reference takes from Gen3Dynamics.compute.
class SampleDynamics {
 public:
  /// Raises std::invalid_argument if a sensor frame is not in the model.
  SampleDynamics(const ModelSpec& spec, const std::vector<std::string>& frames) : model_(spec) {
    for (const std::string& name : frames) {
      const int id = model_.frame_id(name);
      if (id < 0) throw std::invalid_argument("unknown sensor frame " + name);
      frames_.push_back(id);
    }
    terms_.J_local.resize(frames_.size());
  }

  const NumpyBlas& blas() const { return blas_; }

  /// p = M q̇ (eq. (4)), Cᵀq̇ and g at (q, q̇), and J_local of each sensor frame.
  const SampleTerms& compute(const Vec7& q, const Vec7& v) {
    model_.compute(q, v);
    const pinocchio::Data& data = model_.data();
    M_ = data.M;  // row-major copies: the arrays numpy's dot sees
    C_ = data.C;
    blas_.a_dot_x(M_.data(), NV, NV, NV, v.data(), terms_.p.data());
    blas_.at_dot_x(C_.data(), NV, NV, NV, v.data(), terms_.CTv.data());
    terms_.g = data.g;
    for (size_t l = 0; l < frames_.size(); ++l) {
      J_.setZero();  // as the Python binding's getFrameJacobian: a zeroed 6 x nv matrix
      pinocchio::getFrameJacobian(model_.model(), model_.data(), frames_[l], pinocchio::LOCAL, J_);
      terms_.J_local[l] = J_;
    }
    return terms_;
  }

  /// τ_sensor = Σ_l J_lᵀ F_l, summed in the order of the frames (eqs. (2), (6)).
  Vec7 sensor_torque(const double* wrenches) const {
    Vec7 tau, part;
    blas_.at_dot_x(terms_.J_local[0].data(), 6, NV, NV, wrenches, tau.data());
    for (size_t l = 1; l < frames_.size(); ++l) {
      blas_.at_dot_x(terms_.J_local[l].data(), 6, NV, NV, wrenches + 6 * l, part.data());
      for (int i = 0; i < NV; ++i) tau[i] += part[i];
    }
    return tau;
  }

  /// F = (J Jᵀ)⁻¹ J τ at sensor frame 0 (LOCAL axes) by Cholesky; false when J's Cholesky factor
  /// is singular or its condition estimate is at or above 1/rcond_min (the caller then uses the SVD).
  bool equivalent_wrench(const Vec7& tau, double rcond_min, Vec6& F) const {
    const RowMat6x7& J = terms_.J_local[0];
    Eigen::Matrix<double, 6, 6, Eigen::RowMajor> JJt;  // symmetric: its C and Fortran orders agree
    blas_.a_dot_at(J.data(), 6, NV, JJt.data());
    blas_.a_dot_x(J.data(), 6, NV, NV, tau.data(), F.data());
    if (blas_.dposv(6, JJt.data(), F.data()) != 0) return false;
    return blas_.dtrcon(6, JJt.data()) > rcond_min;
  }

  const RowMat6x7& jacobian_local(size_t l) const { return terms_.J_local[l]; }
  const RowMat7& M_link() const { return M_; }
  const RowMat7& C() const { return C_; }
  const SampleTerms& terms() const { return terms_; }

 private:
  Gen3Model model_;
  std::vector<int> frames_;
  NumpyBlas blas_;
  RowMat7 M_, C_;
  pinocchio::Data::Matrix6x J_ = pinocchio::Data::Matrix6x::Zero(6, NV);
  SampleTerms terms_;
};

}  // namespace ksc::est
