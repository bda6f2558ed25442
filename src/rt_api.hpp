// The seam of the real-time split (src/rt.cpp runs it, src/loop.cpp implements it): the law side
// of the coupled loop (the encoders' filters on the angles a device reports, the law, the torque
// demand) and its device side (the true device, the encoders' quantisation, the drives with their
// saturation and true gains, the delay line, friction, hand, environment, sensor), each a
// separate object, so that they can run in two processes over a device interface
// (haptic_pin/include/haptic_device.h). Stepped in lockstep they are the CoupledLoop's period.
#pragma once

#include <cstdint>

#include "haptic_device.h"

namespace haptic {

// The law tick: one sample of the device in, the joint torque demand [N m] (n) out.
class LawApi {
 public:
  virtual ~LawApi() = default;
  virtual int law_n_ind() const = 0;
  virtual int law_n_task() const = 0;
  // status 0, or the loop's failure (1: the controller's model cannot close at these angles)
  virtual int law_tick(const haptic_sample &sample, double *tau_demand) = 0;
};

// The device step: a simulated device over one period with a demand held.
class DeviceModelApi {
 public:
  virtual ~DeviceModelApi() = default;
  virtual int model_n_ind() const = 0;
  virtual int model_n_task() const = 0;
  virtual int64_t model_periods() const = 0;  // how many periods its session has
  virtual int model_row_width() const = 0;    // doubles per record row (its truth of a period)
  // the sample of period 0 (the start: no F/T reading yet)
  virtual void model_initial(haptic_sample &sample) = 0;
  // period k with the demand (n) held: the sample of period k + 1 into `next`, the truth of
  // period k into `row` (model_row_width doubles); status 0 or the loop's failure (2, 3, 4)
  virtual int model_step(int64_t k, const double *tau_demand, haptic_sample &next, double *row) = 0;
};

}  // namespace haptic
