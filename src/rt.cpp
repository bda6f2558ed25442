// The real-time loop of `haptic run` (haptic_pin/realtime/) and its device adapters.
//
// - The device interface is the C table of haptic_pin/include/haptic_device.h. Adapters here: a
//   client of a device served over shared memory (ShmClient: the simulated device runs in its own
//   process, haptic_pin/device/simulated.py), a log replayed period by period (LogDevice), and a
//   plugin (PluginDevice: a shared library exporting haptic_device_open).
// - The transport: one POSIX shared-memory segment (ShmPort) holding the device's info, the last
//   sample and the last command (each a seqlock: one writer, any reader), futex words to wait on
//   (FUTEX_WAIT_BITSET: absolute CLOCK_MONOTONIC deadlines), and the simulated device's own record
//   of every period (its truth: the wrench on the hand, the torque it applied).
// - serve(): the simulated device's loop (the device process): period k begins at t_k = t0 + k T;
//   it takes the newest command written by t_k + w T (w the command window; later: it holds the
//   last one and counts the period late), steps the device over the period (src/rt_api.hpp's
//   DeviceModelApi) and publishes the sample of t_(k+1).
// - RealtimeLoop: the law's thread (the haptic run process): absolute-deadline waits on the
//   monotonic clock (clock_nanosleep TIMER_ABSTIME), SCHED_FIFO and a CPU where the system allows
//   it, memory locked; per period: wait for t_k, read the sample of period k, the law tick
//   (LawApi), write the command; a watchdog stops the run (zero torque written at once, then the
//   device disabled) on a signal (SIGINT, SIGTERM), a device that does not answer, a non-finite
//   reading or command, a command saturated or deadlines missed beyond their bounds. Nothing is
//   allocated between the first and the last period: the records are the caller's arrays.

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <climits>
#include <cmath>
#include <condition_variable>
#include <csignal>
#include <cstring>
#include <ctime>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <dlfcn.h>
#include <fcntl.h>
#include <linux/futex.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "rt_api.hpp"

namespace nb = nanobind;

namespace {

using Arr = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using CArr = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using I64Arr = nb::ndarray<int64_t, nb::c_contig, nb::device::cpu>;
using I32Arr = nb::ndarray<int32_t, nb::c_contig, nb::device::cpu>;
using U32Arr = nb::ndarray<uint32_t, nb::c_contig, nb::device::cpu>;
using CU32Arr = nb::ndarray<const uint32_t, nb::c_contig, nb::device::cpu>;

constexpr int64_t kSecond = 1000000000;

// ------------------------------------------------------------------ clocks and futexes
int64_t now_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t(ts.tv_sec) * kSecond + ts.tv_nsec;
}

timespec at(int64_t t) { return timespec{time_t(t / kSecond), long(t % kSecond)}; }

