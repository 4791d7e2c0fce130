// DAQP on the compliant QP (24), set up once and updated in place each tick
// (the compiled twin of control/qp.py QPSolver with control/_daqp.py DaqpWorkspace).
//
// min ½ xᵀ H x + fᵀ x s.t. A x ≤ b (blower = −DAQP_INF), H and A dense row-major blocks of
// `capacity` rows; rows a tick does not use are 0 ≤ DAQP_INF. The same calls as the Python binding's
// daqp.Model makes for DaqpWorkspace: a zeroed workspace with default settings, setup_daqp_main,
// then iter_limit (and time_limit) set; each tick daqp_update_ldp of H, f, A, b and the constraint
// states of the last solve (its warm start), then daqp_solve. So the solves are the same bit for bit.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "daqp_abi.hpp"
#include "qp_backend.hpp"

namespace ksc {

/// DAQP's exit flag as a status text (control/_daqp.py _STATUS; OSQP's wording where it means the same).
inline std::string daqp_status(int flag) {
  switch (flag) {
    case 1: return "solved";
    case 2: return "solved (soft constraints violated)";
    case -1: return "primal infeasible";
    case -2: return "cycling detected";
    case -3: return "unbounded";
    case -4: return "maximum iterations reached";
    case -5: return "non-convex problem";
    case -6: return "overdetermined initial active set";
    default: return "exitflag " + std::to_string(flag);
  }
}

struct DaqpOptions {
  int iter_limit = 4000;
  double time_limit = 0.0;  // 0: DAQP's default
};

class DaqpSolver : public QpBackend {
 public:
  explicit DaqpSolver(const DaqpOptions& options = DaqpOptions()) : options_(options) {}
  ~DaqpSolver() override { cleanup(); }
  DaqpSolver(const DaqpSolver&) = delete;
  DaqpSolver& operator=(const DaqpSolver&) = delete;

  TickStatus solve(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows, int capacity,
                   Vec7& x) override;
  /// Hands the loaded values to DAQP with every constraint inactive: the next solve starts cold.
  void reset_warm_start() override {
    std::fill(sense_.begin(), sense_.end(), 0);
    update(sense_.data());
  }

  /// Bytes past the declared DAQPWorkspace that DAQP wrote (0 unless the declared layout is short).
  int tail_written() const {
    if (work_ == nullptr) return 0;
    const unsigned char* tail = reinterpret_cast<const unsigned char*>(work_) + sizeof(daqp::Workspace);
    return static_cast<int>(std::count_if(tail, tail + kTail, [](unsigned char c) { return c != 0; }));
  }
  const daqp::Workspace* workspace() const { return work_; }

 private:
  static constexpr std::size_t kTail = 256;  // zeroed guard bytes after the workspace

  bool load(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows);
  bool setup(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows, int capacity);
  /// daqp_update_ldp of H, f, A, b and the constraint states `sense` (DaqpWorkspace.update). Its
  /// flag is not read, as the binding's caller does not: a failed update shows in the solve's flag.
  void update(int* sense) {
    qp_.sense = sense;
    daqp::daqp_update_ldp(daqp::UPDATE_Rinv | daqp::UPDATE_M | daqp::UPDATE_v | daqp::UPDATE_d | daqp::UPDATE_sense,
                          work_, &qp_);
  }
  /// As daqp.Model's deallocation: the workspace's arrays (and settings), its LDP, the struct.
  void cleanup() {
    if (work_ != nullptr) {
      daqp::free_daqp_workspace(work_);
      daqp::free_daqp_ldp(work_);
      std::free(work_);
    }
    work_ = nullptr, has_model_ = solved_ = false;
  }

