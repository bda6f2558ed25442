// haptic_pin._kernel.CoupledLoop: the coupled control loop of haptic_pin.simulation.coupled in C++,
// the control tick (encoders, the law's computed torque and force loop, the drives) and the
// physics of device + hand over a period (RK4 with the torque held, the friction as an implicit
// kick, the sensor at the period's end). Every step follows one of the Python reference (named
// in its comment) and is tested equal to it; the Python wrapper
// (haptic_pin/simulation/kernel_loop.py) checks the inputs, allocates the outputs and decides
// whether a loop is covered here (else the Python loop runs).
//
// Sizes come from the arrays and the chains: n independent joints, m task rows
// (haptic_pin.taskspace.TaskSpace): each row a translation of the tool point along a world unit
// vector or a rotation about one tool axis X', Y', Z', in any order (``row_axes``: -1 for a
// translation row, else the tool axis; the translations' world vectors in ``translation_axes``).
// The paper's task: x, y, then X', Y', Z'; the delta's: x, y, z.

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <pinocchio/spatial/explog.hpp>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/map.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "chain_api.hpp"
#include "rt_api.hpp"

namespace nb = nanobind;

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using haptic::ChainApi;
using haptic::ChainState;
using Mat3 = Eigen::Matrix3d;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using CMapVec = Eigen::Map<const VectorXd>;
using MapVec = Eigen::Map<VectorXd>;
using Arr = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using CArr = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using BoolArr = nb::ndarray<bool, nb::c_contig, nb::device::cpu>;
using Arrays = std::map<std::string, std::vector<double>>;
using Scalars = std::map<std::string, double>;

// Status of a tick or a period (the wrapper raises or reports divergence).
constexpr int OK = 0;
constexpr int CONTROLLER_CLOSURE = 1;  // the controller's model cannot close at the estimated angles
constexpr int PLANT_CLOSURE = 2;       // the device's loops cannot close (it left its workspace)
constexpr int LIMITS = 3;              // the device left its joint limits or its state is not finite
constexpr int SINGULAR = 4;            // singular mass matrix
constexpr int BAD_INPUT = 5;           // an input of the wrong size or with NaN/inf

using CVec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

bool finite_of_size(const CVec &x, int n) {
  if (x.size() != size_t(n)) return false;
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(x.data()[i])) return false;
  return true;
}

const std::vector<double> &get(const Arrays &arrays, const std::string &key, size_t size) {
  const auto it = arrays.find(key);
  if (it == arrays.end()) throw std::invalid_argument("missing array " + key);
  if (it->second.size() != size)
    throw std::invalid_argument(key + ": expected " + std::to_string(size) + " entries, got " +
                                std::to_string(it->second.size()));
  return it->second;
}

double get(const Scalars &scalars, const std::string &key) {
  const auto it = scalars.find(key);
  if (it == scalars.end()) throw std::invalid_argument("missing scalar " + key);
  return it->second;
}

VectorXd vec(const std::vector<double> &x) { return CMapVec(x.data(), Eigen::Index(x.size())); }

void need(size_t got, size_t expected, const char *name) {
  if (got != expected)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(expected) + " entries, got " +
                                std::to_string(got));
}

// The virtual environment's wrench F_des, one of haptic_pin.environment's:
// kind URETHRA: the urethra path's closest point and tangent (UrethraPath._closest_xy and
//   tangent_angle) and the tissue wrench of Eq. 8 (VirtualEnvironment.wrench), on the paper's task;
// kind WALL / SPHERE: VirtualWall / VirtualSphere (_ContactEnvironment.wrench): a depth d along a
//   unit normal n (world), F = (k d - b n.v) n on the translation rows while d > 0, else 0 (a
//   bilateral one: for any d), the tool point's world velocity v = to_world v_task, the force on
//   the rows to_task F.
constexpr int URETHRA = 0, WALL = 1, SPHERE = 2;

struct Environment {
  int kind = URETHRA;
  // contact environments: k [N/m], b [N s/m], the plane's point and unit normal or the sphere's
  // centre and radius [m], to_world (3, m) and to_task (m, 3)
  double k = 0, b = 0, sphere_radius = 0;
  bool bilateral = false;
  Eigen::Vector3d point, normal, centre;
  Eigen::Matrix<double, 3, Eigen::Dynamic> to_world;
  Eigen::Matrix<double, Eigen::Dynamic, 3> to_task;
  VectorXd stiffness, damping;
  double ax, ay, ux, uy, bx, by, wx, wy, cx, cy, radius, phi_ab, turn, s1, s2, total, phi_bc;

  void closest(double x, double y, double &px, double &py, double &s) const {
    double t = std::min(std::max((x - ax) * ux + (y - ay) * uy, 0.0), s1);
    px = ax + t * ux, py = ay + t * uy, s = t;
    double cand[3][3];
    int n = 0;
    t = std::min(std::max((x - bx) * wx + (y - by) * wy, 0.0), total - s2);
    cand[n][0] = bx + t * wx, cand[n][1] = by + t * wy, cand[n][2] = s2 + t, ++n;
    if (s2 > s1) {
      const double rx = x - cx, ry = y - cy;
      double phi = turn > 0 ? std::atan2(rx, -ry) : std::atan2(-rx, ry);
      const double frac = std::min(std::max(std::remainder(phi - phi_ab, 2.0 * M_PI) / turn, 0.0), 1.0);
      phi = phi_ab + frac * turn;
      cand[n][0] = cx + radius * std::sin(phi), cand[n][1] = cy - radius * std::cos(phi);
      cand[n][2] = s1 + frac * (s2 - s1), ++n;
    }
    for (int i = 0; i < n; ++i) {
      const double dx = cand[i][0] - x, dy = cand[i][1] - y, ex = px - x, ey = py - y;
      if (dx * dx + dy * dy < ex * ex + ey * ey) px = cand[i][0], py = cand[i][1], s = cand[i][2];
    }
  }

  double tangent_angle(double s) const {
    if (s2 > s1) return phi_ab + std::min(std::max((s - s1) / (s2 - s1), 0.0), 1.0) * turn;
    return s <= s1 ? phi_ab : phi_bc;
  }

  // F_r = -K_r x_e - B_r v, x_e = [p - p_c; log3(R_d^T R)]: the path lies in the world x-y plane,
  // so the task's translations are x, y (rows 0, 1), then the three rotations (rows 2..4), the
  // sizes those of stiffness, damping and velocity (checked by the loop's constructor).
  void wrench(const Eigen::Vector3d &position, const RowMat3 &rotation, const VectorXd &velocity,
              VectorXd &out) const {
    if (kind != URETHRA) {
      contact(position, velocity, out);
      return;
    }
    const double x = position[0], y = position[1];
    double px, py, s;
    closest(x, y, px, py, s);
    const double phi = tangent_angle(s), c = std::cos(phi), n = std::sin(phi);
    Mat3 rd_t;  // R_d^T
    rd_t << c, n, 0.0, -n, c, 0.0, 0.0, 0.0, 1.0;
    const Mat3 relative = rd_t * rotation;
    error.resize(stiffness.size());
    error[0] = x - px, error[1] = y - py;
    error.tail<3>() = pinocchio::log3(relative);
    out = -(stiffness.cwiseProduct(error) + damping.cwiseProduct(velocity));
  }

