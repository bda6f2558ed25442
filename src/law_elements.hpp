// The law's elements beyond the PI(D) force loop, for the compiled coupled loop and replay
// (src/loop.cpp), each step for step its Python reference's:
//   Passivity            haptic_pin.passivity.PassivityLayer (observer, drift bound, damper)
//   AccelerationObserver haptic_pin.observer.KalmanAcceleration (inertia "observer")
//   DriveCompensation    haptic_pin.identification.model.DriveCompensation (a torque compensation)
// (the sensor-bias observer, ``controller.bias_cutoff``, is part of the force law in loop.cpp).
// Each is on when its parameter struct is given (PassivityParams, ObserverParams,
// CompensationParams below, built by the Python element's ``kernel_params()``); its state
// crosses to Python by name (state / set_state), as the Python objects keep it. The tick
// allocates nothing once loaded (the real-time loop).
//
// Sums follow NumPy's order (sum_like_numpy: sequential below 8 terms, pairwise above); the
// matrix-vector products are Eigen's, which round differently from NumPy's BLAS: the two
// implementations agree to rounding (tests/test_kernel_elements.py), not to the bit.
#pragma once

#include <map>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "chain_api.hpp"

namespace haptic {

using ElementArrays = std::map<std::string, std::vector<double>>;
using ElementScalars = std::map<std::string, double>;

// The array `key` of `size` entries, the scalar `key` (std::invalid_argument when missing or of
// another size).
const std::vector<double> &array_entry(const ElementArrays &arrays, const std::string &key, size_t size);
double scalar_entry(const ElementScalars &scalars, const std::string &key);

// NumPy's sum of n contiguous doubles (pairwise_sum: sequential below 8, eight accumulators
// then halves above), so that a reduction of the Python reference rounds the same way.
double sum_like_numpy(const double *x, Eigen::Index n);

// PassivityLayer.kernel_params: the layer's constants.
struct PassivityParams {
  double period = 0;              // the control period T [s]
  bool per_axis = false;          // one energy per task row (else one for the port)
  int window = 0;                 // the energy's window W [samples] (0: from the start)
  int in_flight = 2;              // commanded dissipations not yet measured [samples]
  double smoothing = 1;           // the damper's velocity filter weight 1 - exp(-2 pi f T) [1]
  double observer_gain = 1;       // the observer's matched low-pass weight [1]
  double sensor_pole = 0;         // the F/T sensor's filter pole, undone by the observer [1]
  double energy_margin = 0;       // [J]
  bool bias_margin = true;        // the sensor bias times the net travel is allowed on top
  bool has_resolution = false;    // the encoders' quantisation enters the drift bound
  std::vector<bool> mask;         // the port's task rows (n)
  Eigen::VectorXd limit;          // the damping's limit [N s/m, N m s/rad] (n)
  Eigen::VectorXd bias_bound;     // the sensor's bias bound [N, N m] (n)
  Eigen::VectorXd resolution;     // the encoders' resolution [rad] (n_ind; zeros without)
};

// KalmanAcceleration.kernel_params: the steady-state filter of [q, v, a] per joint.
struct ObserverParams {
  Eigen::Matrix3d F = Eigen::Matrix3d::Identity();  // the transition over a period [1, s, s^2]
  RowMatrix gain;                                    // the Kalman gain per joint [1, 1/s, 1/s^2] (n, 3)
};

// KalmanAcceleration.kernel_state: started (its x is None in Python when not), x (n, 3)
// [rad, rad/s, rad/s^2].
struct ObserverState {
  bool started = false;
  RowMatrix x;
};

// DriveCompensation.kernel_params: tau_demand = (tau + c tanh(v / v_c) + b v) / G per joint.
struct CompensationParams {
  Eigen::VectorXd gain;     // G [1] (n)
  Eigen::VectorXd coulomb;  // c [N m] (n)
  Eigen::VectorXd viscous;  // b [N m s/rad] (n)
  double velocity = 1;      // v_c [rad/s]
};

// PassivityLayer.apply and _bound_step (haptic_pin/passivity.py's docstring has the method): n task
// rows, n_ind joints, m energy columns (n per axis, 1 for the port), W the window [samples].
struct Passivity {
  bool on = false;
  // constants (PassivityLayer.__init__)
  bool per_axis = false, bias_margin = true, has_resolution = false;
  int n = 0, n_ind = 0, m = 0, window = 0, in_flight_samples = 2;
  double period = 0, smoothing = 1, observer_gain = 1, sensor_pole = 0, energy_margin = 0;
  std::vector<char> mask;
  Eigen::VectorXd limit, bias_bound, resolution;
  // state (None in Python: the flags false)
  bool started = false, has_image = false, has_rings = false;
  long tick = 0;
  Eigen::VectorXd q, q_filtered, y, f, v_filtered, energy, displacement;
  Eigen::MatrixXd in_flight;                          // (in_flight_samples, m)
  RowMatrix image, image_first, variation;            // (m, n_ind)
  RowMatrix power_ring, displacement_ring;            // (W, m), (W, n)
  RowMatrix variation_ring, image_ring;               // (W m, n_ind): W blocks of (m, n_ind)
  // what the last sample left (the run's record)
  Eigen::VectorXd expected, bias_term, added, alpha;  // (m), (m), (n), (n)
  double bound = 0, margin = 0, shortfall = 0;

