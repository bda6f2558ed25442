// The law's elements for the compiled loop (src/law_elements.hpp): each function names the
// Python it follows, line for line.

#include "law_elements.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace haptic {

namespace {

using Eigen::Index;
using Eigen::VectorXd;

const std::vector<double> &entry(const ElementArrays &arrays, const std::string &key, size_t size) {
  return array_entry(arrays, key, size);
}

std::vector<double> list(const double *x, Index n) { return std::vector<double>(x, x + n); }
std::vector<double> list(const VectorXd &x) { return list(x.data(), x.size()); }
std::vector<double> list(const RowMatrix &x) { return list(x.data(), x.size()); }
std::vector<double> flag(bool x) { return {x ? 1.0 : 0.0}; }

void take(const ElementArrays &s, const std::string &key, VectorXd &x) {
  const std::vector<double> &v = entry(s, key, size_t(x.size()));
  x = Eigen::Map<const VectorXd>(v.data(), x.size());
}
void take(const ElementArrays &s, const std::string &key, RowMatrix &x) {
  const std::vector<double> &v = entry(s, key, size_t(x.size()));
  x = Eigen::Map<const RowMatrix>(v.data(), x.rows(), x.cols());
}
bool take_flag(const ElementArrays &s, const std::string &key) { return entry(s, key, 1)[0] != 0.0; }

// pairwise_sum of numpy/_core/src/umath/loops_utils.h.src (blocks of 128)
double pairwise(const double *x, Index n) {
  if (n < 8) {
    double res = 0.0;
    for (Index i = 0; i < n; ++i) res += x[i];
    return res;
  }
  if (n <= 128) {
    double r[8];
    for (int j = 0; j < 8; ++j) r[j] = x[j];
    Index i = 8;
    for (; i < n - (n % 8); i += 8)
      for (int j = 0; j < 8; ++j) r[j] += x[i + j];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < n; ++i) res += x[i];
    return res;
  }
  Index half = n / 2;
  half -= half % 8;
  return pairwise(x, half) + pairwise(x + half, n - half);
}

}  // namespace

const std::vector<double> &array_entry(const ElementArrays &arrays, const std::string &key, size_t size) {
  const auto it = arrays.find(key);
  if (it == arrays.end()) throw std::invalid_argument("missing array " + key);
  if (it->second.size() != size)
    throw std::invalid_argument(key + ": expected " + std::to_string(size) + " entries, got " +
                                std::to_string(it->second.size()));
  return it->second;
}

double scalar_entry(const ElementScalars &scalars, const std::string &key) {
  const auto it = scalars.find(key);
  if (it == scalars.end()) throw std::invalid_argument("missing scalar " + key);
  return it->second;
}

double sum_like_numpy(const double *x, Index n) { return pairwise(x, n); }

// ------------------------------------------------------------------ Passivity
static void need_size(Index got, Index expected, const char *name) {
  if (got != expected)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(expected) + " entries, got " +
                                std::to_string(got));
}

void Passivity::load(const PassivityParams *params, int n_task, int joints) {
  on = params != nullptr;
  n = n_task, n_ind = joints;
  if (!on) return;
  const PassivityParams &p = *params;
  period = p.period, per_axis = p.per_axis, window = p.window, in_flight_samples = p.in_flight;
  smoothing = p.smoothing, observer_gain = p.observer_gain, sensor_pole = p.sensor_pole;
  energy_margin = p.energy_margin, bias_margin = p.bias_margin, has_resolution = p.has_resolution;
  if (!(period > 0.0) || window < 0 || in_flight_samples < 1) throw std::invalid_argument("bad passivity constants");
  need_size(Index(p.mask.size()), n, "PassivityParams.mask");
  need_size(p.limit.size(), n, "PassivityParams.limit");
  need_size(p.bias_bound.size(), n, "PassivityParams.bias_bound");
  need_size(p.resolution.size(), n_ind, "PassivityParams.resolution");
  mask.assign(p.mask.begin(), p.mask.end());
  limit = p.limit, bias_bound = p.bias_bound, resolution = p.resolution;
  m = per_axis ? n : 1;
  for (VectorXd *x : {&f_hat_, &f_obs_, &dx_obs_, &dx_, &f_port_, &rows_, &displacement_work_}) x->setZero(n);
  for (VectorXd *x : {&qf_new_, &dq_}) x->setZero(n_ind);
  for (VectorXd *x : {&power_, &margin_, &deficit_, &dissipation_, &in_flight_sum_}) x->setZero(m);
  for (RowMatrix *x : {&image_new_, &variation_use_, &first_use_, &bound_terms_}) x->setZero(m, n_ind);
  reset();
}