  // _ContactEnvironment.wrench with VirtualWall/VirtualSphere._depth_normal
  void contact(const Eigen::Vector3d &position, const VectorXd &velocity, VectorXd &out) const {
    double depth;
    Eigen::Vector3d n;
    if (kind == WALL) {
      n = normal;
      depth = (point - position).dot(n);
    } else {
      const Eigen::Vector3d r = position - centre;
      const double distance = r.norm();
      n = distance > 1e-12 ? Eigen::Vector3d(r / distance) : Eigen::Vector3d(0.0, 0.0, 1.0);
      depth = sphere_radius - distance;
    }
    if (!bilateral && !(depth > 0.0)) {
      out.setZero(to_task.rows());
      return;
    }
    const double speed = n.dot(to_world * velocity);
    out.noalias() = to_task * ((k * depth - b * speed) * n);
  }
  mutable VectorXd error;
};

// ClosedLoopController.force_command (Eq. 12: PI(D) with anti-windup and the integral clamp),
// or OpenLoopController's (F_in = F_des). Its memory: the integral and the previous error.
struct ForceLaw {
  bool closed = false, anti_windup = true, derivative = false;
  VectorXd kp, ki, kd, limit, integral, previous, error;
  bool has_previous = false;

  void load(const Arrays &arrays, size_t m, bool closed_law, bool windup, bool use_derivative) {
    closed = closed_law, anti_windup = windup, derivative = use_derivative;
    kp = vec(get(arrays, "kp", m)), ki = vec(get(arrays, "ki", m)), kd = vec(get(arrays, "kd", m));
    limit = vec(get(arrays, "integral_limit", m));
    previous = VectorXd::Zero(Eigen::Index(m));
    reset();
  }
  void reset() {
    integral.setZero(kp.size());
    has_previous = false;
  }
  // F_in [N, N m] (m) for F_des now, F_des of the reading's instant, the reading, whether a drive
  // saturated at the last tick, the period T [s].
  void command(const VectorXd &f_des, const VectorXd &f_des_of_reading, const VectorXd &reading, bool saturated,
               double period, VectorXd &f_in) {
    if (!closed) {
      f_in = f_des;
      return;
    }
    const Eigen::Index m = f_des.size();
    error = f_des_of_reading - reading;
    if (!(anti_windup && saturated))
      for (Eigen::Index i = 0; i < m; ++i)
        integral[i] = std::min(std::max(integral[i] + ki[i] * period * error[i], -limit[i]), limit[i]);
    f_in = f_des + kp.cwiseProduct(error) + integral;
    if (derivative) {
      const VectorXd &before = has_previous ? previous : error;
      for (Eigen::Index i = 0; i < m; ++i) f_in[i] += kd[i] * (error[i] - before[i]) / period;
    }
    previous = error;
    has_previous = true;
  }
};

// Drives.apply: the demand clipped at the current limit, through the true gains (in place);
// true when a drive saturated.
struct DriveModel {
  VectorXd peak, gain;
  bool apply(VectorXd &tau) const {
    bool hit = false;
    for (Eigen::Index i = 0; i < tau.size(); ++i) {
      const double clipped = std::min(std::max(tau[i], -peak[i]), peak[i]);
      hit = hit || clipped != tau[i];
      tau[i] = gain[i] * clipped;
    }
    return hit;
  }
};

// ForceSensor.read: bias, white noise (given), first-order low-pass; its state is the last reading.
struct SensorModel {
  VectorXd bias, state, raw;
  double alpha = 0.0;
  bool started = false;
  const VectorXd &read(const VectorXd &wrench, const double *white) {
    raw = wrench + bias;
    if (white) raw += CMapVec(white, raw.size());
    if (!started || alpha == 0.0)
      state = raw;
    else
      state = alpha * (state - raw) + raw;
    started = true;
    return state;
  }
};

// JointEstimator: quantised angles (np.round: to the nearest, ties to even), velocity and
// acceleration by first-order-filtered backward differences; exact: the true state through.
struct Encoders {
  bool exact = true, quantised = true, partly_exact = false;
  VectorXd counts_per_rad, rad_per_count, resolution;
  double alpha_v = 0, alpha_a = 0, gain_v = 0, gain_a = 0;
  bool started = false;
  VectorXd q, v, a, q_meas, v_new;  // the estimate (when not exact)

  void load(const Scalars &scalars, const Arrays &arrays, size_t n, bool is_exact, bool is_quantised, bool partly) {
    exact = is_exact, quantised = is_quantised, partly_exact = partly;
    counts_per_rad = vec(get(arrays, "counts_per_rad", n));
    rad_per_count = vec(get(arrays, "rad_per_count", n));
    resolution = vec(get(arrays, "resolution", n));
    alpha_v = get(scalars, "alpha_v"), alpha_a = get(scalars, "alpha_a");
    gain_v = get(scalars, "gain_v"), gain_a = get(scalars, "gain_a");
    q = v = a = VectorXd::Zero(Eigen::Index(n));
  }
  // JointEstimator.quantise: the encoders' reading of the true angles (exact where no counts).
  void quantise(const Eigen::Ref<const VectorXd> &q_true, VectorXd &out) const {
    out = q_true;
    if (quantised)
      for (Eigen::Index i = 0; i < q_true.size(); ++i) {
        const double measured = std::nearbyint(q_true[i] * counts_per_rad[i]) * rad_per_count[i];
        out[i] = (partly_exact && !(resolution[i] > 0.0)) ? q_true[i] : measured;
      }
  }
  // JointEstimator.update (not exact): one sample of the true angles in, (q, v, a) updated.
  void update(const Eigen::Ref<const VectorXd> &q_true) {
    quantise(q_true, q_meas);
    if (!started) {  // start at rest at the first reading
      started = true;
      q = q_meas, v.setZero(q_meas.size()), a.setZero(q_meas.size());
      return;
    }
    v_new = alpha_v * v + gain_v * (q_meas - q);
    a = alpha_a * a + gain_a * (v_new - v);
    q = q_meas, v = v_new;
  }
};

// The drives' command delay: the torque applied is the one commanded ``delay`` ticks before.
struct DelayLine {
  int delay = 0;
  MatrixXd pending;  // (delay, n), oldest first
  bool primed = false;
  void prime(const VectorXd &tau) {  // (the first command fills the line)
    for (int i = 0; i < delay; ++i) pending.row(i) = tau.transpose();
    primed = true;
  }
  void pass(VectorXd &tau) {  // tau in: the new command; out: the one applied now
    if (!delay) return;
    if (!primed) prime(tau);
    const VectorXd oldest = pending.row(0).transpose();
    for (int i = 0; i + 1 < delay; ++i) pending.row(i) = pending.row(i + 1);
    pending.row(delay - 1) = tau.transpose();
    tau = oldest;
  }
};