// Sleep until t [ns] of CLOCK_MONOTONIC (an absolute deadline: no drift from the time the call takes).
void sleep_until(int64_t t) {
  const timespec ts = at(t);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

using Word = std::atomic<uint32_t>;
static_assert(sizeof(Word) == sizeof(uint32_t) && Word::is_always_lock_free, "futex words are plain 32-bit atomics");
static_assert(std::atomic<int64_t>::is_always_lock_free && std::atomic<uint64_t>::is_always_lock_free,
              "the shared counters are lock-free (they live in shared memory)");

// Wait while *word == expected, until the absolute deadline (CLOCK_MONOTONIC); shared between
// processes (no FUTEX_PRIVATE_FLAG). 0: woken or the value changed; ETIMEDOUT; EINTR.
int futex_wait(Word *word, uint32_t expected, int64_t deadline) {
  const timespec ts = at(deadline);
  const long r = syscall(SYS_futex, reinterpret_cast<uint32_t *>(word), FUTEX_WAIT_BITSET, expected, &ts, nullptr,
                         FUTEX_BITSET_MATCH_ANY);
  if (r == 0) return 0;
  return errno == EAGAIN ? 0 : errno;
}

void futex_wake(Word *word) {
  syscall(SYS_futex, reinterpret_cast<uint32_t *>(word), FUTEX_WAKE, INT_MAX, nullptr, nullptr, 0);
}

// One writer, any number of readers, no lock (Lamport's sequence lock): the writer makes the
// sequence odd, writes, makes it even; a reader retries while it was odd or moved.
template <class T>
struct Seqlocked {
  Word seq{0};
  T value;
  void store(const T &x) {
    const uint32_t s = seq.load(std::memory_order_relaxed);
    seq.store(s + 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    std::memcpy(static_cast<void *>(&value), &x, sizeof(T));
    seq.store(s + 2, std::memory_order_release);
  }
  void load(T &out) const {
    for (;;) {
      const uint32_t s1 = seq.load(std::memory_order_acquire);
      std::memcpy(static_cast<void *>(&out), &value, sizeof(T));
      std::atomic_thread_fence(std::memory_order_acquire);
      const uint32_t s2 = seq.load(std::memory_order_relaxed);
      if (!(s1 & 1u) && s1 == s2) return;
    }
  }
};

// ------------------------------------------------------------------ real-time setup of a thread
// errno of each request (0: granted).
struct RtSetup {
  int fifo = 0, affinity = 0, memory = 0;
};

void apply_rt(RtSetup &setup, int cpu, int priority) {
  if (priority > 0) {
    sched_param param{};
    param.sched_priority = priority;
    setup.fifo = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
  } else {
    setup.fifo = -1;  // not asked
  }
  if (cpu >= 0) {
    if (cpu >= CPU_SETSIZE) {
      setup.affinity = EINVAL;
    } else {
      cpu_set_t set;
      CPU_ZERO(&set);
      CPU_SET(cpu, &set);
      setup.affinity = pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
    }
  } else {
    setup.affinity = -1;
  }
}

int lock_memory() { return mlockall(MCL_CURRENT | MCL_FUTURE) == 0 ? 0 : errno; }

// ------------------------------------------------------------------ the device's info
void copy_text(char *dst, size_t size, const std::string &src) {
  if (src.size() >= size) throw std::invalid_argument("device info: '" + src + "' is too long");
  std::memset(dst, 0, size);
  std::memcpy(dst, src.data(), src.size());
}

void fill_info(haptic_device_info &info, const std::string &name, const std::string &mechanism,
               const std::string &joints, const std::string &task_axes, int n, int m, double max_rate,
               double window, const std::vector<double> &torque_limit, unsigned measures) {
  if (n < 1 || n > HAPTIC_MAX_JOINTS || m < 1 || m > HAPTIC_MAX_TASK)
    throw std::invalid_argument("device info: 1 to " + std::to_string(HAPTIC_MAX_JOINTS) + " joints and 1 to " +
                                std::to_string(HAPTIC_MAX_TASK) + " task rows");
  if (torque_limit.size() != size_t(n)) throw std::invalid_argument("device info: one torque limit per joint");
  if (!(max_rate > 0.0) || !(window > 0.0 && window <= 1.0))
    throw std::invalid_argument("device info: max_rate > 0 and 0 < command_window <= 1");
  std::memset(&info, 0, sizeof(info));
  copy_text(info.name, sizeof(info.name), name);
  copy_text(info.mechanism, sizeof(info.mechanism), mechanism);
  copy_text(info.joints, sizeof(info.joints), joints);
  copy_text(info.task_axes, sizeof(info.task_axes), task_axes);
  info.n_joints = n, info.n_task = m, info.max_rate = max_rate, info.command_window = window;
  for (int i = 0; i < n; ++i) info.torque_limit[i] = torque_limit[i];
  info.measures = measures;
}

nb::dict info_dict(const haptic_device_info &info) {
  nb::dict d;
  d["name"] = std::string(info.name);
  d["mechanism"] = std::string(info.mechanism);
  d["joints"] = std::string(info.joints);
  d["task_axes"] = std::string(info.task_axes);
  d["n_joints"] = info.n_joints;
  d["n_task"] = info.n_task;
  d["max_rate"] = info.max_rate;
  d["command_window"] = info.command_window;
  const int n = std::min(std::max(info.n_joints, 0), HAPTIC_MAX_JOINTS);
  d["torque_limit"] = std::vector<double>(info.torque_limit, info.torque_limit + n);
  d["measures"] = info.measures;
  return d;
}

// ------------------------------------------------------------------ the shared-memory port
constexpr uint64_t kPortMagic = 0x54524f5054504148ull;  // "HAPTPORT"
constexpr uint32_t kPortLayout = 1;
enum ServerState : uint32_t { STARTING = 0, READY = 1, RUNNING = 2, FAILED = 3, EXITED = 4 };

struct alignas(64) PortShared {
  uint64_t magic;
  uint32_t layout, record_width;
  uint64_t bytes, record_capacity;
  Word state;    // ServerState (a futex word)
  Word started;  // 1 once t0 and the period are set (a futex word)
  Word enabled, shutdown;
  std::atomic<int64_t> t0_ns, period_ns;
  std::atomic<int64_t> enabled_at, disabled_at;  // the periods the server saw them at (-1: not yet)
  std::atomic<uint64_t> steps, late_commands, record_rows;
  std::atomic<uint64_t> step_ns_sum, step_ns_max, overruns;  // the device step's cost; steps ending past t_(k+1)
  std::atomic<int32_t> server_pid;
  std::atomic<int32_t> server_fifo, server_affinity, server_memory;  // the server's RtSetup
  char error[256];
  haptic_device_info info;
  alignas(64) Word sample_count;  // samples published (a futex word)
  Seqlocked<haptic_sample> sample;
  alignas(64) Word command_count;  // commands written (a futex word)
  Seqlocked<haptic_command> command;
};

size_t record_offset() { return (sizeof(PortShared) + 63) / 64 * 64; }

class ShmPort {
 public:
  // A new segment /name for a device of record rows of `width` doubles, up to `capacity` rows.
  static ShmPort *create(const std::string &name, uint64_t capacity, uint32_t width) {
    const size_t bytes = record_offset() + size_t(capacity) * width * sizeof(double);
    const int fd = shm_open(name.c_str(), O_CREAT | O_EXCL | O_RDWR, 0600);
    if (fd < 0) throw std::runtime_error("shm_open " + name + ": " + std::strerror(errno));
    if (ftruncate(fd, off_t(bytes)) != 0) {
      const int e = errno;
      close(fd);
      shm_unlink(name.c_str());
      throw std::runtime_error("ftruncate " + name + ": " + std::strerror(e));
    }
    auto *port = new ShmPort(name, fd, bytes, true);
    PortShared *sh = new (port->base_) PortShared();
    sh->magic = kPortMagic, sh->layout = kPortLayout, sh->bytes = bytes;
    sh->record_capacity = capacity, sh->record_width = width;
    sh->enabled_at = -1, sh->disabled_at = -1;
    std::memset(sh->error, 0, sizeof(sh->error));
    return port;
  }

  // The segment /name made by another process.
  static ShmPort *attach(const std::string &name) {
    const int fd = shm_open(name.c_str(), O_RDWR, 0600);
    if (fd < 0) throw std::runtime_error("shm_open " + name + ": " + std::strerror(errno));
    struct stat st;
    if (fstat(fd, &st) != 0 || size_t(st.st_size) < sizeof(PortShared)) {
      close(fd);
      throw std::runtime_error("shared memory " + name + " is not a device port");
    }
    auto *port = new ShmPort(name, fd, size_t(st.st_size), false);
    if (port->shared().magic != kPortMagic || port->shared().layout != kPortLayout ||
        port->shared().bytes != size_t(st.st_size)) {
      delete port;
      throw std::runtime_error("shared memory " + name + " is not a device port of this version");
    }
    return port;
  }

  ~ShmPort() {
    munmap(base_, bytes_);
    close(fd_);
    if (owner_ && !unlinked_) shm_unlink(name_.c_str());
  }

  PortShared &shared() const { return *static_cast<PortShared *>(base_); }
  double *record() const { return reinterpret_cast<double *>(static_cast<char *>(base_) + record_offset()); }

  void unlink() {  // (the mapping stays: the processes that mapped it keep it)
    if (!unlinked_) shm_unlink(name_.c_str());
    unlinked_ = true;
  }

  // ---- for Python
  std::string name() const { return name_; }
  uint32_t state() const { return shared().state.load(); }
  std::string error() const { return std::string(shared().error, strnlen(shared().error, sizeof(shared().error))); }
  void set_info(const std::string &name, const std::string &mechanism, const std::string &joints,
                const std::string &task_axes, int n, int m, double max_rate, double window,
                const std::vector<double> &torque_limit, unsigned measures) {
    fill_info(shared().info, name, mechanism, joints, task_axes, n, m, max_rate, window, torque_limit, measures);
  }
  nb::dict info() const { return info_dict(shared().info); }
  void set_state(uint32_t state, const std::string &message) {  // the server: READY, FAILED (with a message)
    if (!message.empty()) copy_text(shared().error, sizeof(shared().error), message.substr(0, 255));
    shared().state.store(state);
    futex_wake(&shared().state);
    if (state == FAILED || state == EXITED) {  // (wake a reader waiting for a sample)
      shared().sample_count.fetch_add(1);
      futex_wake(&shared().sample_count);
    }
  }
  // Wait (GIL released) until the state is not `state` or the timeout [s] passes; the state.
  uint32_t wait_state(uint32_t state, double timeout) {
    const int64_t deadline = now_ns() + int64_t(timeout * kSecond);
    for (;;) {
      const uint32_t s = shared().state.load();
      if (s != state || now_ns() >= deadline) return s;
      futex_wait(&shared().state, s, std::min(deadline, now_ns() + kSecond / 10));
    }
  }
  void request_shutdown() {
    shared().shutdown.store(1);
    shared().command_count.fetch_add(1);  // (wake a server waiting for a command)
    futex_wake(&shared().command_count);
    shared().started.store(shared().started.load() | 2u);
    futex_wake(&shared().started);
  }
  bool enabled() const { return shared().enabled.load() != 0; }
  int64_t enabled_at() const { return shared().enabled_at.load(); }
  int64_t disabled_at() const { return shared().disabled_at.load(); }
  uint64_t steps() const { return shared().steps.load(); }
  uint64_t late_commands() const { return shared().late_commands.load(); }
  // (the device step's mean and largest cost [ns], the steps that ended after their period's end)
  std::tuple<double, uint64_t, uint64_t> step_costs() const {
    const uint64_t n = shared().steps.load();
    return {n ? double(shared().step_ns_sum.load()) / double(n) : 0.0, shared().step_ns_max.load(),
            shared().overruns.load()};
  }
  uint64_t record_rows() const { return shared().record_rows.load(std::memory_order_acquire); }
  uint32_t record_width() const { return shared().record_width; }
  uint64_t record_capacity() const { return shared().record_capacity; }
  // The record's first min(rows, out rows) rows into out (rows, width); how many.
  uint64_t read_record(Arr out) const {
    const uint32_t w = shared().record_width;
    if (w == 0 || out.size() % w) throw std::invalid_argument("out must have record_width columns");
    const uint64_t rows = std::min<uint64_t>(record_rows(), out.size() / w);
    std::copy(record(), record() + rows * w, out.data());
    return rows;
  }
  void set_server_pid(int pid) { shared().server_pid.store(pid); }
  // the server's real-time setup: errnos of (SCHED_FIFO, affinity, mlockall), -1 not asked
  std::tuple<int, int, int> server_setup() const {
    return {shared().server_fifo.load(), shared().server_affinity.load(), shared().server_memory.load()};
  }

 private:
  ShmPort(const std::string &name, int fd, size_t bytes, bool owner) : name_(name), fd_(fd), bytes_(bytes), owner_(owner) {
    base_ = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    if (base_ == MAP_FAILED) {
      const int e = errno;
      close(fd);
      if (owner) shm_unlink(name.c_str());
      throw std::runtime_error("mmap " + name + ": " + std::strerror(e));
    }
  }
  std::string name_;
  int fd_;
  size_t bytes_;
  bool owner_, unlinked_ = false;
  void *base_ = nullptr;
};

// ------------------------------------------------------------------ the device server
void publish(PortShared &sh, const haptic_sample &s) {
  sh.sample.store(s);
  sh.sample_count.fetch_add(1, std::memory_order_release);
  futex_wake(&sh.sample_count);
}

// The simulated device's loop (see the file's comment), on the calling thread with the GIL
// released: waits for the start (or a shutdown), then serves model.model_periods() periods.
// Returns (status: 0 served them all or shut down, else the model's failure; the period it
// stopped at; the real-time setup's errnos (SCHED_FIFO, affinity, mlockall)).
std::tuple<int, int64_t, int, int, int> serve(ShmPort &port, haptic::DeviceModelApi &model, int cpu, int priority,
                                               bool lock) {
  PortShared &sh = port.shared();
  if (model.model_row_width() != int(sh.record_width) || uint64_t(model.model_periods()) > sh.record_capacity)
    throw std::invalid_argument("the port's record does not fit the device's");
  if (model.model_n_ind() != sh.info.n_joints || model.model_n_task() != sh.info.n_task)
    throw std::invalid_argument("the port's info does not describe this device");
  RtSetup setup;
  apply_rt(setup, cpu, priority);
  setup.memory = lock ? lock_memory() : -1;
  sh.server_fifo.store(setup.fifo), sh.server_affinity.store(setup.affinity), sh.server_memory.store(setup.memory);
  std::vector<double> row(size_t(model.model_row_width()));
  haptic_sample s{}, next{};
  haptic_command cmd{};
  double tau[HAPTIC_MAX_JOINTS] = {0.0};
  double zero[HAPTIC_MAX_JOINTS] = {0.0};
  const int n = model.model_n_ind();
  port.set_state(READY, "");
  // the start: t0 and the period, or a shutdown
  while (!(sh.started.load() & 1u)) {
    if (sh.shutdown.load()) return {0, 0, setup.fifo, setup.affinity, setup.memory};
    futex_wait(&sh.started, sh.started.load(), now_ns() + kSecond / 10);
  }
  if (sh.shutdown.load()) return {0, 0, setup.fifo, setup.affinity, setup.memory};
  port.set_state(RUNNING, "");
  const int64_t t0 = sh.t0_ns.load(), period = sh.period_ns.load();
  const int64_t window = int64_t(std::llround(sh.info.command_window * double(period)));
  model.model_initial(s);
  s.index = 0, s.stamp_ns = t0;
  publish(sh, s);
  bool have_command = false, was_enabled = false;
  const int64_t periods = model.model_periods();
  for (int64_t k = 0; k < periods; ++k) {
    const int64_t deadline = t0 + k * period + window;
    // the newest command by the deadline: that of period k, or (late) an older one
    for (;;) {
      const uint32_t count = sh.command_count.load(std::memory_order_acquire);
      if (sh.shutdown.load()) {
        if (was_enabled && !sh.enabled.load() && sh.disabled_at.load() < 0) sh.disabled_at.store(k);
        port.set_state(EXITED, "");
        return {0, k, setup.fifo, setup.affinity, setup.memory};
      }
      if (count > 0) {
        sh.command.load(cmd);
        if (cmd.stamp_ns != 0 && int64_t(cmd.index) >= k) break;
      }
      if (futex_wait(&sh.command_count, count, deadline) == ETIMEDOUT) {
        if (sh.command_count.load(std::memory_order_acquire) != count) sh.command.load(cmd);  // (one written as
        break;                                                                                // the wait ended)
      }
    }
    const bool on_time = cmd.stamp_ns != 0 && int64_t(cmd.index) >= k;
    if (cmd.stamp_ns != 0) std::copy(cmd.tau, cmd.tau + n, tau), have_command = true;
    if (!on_time) sh.late_commands.fetch_add(1);
    const bool enabled = sh.enabled.load() != 0;
    if (enabled && !was_enabled) sh.enabled_at.store(k);
    if (!enabled && was_enabled && sh.disabled_at.load() < 0) sh.disabled_at.store(k);
    was_enabled = was_enabled || enabled;
    // disabled drives apply no torque
    const int64_t began = now_ns();
    const int status = model.model_step(k, (enabled && have_command) ? tau : zero, next, row.data());
    const int64_t ended = now_ns();
    sh.step_ns_sum.fetch_add(uint64_t(ended - began));
    if (uint64_t(ended - began) > sh.step_ns_max.load()) sh.step_ns_max.store(uint64_t(ended - began));
    if (ended > t0 + (k + 1) * period) sh.overruns.fetch_add(1);
    if (status != 0) {
      next = s;
      next.index = uint64_t(k + 1), next.flags |= HAPTIC_FAULT;
      publish(sh, next);
      port.set_state(FAILED, "the simulated device failed at period " + std::to_string(k) +
                                 (status == 3 ? ": it left its joint limits"
                                  : status == 2 ? ": its loops cannot close (it left its workspace)"
                                  : status == 4 ? ": singular mass matrix"
                                                : ": status " + std::to_string(status)));
      return {status, k, setup.fifo, setup.affinity, setup.memory};
    }
    std::copy(row.begin(), row.end(), port.record() + size_t(k) * row.size());
    sh.record_rows.store(uint64_t(k + 1), std::memory_order_release);
    next.stamp_ns = t0 + (k + 1) * period;
    s = next;
    publish(sh, s);
    sh.steps.store(uint64_t(k + 1));
  }
  port.set_state(EXITED, "");
  return {0, periods, setup.fifo, setup.affinity, setup.memory};
}

// ------------------------------------------------------------------ device adapters
// A device the loop drives: the C table and the info (bound as _kernel.Device).
class Device {
 public:
  Device() = default;
  Device(const Device &) = delete;
  Device &operator=(const Device &) = delete;
  virtual ~Device() { close(); }
  void close() {
    if (device_.close && !closed_) device_.close(device_.self);
    closed_ = true;
  }
  haptic_device &table() { return device_; }
  const haptic_device_info &info() const { return info_; }
  nb::dict info_py() const { return info_dict(info_); }

 protected:
  haptic_device device_{};
  haptic_device_info info_{};
  bool closed_ = false;
};

// A built-in adapter: the table's functions call these virtual methods.
class Adapter : public Device {
 protected:
  Adapter() {
    device_.abi = HAPTIC_DEVICE_ABI;
    device_.self = this;
    device_.start = [](void *self, int64_t t0, int64_t period) { return as(self)->start(t0, period); };
    device_.enable = [](void *self) { return as(self)->enable(); };
    device_.disable = [](void *self) { return as(self)->disable(); };
    device_.read = [](void *self, uint64_t index, int64_t deadline, haptic_sample *out) {
      return as(self)->read(index, deadline, *out);
    };
    device_.write = [](void *self, const haptic_command *command) { return as(self)->write(*command); };
    device_.close = nullptr;
  }
  static Adapter *as(void *self) { return static_cast<Adapter *>(self); }
  virtual int start(int64_t t0, int64_t period) = 0;
  virtual int enable() = 0;
  virtual int disable() = 0;
  virtual int read(uint64_t index, int64_t deadline, haptic_sample &out) = 0;
  virtual int write(const haptic_command &command) = 0;
};

// The client of a device served over a ShmPort (the simulated device's process).
class ShmClient : public Adapter {
 public:
  explicit ShmClient(ShmPort &port) : port_(port) { info_ = port.shared().info; }

 protected:
  int start(int64_t t0, int64_t period) override {
    PortShared &sh = port_.shared();
    sh.t0_ns.store(t0), sh.period_ns.store(period);
    sh.started.fetch_or(1u);
    futex_wake(&sh.started);
    return HAPTIC_OK;
  }
  int enable() override {
    port_.shared().enabled.store(1);
    return HAPTIC_OK;
  }
  int disable() override {
    port_.shared().enabled.store(0);
    return HAPTIC_OK;
  }
  int read(uint64_t index, int64_t deadline, haptic_sample &out) override {
    PortShared &sh = port_.shared();
    for (;;) {
      const uint32_t count = sh.sample_count.load(std::memory_order_acquire);
      const uint32_t state = sh.state.load();
      if (count > 0) {
        sh.sample.load(out);
        if (out.flags & HAPTIC_FAULT) return HAPTIC_FAILED;
        if (out.index >= index && out.stamp_ns != 0) return HAPTIC_OK;
      }
      if (state == FAILED) return HAPTIC_FAILED;
      if (state == EXITED) return HAPTIC_CLOSED;
      if (futex_wait(&sh.sample_count, count, deadline) == ETIMEDOUT) return HAPTIC_TIMEOUT;
    }
  }
  int write(const haptic_command &command) override {
    PortShared &sh = port_.shared();
    sh.command.store(command);
    sh.command_count.fetch_add(1, std::memory_order_release);
    futex_wake(&sh.command_count);
    return HAPTIC_OK;
  }

 private:
  ShmPort &port_;
};

// A recorded session replayed: sample k is the recording's k-th, available from its instant t_k
// on (a loop that fell behind reads the newest one whose instant has passed); the commands are
// kept (they move nothing), as are the periods it was enabled and disabled at.
class LogDevice : public Adapter {
 public:
  LogDevice(CArr q, CArr v, CArr a, CArr wrench, CU32Arr flags, const std::string &mechanism,
            const std::string &joints, const std::string &task_axes, double rate, const std::vector<double> &limit) {
    if (q.ndim() != 2 || wrench.ndim() != 2) throw std::invalid_argument("q and wrench must be (N, n), (N, m)");
    periods_ = int64_t(q.shape(0)), n_ = int(q.shape(1)), m_ = int(wrench.shape(1));
    const size_t N = size_t(periods_);
    if (v.size() != N * n_ || a.size() != N * n_ || wrench.shape(0) != N || flags.size() != N)
      throw std::invalid_argument("a log's arrays have one row per period");
    unsigned measures = 0;
    for (size_t k = 0; k < N; ++k) measures |= flags.data()[k];
    fill_info(info_, "log", mechanism, joints, task_axes, n_, m_, rate, 1.0, limit,
              measures & (HAPTIC_HAS_VELOCITY | HAPTIC_HAS_ACCELERATION | HAPTIC_HAS_WRENCH));
    samples_.resize(N);
    for (size_t k = 0; k < N; ++k) {
      haptic_sample &s = samples_[k];
      s = haptic_sample{};
      s.index = k, s.flags = flags.data()[k];
      std::copy(q.data() + k * n_, q.data() + (k + 1) * n_, s.q);
      std::copy(v.data() + k * n_, v.data() + (k + 1) * n_, s.v);
      std::copy(a.data() + k * n_, a.data() + (k + 1) * n_, s.a);
      std::copy(wrench.data() + k * m_, wrench.data() + (k + 1) * m_, s.wrench);
    }
    commands_.assign(N * n_, std::nan(""));
  }
  int64_t periods() const { return periods_; }
  int64_t enabled_at() const { return enabled_at_; }
  int64_t disabled_at() const { return disabled_at_; }
  std::vector<double> commands() const { return commands_; }  // (N * n), NaN where none came

 protected:
  int start(int64_t t0, int64_t period) override {
    t0_ = t0, period_ = period;
    return HAPTIC_OK;
  }
  int enable() override {
    enabled_at_ = last_;
    return HAPTIC_OK;
  }
  int disable() override {
    disabled_at_ = last_;
    return HAPTIC_OK;
  }
  int read(uint64_t index, int64_t deadline, haptic_sample &out) override {
    if (int64_t(index) >= periods_) return HAPTIC_CLOSED;
    const int64_t instant = t0_ + int64_t(index) * period_;
    if (instant > deadline) return HAPTIC_TIMEOUT;
    sleep_until(instant);
    const int64_t passed = (now_ns() - t0_) / period_;  // (the newest sample measured by now)
    const int64_t k = std::min(std::max(int64_t(index), passed), periods_ - 1);
    out = samples_[size_t(k)];
    out.stamp_ns = t0_ + k * period_;
    last_ = k;
    return HAPTIC_OK;
  }
  int write(const haptic_command &command) override {
    if (int64_t(command.index) < periods_)
      std::copy(command.tau, command.tau + n_, commands_.begin() + int64_t(command.index) * n_);
    return HAPTIC_OK;
  }

 private:
  int64_t periods_ = 0, t0_ = 0, period_ = 1, last_ = 0, enabled_at_ = -1, disabled_at_ = -1;
  int n_ = 0, m_ = 0;
  std::vector<haptic_sample> samples_;
  std::vector<double> commands_;
};

// A device adapter compiled apart: a shared library exporting haptic_device_open.
class PluginDevice : public Device {
 public:
  PluginDevice(const std::string &path, const std::string &args) {
    handle_ = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!handle_) throw std::runtime_error(std::string("cannot load the device plugin: ") + dlerror());
    auto open = reinterpret_cast<haptic_device_open_fn>(dlsym(handle_, "haptic_device_open"));
    if (!open) {
      dlclose(handle_);
      throw std::runtime_error("the device plugin " + path + " exports no haptic_device_open");
    }
    const int status = open(args.c_str(), &info_, &device_);
    if (status != HAPTIC_OK || device_.abi != HAPTIC_DEVICE_ABI || !device_.start || !device_.enable ||
        !device_.disable || !device_.read || !device_.write) {
      const std::string why = status != HAPTIC_OK ? std::string(info_.error, strnlen(info_.error, sizeof(info_.error)))
                                                  : "it filled the table of another ABI or left functions out";
      if (status == HAPTIC_OK && device_.close) device_.close(device_.self);
      device_ = haptic_device{};
      dlclose(handle_);
      throw std::runtime_error("the device plugin " + path + " did not open: " + why);
    }
    if (info_.n_joints < 1 || info_.n_joints > HAPTIC_MAX_JOINTS || info_.n_task < 1 ||
        info_.n_task > HAPTIC_MAX_TASK || !(info_.max_rate > 0.0) ||
        !(info_.command_window > 0.0 && info_.command_window <= 1.0)) {
      if (device_.close) device_.close(device_.self);
      device_ = haptic_device{};
      dlclose(handle_);
      throw std::runtime_error("the device plugin " + path + " declared an impossible info (sizes, rate or window)");
    }
  }
  ~PluginDevice() override {
    close();
    if (handle_) dlclose(handle_);
  }

 private:
  void *handle_ = nullptr;
};

// The scheduling of the calling thread: (policy, priority, the CPUs it may run on).
std::tuple<int, int, std::vector<int>> thread_scheduling() {
  int policy = 0;
  sched_param param{};
  pthread_getschedparam(pthread_self(), &policy, &param);
  cpu_set_t set;
  CPU_ZERO(&set);
  std::vector<int> cpus;
  if (pthread_getaffinity_np(pthread_self(), sizeof(set), &set) == 0)
    for (int i = 0; i < CPU_SETSIZE; ++i)
      if (CPU_ISSET(i, &set)) cpus.push_back(i);
  return {policy, param.sched_priority, cpus};
}

// ------------------------------------------------------------------ allocations
// A process run with a counting allocator (tests/data/count_malloc.c, LD_PRELOAD) exports
// haptic_malloc_count: the calling thread's allocations so far. The loop reads it around its
// periods (the count it reports: -1 where nothing counts).
using CountFn = uint64_t (*)();
CountFn malloc_counter() { return reinterpret_cast<CountFn>(dlsym(RTLD_DEFAULT, "haptic_malloc_count")); }

// ------------------------------------------------------------------ signals
std::atomic<int> g_signal{0};
void on_signal(int signo) { g_signal.store(signo); }

// ------------------------------------------------------------------ the law's real-time loop
// Why a run ended (haptic_pin/realtime/result.py STOPS names them).
enum Stop : int {
  COMPLETED = 0,
  SIGNAL_INT = 1,
  SIGNAL_TERM = 2,
  DEVICE_TIMEOUT = 3,
  DEVICE_CLOSED = 4,
  DEVICE_FAILED = 5,
  BAD_READING = 6,
  BAD_COMMAND = 7,
  SATURATED = 8,
  MISSES = 9,
  LAW_FAILED = 10,
  REQUESTED = 11,
  START_FAILED = 12,
};
// A period's status in the record.
enum Row : int32_t { NOT_RUN = 0, ON_TIME = 1, LATE = 2, SKIPPED = 3, STOPPED = 4 };
// The per-period timestamps (ns from t0): the release t_k, the wake-up, the sample in, the law
// done, the command written.
constexpr int kTimes = 5;

class RealtimeLoop {
 public:
  RealtimeLoop(haptic::LawApi &law, Device &device, double period, int64_t periods, double timeout,
               int64_t max_misses, int64_t max_saturated, int cpu, int priority, bool lock, I64Arr times,
               I32Arr status, U32Arr flags, Arr samples, Arr tau)
      : law_(law), device_(device), times_(times), status_(status), flags_(flags), samples_(samples), tau_(tau) {
    n_ = law.law_n_ind(), m_ = law.law_n_task();
    const haptic_device_info &info = device.info();
    if (info.n_joints != n_ || info.n_task != m_)
      throw std::invalid_argument("the device's joints or task rows are not the law's");
    if (!(period > 0.0) || periods < 1 || !(timeout > 0.0) || max_misses < 0 || max_saturated < 0)
      throw std::invalid_argument("bad period, periods, timeout or bounds");
    const size_t N = size_t(periods);
    if (times.size() != N * kTimes || status.size() != N || flags.size() != N || samples.size() != N * (3 * n_ + m_) ||
        tau.size() != N * n_)
      throw std::invalid_argument("the records must have one row per period");
    period_ns_ = std::llround(period * kSecond), periods_ = periods;
    timeout_ns_ = std::llround(timeout * kSecond);
    window_ns_ = std::llround(info.command_window * double(period_ns_));
    max_misses_ = max_misses, max_saturated_ = max_saturated;
    cpu_ = cpu, priority_ = priority, lock_ = lock;
    for (int i = 0; i < n_; ++i) limit_[i] = info.torque_limit[i];
  }
  ~RealtimeLoop() {
    request_stop();
    if (thread_.joinable()) {
      nb::gil_scoped_release release;
      thread_.join();
    }
    restore();
  }

  // Start the thread, period 0 `delay` [s] from now; the errnos of the real-time setup
  // (SCHED_FIFO, CPU affinity, mlockall; 0 granted, -1 not asked).
  std::tuple<int, int, int> start(double delay) {
    if (started_) throw std::runtime_error("a RealtimeLoop runs once");
    started_ = true;
    setup_.memory = lock_ ? lock_memory() : -1;
    g_signal.store(0);
    struct sigaction action {};
    action.sa_handler = on_signal;
    sigemptyset(&action.sa_mask);
    sigaction(SIGINT, &action, &old_int_);
    sigaction(SIGTERM, &action, &old_term_);
    handlers_ = true;
    t0_ = now_ns() + std::llround(delay * kSecond);
    thread_ = std::thread([this] { body(); });
    {  // the thread's real-time setup, before the first period
      nb::gil_scoped_release release;
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [this] { return setup_done_; });
    }
    return std::make_tuple(setup_.fifo, setup_.affinity, setup_.memory);
  }

  // Wait (the GIL released) up to `timeout` [s]; whether the run has ended.
  bool wait(double timeout) {
    {
      nb::gil_scoped_release release;
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait_for(lock, std::chrono::duration<double>(timeout), [this] { return finished_.load(); });
    }
    if (finished_.load()) {
      if (thread_.joinable()) thread_.join();
      restore();
    }
    return finished_.load();
  }
  int64_t done() const { return done_.load(); }
  void request_stop() { requested_.store(true); }

  nb::dict result() const {
    if (!finished_.load()) throw std::runtime_error("the run has not ended");
    nb::dict d;
    d["stop"] = int(stop_);
    d["stop_period"] = stop_period_;
    d["detected_ns"] = detected_ns_;  // (from t0; -1 for a completed run)
    d["zero_ns"] = zero_ns_;
    d["disabled_ns"] = disabled_ns_;
    d["device_status"] = device_status_;
    d["law_status"] = law_status_;
    d["periods_run"] = done_.load();
    d["misses"] = misses_;
    d["skipped"] = skipped_;
    d["t0_ns"] = t0_;
    d["fifo_errno"] = setup_.fifo;
    d["affinity_errno"] = setup_.affinity;
    d["memory_errno"] = setup_.memory;
    d["window_ns"] = window_ns_;
    d["allocations"] = allocations_;
    d["policy"] = std::get<0>(scheduling_);  // the thread's, as it ran: SCHED_FIFO is 1
    d["priority"] = std::get<1>(scheduling_);
    d["cpus"] = std::get<2>(scheduling_);
    return d;
  }

 private:
  void restore() {
    if (!handlers_) return;
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
    handlers_ = false;
    if (setup_.memory == 0) munlockall();
  }

  bool finite(const haptic_sample &s) const {
    for (int i = 0; i < n_; ++i)
      if (!std::isfinite(s.q[i]) || ((s.flags & HAPTIC_HAS_VELOCITY) && !std::isfinite(s.v[i])) ||
          ((s.flags & HAPTIC_HAS_ACCELERATION) && !std::isfinite(s.a[i])))
        return false;
    if (s.flags & HAPTIC_HAS_WRENCH)
      for (int i = 0; i < m_; ++i)
        if (!std::isfinite(s.wrench[i])) return false;
    return true;
  }

  void record_sample(int64_t k, const haptic_sample &s) {  // row k: q, v, a (n each), wrench (m)
    double *row = samples_.data() + k * (3 * n_ + m_);
    std::copy(s.q, s.q + n_, row), std::copy(s.v, s.v + n_, row + n_), std::copy(s.a, s.a + n_, row + 2 * n_);
    std::copy(s.wrench, s.wrench + m_, row + 3 * n_);
    flags_.data()[k] = s.flags;
  }

  // Zero torque at once, then the device disabled; the stop's facts kept.
  void stop(Stop why, int64_t k, int64_t detected) {
    haptic_device &d = device_.table();
    haptic_command zero{};
    zero.index = uint64_t(std::max<int64_t>(k, 0));
    zero.stamp_ns = now_ns();
    d.write(d.self, &zero);
    zero_ns_ = now_ns() - t0_;
    d.disable(d.self);
    disabled_ns_ = now_ns() - t0_;
    stop_ = why, stop_period_ = k, detected_ns_ = detected - t0_;
    if (k < periods_ && status_.data()[k] == NOT_RUN) status_.data()[k] = STOPPED;
  }

  void body() {
    sigset_t block;  // (the process's other threads take SIGINT and SIGTERM: the handler sets g_signal)
    sigemptyset(&block);
    sigaddset(&block, SIGINT);
    sigaddset(&block, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &block, nullptr);
    apply_rt(setup_, cpu_, priority_);
    scheduling_ = thread_scheduling();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      setup_done_ = true;
    }
    cv_.notify_all();
    run();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      finished_ = true;
    }
    cv_.notify_all();
  }

  void run() {
    haptic_device &d = device_.table();
    const int64_t T = period_ns_, N = periods_;
    haptic_sample s{};
    haptic_command cmd{};
    if ((device_status_ = d.start(d.self, t0_, T)) != HAPTIC_OK || (device_status_ = d.enable(d.self)) != HAPTIC_OK) {
      stop(START_FAILED, 0, now_ns());
      return;
    }
    int64_t k = 0, miss_run = 0, sat_run = 0;
    const CountFn count = malloc_counter();
    const uint64_t allocated = count ? count() : 0;
    while (k < N) {
      int64_t release = t0_ + k * T;
      sleep_until(release);
      const int64_t wake = now_ns();
      times_.data()[k * kTimes] = release - t0_, times_.data()[k * kTimes + 1] = wake - t0_;
      const int signo = g_signal.load();
      if (signo || requested_.load()) {
        stop(signo == SIGINT ? SIGNAL_INT : signo == SIGTERM ? SIGNAL_TERM : REQUESTED, k, wake);
        break;
      }
      const int r = d.read(d.self, uint64_t(k), release + timeout_ns_, &s);
      const int64_t ready = now_ns();
      if (r != HAPTIC_OK) {
        device_status_ = r;
        stop(r == HAPTIC_TIMEOUT ? DEVICE_TIMEOUT : r == HAPTIC_CLOSED ? DEVICE_CLOSED : DEVICE_FAILED, k, ready);
        break;
      }
      if (int64_t(s.index) > k) {  // fell behind: the periods the device went through without a command
        const int64_t upto = std::min<int64_t>(int64_t(s.index), N);
        for (int64_t j = k; j < upto; ++j) status_.data()[j] = SKIPPED;
        skipped_ += upto - k, miss_run += upto - k, k = upto;
        if (k >= N) break;
        if (miss_run > max_misses_) {
          stop(MISSES, k, ready);
          break;
        }
        release = t0_ + k * T;  // (the period in hand is the device's newest)
        times_.data()[k * kTimes] = release - t0_, times_.data()[k * kTimes + 1] = wake - t0_;
      }
      int64_t *times = times_.data() + k * kTimes;
      times[0] = release - t0_, times[1] = wake - t0_, times[2] = ready - t0_;
      record_sample(k, s);
      if (!finite(s)) {
        stop(BAD_READING, k, ready);
        break;
      }
      law_status_ = law_.law_tick(s, cmd.tau);
      const int64_t computed = now_ns();
      times[3] = computed - t0_;
      if (law_status_ != 0) {
        stop(LAW_FAILED, k, computed);
        break;
      }
      bool is_finite = true, saturated = false;
      for (int i = 0; i < n_; ++i) {
        is_finite = is_finite && std::isfinite(cmd.tau[i]);
        saturated = saturated || std::abs(cmd.tau[i]) > limit_[i];
      }
      std::copy(cmd.tau, cmd.tau + n_, tau_.data() + k * n_);
      if (!is_finite) {
        stop(BAD_COMMAND, k, computed);
        break;
      }
      sat_run = saturated ? sat_run + 1 : 0;
      if (sat_run > max_saturated_) {
        stop(SATURATED, k, computed);
        break;
      }
      cmd.index = uint64_t(k), cmd.stamp_ns = now_ns();
      d.write(d.self, &cmd);
      const int64_t written = now_ns();
      times[4] = written - t0_;
      const bool late = written - release > window_ns_;
      status_.data()[k] = late ? LATE : ON_TIME;
      misses_ += late;
      miss_run = late ? miss_run + 1 : 0;
      done_.store(k + 1);
      if (miss_run > max_misses_) {
        stop(MISSES, k, written);
        break;
      }
      ++k;
    }
    allocations_ = count ? int64_t(count() - allocated) : -1;  // (from period 0 to the stop or the last period)
    if (stop_ == COMPLETED) {  // the end of the last period (the device applies its command to the end), then
      sleep_until(t0_ + N * T);  // zero torque and the drives off
      haptic_command zero{};
      zero.index = uint64_t(N), zero.stamp_ns = now_ns();
      d.write(d.self, &zero);
      zero_ns_ = now_ns() - t0_;
      d.disable(d.self);
      disabled_ns_ = now_ns() - t0_;
      stop_period_ = N;
    }
    done_.store(std::max(done_.load(), std::min(k + (stop_ != COMPLETED), N)));
  }

  haptic::LawApi &law_;
  Device &device_;
  I64Arr times_;
  I32Arr status_;
  U32Arr flags_;
  Arr samples_, tau_;
  int n_ = 0, m_ = 0, cpu_ = -1, priority_ = 0;
  bool lock_ = true, started_ = false, handlers_ = false, setup_done_ = false;
  std::atomic<bool> finished_{false};
  int64_t period_ns_ = 0, periods_ = 0, timeout_ns_ = 0, window_ns_ = 0, max_misses_ = 0, max_saturated_ = 0;
  double limit_[HAPTIC_MAX_JOINTS] = {0.0};
  int64_t t0_ = 0;
  std::thread thread_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::atomic<bool> requested_{false};
  std::atomic<int64_t> done_{0};
  RtSetup setup_;
  std::tuple<int, int, std::vector<int>> scheduling_;
  struct sigaction old_int_ {}, old_term_ {};
  // the outcome
  Stop stop_ = COMPLETED;
  int64_t stop_period_ = -1, detected_ns_ = -1, zero_ns_ = -1, disabled_ns_ = -1, misses_ = 0, skipped_ = 0;
  int64_t allocations_ = -1;
  int device_status_ = 0, law_status_ = 0;
};

}  // namespace

