// Per-joint models between the physics and the Kortex feedback, the compiled twins of
// kinova_safe_compliance/sim/joint_models.py (shared/design.md §5, the reality gap):
//
// * JointFriction: motor-side friction τ_f = τ_c·tanh(q̇/v_s) + b·q̇ [N.m];
// * Encoder: measured angle = wrap(resolution·round(q/resolution)), continuous joints wrapped
//   to (−π, π] with wrap_angle's formula π − mod(π − x, 2π);
// * TorqueSensor: reading = s·τ_out + (s·σ·n) + (b − offset) [N.m], the noise rows drawn in
//   Python (numpy Generator, blocks of 1024) and read here.
//
// Each operation is the reference's numpy operation on the same operands in the same order, so
// the results are equal bit for bit (np.tanh through numpy's own loop, numpy_tanh.hpp; np.rint
// is IEEE round-half-even = std::nearbyint; np.mod is npy_remainder, reproduced below).
#pragma once

#include "numpy_tanh.hpp"

#include <pybind11/pybind11.h>

#include <cmath>

namespace ksc::sim {

constexpr int NJ = 7;  // the Gen3's joints

/// τ_f(q̇) = τ_c·tanh(q̇/v_s) + b·q̇, as JointFriction.torque computes it.
struct JointFriction {
  double coulomb[NJ], viscous[NJ], inverse_vs[NJ];
  bool enabled = false;

  void torque(const double* qd, double* out, const UnaryUfunc& tanh) const {
    double work[NJ];
    for (int j = 0; j < NJ; ++j) work[j] = qd[j] * inverse_vs[j];
    tanh(work, work, NJ);
    for (int j = 0; j < NJ; ++j) out[j] = coulomb[j] * work[j];
    for (int j = 0; j < NJ; ++j) work[j] = viscous[j] * qd[j];
    for (int j = 0; j < NJ; ++j) out[j] += work[j];
  }
};

/// numpy's float64 remainder (npy_remainder → npy_divmod): the result has the divisor's sign.
inline double npy_remainder(double a, double b) {
  double mod = std::fmod(a, b);
  if (b == 0.0) return mod;
  if (mod != 0.0) {
    if ((b < 0.0) != (mod < 0.0)) mod += b;
  } else {
    mod = std::copysign(0.0, b);
  }
  return mod;
}

/// Measured and true joint angles, as Encoder.measure computes them.
struct Encoder {
  double resolution = 0.0, inverse[NJ], step[NJ];
  bool continuous[NJ];

  /// measured (7) and true (7) angles [rad] for the true angles q.
  void measure(const double* q, double* measured, double* true_angle) const {
    for (int j = 0; j < NJ; ++j) true_angle[j] = q[j];
    if (resolution > 0.0) {
      for (int j = 0; j < NJ; ++j) measured[j] = std::nearbyint(q[j] * inverse[j]) * step[j];
    } else {
      for (int j = 0; j < NJ; ++j) measured[j] = q[j];
    }
    const double pi = M_PI, two_pi = 2.0 * M_PI;
    for (int j = 0; j < NJ; ++j) {
      if (!continuous[j]) continue;
      measured[j] = pi - npy_remainder(pi - measured[j], two_pi);
      true_angle[j] = pi - npy_remainder(pi - true_angle[j], two_pi);
    }
  }
};

/// reading = τ_out·s + noise row + shift, as TorqueSensor.read computes it. The noise block and
/// the shift (bias − offset) are the Python sensor's arrays, read in place: SetTorqueOffset and
/// the block refills (``refill``, TorqueSensor._refill) change them there.
struct TorqueSensor {
  double sign[NJ];
  const double* shift = nullptr;
  const double* block = nullptr;  // rows x 7, pre-scaled by s·σ
  int rows = 0, next = 0;
  bool noisy = false;
  pybind11::object refill;

  void read(const double* tau_out, double* out) {
    for (int j = 0; j < NJ; ++j) out[j] = tau_out[j] * sign[j];
    if (noisy) {
      if (next == rows) {
        refill();
        next = 0;
      }
      const double* row = block + static_cast<size_t>(next) * NJ;
      for (int j = 0; j < NJ; ++j) out[j] += row[j];
      ++next;
    }
    for (int j = 0; j < NJ; ++j) out[j] += shift[j];
  }
};

}  // namespace ksc::sim