class CoupledLoop {
 public:
  CoupledLoop(ChainApi &controller, ChainApi &plant, const Scalars &scalars, const Arrays &arrays,
              const std::vector<int> &row_axes, const std::vector<int> &flags)
      : ctrl_(controller), plant_(plant) {
    n_ = controller.api_n_ind();
    m_ = controller.api_n_task();
    if (plant.api_n_ind() != n_ || plant.api_n_task() != m_)
      throw std::invalid_argument("the controller's model and the device differ in size");
    need(row_axes.size(), size_t(m_), "row_axes");
    bool seen[3] = {false, false, false};
    for (int i = 0; i < m_; ++i) {
      const int axis = row_axes[i];
      if (axis < -1 || axis > 2) throw std::invalid_argument("row_axes must be -1 (translation) or a tool axis 0, 1, 2");
      if (axis < 0) {
        trans_rows_.push_back(i);
        continue;
      }
      if (seen[axis]) throw std::invalid_argument("a task rotates about each tool axis once");
      seen[axis] = true;
      rot_rows_.push_back(i), rot_axes_.push_back(axis);
    }
    n_lin_ = int(trans_rows_.size());
    n_rot_ = int(rot_rows_.size());
    need(flags.size(), 8, "flags");
    inertia_full_ = flags[6], has_friction_ = flags[7];
    period_ = get(scalars, "period");
    substeps_ = int(get(scalars, "substeps"));
    if (!(period_ > 0.0) || substeps_ < 1) throw std::invalid_argument("bad period or substeps");
    dt_ = period_ / substeps_;
    delay_ = int(get(scalars, "delay"));
    if (delay_ < 0) throw std::invalid_argument("delay must be >= 0");
    line_.delay = delay_;
    friction_velocity_ = get(scalars, "friction_velocity");
    inverse_velocity_ = 1.0 / friction_velocity_;
    sensor_.alpha = get(scalars, "sensor_alpha");
    const size_t n = size_t(n_), m = size_t(m_);
    drives_.peak = vec(get(arrays, "peak_demand", n));
    drives_.gain = vec(get(arrays, "demand_gain", n));
    coulomb_ = vec(get(arrays, "coulomb", n));
    viscous_ = vec(get(arrays, "viscous", n));
    enc_.load(scalars, arrays, n, flags[0], flags[1], flags[2]);
    lower_ = vec(get(arrays, "lower", n));
    upper_ = vec(get(arrays, "upper", n));
    sensor_.bias = vec(get(arrays, "sensor_bias", m));
    hand_mass_ = vec(get(arrays, "hand_mass", m));
    hand_k_ = vec(get(arrays, "hand_stiffness", m));
    hand_b_ = vec(get(arrays, "hand_damping", m));
    law_.load(arrays, m, flags[3], flags[4], flags[5]);
    // the translation rows' world unit vectors (n_lin, 3); a basis vector is read by index
    // (TaskSpace.translation_coordinates)
    const std::vector<double> &axes = get(arrays, "translation_axes", size_t(3 * n_lin_));
    trans_axes_.resize(n_lin_, 3);
    for (int i = 0; i < n_lin_; ++i) {
      int basis = -1, ones = 0, zeros = 0;
      for (int j = 0; j < 3; ++j) {
        const double x = axes[3 * i + j];
        trans_axes_(i, j) = x;
        if (x == 1.0) ++ones, basis = j;
        else if (x == 0.0) ++zeros;
      }
      trans_basis_.push_back(ones == 1 && zeros == 2 ? basis : -1);
    }
    env_.kind = int(get(scalars, "environment"));
    if (env_.kind == URETHRA) {
      env_.stiffness = vec(get(arrays, "env_stiffness", m));
      env_.damping = vec(get(arrays, "env_damping", m));
      const bool paper = m_ == 5 && trans_rows_ == std::vector<int>{0, 1} && rot_rows_ == std::vector<int>{2, 3, 4} &&
                         rot_axes_ == std::vector<int>{0, 1, 2} && trans_basis_ == std::vector<int>{0, 1};
      if (!paper) throw std::invalid_argument("the urethra environment needs the paper's task x, y, rx, ry, rz");
      const std::vector<double> &path = get(arrays, "path", 17);
      double *fields[17] = {&env_.ax, &env_.ay, &env_.ux, &env_.uy, &env_.bx, &env_.by, &env_.wx, &env_.wy, &env_.cx,
                            &env_.cy, &env_.radius, &env_.phi_ab, &env_.turn, &env_.s1, &env_.s2, &env_.total,
                            &env_.phi_bc};
      for (int i = 0; i < 17; ++i) *fields[i] = path[i];
    } else if (env_.kind == WALL || env_.kind == SPHERE) {
      env_.k = get(scalars, "env_k"), env_.b = get(scalars, "env_b");
      env_.bilateral = get(scalars, "env_bilateral") != 0.0;
      const std::vector<double> &to_world = get(arrays, "env_to_world", 3 * m), &to_task = get(arrays, "env_to_task", 3 * m);
      env_.to_world = Eigen::Map<const Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>>(to_world.data(), 3, m_);
      env_.to_task = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(to_task.data(), m_, 3);
      if (env_.kind == WALL) {
        env_.point = CMapVec(get(arrays, "env_point", 3).data(), 3);
        env_.normal = CMapVec(get(arrays, "env_normal", 3).data(), 3);
      } else {
        env_.centre = CMapVec(get(arrays, "env_centre", 3).data(), 3);
        env_.sphere_radius = get(scalars, "env_radius");
      }
    } else {
      throw std::invalid_argument("environment must be 0 (urethra), 1 (wall) or 2 (sphere)");
    }
    // state and work buffers
    q_ = v_ = a_ = VectorXd::Zero(n_);
    reading_ = sensor_.state = VectorXd::Zero(m_);
    line_.pending = MatrixXd::Zero(delay_, n_);
    lhs_ = MatrixXd::Zero(n_, n_);
  }

  int n_ind() const { return n_; }
  int n_task() const { return m_; }
  int delay() const { return delay_; }
  bool saturated() const { return saturated_; }
  // The wrench on the hand at the end of the last physics period [N, N m] (m; empty before one),
  // what the sensor read then (CoupledLoop.last_wrench).
  std::vector<double> last_wrench() const { return list(wrench_); }

  // CoupledLoop.start: the device at (q, v, a), the law and the sensor's reading fresh (the
  // encoders' filters are not reset, as in Python).
  void start(CArr q, CArr v, CArr a) {
    need(q.size(), n_, "q");
    need(v.size(), n_, "v");
    need(a.size(), n_, "a");
    q_ = CMapVec(q.data(), n_), v_ = CMapVec(v.data(), n_), a_ = CMapVec(a.data(), n_);
    law_.reset();
    has_reading_ = saturated_ = line_.primed = false;
    cached_ = mass_valid_ = false;
  }

  // The loop's state as the Python CoupledLoop keeps it (see kernel_loop.py): (q, v, a,
  // estimator started, its q, v, a, has reading, reading, has sensor state, sensor state,
  // saturated, pending primed, pending (delay * n), integral, has previous error, previous error).
  nb::tuple get_state() const {
    return nb::make_tuple(list(q_), list(v_), list(a_), enc_.started, list(enc_.q), list(enc_.v), list(enc_.a),
                          has_reading_, list(reading_), sensor_.started, list(sensor_.state), saturated_,
                          line_.primed, list(pending_flat()), list(law_.integral), law_.has_previous,
                          list(law_.previous));
  }

  void set_state(CArr q, CArr v, CArr a, bool est_started, CArr est_q, CArr est_v, CArr est_a, bool has_reading,
                 CArr reading, bool has_sensor, CArr sensor, bool saturated, bool pending_primed, CArr pending,
                 CArr integral, bool has_previous, CArr previous) {
    for (const CArr *x : {&q, &v, &a, &est_q, &est_v, &est_a}) need(x->size(), n_, "joint state");
    for (const CArr *x : {&reading, &sensor, &integral, &previous}) need(x->size(), m_, "task state");
    need(pending.size(), size_t(delay_ * n_), "pending");
    q_ = CMapVec(q.data(), n_), v_ = CMapVec(v.data(), n_), a_ = CMapVec(a.data(), n_);
    enc_.started = est_started;
    enc_.q = CMapVec(est_q.data(), n_), enc_.v = CMapVec(est_v.data(), n_), enc_.a = CMapVec(est_a.data(), n_);
    has_reading_ = has_reading;
    reading_ = CMapVec(reading.data(), m_);
    sensor_.started = has_sensor;
    sensor_.state = CMapVec(sensor.data(), m_);
    saturated_ = saturated;
    line_.primed = pending_primed;
    for (int i = 0; i < delay_; ++i) line_.pending.row(i) = CMapVec(pending.data() + i * n_, n_).transpose();
    law_.integral = CMapVec(integral.data(), m_);
    law_.has_previous = has_previous;
    law_.previous = CMapVec(previous.data(), m_);
    cached_ = mass_valid_ = false;
  }

