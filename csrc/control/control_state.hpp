// The controller's view of one tick (the compiled twin of control/state.py ControlState).
//
// Dynamics of eq. (1) on the motor side (M_motor = M_link + diag(armature)), the bias
// C q̇ + g − τ̂e shared by the torque limit (9) and the torque equation (10), and
// q̈ᵉ = M_motor⁻¹ τ̂e of eq. (24). Frame terms (⁰T, J, J̇ q̇) are computed at a frame's first query
// of the tick, as the Python state caches them.
#pragma once

#include <cmath>
#include <vector>

#include "numpy_blas.hpp"
#include "types.hpp"

namespace ksc {

/// ⁰T (row-major 4x4), J (6x7, [linear; angular], origin at the frame, base axes), J̇ q̇ (6).
struct FrameTerms {
  RowMat4 T;
  RowMat6x7 J;
  Vec6 Jdv;
};

class ControlState {
 public:
  ControlState(const ModelSpec& spec, const Vec7& armature, const Limits& limits, double dt,
               const NumpyBlas& blas)
      : limits(limits), dt(dt), blas(blas), model_(spec), armature_matrix_(armature.asDiagonal()) {}

  /// Computes the tick's terms at (q, q̇, τ̂e); returns a status other than ok on a non-finite input.
  TickStatus update(const Vec7& q_in, const Vec7& v_in, const Vec7& tau_ext_in) {
    // the reference's order: τ̂e is checked first, then q and q̇ (Gen3Dynamics.compute)
    if (!tau_ext_in.allFinite()) return TickStatus::bad_tau_ext;
    if (!q_in.allFinite()) return TickStatus::bad_q;
    if (!v_in.allFinite()) return TickStatus::bad_v;
    q = q_in;
    v = v_in;
    tau_ext_measured = tau_ext_in;
    model_.compute(q, v);
    M_motor = model_.M_link() + armature_matrix_;  // every entry, as M + diag(armature) in numpy
    const RowMat7 C = model_.C();
    g = model_.g();
    Vec7 Cv;
    blas.a_dot_x(C.data(), NV, NV, NV, v.data(), Cv.data());  // numpy: C.dot(v)
    valid = true;
    frames_valid_.assign(frames_valid_.size(), false);
    if (use_external_torque) {
      tau_ext = tau_ext_in;
      if (!solve_motor(tau_ext, qdd_ext)) return TickStatus::singular_inertia;
    } else {
      tau_ext.setZero();
      qdd_ext.setZero();
    }
    bias = Cv + g - tau_ext;  // C q̇ + g − τ̂e, as (Cv + g) − τ̂e in the reference
    return TickStatus::ok;
  }

  /// τʳ = M_motor q̈ʳ + C q̇ + g − τ̂e (eq. (10)).
  Vec7 torque(const Vec7& qdd_r) const {
    Vec7 Mq;
    blas.a_dot_x(M_motor.data(), NV, NV, NV, qdd_r.data(), Mq.data());  // numpy: M_motor.dot(qdd_r)
    return Mq + bias;
  }

  /// The frame's terms at this tick's q, computed at its first query.
  const FrameTerms& frame(int id) {
    if (id >= static_cast<int>(frames_.size())) {
      frames_.resize(id + 1);
      frames_valid_.resize(id + 1, false);
    }
    if (!frames_valid_[id]) {
      FrameTerms& f = frames_[id];
      f.T = model_.frame_placement(id).toHomogeneousMatrix();
      f.J = model_.frame_jacobian(id, pinocchio::LOCAL_WORLD_ALIGNED);
      f.Jdv = model_.frame_jacobian_dot_v(id, pinocchio::LOCAL_WORLD_ALIGNED);
      frames_valid_[id] = true;
    }
    return frames_[id];
  }

  int frame_id(const std::string& name) const { return model_.frame_id(name); }
  const RowMat7 M_link() const { return model_.M_link(); }

  Vec7 q = Vec7::Zero(), v = Vec7::Zero(), g = Vec7::Zero();
  Vec7 tau_ext = Vec7::Zero(), qdd_ext = Vec7::Zero(), bias = Vec7::Zero();
  Vec7 tau_ext_measured = Vec7::Zero();  // τ̂e as given, also when it is not used
  RowMat7 M_motor = RowMat7::Zero();
  const Limits limits;
  const double dt;
  bool use_external_torque = true;
  bool valid = false;  // a tick's terms were computed (the fallback torque reads g and q̇)
  const NumpyBlas& blas;

 private:
  /// x = M_motor⁻¹ τ by Cholesky, as scipy's dposv; false if M_motor is not positive definite.
  bool solve_motor(const Vec7& tau, Vec7& x) const {
    Eigen::Matrix<double, NV, NV> A = M_motor;  // column-major, as f2py hands it to LAPACK
    x = tau;
    return blas.dposv(NV, A.data(), x.data()) == 0;
  }

  Gen3Model model_;
  Mat7 armature_matrix_;
  std::vector<FrameTerms> frames_;
  std::vector<bool> frames_valid_;
};

}  // namespace ksc
