// ldm-trace-host: plays the fixed trace sequence through the firmware application on the fake
// bridge and prints the PWM period, the fewest events the sequence must produce, every bridge
// call with its tick, then the final status (one line each).
// The firmware images print the same from the STM32 backend under QEMU; a test compares them.
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "ldm/app.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/hal/trace.hpp"
#include "trace_sequence.hpp"

namespace {

struct CountingWatchdog {
  void start() noexcept {}
  void feed() noexcept { ++feeds; }
  unsigned feeds = 0;
};

}  // namespace

int main(int argc, char** argv) {
  using namespace ldm;
  // The PWM period of the board whose trace this one is compared with (compare values scale).
  unsigned long period = 3600;
  if (argc == 3 && std::string_view{argv[1]} == "--period") {
    char* end = nullptr;
    period = std::strtoul(argv[2], &end, 10);
    if (*end != '\0' || period == 0 || period > 65535) {
      std::fprintf(stderr, "ldm-trace-host: --period: a PWM period in counts, 1..65535 (got %s)\n", argv[2]);
      return 2;
    }
  } else if (argc != 1) {
    std::fprintf(stderr,
                 "usage: ldm-trace-host [--period COUNTS]\n"
                 "Plays the fixed trace sequence on the fake bridge and prints every bridge call.\n");
    return argc == 2 && std::string_view{argv[1]} == "--help" ? 0 : 2;
  }
  const auto model = make_model(trace::kModel);
  if (!model.ok()) {
    std::fprintf(stderr, "ldm-trace-host: %s\n", to_string(model.error()));
    return 1;
  }
  hal::FakeClock clock;
  hal::FakeBridge fake{clock, static_cast<std::uint32_t>(period)};
  hal::TracingBridge<hal::FakeBridge> bridge{fake};
  CountingWatchdog dog;
  hal::SpinLock lock;
  App<hal::TracingBridge<hal::FakeBridge>, CountingWatchdog, hal::SpinLock> app{
      bridge, dog, lock, model.value(), trace::kConfig};
  app.start();
  for (std::uint32_t t = 0; t < trace::kRunTicks; ++t) {
    app.play_sequence(trace::kSequence);
    bridge.set_tick(t);
    app.on_tick();
    app.poll();
    clock.advance();
  }
  char line[32];
  std::printf("period %lu\n", period);
  std::printf("minimum_events %u\n", static_cast<unsigned>(trace::kMinTraceEvents));
  for (std::size_t i = 0; i < bridge.size(); ++i) {
    hal::format_event(bridge[i], line);
    std::fputs(line, stdout);
  }
  char status[160];
  trace::format_status(app.status(), bridge.overflowed(), status);
  std::fputs(status, stdout);
  return 0;
}
