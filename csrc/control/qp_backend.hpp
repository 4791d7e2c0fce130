// What the controller's tick asks of a QP solver (OSQP or DAQP), set up once and updated in place.
//
// min ½ xᵀ P x + qᵀ x s.t. G x ≤ h on x = q̈ʳ (eq. (24)): solve() takes the problem's first `rows`
// rows and reserves `capacity` rows in its workspace (rows a tick does not use are 0 ≤ +inf),
// rebuilding it only when a problem brings more rows, as control/qp.py QPSolver does.
#pragma once

#include <string>

#include "types.hpp"

namespace ksc {

/// The last solve's status text and code, iterations and the solver's own run time [s].
struct SolveInfo {
  std::string status = "";
  int status_val = 0, iterations = 0;
  double run_time = 0.0;
};

class QpBackend {
 public:
  virtual ~QpBackend() = default;
  /// q̈ʳ of the problem (G, h: its first `rows` rows); ok, non_finite_data or not_solved.
  virtual TickStatus solve(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows,
                           int capacity, Vec7& x) = 0;
  /// Start the next solve from scratch (after a failure the warm start may be garbage).
  virtual void reset_warm_start() = 0;

  const SolveInfo& last() const { return last_; }
  int setups() const { return setups_; }

 protected:
  SolveInfo last_;
  int setups_ = 0;
};

}  // namespace ksc
