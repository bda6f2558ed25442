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
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <pinocchio/spatial/explog.hpp>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/map.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "chain_api.hpp"
#include "law_elements.hpp"
#include "loop_params.hpp"
#include "rt_api.hpp"

namespace nb = nanobind;

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using haptic::ChainApi;
using haptic::ChainState;
using haptic::CompensationParams;
using haptic::DriveParams;
using haptic::EncoderParams;
using haptic::EnvironmentKind;
using haptic::EnvironmentParams;
using haptic::HandParams;
using haptic::LawParams;
using haptic::LawState;
using haptic::LoopParams;
using haptic::LoopState;
using haptic::ObserverParams;
using haptic::ObserverState;
using haptic::PassivityParams;
using haptic::RowMatrix;
using haptic::SensorParams;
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

void need(size_t got, size_t expected, const char *name) {
  if (got != expected)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(expected) + " entries, got " +
                                std::to_string(got));
}
void need(Eigen::Index got, Eigen::Index expected, const char *name) { need(size_t(got), size_t(expected), name); }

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

// ClosedLoopController.force_command (Eq. 12: PI(D) with anti-windup and the integral clamp, the
// sensor-bias observer of ``bias_cutoff``), or OpenLoopController's (F_in = F_des). Its memory:
// the integral, the previous error, the bias estimate and the last F_in.
struct ForceLaw {
  bool closed = false, anti_windup = true, derivative = false;
  VectorXd kp, ki, kd, limit, integral, previous, error;
  bool has_previous = false;
  // the sensor-bias observer (closed loop with "bias_smoothing" = 1 - exp(-2 pi f_b T) given)
  bool bias_on = false, has_last = false;
  double bias_smoothing = 0.0;
  VectorXd bias, last_f_in, sensed;