  // The layer's constants (on: given; off: nullptr).
  void load(const PassivityParams *params, int n_task, int joints);
  void reset();
  // The wrench to render (n) into out: `wrench` plus the damping, from the last reading
  // f_sensor (n), the task Jacobian at the encoders' angles (n, n_ind) and those angles (n_ind).
  void apply(const Eigen::VectorXd &wrench, const Eigen::VectorXd &f_sensor, const Eigen::Ref<const RowMatrix> &jac,
             const Eigen::VectorXd &q_ind, Eigen::VectorXd &out);
  // Per-row energies (n) as the observer's columns (m): zero off the port, summed for the port.
  void columns(const Eigen::VectorXd &rows, Eigen::VectorXd &out) const;
  // A record row: energy (m), expected (m), bound, shortfall, margin, added (n).
  int record_width() const { return 2 * m + 3 + n; }
  void record(double *row) const;
  ElementArrays state() const;
  void set_state(const ElementArrays &s);

 private:
  void bound_step(const Eigen::Ref<const RowMatrix> &jac);
  // work (sized by load)
  Eigen::VectorXd f_hat_, f_obs_, qf_new_, dq_, dx_obs_, dx_, f_port_, rows_, power_, margin_, deficit_, dissipation_,
      displacement_work_, in_flight_sum_;
  RowMatrix image_new_, variation_use_, first_use_, bound_terms_;
};

// KalmanAcceleration.update: the steady-state Kalman filter of [q, v, a] per joint (F (3, 3), the
// gain (n, 3) from Python's Riccati solution); its state x (n, 3) [rad, rad/s, rad/s^2].
struct AccelerationObserver {
  bool on = false, started = false;
  Eigen::Matrix3d F;
  RowMatrix gain, x, predicted;

  void load(const ObserverParams *params, int joints);  // (off: nullptr)
  void reset() { started = false; }
  // One sample of the encoders' angles (n) in, the acceleration estimate (n) into a.
  void update(const Eigen::VectorXd &q_meas, Eigen::VectorXd &a);
  ObserverState state() const { return {started, x}; }
  void set_state(const ObserverState &s);
};

// DriveCompensation: tau_demand = (tau + c tanh(v / v_c) + b v) / G per joint, in place.
struct DriveCompensation {
  bool on = false;
  Eigen::VectorXd gain, coulomb, viscous;
  double velocity = 1;

  void load(const CompensationParams *params, int joints);  // (off: nullptr)
  void apply(Eigen::VectorXd &tau, const Eigen::VectorXd &v_ind) const;
};

}  // namespace haptic
