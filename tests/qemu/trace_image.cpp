// Firmware image: plays the fixed trace sequence through the firmware application on the real
// STM32 backend from the tick interrupt, then prints the PWM period, the fewest events the
// sequence must produce, every bridge call with its tick and the final status over semihosting,
// exactly as ldm-trace-host prints them from the fake bridge.
#include "board.hpp"
#include "ldm/app.hpp"
#include "ldm/hal/cortexm/irq.hpp"
#include "ldm/hal/cortexm/semihosting.hpp"
#include "ldm/hal/trace.hpp"
#include "trace_sequence.hpp"

namespace {

namespace sh = ldm::hal::cortexm::semihosting;
using Traced = ldm::hal::TracingBridge<ldm::board::Bridge>;
using TraceApp = ldm::App<Traced, ldm::board::Watchdog, ldm::hal::cortexm::IrqLock>;

TraceApp* g_app = nullptr;
Traced* g_bridge = nullptr;
volatile std::uint32_t g_tick = 0;

void on_tick() noexcept {
  const std::uint32_t t = g_tick;
  if (t >= ldm::trace::kRunTicks) return;  // the run is over: leave the outputs alone
  g_app->play_sequence(ldm::trace::kSequence);
  g_bridge->set_tick(t);
  g_app->on_tick();
  g_tick = t + 1;
}

}  // namespace

int main() {
  using namespace ldm;
  board::init_clocks();
  const auto model = make_model(trace::kModel);
  if (!model.ok()) {
    sh::write("trace image: model rejected\n");
    sh::exit(1);
  }
  static Traced bridge{board::bridge()};
  static hal::cortexm::IrqLock lock;
  static TraceApp app{bridge, board::watchdog(), lock, model.value(), trace::kConfig};
  g_bridge = &bridge;
  g_app = &app;
  app.start();
  board::start_tick(on_tick);
  while (g_tick < trace::kRunTicks) app.poll();

  char line[32];
  sh::write("period ");
  sh::write_dec(bridge.period_counts());
  sh::write("\nminimum_events ");
  sh::write_dec(trace::kMinTraceEvents);
  sh::write("\n");
  for (std::size_t i = 0; i < bridge.size(); ++i) {
    hal::format_event(bridge[i], line);
    sh::write(line);
  }
  char status[160];
  trace::format_status(app.status(), bridge.overflowed(), status);
  sh::write(status);
  sh::exit(0);
}
