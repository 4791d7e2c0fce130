// Our own declarations of the part of DAQP's C API this core calls, on the library the daqp wheel
// ships (daqp.cpython-311-*.so, which exports the C API but no headers).
//
// They mirror DAQP 0.11.0's ABI (csrc/include/types.h and api.h, utils.h of that release): every
// field of the structs the core allocates or fills, with its type, in the header's order; the
// nested structs the core never reads are opaque pointers. The wheel pin in requirements.txt
// (daqp==0.11.0) must move with them: a new DAQP release may change these layouts. The sizes and
// offsets below were read from the wheel's own debug information (gdb `ptype /o`); the static
// asserts keep these declarations on them, test/control/test_compiled_core.py compares them with
// the wheel's DWARF again and solves a small QP through them.
#pragma once

#include <cstddef>

namespace ksc::daqp {

constexpr double INF = 1e30;          // DAQP_INF: a bound at or beyond it is absent
constexpr int UPDATE_Rinv = 1;        // DAQP_UPDATE_Rinv: H changed (refactor)
constexpr int UPDATE_M = 2;           // DAQP_UPDATE_M: A changed
constexpr int UPDATE_v = 4;           // DAQP_UPDATE_v: f changed
constexpr int UPDATE_d = 8;           // DAQP_UPDATE_d: the bounds changed
constexpr int UPDATE_sense = 16;      // DAQP_UPDATE_sense: the constraint states changed

/// DAQPProblem: min ½ xᵀ H x + fᵀ x s.t. blower ≤ [x[:ms]; A x] ≤ bupper (H, A dense, row-major).
struct Problem {
  int n, m, ms;
  double* H;
  double* f;
  double* A;
  double* bupper;
  double* blower;
  int* sense;
  int* break_points;
  int nh;
  int problem_type;
};

/// DAQPSettings.
struct Settings {
  double primal_tol, dual_tol, zero_tol, pivot_tol, progress_tol;
  int cycle_tol, iter_limit;
  double fval_bound, eps_prox, eta_prox, rho_soft, rel_subopt, abs_subopt, sing_tol, refactor_tol, time_limit,
      w_soft;
  int eq_reduction, presolve;
};

/// DAQPResult: x and lam are the caller's buffers (n and m values).
struct Result {
  double* x;
  double* lam;
  double fval, soft_slack;
  int exitflag, iter, nodes;
  double solve_time, setup_time;
};

struct Opaque;  // DAQPBnB, DAQPHierarchy, DAQPAVI, DAQPEqElim: never read here

/// DAQPWorkspace, declared whole because the caller allocates it (zeroed, as daqp.Model does).
struct Workspace {
  Problem* qp;
  int n, m, ms;
  double *M, *dupper, *dlower, *Rinv, *v;
  int* sense;
  double *scaling, *RinvD, *x, *xold, *lam, *lam_star, *u;
  double fval;
  double *L, *D, *xldl, *zldl;
  int reuse_ind;
  int* WS;
  int n_active, iterations, sing_ind;
  int* prox_mask;
  int n_prox;
  double soft_slack;
  Settings* settings;
  Opaque* bnb;
  int outer_iter;
  Opaque* hierarchy;
  Opaque* avi;
  Opaque* eq;
  void* timer;
  double *Mu, *rho_ls, *rho_us, *w_ls, *w_us;
  int state;
};

// The wheel's layout (x86-64, LP64), from its DWARF.
static_assert(sizeof(Problem) == 80 && offsetof(Problem, H) == 16 && offsetof(Problem, sense) == 56 &&
              offsetof(Problem, nh) == 72 && offsetof(Problem, problem_type) == 76, "DAQPProblem layout");
static_assert(sizeof(Settings) == 136 && offsetof(Settings, cycle_tol) == 40 && offsetof(Settings, iter_limit) == 44 &&
              offsetof(Settings, time_limit) == 112 && offsetof(Settings, presolve) == 132, "DAQPSettings layout");
static_assert(sizeof(Result) == 64 && offsetof(Result, exitflag) == 32 && offsetof(Result, iter) == 36 &&
              offsetof(Result, solve_time) == 48, "DAQPResult layout");
static_assert(sizeof(Workspace) == 328 && offsetof(Workspace, sense) == 64 && offsetof(Workspace, iterations) == 188 &&
              offsetof(Workspace, settings) == 224 && offsetof(Workspace, timer) == 272 &&
              offsetof(Workspace, state) == 320, "DAQPWorkspace layout");

extern "C" {
/// Fills settings with DAQP's defaults.
void daqp_default_settings(Settings* settings);
/// Allocates work->settings, filled with the defaults.
void allocate_daqp_settings(Workspace* work);
/// Allocates the workspace for qp and forms its LDP; < 0 on failure (work->settings is then freed).
int setup_daqp_main(Problem* qp, Workspace* work, double* setup_time, int init_mask);
/// Forms again the parts of the LDP named by mask (UPDATE_*) from qp; < 0 on failure.
int daqp_update_ldp(int mask, Workspace* work, Problem* qp);
/// Solves from the workspace's active set into res (res->x, res->lam given by the caller).
void daqp_solve(Result* res, Workspace* work);
/// Frees what setup_daqp_main allocated (the settings too); then free_daqp_ldp, then the struct.
void free_daqp_workspace(Workspace* work);
void free_daqp_ldp(Workspace* work);
}

}  // namespace ksc::daqp