  // CoupledLoop.tick on the loop's state: the applied torque into tau (n) and the status.
  int tick_state(Arr tau) {
    need(tau.size(), n_, "tau");
    const int status = tick();
    if (status == OK) MapVec(tau.data(), n_) = tau_applied_;
    return status;
  }

  // The per-tick entry of a real-time loop: the device's (q, v, a) [rad, rad/s, rad/s^2] through
  // the encoders, the sensor's reading [N, N m] (m) -> the torque the drives apply (n); the
  // encoders' filters, the law's memory, the saturation flag and the delay line carry over.
  // Inputs of the wrong size or with NaN/inf: status BAD_INPUT, nothing changed (the wrapper then
  // runs its checks, which raise the InputError).
  int tick_at(CVec q, CVec v, CVec a, CVec reading, Arr tau) {
    if (!finite_of_size(q, n_) || !finite_of_size(v, n_) || !finite_of_size(a, n_) || !finite_of_size(reading, m_))
      return BAD_INPUT;
    need(tau.size(), n_, "tau");
    q_ = CMapVec(q.data(), n_), v_ = CMapVec(v.data(), n_), a_ = CMapVec(a.data(), n_);
    reading_ = CMapVec(reading.data(), m_);
    has_reading_ = true;
    cached_ = false;
    const int status = tick();
    if (status == OK) MapVec(tau.data(), n_) = tau_applied_;
    return status;
  }

  // CoupledLoop.physics with the torque held (n), the hand's reference of the period (position
  // (n_lin) and its next, rotation (3, 3) row-major, velocity (m) and its next), the sensor's
  // white noise of this reading (m, used when noisy): the wrench at the period's start and F_des
  // of the true state there into f_user, f_des (m).
  int physics_at(CArr tau, CArr p, CArr p_next, CArr rotation, CArr vel, CArr vel_next, CArr noise, bool noisy,
                 Arr f_user, Arr f_des) {
    need(tau.size(), n_, "tau");
    need(p.size(), n_lin_, "position");
    need(p_next.size(), n_lin_, "position_next");
    need(rotation.size(), 9, "rotation");
    need(vel.size(), m_, "velocity");
    need(vel_next.size(), m_, "velocity_next");
    need(noise.size(), m_, "noise");
    need(f_user.size(), m_, "f_user");
    need(f_des.size(), m_, "f_des");
    tau_applied_ = CMapVec(tau.data(), n_);
    set_reference(p.data(), p_next.data(), rotation.data(), vel.data(), vel_next.data());
    const int status = physics(noisy ? noise.data() : nullptr);
    if (status == OK) {
      MapVec(f_user.data(), m_) = f_user_;
      MapVec(f_des.data(), m_) = f_des_;
    }
    return status;
  }

  // runner._run_coupled: periods [start, stop) of a session, each a tick then the physics, the
  // hand's reference of period k from sample k to min(k + 1, N - 1). Fills row k of tau (N, n),
  // f_user, f_des, reading (N, m), q (N, n) (the device at t_k), saturated (N) for every period
  // that completes; returns (the first period not completed, status).
  std::tuple<int, int> run(CArr ref_p, CArr ref_r, CArr ref_v, CArr noise, bool noisy, int start, int stop, Arr tau,
                           Arr f_user, Arr f_des, Arr reading, Arr q_out, BoolArr saturated) {
    const size_t n = ref_p.ndim() ? ref_p.shape(0) : 0;
    need(ref_p.size(), n * n_lin_, "reference positions");
    need(ref_r.size(), n * 9, "reference rotations");
    need(ref_v.size(), n * m_, "reference velocities");
    need(noise.size(), n * m_, "noise");
    need(tau.size(), n * n_, "tau");
    need(q_out.size(), n * n_, "q");
    need(f_user.size(), n * m_, "f_user");
    need(f_des.size(), n * m_, "f_des");
    need(reading.size(), n * m_, "reading");
    need(saturated.size(), n, "saturated");
    if (start < 0 || stop < start || size_t(stop) > n) throw std::invalid_argument("bad period range");
    for (int k = start; k < stop; ++k) {
      const size_t kn = std::min(size_t(k) + 1, n - 1);
      const VectorXd q_start = q_;
      int status = tick();
      if (status == OK) {
        set_reference(ref_p.data() + k * n_lin_, ref_p.data() + kn * n_lin_, ref_r.data() + 9 * k,
                      ref_v.data() + k * m_, ref_v.data() + kn * m_);
        status = physics(noisy ? noise.data() + k * m_ : nullptr);
      }
      if (status != OK) return {k, status};
      MapVec(tau.data() + k * n_, n_) = tau_applied_;
      MapVec(q_out.data() + k * n_, n_) = q_start;
      MapVec(f_user.data() + k * m_, m_) = f_user_;
      MapVec(f_des.data() + k * m_, m_) = f_des_;
      MapVec(reading.data() + k * m_, m_) = reading_;
      saturated.data()[k] = saturated_;
    }
    return {stop, OK};
  }

  // ---------------------------------------------------------------- the real-time split (src/rt_api.hpp)
  // LawTick and DeviceStep below each hold a copy of the loop and use one half of it.

  // For the law's side: the encoders' filters take the angles a device reports, rounded there to
  // its counts; and every work buffer of the tick sized now (the tick then allocates nothing).
  void take_measured_angles() {
    enc_.quantised = false;
    const int nv = ctrl_.api_nv();
    cst_.q.resize(nv), cst_.v.resize(nv), cst_.drift.resize(nv), cst_.jdv.resize(m_);
    cst_.S.resize(nv, n_), cst_.jac.resize(m_, n_);
    for (VectorXd *x : {&q_e_, &v_e_, &a_e_, &a_ff_, &tau_applied_, &enc_.q_meas, &enc_.v_new}) x->resize(n_);
    for (VectorXd *x : {&v_task_, &f_cmd_des_, &f_in_, &law_.error, &env_.error}) x->resize(m_);
  }

  // The law tick on a device's sample: its angles q [rad] through the encoders' filters (exact
  // encoders: its v [rad/s] and a [rad/s^2] as they are), its F/T reading [N, N m] (none at the
  // first sample: the law starts without an error, as tick()), the saturation of the last command;
  // the torque demand [N m] (n) into tau.
  int law_tick(const haptic_sample &s, double *tau) {
    q_ = CMapVec(s.q, n_);
    if (enc_.exact) v_ = CMapVec(s.v, n_), a_ = CMapVec(s.a, n_);
    has_reading_ = (s.flags & HAPTIC_HAS_WRENCH) != 0;
    if (has_reading_) reading_ = CMapVec(s.wrench, m_);
    saturated_ = (s.flags & HAPTIC_SATURATED) != 0;
    estimate();
    const int status = law_command();
    if (status == OK) MapVec(tau, n_) = tau_applied_;
    return status;
  }

  // The device step: the demand [N m] (n) through the drives and the delay line, held over the
  // period with the hand's reference of it (as run()), the sensor's white noise (m, or null).
  int device_step(const double *tau_demand, const double *p, const double *p_next, const double *rotation,
                  const double *vel, const double *vel_next, const double *white) {
    tau_applied_ = CMapVec(tau_demand, n_);
    drive();
    set_reference(p, p_next, rotation, vel, vel_next);
    return physics(white);
  }

