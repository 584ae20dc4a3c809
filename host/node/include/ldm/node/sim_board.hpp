// The simulated board of ldm-node (and of the tick-loop latency benchmark, which measures what
// ldm-node runs): the application on the fake bridge, the plant that bridge drives, and the
// current sense that reads the plant's coil current, one tick at a time in the real-time tick
// thread.
#pragma once

#include <exception>
#include <memory>
#include <optional>
#include <string>

#include "ldm/app.hpp"
#include "ldm/curve.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/fake_current_sense.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/runtime/pi_mutex.hpp"

namespace ldm::node {

struct NullWatchdog {
  void start() noexcept {}
  void feed() noexcept {}
};
using SimApp = App<hal::FakeBridge, NullWatchdog, runtime::PiMutex>;

// Held on the heap (the App is a few kilobytes), built once, torn down after the tick thread has
// been joined. The plant is reset to its start before (the current sense converts its current
// once before the first tick). With `curve`, the board keeps the static curve and the App's
// AppConfig::curve points at it (else config.curve as given).
struct SimBoard {
  SimBoard(const Model& m, const AppConfig& config, std::unique_ptr<host::Plant> p,
           const hal::FakeCurrentSenseOptions& sense_options = {},
           const std::optional<Curve>& c = std::nullopt)
      : model{m},
        curve{c},
        app{bridge, dog, lock, model, with_curve(config, curve)},
        plant{std::move(p)},
        sense{sense_options} {
    app.start();
    (void)sense.start();
    sense.feed(plant->state().current_a);
  }
  static AppConfig with_curve(AppConfig config, const std::optional<Curve>& table) {
    if (table) config.curve = &*table;
    return config;
  }
  const Model model;
  const std::optional<Curve> curve;  // before the App, which reads it, and after it goes
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock, 65535};
  runtime::PiMutex lock;
  NullWatchdog dog;
  SimApp app;
  std::unique_ptr<host::Plant> plant;  // the tick thread's, until it is joined
  // The coil current as a PWM-synchronised ADC converts it (the tick thread's; scale() any).
  hal::FakeCurrentSense sense;
  std::string failure;  // the plant's, written by the tick thread before it ends
};

// One tick: app.on_tick(), then `after_app_tick()` (the CAN node's record_tick(b.sense): the tick
// reads the current sense while the duty just applied plays), then the plant advanced by one tick
// with the duty the bridge applies, and the current sense fed with the plant's current after it.
// Alignment: the plant's current after tick k's advance is the current at the boundary between
// ticks k and k + 1, the instant tick k + 1's duty starts (the conversion at the middle of that
// tick's first PWM on-pulse under centre-aligned PWM): so the code tick k + 1 reads is the current
// at its own start, before its duty acts (the first tick's: the plant's at the start). False when
// the plant model broke down (`failure` says why).
template <class AfterAppTick>
bool tick_sim_board(SimBoard& b, double tick_s, AfterAppTick&& after_app_tick) {
  b.app.on_tick();
  after_app_tick();
  double duty = 0.0;
  {
    // The bridge is written under this lock (by this thread's tick and by a trip from the main
    // thread), and the fake bridge stamps its events with the clock.
    hal::LockGuard<runtime::PiMutex> guard{b.lock};
    duty = b.bridge.applied_duty();
    b.clock.advance();
  }
  try {
    b.plant->advance(tick_s, duty);
  } catch (const std::exception& e) {
    b.failure = e.what();
    return false;
  }
  b.sense.feed(b.plant->state().current_a);
  return true;
}
inline bool tick_sim_board(SimBoard& b, double tick_s) {
  return tick_sim_board(b, tick_s, [] {});
}

}  // namespace ldm::node
