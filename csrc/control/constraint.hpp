// Base class of the QP's safety and feasibility constraints (§II-C-1): rows G q̈ʳ ≤ h of eq. (24).
#pragma once

#include "control_state.hpp"

namespace ksc {

class Constraint {
 public:
  virtual ~Constraint() = default;
  /// Writes this tick's rows into G (row-major, nv columns) and h from their first row; returns
  /// how many (0: inactive). At most max_rows().
  virtual int compute_qp_inequalities(ControlState& state, double* G, double* h) = 0;
  /// Upper bound on the rows ever written; the solver reserves that many.
  virtual int max_rows() const { return 2 * NV; }
};

}  // namespace ksc
