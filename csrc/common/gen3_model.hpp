// The Gen3's rigid-body model in Pinocchio's C++ API, shared by the compiled cores.
//
// Built from the Python Pinocchio model (joint placements, link inertias, frames) that
// kinova_safe_compliance.dynamics parses from gen3.xml, so both hold the same numbers; the
// armature is zero here, as in the Python model, and added by the caller on the motor side.
#pragma once

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/frames.hpp>

#include <Eigen/Core>
#include <string>
#include <vector>

namespace ksc {

constexpr int NV = 7;
using Vec7 = Eigen::Matrix<double, NV, 1>;
using Mat7 = Eigen::Matrix<double, NV, NV>;
using Mat6x7 = Eigen::Matrix<double, 6, NV>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

/// One body frame of the Python model: its name, parent joint and placement in that joint.
struct FrameSpec {
  std::string name;
  int parent_joint;
  Eigen::Matrix4d placement;
};

/// The seven revolute (about z) joints of the Gen3, with their link inertias and frames.
struct ModelSpec {
  std::vector<Eigen::Matrix4d> joint_placements;  // joint i in its parent joint, i = 1..7
  std::vector<double> masses;                     // [kg]
  std::vector<Eigen::Vector3d> coms;              // centre of mass in the joint frame [m]
  std::vector<Eigen::Matrix3d> inertias;          // about the centre of mass [kg.m^2]
  std::vector<FrameSpec> frames;
};

/// Pinocchio model and data of the Gen3; compute() fills the joint-space terms of eq. (1).
class Gen3Model {
 public:
  explicit Gen3Model(const ModelSpec& spec) {
    for (int i = 0; i < NV; ++i) {
      const Eigen::Matrix4d& T = spec.joint_placements[i];
      pinocchio::SE3 X(T.topLeftCorner<3, 3>(), T.topRightCorner<3, 1>());
      auto id = model_.addJoint(i, pinocchio::JointModelRZ(), X, "joint_" + std::to_string(i + 1));
      // Assigned, not appended: appendBodyToJoint adds the link to a zero inertia, a sum that
      // rounds the centre of mass (m c / m) off the Python model's.
      model_.inertias[id] = pinocchio::Inertia(spec.masses[i], spec.coms[i], spec.inertias[i]);
    }
    for (const FrameSpec& f : spec.frames) {
      pinocchio::SE3 X(f.placement.topLeftCorner<3, 3>(), f.placement.topRightCorner<3, 1>());
      // append_inertia = false: the frames carry no inertia, and adding their zero one to the
      // joint's would round its centre of mass (m c / m) off the Python model's.
      model_.addFrame(pinocchio::Frame(f.name, f.parent_joint, X, pinocchio::OP_FRAME), false);
    }
    data_ = pinocchio::Data(model_);
  }

  /// Kinematics (a = 0, so frame accelerations are J̇ q̇), Jacobians, M (link side), C, g at (q, q̇).
  ///
  /// The arguments are passed as Eigen::Ref<const VectorXd>, the Python binding's types: they
  /// select the library's compiled instantiations (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION), the
  /// code Python runs, so the bits do not depend on how the caller is compiled.
  void compute(const Vec7& q7, const Vec7& v7) {
    using Ref = Eigen::Ref<const Eigen::VectorXd>;
    q_ = q7, v_ = v7;
    const Ref q(q_), v(v_), a(zero_);
    pinocchio::forwardKinematics(model_, data_, q, v, a);
    pinocchio::computeJointJacobians(model_, data_);
    // crba writes the upper triangle only: zeroed first and mirrored after, as the binding does
    data_.M.setZero();
    pinocchio::crba(model_, data_, q, pinocchio::Convention::WORLD);
    data_.M.triangularView<Eigen::StrictlyLower>() = data_.M.transpose().triangularView<Eigen::StrictlyLower>();
    pinocchio::computeCoriolisMatrix(model_, data_, q, v);
    pinocchio::computeGeneralizedGravity(model_, data_, q);
  }

  /// Frame id by name; -1 if the model has no such frame.
  int frame_id(const std::string& name) const {
    return model_.existFrame(name) ? static_cast<int>(model_.getFrameId(name)) : -1;
  }

  const Mat7 M_link() const { return data_.M; }
  const Mat7 C() const { return data_.C; }
  const Vec7 g() const { return data_.g; }

  /// ⁰T_frame at the last computed q.
  const pinocchio::SE3& frame_placement(int frame) {
    return pinocchio::updateFramePlacement(model_, data_, frame);
  }
  /// J (6x7, [linear; angular]) at the last computed q, LOCAL_WORLD_ALIGNED or LOCAL.
  Mat6x7 frame_jacobian(int frame, pinocchio::ReferenceFrame ref) {
    Mat6x7 J = Mat6x7::Zero();
    pinocchio::getFrameJacobian(model_, data_, frame, ref, J);
    return J;
  }
  /// J̇ q̇ (6, [linear; angular]): the frame's classical acceleration when q̈ = 0.
  Vec6 frame_jacobian_dot_v(int frame, pinocchio::ReferenceFrame ref) {
    return pinocchio::getFrameClassicalAcceleration(model_, data_, frame, ref).toVector();
  }

  const pinocchio::Model& model() const { return model_; }
  pinocchio::Data& data() { return data_; }

 private:
  pinocchio::Model model_;
  pinocchio::Data data_;
  Eigen::VectorXd q_ = Eigen::VectorXd::Zero(NV), v_ = Eigen::VectorXd::Zero(NV), zero_ = Eigen::VectorXd::Zero(NV);
};

}  // namespace ksc
