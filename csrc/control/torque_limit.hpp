// Joint torque limits (9) on q̈ʳ through the torque equation (10):
// G = [M; −M], h = [τ_max − b; τ_max + b], b = C q̇ + g − τ̂e, M the motor-side inertia.
#pragma once

#include "constraint.hpp"

namespace ksc {

class TorqueLimit : public Constraint {
 public:
  explicit TorqueLimit(const Limits& limits) : limits_(limits) { set(1.0); }

  /// The share of the hardware limit allowed, in (0, 1] (validated by the Python constraint).
  void set(double fraction) { tau_max_ = fraction * limits_.tau_max; }

  int compute_qp_inequalities(ControlState& state, double* G, double* h) override {
    Eigen::Map<RowMatX> rows(G, 2 * NV, NV);
    rows.topRows<NV>() = state.M_motor;
    rows.bottomRows<NV>() = -state.M_motor;
    Eigen::Map<VecX> bound(h, 2 * NV);
    bound.head<NV>() = tau_max_ - state.bias;
    bound.tail<NV>() = tau_max_ + state.bias;
    return 2 * NV;
  }

 private:
  Limits limits_;
  Vec7 tau_max_;
};

}  // namespace ksc