// PassivityLayer.reset
void Passivity::reset() {
  if (!on) return;
  energy.setZero(m), expected.setZero(m), bias_term.setZero(m);
  bound = 0.0, margin = energy_margin, shortfall = 0.0;
  added.setZero(n), alpha.setZero(n);
  started = has_image = has_rings = false;
  q.setZero(n_ind), q_filtered.setZero(n_ind), y.setZero(n), f.setZero(n);
  v_filtered.setZero(n), displacement.setZero(n);
  in_flight.setZero(in_flight_samples, m);
  image.setZero(m, n_ind), image_first.setZero(m, n_ind), variation.setZero(m, n_ind);
  tick = 0;
  power_ring.setZero(window, m), displacement_ring.setZero(window, n);
  variation_ring.setZero(Index(window) * m, n_ind), image_ring.setZero(Index(window) * m, n_ind);
}

// PassivityLayer.columns
void Passivity::columns(const VectorXd &rows, VectorXd &out) const {
  if (per_axis) {
    for (int i = 0; i < n; ++i) out[i] = mask[i] ? rows[i] : 0.0;
    return;
  }
  double sum = 0.0;  // (np.where(mask, rows, 0.0).sum(): n < 8 terms, in order)
  double masked[64];
  if (n <= 64) {
    for (int i = 0; i < n; ++i) masked[i] = mask[i] ? rows[i] : 0.0;
    sum = sum_like_numpy(masked, n);
  } else {
    for (int i = 0; i < n; ++i) sum += mask[i] ? rows[i] : 0.0;
  }
  out[0] = sum;
}

// PassivityLayer.apply
void Passivity::apply(const VectorXd &wrench, const VectorXd &f_sensor, const Eigen::Ref<const RowMatrix> &jac,
                      const VectorXd &q_ind, VectorXd &out) {
  const double T = period;
  if (!started) {  // the first sample: the observer starts here
    q = q_ind, q_filtered = q_ind, y = f_sensor, f = f_sensor;
    started = true;
  }
  if (sensor_pole != 0.0) {  // the sensor's filter undone: y[n] = a y[n-1] + (1 - a) F[n]
    const double a = sensor_pole;
    for (int i = 0; i < n; ++i) f_hat_[i] = (f_sensor[i] - a * y[i]) / (1.0 - a);
  } else {
    f_hat_ = f_sensor;
  }
  const double b = observer_gain;  // the matched low-pass, on the wrench and the angles alike
  for (int i = 0; i < n; ++i) f_obs_[i] = f[i] + b * (f_hat_[i] - f[i]);
  for (int j = 0; j < n_ind; ++j) {
    qf_new_[j] = q_filtered[j] + b * (q_ind[j] - q_filtered[j]);
    dq_[j] = qf_new_[j] - q_filtered[j];
  }
  dx_obs_.noalias() = jac * dq_;
  for (int i = 0; i < n; ++i) {
    if (!mask[i]) dx_obs_[i] = 0.0;
    f_port_[i] = mask[i] ? f_obs_[i] : 0.0;
    rows_[i] = -f_port_[i] * dx_obs_[i] / T;  // into the device [W]
  }
  columns(rows_, power_);
  for (int j = 0; j < n_ind; ++j) dq_[j] = q_ind[j] - q[j];
  dx_.noalias() = jac * dq_;  // the damper's displacement
  for (int i = 0; i < n; ++i)
    if (!mask[i]) dx_[i] = 0.0;
  q = q_ind, q_filtered = qf_new_, y = f_sensor, f = f_obs_;
  bound_step(jac);
  for (int i = 0; i < n; ++i) v_filtered[i] = v_filtered[i] + smoothing * (dx_[i] / T - v_filtered[i]);
  if (window) {
    const Index i = tick % window;
    for (int c = 0; c < m; ++c) {
      energy[c] = energy[c] - T * power_ring(i, c);
      power_ring(i, c) = power_[c];
    }
  }
  for (int c = 0; c < m; ++c) energy[c] = energy[c] + T * power_[c];
  in_flight_sum_ = in_flight.row(0).transpose();  // (sum(axis=0): row by row, in order)
  for (int r = 1; r < in_flight_samples; ++r) in_flight_sum_ += in_flight.row(r).transpose();
  for (int c = 0; c < m; ++c) {
    expected[c] = energy[c] + in_flight_sum_[c];
    margin_[c] = energy_margin + (bias_margin ? bias_term[c] : 0.0);
    deficit_[c] = -(expected[c] + margin_[c]);  // > 0: to dissipate
  }
  alpha.setZero();
  if (per_axis) {
    for (int i = 0; i < n; ++i) {
      const double v = v_filtered[i];
      if (deficit_[i] > 0 && std::abs(v) > 1e-9) alpha[i] = std::min(deficit_[i] / (T * (v * v)), limit[i]);
      dissipation_[i] = T * alpha[i] * (v * v);
    }
  } else {
    double speed2 = 0.0;  // (v_f @ v_f: a dot of < 8 terms, in order)
    for (int i = 0; i < n; ++i) speed2 += v_filtered[i] * v_filtered[i];
    if (deficit_[0] > 0 && speed2 > 1e-18)
      for (int i = 0; i < n; ++i) alpha[i] = std::min(deficit_[0] / (T * speed2), limit[i]);
    double damped = 0.0;
    for (int i = 0; i < n; ++i) damped += alpha[i] * (v_filtered[i] * v_filtered[i]);
    dissipation_[0] = T * damped;
  }
  in_flight.row(tick % in_flight_samples) = dissipation_.transpose();
  ++tick;
  margin = bias_margin ? sum_like_numpy(margin_.data(), m) : energy_margin;
  shortfall = 0.0;
  for (int c = 0; c < m; ++c) {
    expected[c] = expected[c] + dissipation_[c];
    // unclipped, the dissipation equals the deficit (to rounding): what is left is the shortfall
    const double left = std::max(deficit_[c] - dissipation_[c], 0.0);
    margin_[c] = left > 1e-9 * std::max(deficit_[c], 0.0) ? left : 0.0;  // (reused)
  }
  shortfall = sum_like_numpy(margin_.data(), m);
  for (int i = 0; i < n; ++i) added[i] = -alpha[i] * v_filtered[i];
  out = wrench + added;
}

