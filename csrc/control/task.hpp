// Base class of the acceleration-level tasks: the one place that builds a task's QP objective.
//
// Task k contributes w_k ‖J_k q̈ʳ + J̇_k q̇ − ẍᵒ − ë*_k − γ_k J_k q̈ᵉ‖² to the compliant QP (eq. (24)),
// with ë*_k = −λ_k,1 ė_k − λ_k,2 e_k (eq. (19)) and ė_k = J_k q̇ − ẋᵒ. A concrete task gives its
// error, Jacobian and drift; the sums run in the order of control/tasks/task.py, so the objective
// equals the Python reference's bit for bit.
#pragma once

#include <stdexcept>

#include "control_state.hpp"

namespace ksc {

class Task {
 public:
  explicit Task(int dim)
      : dim(dim), weight2_(VecX::Zero(dim)), stiffness_(VecX::Zero(dim)), damping_(VecX::Zero(dim)),
        gamma_(VecX::Zero(dim)), e_(dim), b_(dim), tmp_(dim), WJ_(dim, NV) {}
  virtual ~Task() = default;

  /// w_k, λ_k,2, λ_k,1 per axis (validated by the Python task, which owns the parameters).
  void set_gains(const VecX& weight, const VecX& stiffness, const VecX& damping) {
    check(weight), check(stiffness), check(damping);
    weight2_ = 2.0 * weight;  // the factor 2 of H = 2 Jᵀ W J, c = 2 Jᵀ W b
    stiffness_ = stiffness;
    damping_ = damping;
  }
  /// γ_k per axis in [0, 1].
  void set_gamma(const VecX& gamma) {
    check(gamma);
    gamma_ = gamma;
    yields_ = (gamma.array() != 0.0).any();
  }
  const VecX& gamma() const { return gamma_; }

  /// e_k (dim); false if the task has no target.
  virtual bool compute_error(ControlState& state, VecX& e) = 0;
  /// J_k (dim x nv, row-major), or nullptr when J_k = I (the products with I are skipped).
  virtual const double* compute_jacobian(ControlState& state) = 0;
  /// J̇_k q̇ (dim), or nullptr when it is zero.
  virtual const double* compute_jacobian_dot_v(ControlState& state) = 0;
  /// ẋᵒ and ẍᵒ (dim), or nullptr without feedforward.
  virtual const double* target_velocity() const { return nullptr; }
  virtual const double* target_acceleration() const { return nullptr; }

  /// ½ xᵀ H x + cᵀ x of w_k ‖J_k q̈ʳ + b_k‖²: H = 2 Jᵀ W J, c = 2 Jᵀ W b (eq. (24));
  /// false (H, c untouched) if the task has no target.
  bool compute_qp_objective(ControlState& state, RowMat7& H, Vec7& c);

  const int dim;

 private:
  void check(const VecX& x) const {
    if (x.size() != dim) throw std::invalid_argument("task parameter of the wrong size");
  }
  /// b_k = ((J̇ q̇ − ẍᵒ) + λ_k,1 ė_k) + λ_k,2 e_k − γ_k (J_k q̈ᵉ), the reference's order.
  void residual(ControlState& state, const double* J);

  VecX weight2_, stiffness_, damping_, gamma_;
  bool yields_ = false;
  VecX e_, b_, tmp_;
  RowMatX WJ_;
};

inline void Task::residual(ControlState& state, const double* J) {
  // ė_k = J q̇ − ẋᵒ
  if (J == nullptr) {
    tmp_ = state.v;
  } else {
    state.blas.a_dot_x(J, dim, NV, NV, state.v.data(), tmp_.data());
  }
  if (const double* twist = target_velocity()) tmp_ -= Eigen::Map<const VecX>(twist, dim);
  b_ = damping_.cwiseProduct(tmp_);
  if (const double* drift = compute_jacobian_dot_v(state)) {
    tmp_ = Eigen::Map<const VecX>(drift, dim);
    if (const double* accel = target_acceleration()) tmp_ -= Eigen::Map<const VecX>(accel, dim);
    b_ = tmp_ + b_;
  }
  b_ += stiffness_.cwiseProduct(e_);
  if (yields_) {
    if (J == nullptr) {
      tmp_ = state.qdd_ext;
    } else {
      state.blas.a_dot_x(J, dim, NV, NV, state.qdd_ext.data(), tmp_.data());
    }
    b_ -= gamma_.cwiseProduct(tmp_);
  }
}

inline bool Task::compute_qp_objective(ControlState& state, RowMat7& H, Vec7& c) {
  if (!compute_error(state, e_)) return false;
  const double* J = compute_jacobian(state);
  residual(state, J);
  if (J == nullptr) {  // H = 2 W, c = 2 W b
    H.setZero();
    H.diagonal() = weight2_;
    c = weight2_.cwiseProduct(b_);
    return true;
  }
  WJ_ = weight2_.asDiagonal() * Eigen::Map<const RowMatX>(J, dim, NV);  // row i times 2 w_i
  state.blas.at_dot_b(J, WJ_.data(), dim, NV, NV, H.data());                 // numpy: J.T.dot(WJ)
  state.blas.at_dot_x(WJ_.data(), dim, NV, NV, b_.data(), c.data());             // numpy: WJ.T.dot(b)
  return true;
}

}  // namespace ksc
