// OSQP on the compliant QP (24), set up once and updated in place each tick
// (the compiled twin of control/qp.py QPSolver with control/_osqp.py OsqpWorkspace).
//
// min ½ xᵀ P x + qᵀ x s.t. A x ≤ u (l = −OSQP_INFTY), P as its full upper triangle and A as a dense
// block of `capacity` rows, every entry explicit, so a tick only replaces values; rows a tick
// does not use are 0 ≤ OSQP_INFTY. Same settings and data as the Python workspace: the same
// iterates, warm-started from the last solution.
#pragma once

#include <osqp.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "qp_backend.hpp"

namespace ksc {

struct OsqpOptions {
  double eps_abs = 1e-4, eps_rel = 1e-5, time_limit = 0.0;  // time_limit 0: OSQP's default
  int max_iter = 4000, check_termination = 5, scaling = 2;
};

class OsqpSolver : public QpBackend {
 public:
  explicit OsqpSolver(const OsqpOptions& options = OsqpOptions()) : options_(options) {}
  ~OsqpSolver() override { cleanup(); }
  OsqpSolver(const OsqpSolver&) = delete;
  OsqpSolver& operator=(const OsqpSolver&) = delete;

  /// q̈ʳ of the problem (G, h: its first `rows` rows); ok, non_finite_data or not_solved.
  TickStatus solve(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows, int capacity,
                   Vec7& x) override;
  /// Start the next solve from zero (after a failure the iterates may be garbage).
  void reset_warm_start() override;

 private:
  bool load(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows);
  void setup(int capacity);
  void cleanup() {
    if (solver_ != nullptr) osqp_cleanup(solver_);
    solver_ = nullptr;
  }

  OsqpOptions options_;
  OSQPSolver* solver_ = nullptr;
  int m_ = 0, used_ = 0;
  std::vector<OSQPFloat> Px_, q_, Ax_, l_, u_;
  std::vector<OSQPInt> Pi_, Pp_, Ai_, Ap_;
};

inline bool OsqpSolver::load(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows) {
  for (int j = 0, k = 0; j < NV; ++j) {
    for (int i = 0; i <= j; ++i) Px_[k++] = P(i, j);  // column-major upper triangle
  }
  for (int i = 0; i < NV; ++i) q_[i] = q[i];
  for (int j = 0; j < NV; ++j) {
    for (int i = 0; i < rows; ++i) Ax_[j * m_ + i] = G(i, j);
    for (int i = rows; i < used_; ++i) Ax_[j * m_ + i] = 0.0;
  }
  for (int i = 0; i < rows; ++i) u_[i] = h[i];
  for (int i = rows; i < used_; ++i) u_[i] = OSQP_INFTY;
  used_ = rows;
  double sum = 0.0;  // NaN and ±inf propagate through the sum, as the reference's one check
  for (double a : Px_) sum += a;
  for (double a : q_) sum += a;
  for (double a : Ax_) sum += a;
  for (double a : u_) sum += a;
  return std::isfinite(sum);
}

inline void OsqpSolver::setup(int capacity) {
  cleanup();
  m_ = capacity;
  Px_.assign(NV * (NV + 1) / 2, 0.0), Pi_.clear(), Pp_.assign(1, 0);
  for (int j = 0; j < NV; ++j) {
    for (int i = 0; i <= j; ++i) Pi_.push_back(i);
    Pp_.push_back(static_cast<OSQPInt>(Pi_.size()));
  }
  Ax_.assign(m_ * NV, 0.0), Ai_.clear(), Ap_.assign(1, 0);
  for (int j = 0; j < NV; ++j) {
    for (int i = 0; i < m_; ++i) Ai_.push_back(i);
    Ap_.push_back(static_cast<OSQPInt>(Ai_.size()));
  }
  q_.assign(NV, 0.0), l_.assign(m_, -OSQP_INFTY), u_.assign(m_, OSQP_INFTY);
  used_ = m_;
}

inline TickStatus OsqpSolver::solve(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows,
                                    int capacity, Vec7& x) {
  if (solver_ == nullptr || rows > m_) {
    const double checksum = P.sum() + q.sum() + G.topRows(rows).sum() + h.head(rows).sum();
    if (!std::isfinite(checksum)) return TickStatus::non_finite_data;  // before any set-up
    setup(std::max(std::max(capacity, rows), 1));
    load(P, q, G, h, rows);
    OSQPSettings settings;
    osqp_set_default_settings(&settings);
    settings.eps_abs = options_.eps_abs, settings.eps_rel = options_.eps_rel;
    settings.max_iter = options_.max_iter, settings.check_termination = options_.check_termination;
    settings.scaling = options_.scaling, settings.polishing = 0, settings.warm_starting = 1;
    settings.adaptive_rho_interval = 25, settings.verbose = 0;  // fixed interval: iterations do not depend on timing
    if (options_.time_limit > 0.0) settings.time_limit = options_.time_limit;
    OSQPCscMatrix Pm{NV, NV, Pp_.data(), Pi_.data(), Px_.data(), static_cast<OSQPInt>(Px_.size()), -1, 0};
    OSQPCscMatrix Am{m_, NV, Ap_.data(), Ai_.data(), Ax_.data(), static_cast<OSQPInt>(Ax_.size()), -1, 0};
    if (osqp_setup(&solver_, &Pm, q_.data(), &Am, l_.data(), u_.data(), m_, NV, &settings) != 0) {
      solver_ = nullptr;
      last_ = SolveInfo{"setup failed", -99, 0, 0.0};
      return TickStatus::not_solved;
    }
    ++setups_;
  } else if (!load(P, q, G, h, rows)) {
    return TickStatus::non_finite_data;
  } else {
    osqp_update_data_vec(solver_, q_.data(), nullptr, u_.data());
    osqp_update_data_mat(solver_, Px_.data(), nullptr, static_cast<OSQPInt>(Px_.size()), Ax_.data(), nullptr,
                         static_cast<OSQPInt>(Ax_.size()));
  }
  osqp_solve(solver_);
  const OSQPInfo& info = *solver_->info;
  last_ = SolveInfo{info.status, static_cast<int>(info.status_val), static_cast<int>(info.iter), info.run_time};
  x = Eigen::Map<const Vec7>(solver_->solution->x);
  if (info.status_val != OSQP_SOLVED || !x.allFinite()) {
    reset_warm_start();
    return TickStatus::not_solved;
  }
  return TickStatus::ok;
}

inline void OsqpSolver::reset_warm_start() {
  const std::vector<OSQPFloat> x0(NV, 0.0), y0(m_, 0.0);
  osqp_warm_start(solver_, x0.data(), y0.data());
}

}  // namespace ksc