  void load(const LawParams &p, Eigen::Index m) {
    closed = p.closed, anti_windup = p.anti_windup, derivative = p.derivative;
    need(p.kp.size(), m, "LawParams.kp"), need(p.ki.size(), m, "LawParams.ki"), need(p.kd.size(), m, "LawParams.kd");
    need(p.integral_limit.size(), m, "LawParams.integral_limit");
    kp = p.kp, ki = p.ki, kd = p.kd, limit = p.integral_limit;
    previous = VectorXd::Zero(m);
    bias_on = closed && p.bias_observer;
    if (bias_on) bias_smoothing = p.bias_smoothing;
    last_f_in = sensed = error = VectorXd::Zero(m);
    reset();
  }
  void reset() {
    integral.setZero(kp.size());
    has_previous = false;
    bias.setZero(kp.size());
    has_last = false;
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
    if (bias_on) {  // the reading's drift while the law's command is steady, low-passed, taken off
      if (has_last && !saturated)
        for (Eigen::Index i = 0; i < m; ++i)
          bias[i] = bias[i] + bias_smoothing * ((reading[i] - last_f_in[i]) - bias[i]);
      sensed = reading - bias;
      error = f_des_of_reading - sensed;
    } else {
      error = f_des_of_reading - reading;
    }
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
    if (bias_on) {
      last_f_in = f_in;
      has_last = true;
    }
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

  void load(const EncoderParams &p, Eigen::Index n) {
    exact = p.exact, quantised = p.quantised, partly_exact = p.partly_exact;
    need(p.counts_per_rad.size(), n, "EncoderParams.counts_per_rad");
    need(p.rad_per_count.size(), n, "EncoderParams.rad_per_count");
    need(p.resolution.size(), n, "EncoderParams.resolution");
    counts_per_rad = p.counts_per_rad, rad_per_count = p.rad_per_count, resolution = p.resolution;
    alpha_v = p.alpha_v, alpha_a = p.alpha_a, gain_v = p.gain_v, gain_a = p.gain_a;
    q = v = a = VectorXd::Zero(n);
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
  CoupledLoop(ChainApi &controller, ChainApi &plant, const LoopParams &loop, const LawParams &law,
              const EnvironmentParams &environment, const DriveParams &drives, const EncoderParams &encoders,
              const SensorParams &sensor, const HandParams &hand, const std::optional<PassivityParams> &passivity,
              const std::optional<ObserverParams> &observer, const std::optional<CompensationParams> &compensation)
      : ctrl_(controller), plant_(plant) {
    n_ = controller.api_n_ind();
    m_ = controller.api_n_task();
    if (plant.api_n_ind() != n_ || plant.api_n_task() != m_)
      throw std::invalid_argument("the controller's model and the device differ in size");
    const std::vector<int> &row_axes = loop.row_axes;
    need(row_axes.size(), size_t(m_), "LoopParams.row_axes");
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
    inertia_full_ = law.acceleration_feedforward, has_friction_ = drives.has_friction;
    period_ = loop.period;
    substeps_ = loop.substeps;
    if (!(period_ > 0.0) || substeps_ < 1) throw std::invalid_argument("bad period or substeps");
    dt_ = period_ / substeps_;
    delay_ = loop.delay;
    if (delay_ < 0) throw std::invalid_argument("delay must be >= 0");
    line_.delay = delay_;
    friction_velocity_ = drives.friction_velocity;
    inverse_velocity_ = 1.0 / friction_velocity_;
    sensor_.alpha = sensor.alpha;
    need(drives.peak_demand.size(), n_, "DriveParams.peak_demand");
    need(drives.demand_gain.size(), n_, "DriveParams.demand_gain");
    need(drives.coulomb.size(), n_, "DriveParams.coulomb");
    need(drives.viscous.size(), n_, "DriveParams.viscous");
    drives_.peak = drives.peak_demand, drives_.gain = drives.demand_gain;
    coulomb_ = drives.coulomb, viscous_ = drives.viscous;
    enc_.load(encoders, n_);
    need(loop.lower.size(), n_, "LoopParams.lower"), need(loop.upper.size(), n_, "LoopParams.upper");
    lower_ = loop.lower, upper_ = loop.upper;
    need(sensor.bias.size(), m_, "SensorParams.bias");
    sensor_.bias = sensor.bias;
    need(hand.mass.size(), m_, "HandParams.mass"), need(hand.stiffness.size(), m_, "HandParams.stiffness");
    need(hand.damping.size(), m_, "HandParams.damping");
    hand_mass_ = hand.mass, hand_k_ = hand.stiffness, hand_b_ = hand.damping;
    law_.load(law, m_);
    passivity_.load(passivity ? &*passivity : nullptr, m_, n_);
    observer_.load(observer ? &*observer : nullptr, n_);
    compensation_.load(compensation ? &*compensation : nullptr, n_);
    q_ind_ = VectorXd::Zero(n_);
    reference_ = VectorXd::Zero(m_);
    port_work_ = true_energy_ = passivity_out_ = VectorXd::Zero(m_);
    // the translation rows' world unit vectors (n_lin, 3); a basis vector is read by index
    // (TaskSpace.translation_coordinates)
    need(loop.translation_axes.rows(), n_lin_, "LoopParams.translation_axes rows");
    if (n_lin_) need(loop.translation_axes.cols(), 3, "LoopParams.translation_axes columns");
    trans_axes_.resize(n_lin_, 3);
    for (int i = 0; i < n_lin_; ++i) {
      int basis = -1, ones = 0, zeros = 0;
      for (int j = 0; j < 3; ++j) {
        const double x = loop.translation_axes(i, j);
        trans_axes_(i, j) = x;
        if (x == 1.0) ++ones, basis = j;
        else if (x == 0.0) ++zeros;
      }
      trans_basis_.push_back(ones == 1 && zeros == 2 ? basis : -1);
    }
    env_.kind = int(environment.kind);
    if (env_.kind == URETHRA) {
      need(environment.stiffness.size(), m_, "EnvironmentParams.stiffness");
      need(environment.damping.size(), m_, "EnvironmentParams.damping");
      env_.stiffness = environment.stiffness, env_.damping = environment.damping;
      const bool paper = m_ == 5 && trans_rows_ == std::vector<int>{0, 1} && rot_rows_ == std::vector<int>{2, 3, 4} &&
                         rot_axes_ == std::vector<int>{0, 1, 2} && trans_basis_ == std::vector<int>{0, 1};
      if (!paper) throw std::invalid_argument("the urethra environment needs the paper's task x, y, rx, ry, rz");
      const haptic::PathParams &path = environment.path;
      env_.ax = path.start_x, env_.ay = path.start_y, env_.ux = path.first_x, env_.uy = path.first_y;
      env_.bx = path.second_x, env_.by = path.second_y, env_.wx = path.second_dx, env_.wy = path.second_dy;
      env_.cx = path.centre_x, env_.cy = path.centre_y, env_.radius = path.radius, env_.phi_ab = path.first_angle;
      env_.turn = path.turn, env_.s1 = path.arc_start, env_.s2 = path.arc_end, env_.total = path.length;
      env_.phi_bc = path.second_angle;
    } else if (env_.kind == WALL || env_.kind == SPHERE) {
      env_.k = environment.contact_stiffness, env_.b = environment.contact_damping;
      env_.bilateral = environment.bilateral;
      need(environment.to_world.rows(), 3, "EnvironmentParams.to_world rows");
      need(environment.to_world.cols(), m_, "EnvironmentParams.to_world columns");
      need(environment.to_task.rows(), m_, "EnvironmentParams.to_task rows");
      need(environment.to_task.cols(), 3, "EnvironmentParams.to_task columns");
      env_.to_world = environment.to_world, env_.to_task = environment.to_task;
      env_.point = environment.point, env_.normal = environment.normal;
      env_.centre = environment.centre, env_.sphere_radius = environment.sphere_radius;
    } else {
      throw std::invalid_argument("environment must be urethra, wall or sphere");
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
    passivity_.reset();
    observer_.reset();
    has_reading_ = saturated_ = line_.primed = false;
    cached_ = mass_valid_ = false;
  }

  // The loop's state as the Python CoupledLoop keeps it (CompiledLoop.pull / push).
  LoopState get_state() const {
    LoopState s;
    s.q = q_, s.v = v_, s.a = a_;
    s.estimator_started = enc_.started;
    s.estimator_q = enc_.q, s.estimator_v = enc_.v, s.estimator_a = enc_.a;
    s.has_reading = has_reading_, s.reading = reading_;
    s.sensor_started = sensor_.started, s.sensor_state = sensor_.state;
    s.saturated = saturated_;
    s.pending_primed = line_.primed, s.pending = line_.pending;
    return s;
  }

  void set_state(const LoopState &s) {
    for (const VectorXd *x : {&s.q, &s.v, &s.a, &s.estimator_q, &s.estimator_v, &s.estimator_a})
      need(x->size(), n_, "LoopState joint state");
    for (const VectorXd *x : {&s.reading, &s.sensor_state}) need(x->size(), m_, "LoopState task state");
    need(s.pending.rows(), delay_, "LoopState.pending rows");
    if (delay_) need(s.pending.cols(), n_, "LoopState.pending columns");
    q_ = s.q, v_ = s.v, a_ = s.a;
    enc_.started = s.estimator_started;
    enc_.q = s.estimator_q, enc_.v = s.estimator_v, enc_.a = s.estimator_a;
    has_reading_ = s.has_reading;
    reading_ = s.reading;
    sensor_.started = s.sensor_started;
    sensor_.state = s.sensor_state;
    saturated_ = s.saturated;
    line_.primed = s.pending_primed;
    if (delay_) line_.pending = s.pending;
    cached_ = mass_valid_ = false;
  }

  // The force law's memory (ClosedLoopController's integral, previous error, bias estimate, last F_in).
  LawState get_law_state() const {
    return {law_.integral, law_.has_previous, law_.previous, law_.bias, law_.has_last, law_.last_f_in};
  }

  void set_law_state(const LawState &s) {
    for (const VectorXd *x : {&s.integral, &s.previous_error, &s.bias, &s.last_f_in})
      need(x->size(), m_, "LawState task state");
    law_.integral = s.integral;
    law_.has_previous = s.has_previous_error;
    law_.previous = s.previous_error;
    if (law_.bias_on) {
      law_.bias = s.bias;
      law_.has_last = s.has_last_f_in;
      law_.last_f_in = s.last_f_in;
    }
  }

  // The acceleration observer's state (None without one).
  std::optional<ObserverState> get_observer_state() const {
    if (!observer_.on) return std::nullopt;
    return observer_.state();
  }
  void set_observer_state(const ObserverState &s) {
    if (!observer_.on) throw std::invalid_argument("the loop has no acceleration observer");
    observer_.set_state(s);
  }

  // The passivity layer's state by PassivityLayer.kernel_state's names (None without the layer).
  std::optional<Arrays> get_passivity_state() const {
    if (!passivity_.on) return std::nullopt;
    return passivity_.state();
  }
  void set_passivity_state(const Arrays &state) {
    if (!passivity_.on) throw std::invalid_argument("the loop has no passivity layer");
    passivity_.set_state(state);
  }

  // The passivity layer's record of run(): from begin_record on, each period's row (the layer's
  // Passivity::record, then the true port energy up to t_k in its columns, m), and the port work
  // measured with the physics (CoupledLoop.measure_port_work); end_record returns the rows and stops.
  void begin_record(int periods) {
    if (!passivity_.on) throw std::invalid_argument("a record needs the passivity layer");
    record_.clear();
    record_.reserve(size_t(std::max(periods, 0)) * record_width());
    recording_ = measure_ = true;
    true_energy_.setZero(m_);
  }
  int record_width() const { return passivity_.record_width() + passivity_.m; }
  std::vector<double> end_record() {
    recording_ = measure_ = false;
    std::vector<double> out;
    out.swap(record_);
    return out;
  }
  // The energy the hand put into the device over the last physics period [J] (m), measured when on.
  bool measure_port_work() const { return measure_; }
  void set_measure_port_work(bool on) { measure_ = on; }
  std::vector<double> port_work() const { return list(port_work_); }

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
      if (recording_) {  // (runner._run_coupled: the layer after tick k, the true energy up to t_k)
        const size_t at = record_.size(), layer = size_t(passivity_.record_width());
        record_.resize(at + size_t(record_width()));
        passivity_.record(record_.data() + at);
        passivity_.columns(true_energy_, passivity_out_);
        std::copy(passivity_out_.data(), passivity_out_.data() + passivity_.m, record_.data() + at + layer);
        true_energy_ += port_work_;
      }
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
    for (VectorXd *x : {&v_task_, &f_cmd_des_, &f_in_, &law_.error, &env_.error, &reference_, &law_.sensed})
      x->resize(m_);
    q_ind_.resize(n_);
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
    // OpenLoopController.command: the passivity layer's damping joins the reference (the force
    // loop renders it), the observer's acceleration or the encoders' (inertia "full") or none
    // feeds the inertia, the torque compensation turns the computed torque into the demand
    if (passivity_.on || observer_.on) ctrl_.api_independent(cst_, q_ind_);
    if (passivity_.on) {
      passivity_.apply(f_cmd_des_, reading_, cst_.jac, q_ind_, reference_);
      law_.command(reference_, reference_, reading_, saturated_, period_, f_in_);
    } else {
      law_.command(f_cmd_des_, f_cmd_des_, reading_, saturated_, period_, f_in_);
    }
    if (observer_.on)
      observer_.update(q_ind_, a_ff_);
    else if (inertia_full_)
      a_ff_ = a_e_;
    else
      a_ff_.setZero(n_);
    ctrl_.api_inverse_dynamics(cst_, a_ff_, tau_applied_);
    tau_applied_.noalias() += cst_.jac.transpose() * f_in_;
    if (compensation_.on) compensation_.apply(tau_applied_, v_e_);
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
    // with measure_: the port work -int F_T v_t dt as one more state of the RK4 step (the wrench
    // on the hand times the tool's task velocity at each stage), as CoupledLoop.physics
    VectorXd *stage = measure_ ? &stage_wrench_ : nullptr;
    auto power = [&](int i) {
      if (measure_) stage_power_[i] = -stage_wrench_.cwiseProduct(v_task_);
    };
    if (measure_) port_work_.setZero(m_);
    for (int j = 0; j < substeps_; ++j) {  // integrators.rk4_step
      const double t = j * dt;
      if (!terms(q, v) || (status = acceleration(v, t + 0.0, false, a1, stage))) return status ? status : PLANT_CLOSURE;
      power(0);
      q2 = q + half * v, v2 = v + half * a1;
      if (!terms(q2, v2) || (status = acceleration(v2, t + 0.5 * dt, false, a2, stage)))
        return status ? status : PLANT_CLOSURE;
      power(1);
      q3 = q + half * v2, v3 = v + half * a2;
      if (!terms(q3, v3) || (status = acceleration(v3, t + 0.5 * dt, false, a3, stage)))
        return status ? status : PLANT_CLOSURE;
      power(2);
      q4 = q + dt * v3, v4 = v + dt * a3;
      if (!terms(q4, v4) || (status = acceleration(v4, t + dt, false, a4, stage)))
        return status ? status : PLANT_CLOSURE;
      power(3);
      q = q + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4);
      v = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
      if (measure_)
        port_work_ += dt / 6.0 * (stage_power_[0] + 2.0 * stage_power_[1] + 2.0 * stage_power_[2] + stage_power_[3]);
      if (has_friction_) {  // backward Euler on the friction, solved to convergence
        if (!terms(q, v, false)) return PLANT_CLOSURE;
        hand_lhs();
        if ((status = friction_step(lhs_, v, dt, dv_))) return status;
        if (measure_) {  // the hand, moving with the tool, gives up its kinetic energy to the step
          jv_.noalias() = pst_.jac * v;
          jdv_t_.noalias() = pst_.jac * dv_;
          port_work_ -= hand_mass_.cwiseProduct(jdv_t_).cwiseProduct(jv_ + 0.5 * jdv_t_);
          // and the tool's displacement J (dt / 2) dv against the hand's pull there (its wrench at
          // a = 0: acceleration() leaves spring_ and gyro_ at (q, v, t + dt)), as coupled.physics
          if (!terms(q, v) || (status = acceleration(v, t + dt, false, a1, nullptr)))
            return status ? status : PLANT_CLOSURE;
          jdv_t_.noalias() = pst_.jac * (half * dv_);
          port_work_ -= (hand_mass_.cwiseProduct(pst_.jdv) + gyro_ - spring_).cwiseProduct(jdv_t_);
        }
        q = q + half * dv_;  // (coupled.physics: the friction's impulse spread over the step)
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
  haptic::Passivity passivity_;
  haptic::AccelerationObserver observer_;
  haptic::DriveCompensation compensation_;
  VectorXd q_ind_, reference_;  // the controller's independent coordinates, the force loop's reference
  // the passivity record of run() (begin_record) and the port work of the physics
  bool recording_ = false, measure_ = false;
  std::vector<double> record_;
  VectorXd port_work_, true_energy_, passivity_out_, stage_wrench_, stage_power_[4], jv_, jdv_t_;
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
// the last is unused with the hold); the law's, the drives' and the sensor's parameters, the
// command delay [periods], the control period T [s] and whether the drives hold each command
// (device.zero_order_hold). Fills F_T, the reading (N, m), the applied torque (N, n) and the
// saturation (N). With a passivity layer (its parameters given): the law's task Jacobian
// (N, m, n) and its encoders' angles (N, n) along the motion, and the layer's record
// (N, Passivity::record_width) filled; else those three empty.
void replay(CArr jac_inv_t, CArr taken, CArr tau_model, CArr jac_t, CArr f_des, CArr noise, bool noisy,
            const LawParams &law_params, const std::optional<PassivityParams> &passivity,
            const DriveParams &drive_params, const SensorParams &sensor_params, int delay, double period, bool hold, Arr f_user, Arr f_sensor,
            Arr tau_out, BoolArr saturated, CArr jacobian, CArr q_ind, Arr record) {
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
  need(drive_params.peak_demand.size(), Eigen::Index(n), "DriveParams.peak_demand");
  need(drive_params.demand_gain.size(), Eigen::Index(n), "DriveParams.demand_gain");
  need(sensor_params.bias.size(), Eigen::Index(m), "SensorParams.bias");
  if (delay < 0) throw std::invalid_argument("delay must be >= 0");
  if (N == 0) return;
  ForceLaw law;
  law.load(law_params, Eigen::Index(m));
  haptic::Passivity layer;
  layer.load(passivity ? &*passivity : nullptr, int(m), int(n));
  if (layer.on) {
    need(jacobian.size(), N * m * n, "jacobian");
    need(q_ind.size(), N * n, "q_ind");
    need(record.size(), N * size_t(layer.record_width()), "record");
  }
  DriveModel drives{drive_params.peak_demand, drive_params.demand_gain};
  SensorModel sensor;
  sensor.bias = sensor_params.bias;
  sensor.alpha = sensor_params.alpha;
  DelayLine line;
  line.delay = delay;
  line.pending = MatrixXd::Zero(line.delay, Eigen::Index(n));
  using CRow = Eigen::Map<const haptic::RowMatrix>;
  const Eigen::Index ni = Eigen::Index(n), mi = Eigen::Index(m);
  auto row = [](const CArr &x, size_t k, Eigen::Index size) { return CMapVec(x.data() + k * size, size); };
  auto jit = [&](size_t k) { return CRow(jac_inv_t.data() + k * m * n, mi, ni); };
  size_t draw = 0;
  auto white = [&]() { return noisy ? noise.data() + (draw++) * m : nullptr; };
  VectorXd tau(ni), wrench(mi), reading(mi), f_in(mi), reference(mi), of_reading(mi), angles(ni);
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
    }
    // without the hold the reading is the previous sample's: compared with that sample's F_des
    of_reading = hold ? fd : VectorXd(row(f_des, k ? k - 1 : 0, mi));
    if (layer.on) {  // its damping joins the reference, as in the law's command
      angles = row(q_ind, k, ni);
      layer.apply(fd, reading, CRow(jacobian.data() + k * m * n, mi, ni), angles, reference);
      if (hold)
        of_reading = reference;
      else
        of_reading += layer.added;
      layer.record(record.data() + k * size_t(layer.record_width()));
      law.command(reference, of_reading, reading, sat, period, f_in);
    } else {
      law.command(fd, of_reading, reading, sat, period, f_in);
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
void estimate_along(CArr q_true, const EncoderParams &params, Arr q_out, Arr v_out, Arr a_out) {
  if (q_true.ndim() != 2) throw std::invalid_argument("q must be (N, n)");
  const size_t N = q_true.shape(0), n = q_true.shape(1);
  for (const Arr *x : {&q_out, &v_out, &a_out}) need(x->size(), N * n, "estimate");
  Encoders enc;
  enc.load(params, Eigen::Index(n));
  enc.exact = false;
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

// The parameter and state structs of src/loop_params.hpp and src/law_elements.hpp, each field by
// name (units: the headers' comments); built by the Python elements' kernel_params() / kernel_state().
void bind_params(nb::module_ &m) {
  using namespace haptic;
  nb::class_<LoopParams>(m, "LoopParams", "The loop's period, substeps, delay, joint limits and task rows.")
      .def(nb::init<>())
      .def_rw("period", &LoopParams::period, "control period T [s]")
      .def_rw("substeps", &LoopParams::substeps, "RK4 steps per period")
      .def_rw("delay", &LoopParams::delay, "command delay [periods]")
      .def_rw("lower", &LoopParams::lower, "joint lower limits [rad] (n_ind,)")
      .def_rw("upper", &LoopParams::upper, "joint upper limits [rad] (n_ind,)")
      .def_rw("row_axes", &LoopParams::row_axes, "per task row: -1 translation, else the tool axis 0..2")
      .def_rw("translation_axes", &LoopParams::translation_axes, "translation rows' world unit vectors (n_lin, 3)");
  nb::class_<LawParams>(m, "LawParams", "The force law (Eq. 9 / Eq. 12), its bias observer and feed-forward.")
      .def(nb::init<>())
      .def_rw("closed", &LawParams::closed, "PI(D) on the reading (else F_in = F_des)")
      .def_rw("anti_windup", &LawParams::anti_windup, "the integral holds while a drive saturates")
      .def_rw("derivative", &LawParams::derivative, "the D term on")
      .def_rw("kp", &LawParams::kp, "proportional gain [1] (n_task,)")
      .def_rw("ki", &LawParams::ki, "integral gain [1/s] (n_task,)")
      .def_rw("kd", &LawParams::kd, "derivative gain [s] (n_task,)")
      .def_rw("integral_limit", &LawParams::integral_limit, "integral clamp [N, N m] (n_task,)")
      .def_rw("bias_observer", &LawParams::bias_observer, "the sensor-bias observer on")
      .def_rw("bias_smoothing", &LawParams::bias_smoothing, "its smoothing 1 - exp(-2 pi f_b T)")
      .def_rw("acceleration_feedforward", &LawParams::acceleration_feedforward,
              "inertia 'full': the encoders' acceleration feeds the computed torque");
  nb::class_<DriveParams>(m, "DriveParams", "The drives: current limit, gains, friction.")
      .def(nb::init<>())
      .def_rw("peak_demand", &DriveParams::peak_demand, "torque demand at the current limit [N m] (n_ind,)")
      .def_rw("demand_gain", &DriveParams::demand_gain, "applied per demanded torque [1] (n_ind,)")
      .def_rw("coulomb", &DriveParams::coulomb, "Coulomb friction [N m] (n_ind,)")
      .def_rw("viscous", &DriveParams::viscous, "viscous friction [N m s/rad] (n_ind,)")
      .def_rw("friction_velocity", &DriveParams::friction_velocity, "tanh friction's velocity scale [rad/s]")
      .def_rw("has_friction", &DriveParams::has_friction, "any friction");
  nb::class_<EncoderParams>(m, "EncoderParams", "The encoders' quantisation and filters.")
      .def(nb::init<>())
      .def_rw("exact", &EncoderParams::exact, "the true state passes through")
      .def_rw("quantised", &EncoderParams::quantised, "angles on the count grid")
      .def_rw("partly_exact", &EncoderParams::partly_exact, "some joints without counts")
      .def_rw("counts_per_rad", &EncoderParams::counts_per_rad, "[count/rad] (n_ind,)")
      .def_rw("rad_per_count", &EncoderParams::rad_per_count, "[rad/count] (n_ind,)")
      .def_rw("resolution", &EncoderParams::resolution, "one count [rad] (n_ind,)")
      .def_rw("alpha_v", &EncoderParams::alpha_v, "velocity filter pole [1]")
      .def_rw("alpha_a", &EncoderParams::alpha_a, "acceleration filter pole [1]")
      .def_rw("gain_v", &EncoderParams::gain_v, "velocity filter's weight of the difference [1/s]")
      .def_rw("gain_a", &EncoderParams::gain_a, "acceleration filter's weight of the difference [1/s]");
  nb::class_<SensorParams>(m, "SensorParams", "The F/T sensor's bias and low-pass.")
      .def(nb::init<>())
      .def_rw("bias", &SensorParams::bias, "constant bias [N, N m] (n_task,)")
      .def_rw("alpha", &SensorParams::alpha, "low-pass pole exp(-2 pi f_s T) [1]");
  nb::class_<HandParams>(m, "HandParams", "The hand beyond the sensor, per task row.")
      .def(nb::init<>())
      .def_rw("mass", &HandParams::mass, "[kg; kg m^2] (n_task,)")
      .def_rw("stiffness", &HandParams::stiffness, "[N/m; N m/rad] (n_task,)")
      .def_rw("damping", &HandParams::damping, "[N s/m; N m s/rad] (n_task,)");
  nb::class_<PathParams>(m, "PathParams", "The urethra path's closest-point geometry (world x-y plane).")
      .def(nb::init<>())
      .def_rw("start_x", &PathParams::start_x, "[m]").def_rw("start_y", &PathParams::start_y, "[m]")
      .def_rw("first_x", &PathParams::first_x, "[1]").def_rw("first_y", &PathParams::first_y, "[1]")
      .def_rw("second_x", &PathParams::second_x, "[m]").def_rw("second_y", &PathParams::second_y, "[m]")
      .def_rw("second_dx", &PathParams::second_dx, "[1]").def_rw("second_dy", &PathParams::second_dy, "[1]")
      .def_rw("centre_x", &PathParams::centre_x, "[m]").def_rw("centre_y", &PathParams::centre_y, "[m]")
      .def_rw("radius", &PathParams::radius, "signed arc radius [m]")
      .def_rw("first_angle", &PathParams::first_angle, "[rad]").def_rw("turn", &PathParams::turn, "[rad]")
      .def_rw("arc_start", &PathParams::arc_start, "[m]").def_rw("arc_end", &PathParams::arc_end, "[m]")
      .def_rw("length", &PathParams::length, "[m]").def_rw("second_angle", &PathParams::second_angle, "[rad]");
  nb::enum_<EnvironmentKind>(m, "EnvironmentKind")
      .value("urethra", EnvironmentKind::urethra)
      .value("wall", EnvironmentKind::wall)
      .value("sphere", EnvironmentKind::sphere);
  nb::class_<EnvironmentParams>(m, "EnvironmentParams", "The law's virtual environment F_des.")
      .def(nb::init<>())
      .def_rw("kind", &EnvironmentParams::kind)
      .def_rw("stiffness", &EnvironmentParams::stiffness, "urethra K_r [N/m, N m/rad] (n_task,)")
      .def_rw("damping", &EnvironmentParams::damping, "urethra B_r [N s/m, N m s/rad] (n_task,)")
      .def_rw("path", &EnvironmentParams::path)
      .def_rw("contact_stiffness", &EnvironmentParams::contact_stiffness, "wall/sphere k [N/m]")
      .def_rw("contact_damping", &EnvironmentParams::contact_damping, "wall/sphere b [N s/m]")
      .def_rw("bilateral", &EnvironmentParams::bilateral)
      .def_rw("to_world", &EnvironmentParams::to_world, "(3, n_task)")
      .def_rw("to_task", &EnvironmentParams::to_task, "(n_task, 3)")
      .def_rw("point", &EnvironmentParams::point, "wall point [m] (3,)")
      .def_rw("normal", &EnvironmentParams::normal, "wall unit normal (3,)")
      .def_rw("centre", &EnvironmentParams::centre, "sphere centre [m] (3,)")
      .def_rw("sphere_radius", &EnvironmentParams::sphere_radius, "[m]");
  nb::class_<PassivityParams>(m, "PassivityParams", "The passivity layer's constants.")
      .def(nb::init<>())
      .def_rw("period", &PassivityParams::period, "[s]")
      .def_rw("per_axis", &PassivityParams::per_axis)
      .def_rw("window", &PassivityParams::window, "[samples]")
      .def_rw("in_flight", &PassivityParams::in_flight, "[samples]")
      .def_rw("smoothing", &PassivityParams::smoothing, "[1]")
      .def_rw("observer_gain", &PassivityParams::observer_gain, "[1]")
      .def_rw("sensor_pole", &PassivityParams::sensor_pole, "[1]")
      .def_rw("energy_margin", &PassivityParams::energy_margin, "[J]")
      .def_rw("bias_margin", &PassivityParams::bias_margin)
      .def_rw("has_resolution", &PassivityParams::has_resolution)
      .def_rw("mask", &PassivityParams::mask, "port rows (n_task,)")
      .def_rw("limit", &PassivityParams::limit, "damping limit [N s/m, N m s/rad] (n_task,)")
      .def_rw("bias_bound", &PassivityParams::bias_bound, "[N, N m] (n_task,)")
      .def_rw("resolution", &PassivityParams::resolution, "[rad] (n_ind,)");
  nb::class_<ObserverParams>(m, "ObserverParams", "The acceleration observer's steady-state Kalman filter.")
      .def(nb::init<>())
      .def_rw("F", &ObserverParams::F, "transition over a period (3, 3)")
      .def_rw("gain", &ObserverParams::gain, "Kalman gain (n_ind, 3)");
  nb::class_<ObserverState>(m, "ObserverState", "The acceleration observer's state.")
      .def(nb::init<>())
      .def_rw("started", &ObserverState::started)
      .def_rw("x", &ObserverState::x, "[rad, rad/s, rad/s^2] (n_ind, 3)");
  nb::class_<CompensationParams>(m, "CompensationParams", "An identified model's torque compensation.")
      .def(nb::init<>())
      .def_rw("gain", &CompensationParams::gain, "G [1] (n_ind,)")
      .def_rw("coulomb", &CompensationParams::coulomb, "[N m] (n_ind,)")
      .def_rw("viscous", &CompensationParams::viscous, "[N m s/rad] (n_ind,)")
      .def_rw("velocity", &CompensationParams::velocity, "v_c [rad/s]");
  nb::class_<LoopState>(m, "LoopState", "The loop's state (the flags: what is None in Python).")
      .def(nb::init<>())
      .def_rw("q", &LoopState::q, "[rad] (n_ind,)")
      .def_rw("v", &LoopState::v, "[rad/s] (n_ind,)")
      .def_rw("a", &LoopState::a, "[rad/s^2] (n_ind,)")
      .def_rw("estimator_started", &LoopState::estimator_started)
      .def_rw("estimator_q", &LoopState::estimator_q, "[rad] (n_ind,)")
      .def_rw("estimator_v", &LoopState::estimator_v, "[rad/s] (n_ind,)")
      .def_rw("estimator_a", &LoopState::estimator_a, "[rad/s^2] (n_ind,)")
      .def_rw("has_reading", &LoopState::has_reading)
      .def_rw("reading", &LoopState::reading, "[N, N m] (n_task,)")
      .def_rw("sensor_started", &LoopState::sensor_started)
      .def_rw("sensor_state", &LoopState::sensor_state, "[N, N m] (n_task,)")
      .def_rw("saturated", &LoopState::saturated)
      .def_rw("pending_primed", &LoopState::pending_primed)
      .def_rw("pending", &LoopState::pending, "[N m] (delay, n_ind)");
  nb::class_<LawState>(m, "LawState", "The force law's memory.")
      .def(nb::init<>())
      .def_rw("integral", &LawState::integral, "[N, N m] (n_task,)")
      .def_rw("has_previous_error", &LawState::has_previous_error)
      .def_rw("previous_error", &LawState::previous_error, "[N, N m] (n_task,)")
      .def_rw("bias", &LawState::bias, "[N, N m] (n_task,)")
      .def_rw("has_last_f_in", &LawState::has_last_f_in)
      .def_rw("last_f_in", &LawState::last_f_in, "[N, N m] (n_task,)");
}

void bind_loop(nb::module_ &m) {
  bind_params(m);
  m.def("estimate_along", &estimate_along);
  m.def("replay", &replay, nb::arg("jac_inv_t"), nb::arg("taken"), nb::arg("tau_model"), nb::arg("jac_t"),
        nb::arg("f_des"), nb::arg("noise"), nb::arg("noisy"), nb::arg("law"), nb::arg("passivity").none(),
        nb::arg("drives"), nb::arg("sensor"), nb::arg("delay"), nb::arg("period"), nb::arg("hold"), nb::arg("f_user"),
        nb::arg("f_sensor"), nb::arg("tau"), nb::arg("saturated"), nb::arg("jacobian"), nb::arg("q_ind"),
        nb::arg("record"));
  nb::class_<CoupledLoop>(m, "CoupledLoop")
      .def(nb::init<ChainApi &, ChainApi &, const LoopParams &, const LawParams &, const EnvironmentParams &,
                    const DriveParams &, const EncoderParams &, const SensorParams &, const HandParams &,
                    const std::optional<PassivityParams> &, const std::optional<ObserverParams> &,
                    const std::optional<CompensationParams> &>(),
           nb::arg("controller"), nb::arg("plant"), nb::arg("loop"), nb::arg("law"), nb::arg("environment"),
           nb::arg("drives"), nb::arg("encoders"), nb::arg("sensor"), nb::arg("hand"), nb::arg("passivity").none(),
           nb::arg("observer").none(), nb::arg("compensation").none(), nb::keep_alive<1, 2>(), nb::keep_alive<1, 3>())
      .def_prop_ro("n_ind", &CoupledLoop::n_ind)
      .def_prop_ro("n_task", &CoupledLoop::n_task)
      .def_prop_ro("delay", &CoupledLoop::delay)
      .def_prop_ro("saturated", &CoupledLoop::saturated)
      .def_prop_ro("last_wrench", &CoupledLoop::last_wrench)
      .def("start", &CoupledLoop::start)
      .def("get_state", &CoupledLoop::get_state)
      .def("set_state", &CoupledLoop::set_state)
      .def("get_law_state", &CoupledLoop::get_law_state)
      .def("set_law_state", &CoupledLoop::set_law_state)
      .def("get_observer_state", &CoupledLoop::get_observer_state)
      .def("set_observer_state", &CoupledLoop::set_observer_state)
      .def("get_passivity_state", &CoupledLoop::get_passivity_state)
      .def("set_passivity_state", &CoupledLoop::set_passivity_state)
      .def("begin_record", &CoupledLoop::begin_record)
      .def("end_record", &CoupledLoop::end_record)
      .def_prop_ro("record_width", &CoupledLoop::record_width)
      .def_prop_rw("measure_port_work", &CoupledLoop::measure_port_work, &CoupledLoop::set_measure_port_work)
      .def_prop_ro("port_work", &CoupledLoop::port_work)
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
