// Null-space posture task (task 0 of §II-C-3): e_0 = q ⊖ q*, J_0 = I, no drift (eqs. (19), (24)).
//
// q ⊖ q* wraps continuous joints to (−π, π] with Python's float modulo, as
// control/tasks/posture_task.py does, so the error is the reference's bit for bit.
#pragma once

#include <cmath>

#include "task.hpp"

namespace ksc {

class PostureTask : public Task {
 public:
  PostureTask() : Task(NV) {}

  void set_target(const Vec7& q_star) {
    target_q_ = q_star;
    has_target_ = true;
  }
  void set_target_from_state(const ControlState& state) { set_target(state.q); }
  bool has_target() const { return has_target_; }
  const Vec7& target_q() const { return target_q_; }

  bool compute_error(ControlState& state, VecX& e) override {
    if (!has_target_) return false;
    e = state.q - target_q_;
    for (int j = 0; j < NV; ++j) {
      if (state.limits.continuous[j]) e[j] = M_PI - python_mod(M_PI - e[j], 2.0 * M_PI);
    }
    return true;
  }
  const double* compute_jacobian(ControlState&) override { return nullptr; }         // J_0 = I
  const double* compute_jacobian_dot_v(ControlState&) override { return nullptr; }   // J̇_0 q̇ = 0

 private:
  /// x mod y with the sign of y, as CPython's float %.
  static double python_mod(double x, double y) {
    double mod = std::fmod(x, y);
    if (mod != 0.0) {
      if ((y < 0) != (mod < 0)) mod += y;
    } else {
      mod = std::copysign(0.0, y);
    }
    return mod;
  }

  bool has_target_ = false;
  Vec7 target_q_ = Vec7::Zero();
};

}  // namespace ksc
