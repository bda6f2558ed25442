/* haptic_device.h: what a haptic device offers the real-time loop of `haptic run`, each period.
 *
 * A device adapter (the simulated device, the log device, a driver of a real device written
 * against its SDK) fills one `haptic_device` table of functions; the loop calls them from its
 * real-time thread, in this order:
 *
 *   start(t0, T)          the device's clock: period k begins at t_k = t0 + k T (CLOCK_MONOTONIC, ns)
 *   enable()              the drives may apply torque from now on
 *   per period k:  read(k, deadline) -> sample of the instant t_k; write(command k)
 *   (on any stop) write(zero torque), then disable()
 *   close()               (from Python, after the run)
 *
 * Units and frames (SI throughout):
 *   q [rad], v [rad/s], a [rad/s^2]: the independent joints, in the order of `info.joints`
 *     (joint side: a motor's angle divided by its drive ratio), the angles the encoders read
 *     (quantised by their counts: an adapter that reads counts converts them with its resolution).
 *   wrench: the F/T reading on the task rows of `info.task_axes` [N on translation rows, N m on
 *     rotation rows]: forces along world axes, torques about the tool frame's axes, as
 *     haptic_pin.taskspace.TaskSpace defines the rows (the paper's device: x, y, X', Y', Z').
 *   tau [N m]: the joint-side torque demand of each independent joint. The drives turn it into a
 *     current with their nominal constants, i = tau / (N K_T) (an SDK that takes currents or
 *     motor torques: the adapter divides by N K_T, or by N), and may clip it at `torque_limit`.
 *
 * Threads: every function except close() is called from the loop's real-time thread only, and
 * must not block longer than asked (read: until `deadline`), allocate, or take locks another
 * thread can hold for long. A real-time adapter keeps its buffers preallocated.
 *
 * A plugin (`haptic run --device plugin:PATH.so[:ARGS]`) is a shared library exporting
 *   int haptic_device_open(const char *args, haptic_device_info *info, haptic_device *device);
 * which fills both structs (abi = HAPTIC_DEVICE_ABI) and returns HAPTIC_OK, or another status
 * with a message in info->error. docs/guide/realtime.md shows one written against a vendor SDK.
 */
#ifndef HAPTIC_DEVICE_H
#define HAPTIC_DEVICE_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define HAPTIC_DEVICE_ABI 1
#define HAPTIC_MAX_JOINTS 12
#define HAPTIC_MAX_TASK 6

/* sample flags (and info.measures: what the device can report) */
#define HAPTIC_HAS_VELOCITY 1u     /* v holds the joint velocities */
#define HAPTIC_HAS_ACCELERATION 2u /* a holds the joint accelerations */
#define HAPTIC_HAS_WRENCH 4u       /* wrench holds an F/T reading */
#define HAPTIC_SATURATED 8u        /* a drive clipped the last command at its current limit */
#define HAPTIC_FAULT 16u           /* the device failed (no further samples) */

/* statuses */
#define HAPTIC_OK 0
#define HAPTIC_TIMEOUT 1 /* read: no sample of that period before the deadline */
#define HAPTIC_CLOSED 2  /* the device ended (a log at its end, a device process gone) */
#define HAPTIC_FAILED 3  /* the device reports a fault */

typedef struct {
  char name[64];           /* the adapter: "simulated", "log", a device's model name */
  char mechanism[128];     /* the mechanism it is (the URDF's robot name) */
  char joints[512];        /* the independent joints' names, comma-separated, the order of q and tau */
  char task_axes[128];     /* the wrench's rows, comma-separated (e.g. "x,y,rx,ry,rz") */
  char error[256];         /* why haptic_device_open failed */
  int32_t n_joints;        /* <= HAPTIC_MAX_JOINTS */
  int32_t n_task;          /* <= HAPTIC_MAX_TASK */
  double max_rate;         /* the highest control rate the device follows [Hz] */
  double command_window;   /* a command must be written within this fraction of the period after
                              its period began (0 < w <= 1); later, the device holds the last one */
  double torque_limit[HAPTIC_MAX_JOINTS]; /* the largest demand the drives follow [N m] (inf: none) */
  uint32_t measures;       /* HAPTIC_HAS_VELOCITY | HAPTIC_HAS_ACCELERATION | HAPTIC_HAS_WRENCH */
} haptic_device_info;

typedef struct {
  uint64_t index;   /* the period k whose instant t_k the sample is of */
  int64_t stamp_ns; /* when it was measured, CLOCK_MONOTONIC [ns] */
  uint32_t flags;   /* HAPTIC_HAS_*, HAPTIC_SATURATED, HAPTIC_FAULT */
  uint32_t reserved;
  double q[HAPTIC_MAX_JOINTS];
  double v[HAPTIC_MAX_JOINTS];
  double a[HAPTIC_MAX_JOINTS];
  double wrench[HAPTIC_MAX_TASK];
} haptic_sample;

typedef struct {
  uint64_t index;   /* the period k it is computed for (from sample k) */
  int64_t stamp_ns; /* when it was written, CLOCK_MONOTONIC [ns] */
  double tau[HAPTIC_MAX_JOINTS];
} haptic_command;

typedef struct {
  uint32_t abi;     /* HAPTIC_DEVICE_ABI */
  void *self;       /* the adapter's state, passed back to every call */
  int (*start)(void *self, int64_t t0_ns, int64_t period_ns);
  int (*enable)(void *self);
  int (*disable)(void *self);
  /* the sample of period `index` or a later one, waiting until `deadline_ns` (CLOCK_MONOTONIC) */
  int (*read)(void *self, uint64_t index, int64_t deadline_ns, haptic_sample *out);
  int (*write)(void *self, const haptic_command *command);
  void (*close)(void *self);
} haptic_device;

typedef int (*haptic_device_open_fn)(const char *args, haptic_device_info *info, haptic_device *device);

#ifdef __cplusplus
}
#endif

#endif /* HAPTIC_DEVICE_H */
