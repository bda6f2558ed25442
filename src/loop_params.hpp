// The compiled coupled loop's parameters (src/loop.cpp), one struct per element with named fields,
// each built by its Python element's own ``kernel_params()`` (bound in src/loop.cpp as
// haptic_pin._kernel.<Name>Params) — no string-keyed dicts or positional flags across the
// boundary. n: independent joints, m: task rows, n_lin: the task's translation rows. SI units
// (per field); sizes are checked when the loop is built (std::invalid_argument).
// The law's elements beyond the force loop (passivity layer, acceleration observer, torque
// compensation) have theirs in src/law_elements.hpp.
#pragma once

#include <vector>

#include <Eigen/Dense>

#include "chain_api.hpp"

namespace haptic {

// The loop itself (haptic_pin.simulation.coupled.CoupledLoop.kernel_params): the period, the
// physics' substeps, the command delay, the device's joint limits and the task rows' layout.
struct LoopParams {
  double period = 0;             // the control period T [s]
  int substeps = 1;              // RK4 steps per period [1]
  int delay = 0;                 // the drives' command delay [periods]
  Eigen::VectorXd lower, upper;  // the device's joint limits [rad] (n)
  std::vector<int> row_axes;     // per task row: -1 a translation, else the tool axis 0, 1, 2 it rotates about (m)
  RowMatrix translation_axes;    // the translation rows' world unit vectors [1] (n_lin, 3)
};

// The force law (ClosedLoopController / OpenLoopController.kernel_params): Eq. 12's PI(D) with
// anti-windup and the integral clamp, the sensor-bias observer, the inertia feed-forward.
struct LawParams {
  bool closed = false;                     // PI(D) on the reading (false: F_in = F_des, Eq. 9)
  bool anti_windup = true;                 // the integral holds while a drive saturates
  bool derivative = false;                 // the D term on (kd != 0)
  Eigen::VectorXd kp;                      // proportional gain [1] (m)
  Eigen::VectorXd ki;                      // integral gain [1/s] (m)
  Eigen::VectorXd kd;                      // derivative gain [s] (m)
  Eigen::VectorXd integral_limit;          // the integral's clamp [N, N m] (m)
  bool bias_observer = false;              // the sensor-bias observer (controller.bias_cutoff) on
  double bias_smoothing = 0;               // its smoothing 1 - exp(-2 pi f_b T) [1]
  bool acceleration_feedforward = false;   // inertia "full": the encoders' acceleration feeds M a
};

// The drives (Drives.kernel_params): current limit, gains, friction.
struct DriveParams {
  Eigen::VectorXd peak_demand;   // the torque demand at the current limit [N m] (n)
  Eigen::VectorXd demand_gain;   // applied torque per demanded torque (the true over the nominal gain) [1] (n)
  Eigen::VectorXd coulomb;       // Coulomb friction [N m] (n)
  Eigen::VectorXd viscous;       // viscous friction [N m s/rad] (n)
  double friction_velocity = 1;  // the tanh friction's velocity scale [rad/s]
  bool has_friction = false;     // any friction (else the friction step is skipped)
};

// The encoders and their filters (JointEstimator.kernel_params).
struct EncoderParams {
  bool exact = true;             // the true state passes through (no quantisation, no filter)
  bool quantised = true;         // angles quantised to the count grid
  bool partly_exact = false;     // some joints have no encoder counts (exact there)
  Eigen::VectorXd counts_per_rad;  // [count/rad] (n)
  Eigen::VectorXd rad_per_count;   // [rad/count] (n)
  Eigen::VectorXd resolution;      // one count [rad] (n; 0: exact joint)
  double alpha_v = 0, alpha_a = 0;  // the velocity / acceleration filters' poles exp(-2 pi f T) [1]
  double gain_v = 0, gain_a = 0;    // their weights of the raw difference (1 - alpha) / T [1/s]
};

// The F/T sensor (ForceSensor.kernel_params); its white noise is drawn in Python.
struct SensorParams {
  Eigen::VectorXd bias;  // constant bias [N, N m] (m)
  double alpha = 0;      // the low-pass pole exp(-2 pi f_s T) [1] (0: unfiltered)
};

// The hand beyond the sensor (Hand.kernel_params): a mass-spring-damper per task row.
struct HandParams {
  Eigen::VectorXd mass;       // [kg; kg m^2 on rotation rows] (m)
  Eigen::VectorXd stiffness;  // [N/m; N m/rad] (m)
  Eigen::VectorXd damping;    // [N s/m; N m s/rad] (m)
};

// The urethra path's closest-point geometry (UrethraPath.kernel_params): two lines joined by an
// arc in the world x-y plane (haptic_pin/path.py).
struct PathParams {
  double start_x = 0, start_y = 0;          // A, the first line's start [m]
  double first_x = 1, first_y = 0;          // the first line's unit direction [1]
  double second_x = 0, second_y = 0;        // the second line's start (after the arc) [m]
  double second_dx = 1, second_dy = 0;      // the second line's unit direction [1]
  double centre_x = 0, centre_y = 0;        // the arc's centre [m]
  double radius = 0;                        // the arc's radius, signed as the turn [m]
  double first_angle = 0;                   // the first line's tangent angle [rad]
  double turn = 0;                          // the arc's turn [rad]
  double arc_start = 0, arc_end = 0;        // the arc's arc lengths s1, s2 [m]
  double length = 0;                        // the path's total length [m]
  double second_angle = 0;                  // the second line's tangent angle [rad]
};

// The law's virtual environment F_des (VirtualEnvironment / VirtualWall / VirtualSphere.kernel_params).
enum class EnvironmentKind { urethra = 0, wall = 1, sphere = 2 };

struct EnvironmentParams {
  EnvironmentKind kind = EnvironmentKind::wall;
  // urethra (Eq. 8, the paper's task rows)
  Eigen::VectorXd stiffness;  // K_r [N/m, N m/rad] (m)
  Eigen::VectorXd damping;    // B_r [N s/m, N m s/rad] (m)
  PathParams path;
  // wall / sphere
  double contact_stiffness = 0;  // k [N/m]
  double contact_damping = 0;    // b [N s/m]
  bool bilateral = false;        // pulls outside too
  RowMatrix to_world;            // the tool point's world velocity from the task velocity [1] (3, m)
  RowMatrix to_task;             // a world force on the task rows [1] (m, 3)
  Eigen::Vector3d point = Eigen::Vector3d::Zero();   // the wall's point [m]
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ(); // its unit normal [1]
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // the sphere's centre [m]
  double sphere_radius = 0;                          // its radius [m]
};

// The loop's state as the Python CoupledLoop keeps it (CompiledLoop.pull / push / state_vector);
// the flags say what is None there.
struct LoopState {
  Eigen::VectorXd q, v, a;           // the device [rad, rad/s, rad/s^2] (n)
  bool estimator_started = false;    // the encoders' filters have a first sample
  Eigen::VectorXd estimator_q, estimator_v, estimator_a;  // their estimate (n)
  bool has_reading = false;          // the law has a reading
  Eigen::VectorXd reading;           // the sensor's last reading the law takes [N, N m] (m)
  bool sensor_started = false;       // the sensor's filter has a state
  Eigen::VectorXd sensor_state;      // its filter state [N, N m] (m)
  bool saturated = false;            // a drive hit its current limit at the last tick
  bool pending_primed = false;       // the delay line was filled by the first command
  RowMatrix pending;                 // the commands in the delay line, oldest first [N m] (delay, n)
};

// The force law's memory (ClosedLoopController.kernel_state): the integral, the previous error,
// the sensor-bias observer's estimate and the last F_in.
struct LawState {
  Eigen::VectorXd integral;           // [N, N m] (m)
  bool has_previous_error = false;
  Eigen::VectorXd previous_error;     // [N, N m] (m)
  Eigen::VectorXd bias;               // the bias estimate [N, N m] (m)
  bool has_last_f_in = false;
  Eigen::VectorXd last_f_in;          // [N, N m] (m)
};

}  // namespace haptic
