// SimCore: the per-step work of Gen3Simulation.step (kinova_safe_compliance/sim/simulation.py)
// on the simulation's own mjModel/mjData, which the Python MjModel/MjData keep owning.
//
// Per step (shared/design.md §5; the reference is kinova_safe_compliance/sim/reference.py):
// 1. the TORQUE actuators' motor torque (the command) into ctrl, which MuJoCo clamps to the
//    actuator limits (RobotSpec.tau_max); a POSITION loop's torque is written by Python instead;
// 2. the acceleration at x_k and semi-implicit Euler (mj_forwardSkip + mj_Euler);
// 3. the scenario's applied wrenches at the new pose (world force f and torque τ at a body's
//    origin, moved to its centre of mass: τ_com = τ + (p_origin − p_com) × f, scenario.py),
//    friction at the new velocity as an applied joint torque, the forward dynamics at x_{k+1};
// 4. the sensors: encoder, velocity, acceleration, motor torque, output torque
//    τ_out = τ_motor − A q̈ − τ_f (+ joint-limit stop torque), τe = Σ_b J_bᵀ F_b, the F/T wrench
//    (minus MuJoCo's force/torque sensor), the torque sensor's reading;
// 5. Kortex's per-step threshold test |feedback − [q_cmd; 0; 0]| > limits (kortex.py update()).
//
// The state buffer, the Kortex arrays and the torque sensor's shift and noise block are the
// Python objects' numpy arrays, written and read in place.
#pragma once

#include "joint_models.hpp"
#include "numpy_blas.hpp"
#include "numpy_tanh.hpp"

#include <mujoco/mujoco.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <vector>

namespace ksc::sim {

namespace py = pybind11;

/// Pointers into the per-step state buffer (state.py STATE_LAYOUT).
struct StateViews {
  double *position, *velocity, *torque, *position_true, *external_torque, *ft_wrench, *acceleration,
      *motor_torque, *output_torque, *friction_torque;
};

/// Kortex's arrays that the per-step threshold test reads and writes (kortex.py).
struct KortexViews {
  const double* commanded_torque = nullptr;  // 7
  const double* reference = nullptr;         // 3 x 7: [commanded position; 0; 0]
  const double* limits = nullptr;            // 3 x 7: following error, |q̇|, |reading|
  bool* over = nullptr;                      // 3 x 7
  double* measured_position = nullptr;       // 7
};

class SimCore {
 public:
  /// model, data: the Python MjModel/MjData. params: the models' constants (simulation.py
  /// _core_parameters). shared: the numpy arrays read and written in place.
  SimCore(py::object model, py::object data, const py::dict& params, const py::dict& shared,
          py::object tanh, py::object refill);

  /// Kortex's arrays, once KortexArm exists (it is built from the first sensor read-out).
  void bind_kortex(const py::dict& shared);

  /// Steps 1-2: motor torque (the command when ``apply_command``) and the 1 ms integration.
  void integrate(bool apply_command);
  /// Steps 3-4: friction, forward dynamics at the new state, sensors.
  void forward();
  /// Step 4 alone (after a forward dynamics done elsewhere).
  void read_sensors();
  /// Step 5: measured angles to Kortex and the threshold test; the number of entries over.
  int check();
  /// Step 3's wrenches: rows [body id, force (3), torque (3)] into xfrc_applied (kinematics
  /// current), as Scenario.write_wrenches writes them.
  void write_wrenches(const double* rows, py::ssize_t n);
  /// integrate, the wrenches (n x 7, n may be 0), forward, check: one whole step; the number of
  /// threshold entries over.
  int step(bool apply_command, const py::array_t<double, py::array::c_style>& wrenches);

  /// The motor-side mass matrix M(q) at the current state (mj_fullM), nv x nv row-major.
  const double* mass_matrix() {
    mj_fullM(m_, d_, M_.data());
    return M_.data();
  }
  int nv() const { return m_->nv; }
  const NumpyBlas& blas() const { return blas_; }

  bool exact() const { return blas_.exact(); }
  int noise_next() const { return sensor_.next; }

 private:
  void output_torque();
  void external_torque();

  py::object model_obj_, data_obj_;
  std::vector<py::object> owners_;  // keeps the shared numpy arrays alive
  mjModel* m_;
  mjData* d_;
  int first_body_, n_bodies_, ft_body_;
  double armature_[NJ];
  JointFriction friction_;
  Encoder encoder_;
  TorqueSensor sensor_;
  StateViews s_{};
  KortexViews k_{};
  UnaryUfunc tanh_;
  NumpyBlas blas_;
  std::vector<double> spatial_;  // (bodies + 1) x 6 spatial forces, base to sensor subtree
  std::vector<double> M_;        // nv x nv mass matrix of the POSITION loop
};

}  // namespace ksc::sim
