// Host fake HAL: an H-bridge and tick source that record every output change with its tick,
// and expose the duty the bridge applies so the host loop can feed the plant model.
#pragma once

#include <cstdint>
#include <vector>

#include "ldm/hal/bridge.hpp"
#include "ldm/units.hpp"

namespace ldm::hal {

// Time only moves when the test or simulator moves it.
class FakeClock {
 public:
  TickStamp now() const noexcept { return now_; }
  void advance(Ticks n = Ticks{1}) noexcept { now_ = now_ + n; }

 private:
  TickStamp now_{};
};

struct BridgeEvent {
  enum class Kind : std::uint8_t { compare, direction, enable, disable };
  TickStamp tick;
  Kind kind;
  std::uint32_t value;  // compare counts, or 1 for reverse direction
  friend bool operator==(const BridgeEvent&, const BridgeEvent&) = default;
};

class FakeBridge {
 public:
  explicit FakeBridge(const FakeClock& clock, std::uint32_t period_counts = 65535)
      : clock_{clock}, period_{period_counts} {}

  std::uint32_t period_counts() const noexcept { return period_; }
  Status set_compare(std::uint32_t compare) noexcept {
    if (fail_next_) return take_failure();
    compare_ = compare > period_ ? period_ : compare;
    record(BridgeEvent::Kind::compare, compare_);
    return Status::ok;
  }
  Status set_direction(Direction d) noexcept {
    if (fail_next_) return take_failure();
    direction_ = d;
    record(BridgeEvent::Kind::direction, d == Direction::reverse ? 1u : 0u);
    return Status::ok;
  }
  Status enable() noexcept {
    if (fail_next_) return take_failure();
    enabled_ = true;
    record(BridgeEvent::Kind::enable, 1);
    return Status::ok;
  }
  void disable() noexcept {
    enabled_ = false;
    record(BridgeEvent::Kind::disable, 0);
  }

  // Signed duty the bridge applies now, in [-1, 1]; 0 while disabled.
  double applied_duty() const {
    if (!enabled_) return 0.0;
    const double mag = static_cast<double>(compare_) / static_cast<double>(period_);
    return direction_ == Direction::reverse ? -mag : mag;
  }
  bool enabled() const { return enabled_; }
  std::uint32_t compare() const { return compare_; }
  Direction direction() const { return direction_; }
  const std::vector<BridgeEvent>& events() const { return events_; }
  // Makes the next set_* or enable() call fail with io_error (fault-path tests).
  void fail_next() { fail_next_ = true; }

 private:
  Status take_failure() {
    fail_next_ = false;
    return Status::io_error;
  }
  void record(BridgeEvent::Kind kind, std::uint32_t value) {
    events_.push_back(BridgeEvent{clock_.now(), kind, value});
  }

  const FakeClock& clock_;
  std::uint32_t period_;
  std::uint32_t compare_ = 0;
  Direction direction_ = Direction::forward;
  bool enabled_ = false;
  bool fail_next_ = false;
  std::vector<BridgeEvent> events_;
};

static_assert(HBridge<FakeBridge>);
static_assert(TickSource<FakeClock>);

// A watchdog that counts what the application does with it (hal::Watchdog).
struct FakeWatchdog {
  void start() noexcept { started = true; }
  void feed() noexcept { ++feeds; }
  bool started = false;
  int feeds = 0;
};

}  // namespace ldm::hal
