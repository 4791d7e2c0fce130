// Joint velocity limits (11) at the acceleration level (12):
// λ_v (q̇⁻ − q̇) ≤ q̈ʳ ≤ λ_v (q̇⁺ − q̇), q̇± = ±fraction · q̇_max, λ_v = 1/T_c unless given.
#pragma once

#include "constraint.hpp"

namespace ksc {

class VelocityLimit : public Constraint {
 public:
  explicit VelocityLimit(const Limits& limits) : limits_(limits) { set(0.8, 0.0); }

  /// fraction in (0, 1]; gain λ_v [1/s] > 0, or 0 for 1/T_c (validated by the Python constraint).
  void set(double fraction, double gain) {
    v_lim_ = fraction * limits_.v_max;
    gain_ = gain;
  }

  int compute_qp_inequalities(ControlState& state, double* G, double* h) override {
    const double lam = gain_ == 0.0 ? 1.0 / state.dt : gain_;
    Eigen::Map<RowMatX> rows(G, 2 * NV, NV);
    rows.topRows<NV>() = RowMat7::Identity();
    rows.bottomRows<NV>() = -RowMat7::Identity();  // −0.0 off the diagonal, as numpy's −eye
    Eigen::Map<VecX> bound(h, 2 * NV);
    bound.head<NV>() = (v_lim_ - state.v) * lam;
    bound.tail<NV>() = (v_lim_ + state.v) * lam;
    return 2 * NV;
  }

 private:
  Limits limits_;
  Vec7 v_lim_;
  double gain_ = 0.0;
};

}  // namespace ksc
