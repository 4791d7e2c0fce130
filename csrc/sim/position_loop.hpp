// The actuators' POSITION mode, τ = τ_h + s·M(q)(ω² e − 2ζω q̇) on the POSITION joints: the
// compiled twin of PositionLoop.torque (kinova_safe_compliance/sim/position_loop.py, which says
// why the loop is shaped by the motor-side mass matrix and scaled into the actuator limits).
//
// M(q) is MuJoCo's (mj_fullM, motor side: the armature is in it); e = wrap(target − measured)
// with wrap(x) = π − mod(π − x, 2π); M·a is numpy's OpenBLAS dgemv (numpy_blas.hpp). Every
// other operation is the reference's elementwise numpy operation in the same order, so the
// torque equals the reference's bit for bit (test/sim/test_compiled_core.py).
#pragma once

#include "joint_models.hpp"
#include "numpy_blas.hpp"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace ksc::sim {

class PositionLoop {
 public:
  PositionLoop(double kp, double kd, const double* tau_max) : kp_(kp), kd_(kd) {
    for (int j = 0; j < NJ; ++j) tau_max_[j] = tau_max[j];
  }

  /// Write the loop torque of the ``active`` joints into ``out`` (others untouched); ``hold``
  /// (τ_h, within the limits) or nullptr. M is nv x nv, row-major (mj_fullM).
  void torque(const double* target, const double* measured, const double* velocity, const double* M, int nv,
              const bool* active, const double* hold, const NumpyBlas& blas, double* out) const {
    double acc[NJ], tau[NJ];
    for (int j = 0; j < NJ; ++j) {
      const double e = M_PI - npy_remainder(M_PI - (target[j] - measured[j]), 2.0 * M_PI);
      acc[j] = kp_ * e;
      acc[j] = acc[j] - kd_ * velocity[j];
      if (!active[j]) acc[j] = 0.0;  // TORQUE joints are not accelerated by the loop
    }
    blas.a_dot_x(M, NJ, NJ, nv, acc, tau);
    if (hold == nullptr) {
      const double excess = excess_ratio(tau, active);
      if (excess > 1.0) {
        for (int j = 0; j < NJ; ++j) tau[j] /= excess;  // keep the direction of M·a
      }
    } else {
      const double s = scale(tau, hold, active);
      for (int j = 0; j < NJ; ++j) tau[j] *= s;
      for (int j = 0; j < NJ; ++j) tau[j] += hold[j];
    }
    for (int j = 0; j < NJ; ++j) {
      if (active[j]) out[j] = tau[j];
    }
  }

 private:
  /// np.max(|τ[active]| / τ_max[active], initial=0) (NaN propagates, as in np.max).
  double excess_ratio(const double* tau, const bool* active) const {
    double excess = 0.0;
    for (int j = 0; j < NJ; ++j) {
      if (!active[j]) continue;
      const double r = std::fabs(tau[j]) / tau_max_[j];
      if (std::isnan(r) || std::isnan(excess)) {
        excess = std::numeric_limits<double>::quiet_NaN();
      } else if (r > excess) {
        excess = r;
      }
    }
    return excess;
  }

  /// The largest s ≤ 1 with |τ_h + s·τ| ≤ τ_max on the active joints (PositionLoop._scale).
  double scale(const double* tau, const double* hold, const bool* active) const {
    bool within = true;
    for (int j = 0; j < NJ; ++j) {
      if (active[j] && !(std::fabs(tau[j] + hold[j]) <= tau_max_[j])) within = false;
    }
    if (within) return 1.0;
    double lowest = std::numeric_limits<double>::infinity();
    bool nan = false;
    for (int j = 0; j < NJ; ++j) {
      if (!active[j] || tau[j] == 0.0) continue;
      const double room = tau[j] > 0.0 ? tau_max_[j] - hold[j] : tau_max_[j] + hold[j];
      const double limit = (std::isnan(room) ? room : std::max(room, 0.0)) / std::fabs(tau[j]);
      if (std::isnan(limit)) nan = true;
      else if (limit < lowest) lowest = limit;
    }
    // Python's min(1.0, x): 1.0 unless x < 1.0 (a NaN minimum gives 1.0).
    if (nan) return 1.0;
    return lowest < 1.0 ? lowest : 1.0;
  }

  double kp_, kd_, tau_max_[NJ];
};

}  // namespace ksc::sim