  DaqpOptions options_;
  daqp::Workspace* work_ = nullptr;
  daqp::Problem qp_{};
  bool has_model_ = false, solved_ = false;
  int m_ = 0, used_ = 0;
  std::vector<double> buf_, lower_, x_, lam_;  // buf_: H (7x7), f, A (m x 7), b, as DaqpWorkspace._buf
  std::vector<int> sense_;                     // all zero: every constraint an inactive inequality
};

inline bool DaqpSolver::load(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows) {
  double* H = buf_.data();
  double* f = H + NV * NV;
  double* A = f + NV;
  double* b = A + m_ * NV;
  std::copy(P.data(), P.data() + NV * NV, H);
  std::copy(q.data(), q.data() + NV, f);
  std::copy(G.data(), G.data() + rows * NV, A);
  std::copy(h.data(), h.data() + rows, b);
  if (rows < used_) {
    std::fill(A + rows * NV, A + used_ * NV, 0.0);
    std::fill(b + rows, b + used_, daqp::INF);
  }
  used_ = rows;
  double sum = 0.0;  // NaN and ±inf propagate through the sum, as the reference's one check
  for (double a : buf_) sum += a;
  return std::isfinite(sum);
}

inline bool DaqpSolver::setup(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows,
                              int capacity) {
  cleanup();
  m_ = std::max(std::max(capacity, rows), 1);
  buf_.assign(NV * NV + NV + m_ * NV + m_, 0.0);
  std::fill(buf_.end() - m_, buf_.end(), daqp::INF);
  used_ = m_;
  load(P, q, G, h, rows);
  lower_.assign(m_, -daqp::INF), sense_.assign(m_, 0), x_.assign(NV, 0.0), lam_.assign(m_, 0.0);
  double* H = buf_.data();
  qp_ = daqp::Problem{NV, m_, 0, H, H + NV * NV, H + NV * NV + NV, H + NV * NV + NV + m_ * NV, lower_.data(),
                      sense_.data(), nullptr, 0, 0};
  work_ = static_cast<daqp::Workspace*>(std::calloc(1, sizeof(daqp::Workspace) + kTail));
  daqp::allocate_daqp_settings(work_);  // DAQP's defaults, as daqp.Model() holds them before setup
  daqp::Settings* settings = work_->settings;
  double setup_time = 0.0;
  // A failed set-up (not met on this QP: P ⪰ εI, bounds ≥ −inf) ends the tick here and is retried on
  // the next; the reference would raise on its next solve (daqp.Model "has not been set up").
  if (daqp::setup_daqp_main(&qp_, work_, &setup_time, 0) < 0) {
    std::free(settings);  // a failed set-up drops the caller's settings without freeing them
    work_->settings = nullptr;
    return false;
  }
  has_model_ = true;
  work_->settings->iter_limit = options_.iter_limit;  // DaqpWorkspace: Model.settings = {...}
  if (options_.time_limit > 0.0) work_->settings->time_limit = options_.time_limit;
  return true;
}

inline TickStatus DaqpSolver::solve(const RowMat7& P, const Vec7& q, const RowMatX& G, const VecX& h, int rows,
                                    int capacity, Vec7& x) {
  if (work_ == nullptr || !has_model_ || rows > m_) {
    const double checksum = P.sum() + q.sum() + G.topRows(rows).sum() + h.head(rows).sum();
    if (!std::isfinite(checksum)) return TickStatus::non_finite_data;  // before any set-up
    const bool ok = setup(P, q, G, h, rows, capacity);
    ++setups_;
    if (!ok) {
      last_ = SolveInfo{"setup failed", -99, 0, 0.0};
      return TickStatus::not_solved;
    }
  } else if (!load(P, q, G, h, rows)) {
    return TickStatus::non_finite_data;
  } else {
    update(solved_ ? work_->sense : sense_.data());  // the last solve's active set: the warm start
  }
  daqp::Result res{x_.data(), lam_.data(), 0.0, 0.0, 0, 0, 0, 0.0, 0.0};
  daqp::daqp_solve(&res, work_);
  solved_ = true;
  last_ = SolveInfo{daqp_status(res.exitflag), res.exitflag, res.iter, res.solve_time};
  x = Eigen::Map<const Vec7>(x_.data());
  if (res.exitflag != 1 || !x.allFinite()) {
    reset_warm_start();
    return TickStatus::not_solved;
  }
  return TickStatus::ok;
}

}  // namespace ksc
