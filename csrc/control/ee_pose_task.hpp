// 6D pose task on a frame with a feedforward trajectory (§II-C-2, eqs. (19), (24)).
//
// e = [p − pᵒ; log(R Rᵒᵀ)] [m; rad], J the frame Jacobian with origin at the frame and base axes,
// drift J̇ q̇ (control/tasks/ee_pose_task.py).
#pragma once

#include <pinocchio/spatial.hpp>

#include "task.hpp"

namespace ksc {

class EePoseTask : public Task {
 public:
  explicit EePoseTask(int frame) : Task(6), frame_(frame) {}

  /// ⁰Tᵒ (a rigid transform, checked by the Python task), and optionally ẋᵒ, ẍᵒ.
  void set_target(const RowMat4& pose, const Vec6* twist, const Vec6* accel) {
    target_pose_ = pose;
    target_Rt_ = pose.topLeftCorner<3, 3>().transpose();
    target_p_ = pose.topRightCorner<3, 1>();
    has_twist_ = twist != nullptr;
    has_accel_ = accel != nullptr;
    twist_ = has_twist_ ? *twist : Vec6::Zero();
    accel_ = has_accel_ ? *accel : Vec6::Zero();
    has_target_ = true;
  }
  void set_target_from_state(ControlState& state) { set_target(state.frame(frame_).T, nullptr, nullptr); }
  bool has_target() const { return has_target_; }
  const RowMat4& target_pose() const { return target_pose_; }
  int frame() const { return frame_; }

  bool compute_error(ControlState& state, VecX& e) override {
    if (!has_target_) return false;
    const RowMat4& T = state.frame(frame_).T;
    RowMat3 R;
    state.blas.a_dot_b(T.data(), 4, target_Rt_.data(), 3, 3, 3, R.data());  // numpy: T[:3, :3].dot(Rᵒᵀ)
    e.head<3>() = T.topRightCorner<3, 1>() - target_p_;
    e.tail<3>() = pinocchio::log3(Eigen::Matrix3d(R));
    return true;
  }
  const double* compute_jacobian(ControlState& state) override { return state.frame(frame_).J.data(); }
  const double* compute_jacobian_dot_v(ControlState& state) override { return state.frame(frame_).Jdv.data(); }
  const double* target_velocity() const override { return has_twist_ ? twist_.data() : nullptr; }
  const double* target_acceleration() const override { return has_accel_ ? accel_.data() : nullptr; }

 private:
  int frame_;
  bool has_target_ = false, has_twist_ = false, has_accel_ = false;
  RowMat4 target_pose_ = RowMat4::Identity();
  RowMat3 target_Rt_ = RowMat3::Identity();
  Eigen::Vector3d target_p_ = Eigen::Vector3d::Zero();
  Vec6 twist_ = Vec6::Zero(), accel_ = Vec6::Zero();
};

}  // namespace ksc
