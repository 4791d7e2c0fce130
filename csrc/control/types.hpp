// Row-major fixed-size matrices: the memory layout of the numpy arrays of the Python reference,
// so the BLAS calls of numpy_blas.hpp see the same operands as numpy's.
#pragma once

#include <Eigen/Core>

#include "gen3_model.hpp"

namespace ksc {

using RowMat7 = Eigen::Matrix<double, NV, NV, Eigen::RowMajor>;
using RowMat6x7 = Eigen::Matrix<double, 6, NV, Eigen::RowMajor>;
using RowMat4 = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using RowMatX = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using VecX = Eigen::VectorXd;

/// The joint limits of the robot description (RobotSpec): τ_max [N.m], q̇_max [rad/s], q± [rad].
struct Limits {
  Vec7 tau_max, v_max, q_min, q_max;
  Eigen::Matrix<bool, NV, 1> continuous;
};

/// Why a tick gave no q̈ʳ (the Python side raises the matching exception from it).
enum class TickStatus : int {
  ok = 0,
  bad_q = 1,           // DynamicsError: q not 7 finite values
  bad_v = 2,           // DynamicsError: q̇ not 7 finite values
  bad_tau_ext = 3,     // InvalidControlState: τ̂e not 7 finite values
  no_target = 4,       // InvalidTarget: a task without a target
  non_finite_data = 5, // NoSolutionFound: non-finite problem data
  not_solved = 6,      // NoSolutionFound: the solver's status (status text kept)
  non_finite_torque = 7,
  singular_inertia = 8,  // M_motor not positive definite (DynamicsError)
};

}  // namespace ksc