// PassivityLayer._bound_step with dx_obs_ (the observer's displacement) and f_port_ (its wrench on
// the port rows), the task Jacobian (n, n_ind).
void Passivity::bound_step(const Eigen::Ref<const RowMatrix> &jac) {
  displacement += dx_obs_;
  displacement_work_ = displacement;
  const bool quantised = has_resolution && tick > 0;  // (the first sample only starts)
  if (quantised) {
    // each port row's wrench per joint (n, n_ind), or their sum (1, n_ind): sum(axis=0), in order
    if (per_axis) {
      for (int r = 0; r < n; ++r)
        for (int j = 0; j < n_ind; ++j) image_new_(r, j) = f_port_[r] * jac(r, j);
    } else {
      for (int j = 0; j < n_ind; ++j) {
        double sum = f_port_[0] * jac(0, j);
        for (int r = 1; r < n; ++r) sum += f_port_[r] * jac(r, j);
        image_new_(0, j) = sum;
      }
    }
    if (has_image)
      for (int r = 0; r < m; ++r)
        for (int j = 0; j < n_ind; ++j) variation(r, j) = variation(r, j) + std::abs(image_new_(r, j) - image(r, j));
    else
      image_first = image_new_.cwiseAbs(), variation.setZero();  // C[1]: the by-parts sum starts here
    image = image_new_;
    has_image = true;
  }
  const RowMatrix *variation_now = &variation, *first_now = &image_first;
  if (window) {  // the same bound over the window, from the values W samples ago
    const Index i = tick % window;
    displacement_work_ -= displacement_ring.row(i).transpose();
    displacement_ring.row(i) = displacement.transpose();
    if (quantised) {
      if (!has_rings) {
        variation_ring.setZero();
        for (int w = 0; w < window; ++w) image_ring.middleRows(Index(w) * m, m) = image_first;
        has_rings = true;
      }
      if (tick >= window) {  // (|C[n-W]| + TV[n] - TV[n-W] >= its value at n-W+1)
        variation_use_ = variation - variation_ring.middleRows(i * m, m);
        first_use_ = image_ring.middleRows(i * m, m);
        variation_now = &variation_use_, first_now = &first_use_;
      }
      variation_ring.middleRows(i * m, m) = variation;
      image_ring.middleRows(i * m, m) = image.cwiseAbs();
    }
  }
  for (int k = 0; k < n; ++k) rows_[k] = bias_bound[k] * std::abs(displacement_work_[k]);
  columns(rows_, bias_term);
  bound = sum_like_numpy(bias_term.data(), m);
  if (quantised) {
    for (int r = 0; r < m; ++r)
      for (int j = 0; j < n_ind; ++j)
        bound_terms_(r, j) =
            (0.5 * resolution[j]) * (std::abs(image(r, j)) + (*first_now)(r, j) + (*variation_now)(r, j));
    bound += sum_like_numpy(bound_terms_.data(), bound_terms_.size());
  }
}

void Passivity::record(double *row) const {
  Eigen::Map<VectorXd>(row, m) = energy;
  Eigen::Map<VectorXd>(row + m, m) = expected;
  row[2 * m] = bound, row[2 * m + 1] = shortfall, row[2 * m + 2] = margin;
  Eigen::Map<VectorXd>(row + 2 * m + 3, n) = added;
}

