// Joint position limits (13) through a velocity damper (eqs. (14)-(18), signs corrected as derived
// in control/constraints/joint_limit_damper.py): on a side with d_j < d_i,
//   ±q̈ʳ_j ≤ λ_θ (ξ (d_j − d_s)/(d_i − d_s) − u_j),  u_j = ±q̇_j the approach speed,
// with ξ (16) set when d_j crosses under d_i: ξ = (d_i − d_s)/(d_j − d_s) · max(u_j, 0) + ξ_off.
// The same IEEE operations in the same order as the Python floats of the reference.
#pragma once

#include <vector>

#include "constraint.hpp"

namespace ksc {

class JointLimitDamper : public Constraint {
 public:
  explicit JointLimitDamper(const Limits& limits) {
    for (int upper = 1; upper >= 0; --upper) {  // upper sides first: the order of the reference's ξ
      for (int j = 0; j < NV; ++j) {
        if (!limits.continuous[j]) sides_.push_back({j, upper ? limits.q_max[j] : limits.q_min[j], upper == 1});
      }
    }
    d_.resize(sides_.size()), approach_.resize(sides_.size()), active_.resize(sides_.size());
    set(0.2, 0.02, 0.1, 0.0);
  }

  /// d_i > d_s ≥ 0 [rad], ξ_off ≥ 0 [rad/s], λ_θ [1/s] > 0 or 0 for 1/T_c (validated in Python);
  /// forgets ξ, as a new Python constraint starts without it.
  void set(double d_i, double d_s, double xi_off, double gain) {
    d_i_ = d_i, d_s_ = d_s, xi_off_ = xi_off, gain_ = gain;
    reset();
  }
  /// Forgets ξ and the sides the joints are inside of.
  void reset() {
    xi_.assign(sides_.size(), xi_off_);
    inside_.assign(sides_.size(), false);
  }
  const std::vector<double>& xi() const { return xi_; }
  int max_rows() const override { return static_cast<int>(sides_.size()); }

  int compute_qp_inequalities(ControlState& state, double* G, double* h) override {
    const size_t n = sides_.size();
    bool any = false;
    for (size_t k = 0; k < n; ++k) {
      d_[k] = distance(k, state.q);
      active_[k] = d_[k] < d_i_;
      any = any || active_[k];
    }
    if (!any) {
      inside_ = active_;
      return 0;
    }
    for (size_t k = 0; k < n; ++k) approach_[k] = sides_[k].upper ? state.v[sides_[k].joint] : -state.v[sides_[k].joint];
    update_xi();
    const double lam = gain_ == 0.0 ? 1.0 / state.dt : gain_;
    int rows = 0;
    for (size_t k = 0; k < n; ++k) {
      if (!active_[k]) continue;
      Eigen::Map<Eigen::Matrix<double, 1, NV>> row(G + rows * NV);
      row.setZero();
      row[sides_[k].joint] = sides_[k].upper ? 1.0 : -1.0;
      h[rows++] = (xi_[k] * (d_[k] - d_s_) / (d_i_ - d_s_) - approach_[k]) * lam;  // (18), (17)
    }
    return rows;
  }

 private:
  struct Side {
    int joint;
    double limit;
    bool upper;
  };
  double distance(size_t k, const Vec7& q) const {  // (15): q⁺ − q, or q − q⁻
    const Side& s = sides_[k];
    return s.upper ? s.limit - q[s.joint] : q[s.joint] - s.limit;
  }
  /// ξ (16) where d_j has just crossed under d_i (Python's max: the first argument unless the
  /// second is larger).
  void update_xi() {
    for (size_t k = 0; k < sides_.size(); ++k) {
      if (!active_[k] || inside_[k]) continue;
      const double margin = d_[k] - d_s_;
      const double scale = margin > 0 ? (d_i_ - d_s_) / (1e-12 > margin ? 1e-12 : margin) : 0.0;
      xi_[k] = scale * (0.0 > approach_[k] ? 0.0 : approach_[k]) + xi_off_;
    }
    inside_ = active_;
  }

  std::vector<Side> sides_;
  double d_i_ = 0.2, d_s_ = 0.02, xi_off_ = 0.1, gain_ = 0.0;
  std::vector<double> xi_;
  std::vector<bool> inside_;
  std::vector<double> d_ = std::vector<double>(2 * NV), approach_ = std::vector<double>(2 * NV);
  std::vector<bool> active_ = std::vector<bool>(2 * NV);
};

}  // namespace ksc
