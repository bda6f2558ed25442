/* A test device for haptic run's plugin interface (tests/test_device.py): a device held still.
 * Its sample of period k, at t_k, has the angles given and a zero wrench; it keeps what the loop
 * did to it and writes that to a file at close. Options (args, "key=value;..."): mechanism,
 * joints, axes (comma-separated), q (the angles [rad]), rate [Hz], limit [N m] (every joint),
 * silent_after=K (no sample from period K on: read waits to its deadline), slow_write_us=U (each
 * write takes U us), log=PATH. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "haptic_device.h"

typedef struct {
  double q[HAPTIC_MAX_JOINTS];
  int n, m;
  int64_t t0, period, silent_after, slow_write_ns, enabled_at, disabled_at, last_read, last_index, writes;
  double last_tau[HAPTIC_MAX_JOINTS];
  char log[256];
} still;

static int64_t now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

static void sleep_until(int64_t t) {
  struct timespec ts = {(time_t)(t / 1000000000), (long)(t % 1000000000)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
  }
}

static int start(void *self, int64_t t0, int64_t period) {
  still *s = self;
  s->t0 = t0, s->period = period;
  return HAPTIC_OK;
}
static int enable(void *self) {
  still *s = self;
  s->enabled_at = s->last_read;
  return HAPTIC_OK;
}
static int disable(void *self) {
  still *s = self;
  s->disabled_at = s->last_read;
  return HAPTIC_OK;
}
static int read_sample(void *self, uint64_t index, int64_t deadline, haptic_sample *out) {
  still *s = self;
  if (s->silent_after >= 0 && (int64_t)index >= s->silent_after) {
    sleep_until(deadline);
    return HAPTIC_TIMEOUT;
  }
  const int64_t instant = s->t0 + (int64_t)index * s->period;
  sleep_until(instant);
  memset(out, 0, sizeof(*out));
  out->index = index, out->stamp_ns = instant, out->flags = HAPTIC_HAS_WRENCH;
  memcpy(out->q, s->q, sizeof(s->q));
  s->last_read = (int64_t)index;
  return HAPTIC_OK;
}
static int write_command(void *self, const haptic_command *command) {
  still *s = self;
  if (s->slow_write_ns > 0) sleep_until(now_ns() + s->slow_write_ns);
  s->last_index = (int64_t)command->index, s->writes += 1;
  memcpy(s->last_tau, command->tau, sizeof(s->last_tau));
  return HAPTIC_OK;
}
static void close_device(void *self) {
  still *s = self;
  if (s->log[0]) {
    FILE *f = fopen(s->log, "w");
    if (f) {
      fprintf(f, "enabled_at %lld\ndisabled_at %lld\nlast_index %lld\nwrites %lld\nlast_tau", (long long)s->enabled_at,
              (long long)s->disabled_at, (long long)s->last_index, (long long)s->writes);
      for (int i = 0; i < s->n; ++i) fprintf(f, " %.17g", s->last_tau[i]);
      fprintf(f, "\n");
      fclose(f);
    }
  }
  free(s);
}

static int count_items(const char *list) {
  int n = *list ? 1 : 0;
  for (; *list; ++list) n += *list == ',';
  return n;
}

int haptic_device_open(const char *args, haptic_device_info *info, haptic_device *device) {
  still *s = calloc(1, sizeof(still));
  if (!s) return HAPTIC_FAILED;
  memset(info, 0, sizeof(*info));
  strcpy(info->name, "still");
  info->max_rate = 1000.0, info->command_window = 0.5, info->measures = HAPTIC_HAS_WRENCH;
  s->silent_after = -1, s->enabled_at = s->disabled_at = s->last_index = -1;
  double limit = INFINITY;
  char buffer[2048];
  snprintf(buffer, sizeof(buffer), "%s", args);
  for (char *item = strtok(buffer, ";"); item; item = strtok(NULL, ";")) {
    char *value = strchr(item, '=');
    if (!value) continue;
    *value++ = '\0';
    if (!strcmp(item, "mechanism")) snprintf(info->mechanism, sizeof(info->mechanism), "%s", value);
    else if (!strcmp(item, "joints")) snprintf(info->joints, sizeof(info->joints), "%s", value);
    else if (!strcmp(item, "axes")) snprintf(info->task_axes, sizeof(info->task_axes), "%s", value);
    else if (!strcmp(item, "rate")) info->max_rate = strtod(value, NULL);
    else if (!strcmp(item, "limit")) limit = strtod(value, NULL);
    else if (!strcmp(item, "silent_after")) s->silent_after = strtoll(value, NULL, 10);
    else if (!strcmp(item, "slow_write_us")) s->slow_write_ns = 1000 * strtoll(value, NULL, 10);
    else if (!strcmp(item, "log")) snprintf(s->log, sizeof(s->log), "%s", value);
    else if (!strcmp(item, "q")) {
      char *end = value;
      for (int i = 0; i < HAPTIC_MAX_JOINTS && *end; ++i) {
        s->q[i] = strtod(end, &end);
        if (*end == ',') ++end;
      }
    } else {
      snprintf(info->error, sizeof(info->error), "unknown option %s", item);
      free(s);
      return HAPTIC_FAILED;
    }
  }
  s->n = info->n_joints = count_items(info->joints);
  s->m = info->n_task = count_items(info->task_axes);
  for (int i = 0; i < HAPTIC_MAX_JOINTS; ++i) info->torque_limit[i] = limit;
  device->abi = HAPTIC_DEVICE_ABI, device->self = s;
  device->start = start, device->enable = enable, device->disable = disable;
  device->read = read_sample, device->write = write_command, device->close = close_device;
  return HAPTIC_OK;
}
