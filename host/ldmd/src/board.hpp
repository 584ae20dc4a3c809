// ldmd's board: the Linux bridge, the application and its CAN node, and what one tick does
// (the application's tick, then the software PWM's edges). Apart from main.cpp so that the
// ThreadSanitizer test runs exactly this with the tick thread and the main thread at once
// (tests/host/test_daemon_concurrency.cpp).
#pragma once

#include <algorithm>
#include <cstdint>
#include <memory>
#include <optional>

#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/curve.hpp"
#include "ldm/hal/linux/linux_bridge.hpp"
#include "ldm/node/param_file.hpp"
#include "ldm/node/robust_planner.hpp"
#include "ldm/runtime/pi_mutex.hpp"
#include "ldm/runtime/tick_loop.hpp"

namespace ldm::ldmd {

struct NullWatchdog {
  void start() noexcept {}
  void feed() noexcept {}
};
using DaemonApp = App<hal::linux_gpio::LinuxBridge, NullWatchdog, runtime::PiMutex>;
// The robust profile (Move profile 5) planned on a worker thread (ldm/node/robust_planner.hpp).
// No calibration recorder (the null one): a board computer's GPIO and PWM lines have no current
// sense, so Calibrate and the recording's messages are answered unsupported.
using DaemonNode = can::Node<DaemonApp, node::ParamFile, node::ThreadedRobustPlanner>;

// The board: the bridge, the application and its node. Built once, torn down after the tick
// thread has been joined; the bridge last (its outputs' destructors release the hardware).
// With `curve` (the configuration's [model] curve), the board keeps the static curve and the
// App's AppConfig::curve points at it (else config.curve as given).
struct Board {
  Board(hal::linux_gpio::LinuxBridge b, const Model& m, const AppConfig& config,
        const can::NodeParams& params, node::ParamFile& store, const std::optional<Curve>& c = std::nullopt)
      : bridge{std::move(b)}, model{m}, curve{c}, app{bridge, dog, lock, model, with_curve(config, curve)} {
    app.start();
    node = std::make_unique<DaemonNode>(app, params, store);
  }
  static AppConfig with_curve(AppConfig config, const std::optional<Curve>& table) {
    if (table) config.curve = &*table;
    return config;
  }
  hal::linux_gpio::LinuxBridge bridge;
  const Model model;
  const std::optional<Curve> curve;  // before the App, which reads it, and after it goes
  runtime::PiMutex lock;
  NullWatchdog dog;
  DaemonApp app;
  std::unique_ptr<DaemonNode> node;
  std::int64_t fall_early_ns = 0;  // the software PWM's fall: how early its sleep ends (tick thread only)
};

// One tick: the application, then the software PWM's edges (under the App's lock, as every
// bridge call): rise now, fall after the on-time.
inline bool tick_board(Board& b, std::int64_t tick_ns) {
  b.app.on_tick();
  if (!b.bridge.has_soft_pwm()) return true;
  // A software PWM edge that failed may leave a line high (driving on): the bridge only counts
  // it, so the tick trips the application (fault bridge_io, latched and reported like any
  // bridge write that failed), after the lock is released (the trip takes it).
  const std::uint64_t failures_before = b.bridge.soft_pwm_failures();
  std::int64_t on_ns = 0;
  // The pulse is on_ns from the rise (just after its write), not from the deadline: a tick that
  // woke late (or runs late, catching up) still gives its whole on-time, so a slow machine
  // stretches the PWM period (a lower frequency) rather than cutting the pulses short.
  {
    hal::LockGuard<runtime::PiMutex> guard{b.lock};
    b.bridge.soft_pwm_rise();
    on_ns = b.bridge.soft_pwm_on_ns(tick_ns);
  }
  const std::int64_t rise_ns = runtime::monotonic_ns();
  if (on_ns > 0) {
    // The fall would come late by the thread's wake-up latency and the write, lengthening every
    // pulse: the sleep ends early by `fall_early_ns`, which integrates each pulse's error (the
    // line's fall after the write against rise + on-time), so the pulses are the on-time on
    // average. Kept by the tick thread alone; at most the on-time is taken off.
    runtime::sleep_until_ns(rise_ns + on_ns - std::min(b.fall_early_ns, on_ns));
    {
      hal::LockGuard<runtime::PiMutex> guard{b.lock};
      b.bridge.soft_pwm_fall();
    }
    const std::int64_t error = runtime::monotonic_ns() - (rise_ns + on_ns);
    b.fall_early_ns = std::clamp<std::int64_t>(b.fall_early_ns + error / 8, 0, tick_ns);
  }
  if (b.bridge.soft_pwm_failures() != failures_before) b.app.trip(Fault::bridge_io);
  return true;
}

}  // namespace ldm::ldmd
