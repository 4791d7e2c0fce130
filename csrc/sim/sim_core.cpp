// SimCore's per-step work (what it models and why: sim_core.hpp). Every expression repeats the
// reference's numpy operation (kinova_safe_compliance/sim/reference.py) on the same operands in
// the same order, so the compiled step equals the reference bit for bit.
#include "sim_core.hpp"

#include <pybind11/stl.h>

#include <cmath>
#include <stdexcept>
#include <string>

namespace ksc::sim {

namespace {

/// A C-contiguous float64 numpy array of ``size`` values, its owner kept in ``owners``.
template <typename T>
T* array_pointer(const py::dict& d, const char* key, size_t size, std::vector<py::object>& owners) {
  py::array a = d[key].cast<py::array>();
  const bool dtype_ok = std::is_same_v<T, bool> ? a.dtype().is(py::dtype::of<bool>())
                                                : a.dtype().is(py::dtype::of<double>());
  if (!dtype_ok || !(a.flags() & py::array::c_style) || static_cast<size_t>(a.size()) != size ||
      !a.writeable()) {
    throw py::value_error(std::string("SimCore: ") + key + " must be a writeable C-contiguous array of " +
                          std::to_string(size) + (std::is_same_v<T, bool> ? " bools" : " float64"));
  }
  owners.push_back(a);
  return static_cast<T*>(a.mutable_data());
}

void copy7(const py::dict& d, const char* key, double* out) {
  auto v = d[key].cast<std::vector<double>>();
  if (v.size() != NJ) throw py::value_error(std::string("SimCore: ") + key + " must have 7 values");
  for (int j = 0; j < NJ; ++j) out[j] = v[j];
}

}  // namespace

SimCore::SimCore(py::object model, py::object data, const py::dict& params, const py::dict& shared,
                 py::object tanh, py::object refill)
    : model_obj_(model), data_obj_(data), tanh_(tanh, "tanh") {
  m_ = reinterpret_cast<mjModel*>(model.attr("_address").cast<uintptr_t>());
  d_ = reinterpret_cast<mjData*>(data.attr("_address").cast<uintptr_t>());
  if (m_->nu != NJ || m_->nv < NJ || m_->nsensordata < 6 || mj_isSparse(m_)) {
    throw py::value_error("SimCore: the model needs 7 actuators, the F/T sensor first, dense Jacobians");
  }
  first_body_ = params["first_body"].cast<int>();
  n_bodies_ = params["n_bodies"].cast<int>();
  ft_body_ = params["ft_body"].cast<int>();
  spatial_.assign(static_cast<size_t>(n_bodies_ + 1) * 6, 0.0);
  M_.assign(static_cast<size_t>(m_->nv) * m_->nv, 0.0);
  copy7(params, "armature", armature_);
  copy7(params, "coulomb", friction_.coulomb);
  copy7(params, "viscous", friction_.viscous);
  copy7(params, "inverse_vs", friction_.inverse_vs);
  friction_.enabled = params["friction_enabled"].cast<bool>();
  encoder_.resolution = params["resolution"].cast<double>();
  copy7(params, "encoder_inverse", encoder_.inverse);
  copy7(params, "encoder_step", encoder_.step);
  auto continuous = params["continuous"].cast<std::vector<bool>>();
  for (int j = 0; j < NJ; ++j) encoder_.continuous[j] = continuous.at(j);
  copy7(params, "sign", sensor_.sign);
  sensor_.noisy = params["noisy"].cast<bool>();
  sensor_.next = params["noise_next"].cast<int>();
  sensor_.rows = params["noise_rows"].cast<int>();
  sensor_.shift = array_pointer<double>(shared, "shift", NJ, owners_);
  sensor_.block = array_pointer<double>(shared, "noise", static_cast<size_t>(sensor_.rows) * NJ, owners_);
  sensor_.refill = refill;
  auto offsets = params["layout"].cast<py::dict>();
  double* buf = array_pointer<double>(shared, "buffer", params["buffer_size"].cast<size_t>(), owners_);
  auto at = [&](const char* name) { return buf + offsets[name].cast<size_t>(); };
  s_ = {at("position"), at("velocity"), at("torque"), at("position_true"), at("external_torque"),
        at("ft_wrench"), at("acceleration"), at("motor_torque"), at("output_torque"), at("friction_torque")};
}

void SimCore::bind_kortex(const py::dict& shared) {
  k_.commanded_torque = array_pointer<double>(shared, "commanded_torque", NJ, owners_);
  k_.reference = array_pointer<double>(shared, "reference", 3 * NJ, owners_);
  k_.limits = array_pointer<double>(shared, "limits", 3 * NJ, owners_);
  k_.over = array_pointer<bool>(shared, "over", 3 * NJ, owners_);
  k_.measured_position = array_pointer<double>(shared, "measured_position", NJ, owners_);
}

void SimCore::integrate(bool apply_command) {
  if (apply_command) {
    if (k_.commanded_torque == nullptr) throw std::runtime_error("SimCore: bind_kortex first");
    for (int j = 0; j < NJ; ++j) d_->ctrl[j] = k_.commanded_torque[j];
  }
  // Acceleration at x_k with this step's torque, then semi-implicit Euler (simulation.py).
  mj_forwardSkip(m_, d_, mjSTAGE_VEL, 1);
  mj_Euler(m_, d_);
}

void SimCore::forward() {
  if (friction_.enabled) {
    friction_.torque(d_->qvel, s_.friction_torque, tanh_);
    for (int j = 0; j < NJ; ++j) d_->qfrc_applied[j] = -s_.friction_torque[j];
  }
  mj_forward(m_, d_);
  read_sensors();
}

void SimCore::read_sensors() {
  encoder_.measure(d_->qpos, s_.position, s_.position_true);
  for (int j = 0; j < NJ; ++j) {
    s_.velocity[j] = d_->qvel[j];
    s_.acceleration[j] = d_->qacc[j];
    s_.motor_torque[j] = d_->actuator_force[j];
  }
  output_torque();
  external_torque();
  for (int i = 0; i < 6; ++i) s_.ft_wrench[i] = -d_->sensordata[i];
  sensor_.read(s_.output_torque, s_.torque);
}

void SimCore::output_torque() {
  // τ_out = τ_motor − A q̈ − τ_f + Jᵀ_limit f_limit (a joint-limit stop sits in the actuator).
  double* out = s_.output_torque;
  for (int j = 0; j < NJ; ++j) out[j] = armature_[j] * d_->qacc[j];
  for (int j = 0; j < NJ; ++j) out[j] = d_->actuator_force[j] - out[j];
  if (friction_.enabled) {
    for (int j = 0; j < NJ; ++j) out[j] -= s_.friction_torque[j];
  }
  if (d_->nl) {
    const int first = d_->ne + d_->nf, nv = m_->nv;
    double stop[NJ];
    blas_.at_dot_x(d_->efc_J + static_cast<size_t>(first) * nv, d_->nl, NJ, nv, d_->efc_force + first, stop);
    for (int j = 0; j < NJ; ++j) out[j] += stop[j];
  }
}

void SimCore::external_torque() {
  // τe_j = cdof_j · Σ_{b beyond joint j} F_b (suffix sums over the serial chain; beyond the
  // sensor: −cfrc_int of ft_frame). Usually only the sensor subtree is touched.
  const double* ext = d_->cfrc_ext + static_cast<size_t>(first_body_) * 6;
  const double* ft = d_->cfrc_int + static_cast<size_t>(ft_body_) * 6;
  double* out = s_.external_torque;
  bool touched = false;
  for (int i = 0; i < n_bodies_ * 6 && !touched; ++i) touched = ext[i] != 0.0;
  if (!touched) {
    blas_.a_dot_x(d_->cdof, NJ, 6, 6, ft, out);
    for (int j = 0; j < NJ; ++j) out[j] = -out[j];
    return;
  }
  // S_k = Σ of the last k + 1 spatial forces (np.cumsum over the reversed rows), then
  // τe_j = Σ_i cdof_j[i]·S_{n−j}[i] summed in index order (np.sum over axis 1).
  const int n = n_bodies_ + 1;
  double* S = spatial_.data();
  for (int i = 0; i < 6; ++i) S[(n - 1) * 6 + i] = -ft[i];
  for (int b = n - 2; b >= 0; --b) {
    for (int i = 0; i < 6; ++i) S[b * 6 + i] = S[(b + 1) * 6 + i] + ext[b * 6 + i];
  }
  for (int j = 0; j < NJ; ++j) {
    const double* cdof = d_->cdof + j * 6;
    double sum = cdof[0] * S[j * 6];
    for (int i = 1; i < 6; ++i) sum += cdof[i] * S[j * 6 + i];
    out[j] = sum;
  }
}

int SimCore::check() {
  if (k_.over == nullptr) throw std::runtime_error("SimCore: bind_kortex first");
  // The feedback rows (position, velocity, torque) are the buffer's first 21 values.
  const double* feedback = s_.position;
  for (int j = 0; j < NJ; ++j) k_.measured_position[j] = feedback[j];
  int count = 0;
  for (int i = 0; i < 3 * NJ; ++i) {
    const bool over = std::fabs(feedback[i] - k_.reference[i]) > k_.limits[i];
    k_.over[i] = over;
    count += over;
  }
  return count;
}

void SimCore::write_wrenches(const double* rows, py::ssize_t n) {
  for (py::ssize_t r = 0; r < n; ++r) {
    const double* row = rows + r * 7;
    const double *f = row + 1, *tau = row + 4;
    const int b = static_cast<int>(row[0]);
    const double* origin = d_->xpos + 3 * b;
    const double* com = d_->xipos + 3 * b;
    const double a[3] = {origin[0] - com[0], origin[1] - com[1], origin[2] - com[2]};
    double* out = d_->xfrc_applied + 6 * b;
    for (int i = 0; i < 3; ++i) out[i] = f[i];
    // np.cross(a, f): a1 f2 − a2 f1, a2 f0 − a0 f2, a0 f1 − a1 f0.
    out[3] = tau[0] + (a[1] * f[2] - a[2] * f[1]);
    out[4] = tau[1] + (a[2] * f[0] - a[0] * f[2]);
    out[5] = tau[2] + (a[0] * f[1] - a[1] * f[0]);
  }
}

int SimCore::step(bool apply_command, const py::array_t<double, py::array::c_style>& wrenches) {
  if (wrenches.ndim() != 2 || wrenches.shape(1) != 7) throw py::value_error("SimCore: wrenches must be n x 7");
  const py::ssize_t n = wrenches.shape(0);
  for (py::ssize_t r = 0; r < n; ++r) {
    const double b = wrenches.at(r, 0);
    if (!(b >= 1.0 && b < m_->nbody)) throw py::value_error("SimCore: wrench body id out of range");
  }
  integrate(apply_command);
  if (n > 0) {
    mj_kinematics(m_, d_);
    write_wrenches(wrenches.data(), n);
  }
  forward();
  return check();
}

}  // namespace ksc::sim
