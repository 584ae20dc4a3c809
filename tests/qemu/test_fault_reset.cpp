// QEMU image: a processor fault on purpose, the fault handler's reset, and what the next boot
// does. QEMU keeps RAM across the SYSRESETREQ the handler requests (its RCC reads 0, so there
// are no reset flags: the record in .noinit alone tells the next boot what happened).
// Boot 1, a power-on: the application starts idle and plays a move; mid-move the image executes
// an undefined instruction. Default_Handler (boards/common/handlers.cpp) turns the bridge off
// (the hook below checks the timer), writes its record and resets the MCU.
// Boot 2: take_start_cause() finds the record, StartCause::fault_reset; the application starts
// latched in the fault state (Fault::cpu_fault) and plays nothing: a move is refused and the
// bridge stays off; after a clear command a move plays again.
#include <cstdint>

#define LDM_QEMU_OWN_FAULT_HOOK
#include "application.hpp"
#include "check.hpp"
#include "start_cause.hpp"

namespace {

using namespace ldm;
using namespace ldm::qemu_test;

// What this image carries across its own reset, in .noinit (QEMU starts with RAM zeroed).
struct Carried {
  std::uint32_t magic;
  std::uint32_t boots;
  std::uint32_t exception;  // what the hook saw
  std::uint32_t failures;   // checks failed in the fault handler
};
__attribute__((section(".noinit"))) volatile Carried g_carried;
constexpr std::uint32_t kCarriedMagic = 0xB007'C0DE;

using Timer = board::Bridge::OutputsType::TimerType;

Command move_to(std::int32_t nm) {
  Command c;
  c.target = PositionNm{nm};
  return c;
}
Command command(CommandKind k) {
  Command c;
  c.kind = k;
  return c;
}

// Polls the application until `done()` or `ticks` more ticks have been played.
template <class Done>
bool run_until(board::Application& app, std::uint32_t ticks, Done done) {
  const std::uint32_t end = app.status().tick + ticks;
  while (static_cast<std::int32_t>(app.status().tick - end) < 0) {
    app.poll();
    if (done()) return true;
  }
  return false;
}

bool bridge_off() {
  const hal::stm32::tim::Registers& t = Timer::regs();
  return !board::bridge().enabled() && t.CCR1 == 0 && t.CCR2 == 0;
}

[[noreturn]] void first_boot(StartCause cause) {
  section("boot 1: power-on");
  check_eq("start cause (0: power-on)", static_cast<std::uint32_t>(cause), 0);
  board::Application& app = board::make_application();
  app.start(cause);
  check_eq("state idle", static_cast<std::uint32_t>(app.status().state),
           static_cast<std::uint32_t>(AppState::idle));
  board::start_tick(board::application_tick);
  check_eq("move accepted", app.submit(move_to(10'000'000)) == Reject::none ? 1 : 0, 1);
  const bool driving =
      run_until(app, 200, [] { return board::bridge().enabled() && Timer::regs().CCR1 != 0; });
  check_eq("the move drives the bridge", driving ? 1 : 0, 1);
  check_eq("plans", app.status().plans, 1);
  if (failures != 0) finish("test_fault_reset");
  sh::write("executing an undefined instruction mid-move\n");
  asm volatile("udf #0");
  sh::write("  FAIL the undefined instruction returned\n");
  sh::exit(1);
}

[[noreturn]] void second_boot(StartCause cause, const board::FaultRecord& record) {
  section("boot 2: after the fault handler's reset");
  check_eq("checks in the fault handler failed", g_carried.failures, 0);
  check_eq("start cause (2: fault reset)", static_cast<std::uint32_t>(cause),
           static_cast<std::uint32_t>(StartCause::fault_reset));
  check_eq("recorded exception number", record.exception, g_carried.exception);
  board::Application& app = board::make_application();
  app.start(cause);
  Status st = app.status();
  check_eq("state fault", static_cast<std::uint32_t>(st.state), static_cast<std::uint32_t>(AppState::fault));
  check_eq("fault reason (5: processor fault)", static_cast<std::uint32_t>(st.fault),
           static_cast<std::uint32_t>(Fault::cpu_fault));
  check_eq("status start cause", static_cast<std::uint32_t>(st.start_cause),
           static_cast<std::uint32_t>(StartCause::fault_reset));
  check_eq("bridge off", bridge_off() ? 1 : 0, 1);

  board::start_tick(board::application_tick);
  check_eq("move queued (refused at the tick)", app.submit(move_to(10'000'000)) == Reject::none ? 1 : 0, 1);
  std::uint32_t polls_on = 0;
  run_until(app, 300, [&] {
    if (!bridge_off()) ++polls_on;
    return false;
  });
  st = app.status();
  check_eq("polls over 300 ticks that saw the bridge on", polls_on, 0);
  check_eq("plans", st.plans, 0);
  check_eq("moves refused", st.rejected, 1);
  check_eq("refused because in fault", static_cast<std::uint32_t>(st.last_reject),
           static_cast<std::uint32_t>(Reject::in_fault));
  check_eq("still latched", static_cast<std::uint32_t>(st.state),
           static_cast<std::uint32_t>(AppState::fault));

  section("clear, then a move plays");
  check_eq("clear queued", app.submit(command(CommandKind::clear_fault)) == Reject::none ? 1 : 0, 1);
  run_until(app, 5, [] { return false; });
  check_eq("move accepted", app.submit(move_to(10'000'000)) == Reject::none ? 1 : 0, 1);
  const bool driving =
      run_until(app, 200, [] { return board::bridge().enabled() && Timer::regs().CCR1 != 0; });
  check_eq("the move drives the bridge", driving ? 1 : 0, 1);
  check_eq("plans", app.status().plans, 1);
  check_eq("no record left for a third boot (cause power-on)",
           static_cast<std::uint32_t>(board::take_start_cause()), 0);
  finish("test_fault_reset");
}

}  // namespace

// Inside Default_Handler, after force_bridge_off() and the record, before the reset: the outputs
// must already be off (compares 0 and loaded: the counter restarted), the record readable.
extern "C" void ldm_fault_hook(std::uint32_t exception_number) noexcept {
  const hal::stm32::tim::Registers& t = Timer::regs();
  const std::uint32_t counter = t.CNT;  // first: counts since force_bridge_off's update event
  sh::write("fault handler: exception ");
  sh::write_dec(exception_number);
  sh::write("\n");
  check_eq("  TIM3 CCR1 after force_bridge_off", t.CCR1, 0);
  check_eq("  TIM3 CCR2 after force_bridge_off", t.CCR2, 0);
  check_range("  TIM3 CNT (restarted: the 0 loaded at once)", counter, 0, 100);
  g_carried.exception = exception_number;
  g_carried.failures = failures;
  sh::write("resetting (SYSRESETREQ)\n");
}

int main() {
  sh::write("test_fault_reset on ");
  sh::write(board::kName);
  sh::write("\n");
  if (g_carried.magic != kCarriedMagic) {
    g_carried.magic = kCarriedMagic;
    g_carried.boots = 0;
    g_carried.exception = 0;
    g_carried.failures = 0;
  }
  g_carried.boots = g_carried.boots + 1;
  board::FaultRecord record{};
  const StartCause cause = board::take_start_cause(&record);
  board::init_clocks();
  if (g_carried.boots == 1) first_boot(cause);
  if (g_carried.boots == 2) second_boot(cause, record);
  sh::write("  FAIL a third boot: the reset loops\n");
  sh::exit(1);
}
