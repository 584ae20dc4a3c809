// ldm-trace-host: plays the fixed trace sequence through the firmware application on the fake
// bridge and prints every bridge call with its tick, then the final status (one line each).
// The firmware images print the same from the STM32 backend under QEMU; a test compares them.
#include <cstdio>

#include "ldm/app.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/trace.hpp"
#include "trace_sequence.hpp"

namespace {

struct CountingWatchdog {
  void start() noexcept {}
  void feed() noexcept { ++feeds; }
  unsigned feeds = 0;
};

}  // namespace

int main() {
  using namespace ldm;
  const auto model = make_model(trace::kModel);
  if (!model.ok()) {
    std::fprintf(stderr, "ldm-trace-host: %s\n", to_string(model.error()));
    return 1;
  }
  hal::FakeClock clock;
  hal::FakeBridge fake{clock, 3600};
  hal::TracingBridge<hal::FakeBridge> bridge{fake};
  CountingWatchdog dog;
  App<hal::TracingBridge<hal::FakeBridge>, CountingWatchdog> app{
      bridge, dog, model.value(), Duty::from_q16(trace::kLimitQ16), State{}, Ticks{trace::kLeadTicks}};
  app.start();
  for (std::uint32_t t = 0; t < trace::kRunTicks; ++t) {
    app.play_sequence(trace::kSequence);
    bridge.set_tick(t);
    app.on_tick();
    app.poll();
    clock.advance();
  }
  char line[32];
  for (std::size_t i = 0; i < bridge.size(); ++i) {
    hal::format_event(bridge[i], line);
    std::fputs(line, stdout);
  }
  const Status st = app.status();
  std::printf("status state %u fault %u target %d estimate %d plans %u rejected %u stale %u overflow %u\n",
              static_cast<unsigned>(st.state), static_cast<unsigned>(st.fault), st.target.nm(), st.estimate.nm(),
              st.plans, st.rejected, st.stale, bridge.overflowed() ? 1u : 0u);
  return 0;
}