  // What the device reports of its state: the encoders' angles (exact encoders: q, v, a), the
  // sensor's last reading (none before the first period), the saturation of the last command.
  void measure(haptic_sample &s) {
    s.flags = 0;
    if (enc_.exact) {
      MapVec(s.q, n_) = q_, MapVec(s.v, n_) = v_, MapVec(s.a, n_) = a_;
      s.flags |= HAPTIC_HAS_VELOCITY | HAPTIC_HAS_ACCELERATION;
    } else {
      enc_.quantise(q_, q_measured_);
      MapVec(s.q, n_) = q_measured_;
    }
    if (has_reading_) {
      MapVec(s.wrench, m_) = reading_;
      s.flags |= HAPTIC_HAS_WRENCH;
    }
    if (saturated_) s.flags |= HAPTIC_SATURATED;
  }

  const VectorXd &state_q() const { return q_; }
  bool exact_encoders() const { return enc_.exact; }

  // The last device step's truth: tau applied (n), F_T at the period's start, F_des of the true
  // state there, the reading at its end (m each), saturated (1).
  void device_record(double *row) const {
    MapVec(row, n_) = tau_applied_;
    MapVec(row + n_, m_) = f_user_;
    MapVec(row + n_ + m_, m_) = f_des_;
    MapVec(row + n_ + 2 * m_, m_) = reading_;
    row[n_ + 3 * m_] = saturated_ ? 1.0 : 0.0;
  }

 private:
  static std::vector<double> list(const VectorXd &x) { return std::vector<double>(x.data(), x.data() + x.size()); }
  VectorXd pending_flat() const {
    VectorXd out(delay_ * n_);
    for (int i = 0; i < delay_; ++i) out.segment(i * n_, n_) = line_.pending.row(i).transpose();
    return out;
  }

  // JointEstimator.update: the encoders' (q, v, a) of the device's (q_, v_, a_) into q_e_, v_e_, a_e_.
  void estimate() {
    if (enc_.exact) {
      q_e_ = q_, v_e_ = v_, a_e_ = a_;
      return;
    }
    enc_.update(q_);
    q_e_ = enc_.q, v_e_ = enc_.v, a_e_ = enc_.a;
  }

  // CoupledLoop.tick: encoders, the controller's state, the law (OpenLoopController.command /
  // ClosedLoopController.force_command), the drives (Drives.apply) and the delay line; in two
  // halves, the law's (law_command) and the device's (drive), the seam of the real-time split.
  int tick() {
    estimate();
    const int status = law_command();
    if (status == OK) drive();
    return status;
  }

  // The law's half of the tick, from the encoders' estimates q_e_, v_e_, a_e_: the torque demand
  // into tau_applied_.
  int law_command() {
    if (!ctrl_.api_state(q_e_.data(), v_e_.data(), false, cst_)) return CONTROLLER_CLOSURE;
    v_task_.noalias() = cst_.jac * v_e_;
    env_.wrench(cst_.position, cst_.rotation, v_task_, f_cmd_des_);
    if (!has_reading_) {  // first tick: no reading yet, no error
      reading_ = f_cmd_des_;
      has_reading_ = true;
    }
    law_.command(f_cmd_des_, f_cmd_des_, reading_, saturated_, period_, f_in_);
    if (inertia_full_)
      a_ff_ = a_e_;
    else
      a_ff_.setZero(n_);
    ctrl_.api_inverse_dynamics(cst_, a_ff_, tau_applied_);
    tau_applied_.noalias() += cst_.jac.transpose() * f_in_;
    return OK;
  }

  // The device's half of the tick: the demand in tau_applied_ through the drives (saturated, true
  // gains) and the delay line: tau_applied_ the torque applied over the period.
  void drive() {
    saturated_ = drives_.apply(tau_applied_);
    line_.pass(tau_applied_);
  }

  void set_reference(const double *p, const double *p_next, const double *rotation, const double *vel,
                     const double *vel_next) {
    ref_p_ = CMapVec(p, n_lin_), ref_p_next_ = CMapVec(p_next, n_lin_);
    ref_r_ = Eigen::Map<const RowMat3>(rotation);
    ref_v_ = CMapVec(vel, m_), ref_v_next_ = CMapVec(vel_next, m_);
  }

  // The device's chain state, M_ind, h_ind at (q, v) into pst_, mass_, h_ (CoupledLoop._terms),
  // kept for the next call at the same (q, v); M_ind is kept for the next call at the same q
  // (the closure there is the same: it starts from it). ``dynamics`` false: the state without
  // Jdot v and M_ind only (the friction step).
  bool terms(const VectorXd &q, const VectorXd &v, bool dynamics = true) {
    if (cached_ && cache_q_ == q && cache_v_ == v) return true;
    cached_ = false;
    if (!plant_.api_state(q.data(), v.data(), dynamics, pst_)) return false;
    if (!(mass_valid_ && mass_q_ == q)) {
      plant_.api_mass(pst_, mass_);
      mass_valid_ = true, mass_q_ = q;
    }
    if (dynamics) {
      plant_.api_bias(pst_, h_);
      cached_ = true, cache_q_ = q, cache_v_ = v;
    }
    return true;
  }

  // CoupledLoop.acceleration at time t [s] into the period, the terms at the state in pst_:
  // a (n), the wrench F_T on the hand (m) and the mass M_ind + J^T M_h J into lhs_.
  int acceleration(const VectorXd &v, double t, bool friction, VectorXd &acc, VectorXd *wrench) {
    const auto &jac = pst_.jac;
    const auto &jdv = pst_.jdv;
    v_task_.noalias() = jac * v;
    const double frac = t / period_;
    x_err_.resize(m_);
    for (int i = 0; i < n_lin_; ++i)  // Hand.pose_error: p_ref - axis . p on the translation rows
      x_err_[trans_rows_[i]] = (ref_p_[i] + frac * (ref_p_next_[i] - ref_p_[i])) - coordinate(i, pst_.position);
    if (n_rot_) {  // Hand.reference_rotation, then log3(R^T R_ref) about the rotation rows' tool axes
      Eigen::Vector3d turn = Eigen::Vector3d::Zero();
      for (int j = 0; j < n_rot_; ++j) turn[rot_axes_[j]] = ref_v_[rot_rows_[j]];
      turn *= t;
      const Mat3 r_ref = ref_r_ * pinocchio::exp3(turn);
      const Mat3 relative = pst_.rotation.transpose() * r_ref;
      const Eigen::Vector3d log = pinocchio::log3(relative);
      for (int j = 0; j < n_rot_; ++j) x_err_[rot_rows_[j]] = log[rot_axes_[j]];
    }
    v_ref_ = ref_v_ + frac * (ref_v_next_ - ref_v_);
    spring_ = hand_k_.cwiseProduct(x_err_) + hand_b_.cwiseProduct(v_ref_ - v_task_);
    gyro_.setZero(m_);
    if (n_rot_) {  // Hand.gyroscopic: omega x (I_h omega) on the rotation rows (0 about an axis not a row)
      double w[3] = {0.0, 0.0, 0.0}, inertia[3] = {0.0, 0.0, 0.0};
      for (int j = 0; j < n_rot_; ++j) w[rot_axes_[j]] = v_task_[rot_rows_[j]], inertia[rot_axes_[j]] = hand_mass_[rot_rows_[j]];
      const double g[3] = {(inertia[2] - inertia[1]) * w[1] * w[2], (inertia[0] - inertia[2]) * w[2] * w[0],
                           (inertia[1] - inertia[0]) * w[0] * w[1]};
      for (int j = 0; j < n_rot_; ++j) gyro_[rot_rows_[j]] = g[rot_axes_[j]];
    }
    force_ = spring_ - hand_mass_.cwiseProduct(jdv) - gyro_;
    rhs_ = tau_applied_ - h_;
    rhs_.noalias() += jac.transpose() * force_;
    if (friction && has_friction_) rhs_ -= friction_of(v);
    hand_lhs();
    lu_.compute(lhs_);
    if (!(std::abs(lu_.determinant()) > 0.0)) return SINGULAR;
    acc = lu_.solve(rhs_);
    if (wrench) {
      *wrench = hand_mass_.cwiseProduct(jac * acc + jdv) + gyro_ - spring_;
    }
    return OK;
  }