ElementArrays Passivity::state() const {
  return {{"started", flag(started)},
          {"q", list(q)},
          {"q_filtered", list(q_filtered)},
          {"y", list(y)},
          {"f", list(f)},
          {"v_filtered", list(v_filtered)},
          {"energy", list(energy)},
          {"expected", list(expected)},
          {"displacement", list(displacement)},
          {"in_flight", list(RowMatrix(in_flight))},
          {"tick", {double(tick)}},
          {"has_image", flag(has_image)},
          {"image", list(image)},
          {"image_first", list(image_first)},
          {"variation", list(variation)},
          {"power_ring", list(power_ring)},
          {"displacement_ring", list(displacement_ring)},
          {"has_rings", flag(has_rings)},
          {"variation_ring", list(variation_ring)},
          {"image_ring", list(image_ring)},
          {"bias_term", list(bias_term)},
          {"added", list(added)},
          {"alpha", list(alpha)},
          {"bound", {bound}},
          {"margin", {margin}},
          {"shortfall", {shortfall}}};
}

void Passivity::set_state(const ElementArrays &s) {
  started = take_flag(s, "started"), has_image = take_flag(s, "has_image"), has_rings = take_flag(s, "has_rings");
  for (auto [key, x] : {std::pair<const char *, VectorXd *>{"q", &q}, {"q_filtered", &q_filtered}, {"y", &y},
                        {"f", &f}, {"v_filtered", &v_filtered}, {"energy", &energy}, {"expected", &expected},
                        {"displacement", &displacement}, {"bias_term", &bias_term}, {"added", &added},
                        {"alpha", &alpha}})
    take(s, key, *x);
  RowMatrix flight(in_flight.rows(), in_flight.cols());
  take(s, "in_flight", flight);
  in_flight = flight;
  for (auto [key, x] : {std::pair<const char *, RowMatrix *>{"image", &image}, {"image_first", &image_first},
                        {"variation", &variation}, {"power_ring", &power_ring},
                        {"displacement_ring", &displacement_ring}, {"variation_ring", &variation_ring},
                        {"image_ring", &image_ring}})
    take(s, key, *x);
  tick = long(entry(s, "tick", 1)[0]);
  bound = entry(s, "bound", 1)[0], margin = entry(s, "margin", 1)[0], shortfall = entry(s, "shortfall", 1)[0];
}

// ------------------------------------------------------------------ AccelerationObserver
void AccelerationObserver::load(const ObserverParams *params, int joints) {
  on = params != nullptr;
  if (!on) return;
  need_size(params->gain.rows(), joints, "ObserverParams.gain rows");
  need_size(params->gain.cols(), 3, "ObserverParams.gain columns");
  F = params->F, gain = params->gain;
  x.setZero(joints, 3), predicted.setZero(joints, 3);
  started = false;
}

// KalmanAcceleration.update: predicted = x F^T (each a dot of three, in order), then the innovation
void AccelerationObserver::update(const VectorXd &q_meas, VectorXd &a) {
  const Index n = gain.rows();
  if (!started) {  // start at rest at the first reading
    x.col(0) = q_meas, x.col(1).setZero(), x.col(2).setZero();
    started = true;
    a = x.col(2);
    return;
  }
  for (Index i = 0; i < n; ++i)
    for (int j = 0; j < 3; ++j) predicted(i, j) = x(i, 0) * F(j, 0) + x(i, 1) * F(j, 1) + x(i, 2) * F(j, 2);
  for (Index i = 0; i < n; ++i) {
    const double innovation = q_meas[i] - predicted(i, 0);
    for (int j = 0; j < 3; ++j) x(i, j) = predicted(i, j) + gain(i, j) * innovation;
  }
  a = x.col(2);
}

void AccelerationObserver::set_state(const ObserverState &s) {
  need_size(s.x.rows(), x.rows(), "ObserverState.x rows");
  need_size(s.x.cols(), 3, "ObserverState.x columns");
  started = s.started;
  x = s.x;
}

// ------------------------------------------------------------------ DriveCompensation
void DriveCompensation::load(const CompensationParams *params, int joints) {
  on = params != nullptr;
  if (!on) return;
  need_size(params->gain.size(), joints, "CompensationParams.gain");
  need_size(params->coulomb.size(), joints, "CompensationParams.coulomb");
  need_size(params->viscous.size(), joints, "CompensationParams.viscous");
  velocity = params->velocity, gain = params->gain, coulomb = params->coulomb, viscous = params->viscous;
}

// DriveCompensation.__call__: (tau + (c tanh(v / v_c) + b v)) / G
void DriveCompensation::apply(VectorXd &tau, const VectorXd &v_ind) const {
  for (Index i = 0; i < tau.size(); ++i)
    tau[i] = (tau[i] + (coulomb[i] * std::tanh(v_ind[i] / velocity) + viscous[i] * v_ind[i])) / gain[i];
}

}  // namespace haptic