void bind_rt(nb::module_ &m) {
  m.attr("DEVICE_ABI") = HAPTIC_DEVICE_ABI;
  m.attr("MAX_JOINTS") = HAPTIC_MAX_JOINTS;
  m.attr("MAX_TASK") = HAPTIC_MAX_TASK;
  nb::class_<ShmPort>(m, "ShmPort")
      .def_static("create", &ShmPort::create, nb::rv_policy::take_ownership)
      .def_static("attach", &ShmPort::attach, nb::rv_policy::take_ownership)
      .def_prop_ro("name", &ShmPort::name)
      .def_prop_ro("state", &ShmPort::state)
      .def_prop_ro("error", &ShmPort::error)
      .def_prop_ro("enabled", &ShmPort::enabled)
      .def_prop_ro("enabled_at", &ShmPort::enabled_at)
      .def_prop_ro("disabled_at", &ShmPort::disabled_at)
      .def_prop_ro("steps", &ShmPort::steps)
      .def_prop_ro("late_commands", &ShmPort::late_commands)
      .def("step_costs", &ShmPort::step_costs)
      .def_prop_ro("record_rows", &ShmPort::record_rows)
      .def_prop_ro("record_width", &ShmPort::record_width)
      .def_prop_ro("record_capacity", &ShmPort::record_capacity)
      .def("unlink", &ShmPort::unlink)
      .def("set_info", &ShmPort::set_info)
      .def("info", &ShmPort::info)
      .def("set_state", &ShmPort::set_state)
      .def("wait_state", &ShmPort::wait_state, nb::call_guard<nb::gil_scoped_release>())
      .def("request_shutdown", &ShmPort::request_shutdown)
      .def("read_record", &ShmPort::read_record)
      .def("set_server_pid", &ShmPort::set_server_pid)
      .def("server_setup", &ShmPort::server_setup);
  m.def("serve", &serve, nb::call_guard<nb::gil_scoped_release>());
  nb::class_<Device>(m, "Device").def("info", &Device::info_py).def("close", &Device::close);
  nb::class_<ShmClient, Device>(m, "ShmClient").def(nb::init<ShmPort &>(), nb::keep_alive<1, 2>());
  nb::class_<LogDevice, Device>(m, "LogDevice")
      .def(nb::init<CArr, CArr, CArr, CArr, CU32Arr, const std::string &, const std::string &, const std::string &,
                    double, const std::vector<double> &>())
      .def_prop_ro("periods", &LogDevice::periods)
      .def_prop_ro("enabled_at", &LogDevice::enabled_at)
      .def_prop_ro("disabled_at", &LogDevice::disabled_at)
      .def("commands", &LogDevice::commands);
  nb::class_<PluginDevice, Device>(m, "PluginDevice").def(nb::init<const std::string &, const std::string &>());
  nb::class_<RealtimeLoop>(m, "RealtimeLoop")
      .def(nb::init<haptic::LawApi &, Device &, double, int64_t, double, int64_t, int64_t, int, int, bool, I64Arr,
                    I32Arr, U32Arr, Arr, Arr>(),
           nb::keep_alive<1, 2>(), nb::keep_alive<1, 3>())
      .def("start", &RealtimeLoop::start)
      .def("wait", &RealtimeLoop::wait)
      .def_prop_ro("done", &RealtimeLoop::done)
      .def("request_stop", &RealtimeLoop::request_stop)
      .def("result", &RealtimeLoop::result);
}