  void hand_lhs() {  // M_ind + J^T M_h J
    lhs_ = mass_;
    lhs_.noalias() += pst_.jac.transpose() * hand_mass_.asDiagonal() * pst_.jac;
  }

  double friction_potential(const VectorXd &w) const {  // Drives.friction_potential, summed
    double sum = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double y = std::abs(w[i] * inverse_velocity_);
      const double log_cosh = y + std::log1p(std::exp(-2.0 * y)) - std::log(2.0);
      sum += coulomb_[i] * friction_velocity_ * log_cosh + 0.5 * viscous_[i] * w[i] * w[i];
    }
    return sum;
  }

  // CoupledLoop.friction_step: dv with M dv + dt f(v + dv) = 0, the minimiser of the convex
  // phi(dv) = dv^T M dv / 2 + dt sum P(v + dv), by Newton with an Armijo line search.
  int friction_step(const MatrixXd &mass, const VectorXd &v, double dt, VectorXd &dv) {
    dv = VectorXd::Zero(n_);
    auto phi = [&](const VectorXd &d) { return 0.5 * d.dot(mass * d) + dt * friction_potential(v + d); };
    double value = phi(dv);
    VectorXd w, gradient, step, trial;
    for (int it = 0; it < kFrictionIterations; ++it) {
      w = v + dv;
      gradient.noalias() = mass * dv;
      gradient += dt * friction_of(w);
      hessian_ = mass;
      for (int i = 0; i < n_; ++i) {
        const double x = std::min(std::abs(w[i]) / friction_velocity_, 350.0), c = std::cosh(x);
        hessian_(i, i) += dt * (coulomb_[i] / friction_velocity_ / (c * c) + viscous_[i]);
      }
      lu_.compute(hessian_);
      if (!(std::abs(lu_.determinant()) > 0.0)) return SINGULAR;
      step = lu_.solve(-gradient);
      const double size = step.cwiseAbs().maxCoeff();
      if (size <= kFrictionNewtonRegion * friction_velocity_) {  // plain Newton (coupled.friction_step)
        dv += step;
        if (size <= kFrictionTolerance * friction_velocity_) return 0;
        continue;
      }
      const double slope = gradient.dot(step);
      double t = 1.0, trial_value = 0.0;
      while (true) {
        trial = dv + t * step;
        trial_value = phi(trial);
        if (trial_value <= value + 1e-4 * t * slope || t < 1e-6) break;
        t *= 0.5;
      }
      dv = trial;
      value = trial_value;
    }
    return SINGULAR;  // (did not converge: reported as the Python loop's LinAlgError)
  }

  VectorXd friction_of(const VectorXd &v) const {  // Drives.friction
    VectorXd f(n_);
    for (int i = 0; i < n_; ++i) f[i] = coulomb_[i] * std::tanh(v[i] * inverse_velocity_) + viscous_[i] * v[i];
    return f;
  }

  // CoupledLoop.physics: substeps of RK4 (no friction) + the backward-Euler friction step, the limits,
  // then the acceleration, the wrench and the sensor's reading at the period's end.
  int physics(const double *white) {
    VectorXd q = q_, v = v_;
    if (!terms(q, v)) return PLANT_CLOSURE;
    int status = acceleration(v, 0.0, true, acc_, &f_user_);
    if (status) return status;
    v_task_.noalias() = pst_.jac * v;
    env_.wrench(pst_.position, pst_.rotation, v_task_, f_des_);
    const double dt = dt_, half = 0.5 * dt;
    VectorXd a1, a2, a3, a4, q2, v2, q3, v3, q4, v4;
    for (int j = 0; j < substeps_; ++j) {  // integrators.rk4_step
      const double t = j * dt;
      if (!terms(q, v) || (status = acceleration(v, t + 0.0, false, a1, nullptr))) return status ? status : PLANT_CLOSURE;
      q2 = q + half * v, v2 = v + half * a1;
      if (!terms(q2, v2) || (status = acceleration(v2, t + 0.5 * dt, false, a2, nullptr)))
        return status ? status : PLANT_CLOSURE;
      q3 = q + half * v2, v3 = v + half * a2;
      if (!terms(q3, v3) || (status = acceleration(v3, t + 0.5 * dt, false, a3, nullptr)))
        return status ? status : PLANT_CLOSURE;
      q4 = q + dt * v3, v4 = v + dt * a3;
      if (!terms(q4, v4) || (status = acceleration(v4, t + dt, false, a4, nullptr)))
        return status ? status : PLANT_CLOSURE;
      q = q + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4);
      v = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
      if (has_friction_) {  // backward Euler on the friction, solved to convergence
        if (!terms(q, v, false)) return PLANT_CLOSURE;
        hand_lhs();
        if ((status = friction_step(lhs_, v, dt, dv_))) return status;
        v = v + dv_;
      }
    }
    for (int i = 0; i < n_; ++i)
      if (!std::isfinite(q[i]) || !(q[i] >= lower_[i]) || !(q[i] <= upper_[i])) return LIMITS;
    if (!terms(q, v)) return PLANT_CLOSURE;
    if ((status = acceleration(v, period_, true, acc_, &wrench_))) return status;
    q_ = q, v_ = v, a_ = acc_;
    // the sensor (its filter state is apart from the law's reading, which the first tick sets to F_des)
    reading_ = sensor_.read(wrench_, white);
    has_reading_ = true;
    return OK;
  }

  // axis . p of translation row i [m] (TaskSpace.translation_coordinates)
  double coordinate(int i, const Eigen::Vector3d &p) const {
    const int basis = trans_basis_[i];
    return basis >= 0 ? p[basis] : trans_axes_.row(i).dot(p);
  }

  ChainApi &ctrl_, &plant_;
  std::vector<int> trans_rows_, rot_rows_, rot_axes_, trans_basis_;
  Eigen::Matrix<double, Eigen::Dynamic, 3> trans_axes_;
  int n_ = 0, m_ = 0, n_lin_ = 0, n_rot_ = 0, substeps_ = 1, delay_ = 0;
  bool inertia_full_ = true, has_friction_ = false;
  double period_ = 0, dt_ = 0, friction_velocity_ = 1, inverse_velocity_ = 1;
  VectorXd coulomb_, viscous_, lower_, upper_;
  VectorXd hand_mass_, hand_k_, hand_b_;
  Environment env_;
  ForceLaw law_;
  DriveModel drives_;
  SensorModel sensor_;
  DelayLine line_;
  Encoders enc_;
  // the loop's state
  VectorXd q_, v_, a_, reading_;
  bool has_reading_ = false, saturated_ = false;
  // work
  ChainState cst_, pst_;
  bool cached_ = false, mass_valid_ = false;
  VectorXd cache_q_, cache_v_, mass_q_;
  VectorXd q_e_, v_e_, a_e_, v_task_, f_cmd_des_, f_in_, a_ff_, tau_applied_;
  VectorXd ref_p_, ref_p_next_, ref_v_, ref_v_next_, x_err_, v_ref_, spring_, gyro_, force_, rhs_, acc_;
  VectorXd f_user_, f_des_, wrench_, h_, q_measured_;
  RowMat3 ref_r_;
  static constexpr int kFrictionIterations = 50;  // coupled._FRICTION_ITERATIONS
  static constexpr double kFrictionTolerance = 1e-10;  // coupled._FRICTION_TOLERANCE
  static constexpr double kFrictionNewtonRegion = 1e-3;  // coupled._FRICTION_NEWTON_REGION
  MatrixXd mass_, lhs_, hessian_;
  VectorXd dv_;
  Eigen::PartialPivLU<MatrixXd> lu_;
};

// A sample's fields into NumPy arrays (q, v, a: n; wrench: m) and its flags.
unsigned unpack(const haptic_sample &s, int n, int m, Arr q, Arr v, Arr a, Arr wrench) {
  need(q.size(), n, "q"), need(v.size(), n, "v"), need(a.size(), n, "a"), need(wrench.size(), m, "wrench");
  std::copy(s.q, s.q + n, q.data()), std::copy(s.v, s.v + n, v.data()), std::copy(s.a, s.a + n, a.data());
  std::copy(s.wrench, s.wrench + m, wrench.data());
  return s.flags;
}

void check_sizes(int n, int m) {
  if (n > HAPTIC_MAX_JOINTS || m > HAPTIC_MAX_TASK)
    throw std::invalid_argument("the device interface carries at most " + std::to_string(HAPTIC_MAX_JOINTS) +
                                " joints and " + std::to_string(HAPTIC_MAX_TASK) + " task rows");
}

// The law side of the real-time split (src/rt_api.hpp): a copy of a CoupledLoop whose tick takes a
// device's sample: the encoders' filters, the controller's state, the law, the torque demand.
class LawTick : public haptic::LawApi {
 public:
  explicit LawTick(const CoupledLoop &loop) : loop_(loop) {
    check_sizes(loop.n_ind(), loop.n_task());
    loop_.take_measured_angles();
  }
  int law_n_ind() const override { return loop_.n_ind(); }
  int law_n_task() const override { return loop_.n_task(); }
  int law_tick(const haptic_sample &s, double *tau) override { return loop_.law_tick(s, tau); }

  // From Python (tests, a lockstep run): a sample's q, v, a (n), wrench (m) and flags -> tau (n).
  int tick(CArr q, CArr v, CArr a, CArr wrench, unsigned flags, Arr tau) {
    const int n = loop_.n_ind(), m = loop_.n_task();
    need(q.size(), n, "q"), need(v.size(), n, "v"), need(a.size(), n, "a"), need(wrench.size(), m, "wrench");
    need(tau.size(), n, "tau");
    haptic_sample s{};
    std::copy(q.data(), q.data() + n, s.q), std::copy(v.data(), v.data() + n, s.v);
    std::copy(a.data(), a.data() + n, s.a), std::copy(wrench.data(), wrench.data() + m, s.wrench);
    s.flags = flags;
    return law_tick(s, tau.data());
  }

 private:
  CoupledLoop loop_;
};

// The device side of the real-time split: a copy of a CoupledLoop (at its start) stepped by
// demands, with its session's hand reference (N periods: positions (N, n_lin), rotations (N, 3, 3),
// task velocities (N, m)) and the sensor's white noise (N, m) drawn beforehand, as run() takes them.
class DeviceStep : public haptic::DeviceModelApi {
 public:
  DeviceStep(const CoupledLoop &loop, CArr ref_p, CArr ref_r, CArr ref_v, CArr noise, bool noisy)
      : loop_(loop), noisy_(noisy) {
    n_ = loop.n_ind(), m_ = loop.n_task();
    check_sizes(n_, m_);
    periods_ = ref_r.ndim() ? int64_t(ref_r.shape(0)) : 0;
    if (periods_ < 1) throw std::invalid_argument("a session of at least one period");
    n_lin_ = int(ref_p.size() / size_t(periods_));
    need(ref_p.size(), size_t(periods_) * n_lin_, "reference positions");
    need(ref_r.size(), size_t(periods_) * 9, "reference rotations");
    need(ref_v.size(), size_t(periods_) * m_, "reference velocities");
    need(noise.size(), size_t(periods_) * m_, "noise");
    p_.assign(ref_p.data(), ref_p.data() + ref_p.size());
    r_.assign(ref_r.data(), ref_r.data() + ref_r.size());
    v_.assign(ref_v.data(), ref_v.data() + ref_v.size());
    noise_.assign(noise.data(), noise.data() + noise.size());
    q_start_ = VectorXd::Zero(n_);
  }
  int model_n_ind() const override { return n_; }
  int model_n_task() const override { return m_; }
  int64_t model_periods() const override { return periods_; }
  // q at t_k (n), then CoupledLoop::device_record's (2n + 3m + 1 in all)
  int model_row_width() const override { return 2 * n_ + 3 * m_ + 1; }
  void model_initial(haptic_sample &s) override { loop_.measure(s); }
  int model_step(int64_t k, const double *tau, haptic_sample &next, double *row) override {
    if (k < 0 || k >= periods_) return BAD_INPUT;
    const int64_t kn = std::min(k + 1, periods_ - 1);
    q_start_ = loop_.state_q();
    const int status = loop_.device_step(tau, p_.data() + k * n_lin_, p_.data() + kn * n_lin_, r_.data() + 9 * k,
                                         v_.data() + k * m_, v_.data() + kn * m_,
                                         noisy_ ? noise_.data() + k * m_ : nullptr);
    if (status != OK) return status;
    MapVec(row, n_) = q_start_;
    loop_.device_record(row + n_);
    loop_.measure(next);
    next.index = uint64_t(k + 1);
    return OK;
  }

  // From Python: the first sample into q, v, a, wrench; its flags.
  unsigned initial(Arr q, Arr v, Arr a, Arr wrench) {
    haptic_sample s{};
    model_initial(s);
    return unpack(s, n_, m_, q, v, a, wrench);
  }
  // From Python: period k with the demand tau (n); the truth row (model_row_width) and the next
  // sample; (status, the sample's flags).
  std::tuple<int, unsigned> step(int64_t k, CArr tau, Arr row, Arr q, Arr v, Arr a, Arr wrench) {
    need(tau.size(), n_, "tau"), need(row.size(), size_t(model_row_width()), "row");
    haptic_sample s{};
    const int status = model_step(k, tau.data(), s, row.data());
    return {status, status == OK ? unpack(s, n_, m_, q, v, a, wrench) : 0u};
  }

 private:
  CoupledLoop loop_;
  bool noisy_;
  int n_ = 0, m_ = 0, n_lin_ = 0;
  int64_t periods_ = 0;
  std::vector<double> p_, r_, v_, noise_;
  VectorXd q_start_;
};

// runner._run_replay's force loop, tick by tick, on the terms precomputed along the replayed
// motion (N samples, n joints, m task axes): J^-T of the device (N, m, n), the torque its own
// dynamics and friction take (N, n), the law's model torque M_ind a + h_ind (N, n), its J^T
// (N, n, m) and F_des at the estimates (N, m); the sensor's white noise per reading (N + 1, m:
// the last is unused with the hold). Fills F_T, the reading (N, m), the applied torque (N, n)
// and the saturation (N).
void replay(CArr jac_inv_t, CArr taken, CArr tau_model, CArr jac_t, CArr f_des, CArr noise, bool noisy,
            const Scalars &scalars, const Arrays &arrays, const std::vector<int> &flags, Arr f_user, Arr f_sensor,
            Arr tau_out, BoolArr saturated) {
  if (tau_model.ndim() != 2 || f_des.ndim() != 2) throw std::invalid_argument("tau_model and f_des must be 2-D");
  const size_t N = tau_model.shape(0), n = tau_model.shape(1), m = f_des.shape(1);
  need(f_des.shape(0), N, "f_des");
  need(jac_inv_t.size(), N * m * n, "jac_inv_t");
  need(taken.size(), N * n, "taken");
  need(jac_t.size(), N * n * m, "jac_t");
  need(noise.size(), (N + 1) * m, "noise");
  need(f_user.size(), N * m, "f_user");
  need(f_sensor.size(), N * m, "f_sensor");
  need(tau_out.size(), N * n, "tau");
  need(saturated.size(), N, "saturated");
  need(flags.size(), 4, "flags");
  if (N == 0) return;
  ForceLaw law;
  law.load(arrays, m, flags[0], flags[1], flags[2]);
  const bool hold = flags[3];
  DriveModel drives{vec(get(arrays, "peak_demand", n)), vec(get(arrays, "demand_gain", n))};
  SensorModel sensor;
  sensor.bias = vec(get(arrays, "sensor_bias", m));
  sensor.alpha = get(scalars, "sensor_alpha");
  DelayLine line;
  line.delay = int(get(scalars, "delay"));
  line.pending = MatrixXd::Zero(line.delay, Eigen::Index(n));
  const double period = get(scalars, "period");
  using CRow = Eigen::Map<const haptic::RowMatrix>;
  const Eigen::Index ni = Eigen::Index(n), mi = Eigen::Index(m);
  auto row = [](const CArr &x, size_t k, Eigen::Index size) { return CMapVec(x.data() + k * size, size); };
  auto jit = [&](size_t k) { return CRow(jac_inv_t.data() + k * m * n, mi, ni); };
  size_t draw = 0;
  auto white = [&]() { return noisy ? noise.data() + (draw++) * m : nullptr; };
  VectorXd tau(ni), wrench(mi), reading(mi), f_in(mi);
  // the device starts with the open-loop command of the first sample (no error yet); without the
  // hold, the first tick's reading (the previous sample's) is of that command too
  tau = row(tau_model, 0, ni);
  tau.noalias() += CRow(jac_t.data(), ni, mi) * row(f_des, 0, mi);
  bool sat = drives.apply(tau);
  if (!hold) {
    wrench.noalias() = jit(0) * (tau - row(taken, 0, ni));
    reading = sensor.read(wrench, white());
  }
  line.prime(tau);
  for (size_t k = 0; k < N; ++k) {
    const VectorXd fd = row(f_des, k, mi);
    if (hold) {  // the wrench at t_k comes from the command held since t_(k-1)
      wrench.noalias() = jit(k) * (tau - row(taken, k, ni));
      reading = sensor.read(wrench, white());
      law.command(fd, fd, reading, sat, period, f_in);
    } else {  // the reading is the previous sample's: compare it with that sample's F_des
      law.command(fd, row(f_des, k ? k - 1 : 0, mi), reading, sat, period, f_in);
    }
    tau = row(tau_model, k, ni);
    tau.noalias() += CRow(jac_t.data() + k * n * m, ni, mi) * f_in;
    sat = drives.apply(tau);
    line.pass(tau);
    if (!hold) {
      wrench.noalias() = jit(k) * (tau - row(taken, k, ni));
      reading = sensor.read(wrench, white());
    }
    MapVec(f_user.data() + k * m, mi) = wrench;
    MapVec(f_sensor.data() + k * m, mi) = reading;
    MapVec(tau_out.data() + k * n, ni) = tau;
    saturated.data()[k] = sat;
  }
}

// JointEstimator.along (not exact): the encoders' estimates along N samples of the true angles
// (N, n) from a fresh start into q_out, v_out, a_out (N, n).
void estimate_along(CArr q_true, const Scalars &scalars, const Arrays &arrays, const std::vector<int> &flags, Arr q_out,
                    Arr v_out, Arr a_out) {
  if (q_true.ndim() != 2) throw std::invalid_argument("q must be (N, n)");
  const size_t N = q_true.shape(0), n = q_true.shape(1);
  need(flags.size(), 2, "flags");
  for (const Arr *x : {&q_out, &v_out, &a_out}) need(x->size(), N * n, "estimate");
  Encoders enc;
  enc.load(scalars, arrays, n, false, flags[0], flags[1]);
  const Eigen::Index ni = Eigen::Index(n);
  for (size_t k = 0; k < N; ++k) {
    enc.update(CMapVec(q_true.data() + k * n, ni));
    MapVec(q_out.data() + k * n, ni) = enc.q;
    MapVec(v_out.data() + k * n, ni) = enc.v;
    MapVec(a_out.data() + k * n, ni) = enc.a;
  }
}

}  // namespace

void bind_rt(nb::module_ &m);  // src/rt.cpp

void bind_loop(nb::module_ &m) {
  m.def("estimate_along", &estimate_along);
  m.def("replay", &replay);
  nb::class_<CoupledLoop>(m, "CoupledLoop")
      .def(nb::init<ChainApi &, ChainApi &, const Scalars &, const Arrays &, const std::vector<int> &,
                    const std::vector<int> &>(),
           nb::keep_alive<1, 2>(), nb::keep_alive<1, 3>())
      .def_prop_ro("n_ind", &CoupledLoop::n_ind)
      .def_prop_ro("n_task", &CoupledLoop::n_task)
      .def_prop_ro("delay", &CoupledLoop::delay)
      .def_prop_ro("saturated", &CoupledLoop::saturated)
      .def_prop_ro("last_wrench", &CoupledLoop::last_wrench)
      .def("start", &CoupledLoop::start)
      .def("get_state", &CoupledLoop::get_state)
      .def("set_state", &CoupledLoop::set_state)
      .def("tick", &CoupledLoop::tick_state)
      .def("tick_at", &CoupledLoop::tick_at)
      .def("physics", &CoupledLoop::physics_at)
      .def("run", &CoupledLoop::run);
  nb::class_<haptic::LawApi>(m, "LawApi");
  nb::class_<haptic::DeviceModelApi>(m, "DeviceModelApi");
  nb::class_<LawTick, haptic::LawApi>(m, "LawTick")
      .def(nb::init<const CoupledLoop &>(), nb::keep_alive<1, 2>())
      .def_prop_ro("n_ind", &LawTick::law_n_ind)
      .def_prop_ro("n_task", &LawTick::law_n_task)
      .def("tick", &LawTick::tick);
  nb::class_<DeviceStep, haptic::DeviceModelApi>(m, "DeviceStep")
      .def(nb::init<const CoupledLoop &, CArr, CArr, CArr, CArr, bool>(), nb::keep_alive<1, 2>())
      .def_prop_ro("n_ind", &DeviceStep::model_n_ind)
      .def_prop_ro("n_task", &DeviceStep::model_n_task)
      .def_prop_ro("periods", &DeviceStep::model_periods)
      .def_prop_ro("row_width", &DeviceStep::model_row_width)
      .def("initial", &DeviceStep::initial)
      .def("step", &DeviceStep::step);
  bind_rt(m);
}
