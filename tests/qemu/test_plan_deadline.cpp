// The planning deadline at a realistic instruction rate (netduino2, Cortex-M3): QEMU runs this
// image with -icount shift=4, 62.5 million instructions per second of virtual time, about what a 72
// MHz Cortex-M3 does from flash with wait states. The SysTick tick runs at its real period (100 us:
// 6 250 instructions), the application's tick handler on it (boards/common/application.hpp, what
// ships), planning in the main loop, and the commands arrive from a second, lower-priority
// interrupt, as CAN frames would: the tick pends it (an unused device interrupt, its vector in a
// RAM table) and it submits the commands whose tick has come. (QEMU's STM32 timers cannot interrupt
// periodically: their model stops or stretches its alarm.) Scenarios: the application with the
// trace sequence (tests/common/trace_sequence.hpp), then a second App (same code, TIM4 bridge, pins
// unwired) on slow plants that make the generator work hardest: w 5 rad/s with zeta 0.3, 1.5 (heavy
// damping) and 0, full-stroke moves to near the holdable limit and retargets from moving states;
// and, at a 100 % duty limit, the family the generator's budget sweep (test_planner_budget.cpp)
// finds costliest: a short move near 60 % of the reach, retargeted back to its start a third of the
// way in. A plan that misses its start tick is dropped by the scheduler and counted (Status::late);
// the test fails unless none does. Prints the figures; the TIM2 counter gives virtual nanoseconds.
#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <new>
#include <span>

#include "application.hpp"
#include "check.hpp"
#include "ldm/hal/stm32/pwm_dir_bridge.hpp"
#include "ldm/hal/stm32/rcc_f2f4.hpp"
#include "ldm/hal/stm32/scs.hpp"
#include "trace_sequence.hpp"

namespace {

using namespace ldm;
using namespace ldm::qemu_test;
namespace stm32 = hal::stm32;
namespace scs = stm32::scs;
namespace tim = stm32::tim;
using Counter = board::CycleCounter;

// -icount shift=4: 16 ns of virtual time per instruction; TIM2 counts 1 per ns under QEMU.
constexpr std::uint32_t kNsPerInstruction = 16;

// The second App: the same application code on its own bridge (TIM4, pins not wired).
using Tim4 = stm32::PwmTimer<tim::TIM4_BASE, stm32::TimerKind::general>;
using SecondBridge = stm32::PwmDirBridge<Tim4, 1, stm32::NoPin, stm32::NoPin>;
struct NoWatchdog {
  void start() noexcept {}
  void feed() noexcept {}
};
using SecondApp = App<SecondBridge, NoWatchdog, hal::cortexm::IrqLock>;

using trace::command;
using trace::move_to;

// Near the holdable limit of the default calibration (gain 66.7 mm at 100 %, limit 57.97 %:
// 38.6 mm), across the whole stroke, with retargets while the coil moves, an e-stop and a
// move from the coasting state after its clearing.
constexpr std::int32_t kNearLimitNm = 38'000'000;
constexpr std::array<TimedCommand, 11> kSlowSequence{{
    {10, move_to(kNearLimitNm)},     // full stroke up from rest
    {1500, move_to(-kNearLimitNm)},  // retarget mid-move: the whole stroke back
    {3000, move_to(20'000'000)},     // and again, from a moving state
    {3080, move_to(-30'000'000)},    // two retargets in quick succession
    {6000, move_to(kNearLimitNm)},
    {9000, move_to(-kNearLimitNm)},
    {9400, command(CommandKind::estop)},
    {9500, command(CommandKind::clear_fault)},
    {9600, move_to(kNearLimitNm)},  // from the coasting, moving state
    {13000, move_to(0)},
    {13100, move_to(-kNearLimitNm)},
}};
// The undamped plant, the same sequence: after the e-stop it coasts on in an oscillation of up
// to about one and a half reaches, from which no one-reversal move may reach the target; the
// planner then brakes first (planner.hpp), within the same deadline.
constexpr auto kUndampedSequence = kSlowSequence;
constexpr std::uint32_t kSlowRunTicks = 17'000;

// The budget sweep's costliest family, timed from the plans themselves: from rest at 60 % of the
// reach, a move to 62 %, retargeted back a third of the way in (the retarget is taken `lead`
// ticks before its plan starts, so its plan starts from the state a third in), five times.
constexpr std::size_t kShortMoves = 5;
using ShortMoveSequence = std::array<TimedCommand, 1 + 2 * kShortMoves>;
struct Built {
  ShortMoveSequence seq{};
  std::uint32_t run_ticks = 0;
  bool ok = false;
};
Built short_retargets(const Model& m, Duty limit) {
  Built b;
  const std::int64_t reach = m.rest_nm(limit);
  const PositionNm from{static_cast<std::int32_t>(reach * 60 / 100)};
  const PositionNm to{static_cast<std::int32_t>(reach * 62 / 100)};
  const auto first = plan_optimal(m, State{}, from, limit);
  const auto shorter = plan_optimal(m, State{from.nm(), 0}, to, limit);
  if (!first.ok() || !shorter.ok()) return b;
  const std::uint32_t move_ticks = shorter.value().end_tick;
  std::uint32_t t = 10;
  std::size_t k = 0;
  b.seq[k++] = TimedCommand{t, move_to(from.nm())};
  t += first.value().end_tick + 1000;  // at rest on `from` (and its hold)
  for (std::size_t i = 0; i < kShortMoves; ++i) {
    b.seq[k++] = TimedCommand{t, move_to(to.nm())};
    // A third in, moved on by a few ticks each time: the knife edges lie somewhere near.
    b.seq[k++] = TimedCommand{t + move_ticks / 3 + 7 * static_cast<std::uint32_t>(i), move_to(from.nm())};
    t += 3 * move_ticks + 2000;  // back at rest on `from`
  }
  b.run_ticks = t;
  b.ok = true;
  return b;
}

// The moves of a sequence that must each be planned at least once (none in the fault state).
constexpr std::uint32_t moves_to_plan(std::span<const TimedCommand> seq) {
  std::uint32_t n = 0;
  bool fault = false;
  for (const TimedCommand& c : seq) {
    if (c.command.kind == CommandKind::estop) fault = true;
    if (c.command.kind == CommandKind::clear_fault) fault = false;
    if (c.command.kind == CommandKind::move && !fault) ++n;
  }
  return n;
}

// What the interrupts run for the scenario of the moment (set by main between scenarios).
using Handler = void (*)() noexcept;
std::atomic<Handler> g_tick_work{nullptr};  // the SysTick handler's work
std::atomic<Handler> g_can_work{nullptr};   // the "CAN" interrupt's work
std::uint32_t g_can_interrupts = 0;

// Submits, from the CAN interrupt, the commands of `seq` whose tick has come for `app`.
template <class AppT>
struct Player {
  AppT* app = nullptr;
  std::span<const TimedCommand> seq;
  std::size_t next = 0;
  void receive() {
    const std::uint32_t now = app->scheduler().next_tick().raw();
    // A refusal here (queue full) is counted in the application's status.
    for (; next < seq.size() && seq[next].tick <= now; ++next) (void)app->submit(seq[next].command);
  }
};

Player<board::Application> g_board_player;
Player<SecondApp> g_second_player;
SecondApp* g_second = nullptr;

void board_can() noexcept { g_board_player.receive(); }
void second_can() noexcept { g_second_player.receive(); }
void second_tick() noexcept { g_second->on_tick(); }
// The CAN stand-in: device interrupt 50 (TIM5's slot, TIM5 itself unused), at a lower priority
// than the tick, its vector in a RAM copy of the table.
constexpr unsigned kCanIrq = 50;
constexpr std::size_t kVectors = 16 + 81;
alignas(512) std::uint32_t g_vectors[kVectors];

void scenario_tick() noexcept {
  if (const Handler h = g_tick_work.load(std::memory_order_acquire)) h();
  scs::nvic().ISPR[kCanIrq / 32] = 1u << (kCanIrq % 32);  // a frame arrived: taken after the tick
}

extern "C" void can_isr() noexcept {
  ++g_can_interrupts;
  if (const Handler h = g_can_work.load(std::memory_order_acquire)) h();
}

void start_can_interrupt() {
  std::memcpy(g_vectors, reinterpret_cast<const void*>(0x0800'0000), sizeof g_vectors);  // the flash table
  g_vectors[16 + kCanIrq] = reinterpret_cast<std::uint32_t>(&can_isr);
  asm volatile("dsb" ::: "memory");
  scs::scb().VTOR = reinterpret_cast<std::uint32_t>(g_vectors);
  asm volatile("dsb\n\tisb" ::: "memory");
  stm32::f2f4::RccRegisters& rcc = stm32::f2f4::rcc();
  rcc.APB1ENR = rcc.APB1ENR | stm32::f2f4::APB1ENR_TIM4EN;  // the second App's bridge
  (void)rcc.APB1ENR;
  scs::systick_set_priority(0);  // the tick preempts the CAN interrupt, never the reverse
  scs::nvic_set_priority(kCanIrq, 1);
  scs::nvic_enable(kCanIrq);
}

struct Totals {
  std::uint32_t plans = 0, late = 0, outdated = 0, rejected = 0, worst_poll_ns = 0;
};
Totals g_totals;

// Runs `app` for `ticks` of its own ticks with the main loop polling it, timing every poll.
template <class AppT>
void run(const char* name, AppT& app, std::uint32_t ticks) {
  std::uint32_t worst = 0;
  while (app.scheduler().next_tick().raw() < ticks) {
    const std::uint32_t t0 = Counter::now();
    app.poll();
    const std::uint32_t dt = Counter::now() - t0;
    if (dt > worst) worst = dt;
  }
  const Status st = app.status();
  g_can_work.store(nullptr, std::memory_order_release);  // no more commands but an e-stop:
  (void)app.submit(command(CommandKind::estop));         // the bridge off for the next scenario
  for (const std::uint32_t t = app.scheduler().next_tick().raw();
       app.scheduler().next_tick().raw() < t + 2;) {
  }
  g_tick_work.store(nullptr, std::memory_order_release);
  sh::write(name);
  sh::write(": plans ");
  sh::write_dec(st.plans);
  sh::write(", late ");
  sh::write_dec(st.late);
  sh::write(", outdated ");
  sh::write_dec(st.outdated);
  sh::write(", refused ");
  sh::write_dec(st.rejected);
  sh::write(", superseded ");
  sh::write_dec(st.superseded);
  sh::write(", worst poll ");
  sh::write_dec(worst / 1000);
  sh::write(" us (");
  sh::write_dec(worst / kNsPerInstruction);
  sh::write(" instructions of time)\n");
  for (Refusal r; app.next_refusal(r);) {
    sh::write("  refused: the command taken at tick ");
    sh::write_dec(r.tick);
    sh::write(", ");
    sh::write(to_string(r.reason));
    if (r.reason == Reject::plan_failed) {
      sh::write(": ");
      sh::write(to_string(r.plan_error));
    }
    sh::write("\n");
  }
  g_totals.plans += st.plans;
  g_totals.late += st.late;
  g_totals.outdated += st.outdated;
  g_totals.rejected += st.rejected;
  if (worst > g_totals.worst_poll_ns) g_totals.worst_poll_ns = worst;
}

// A second App on another plant, playing `seq` (or, with `short_moves`, short_retargets()).
void run_second(const char* name, std::uint32_t omega_urad_s, std::uint32_t zeta_ppm, Duty limit,
                std::span<const TimedCommand> seq, std::uint32_t run_ticks, bool short_moves = false) {
  const auto model =
      make_model(ModelSpec{omega_urad_s, zeta_ppm, board::kDefaultGainNmPerDuty, board::kTickUs});
  if (!model.ok()) {
    sh::write("  FAIL model rejected\n");
    ++failures;
    return;
  }
  static hal::cortexm::IrqLock lock;
  static SecondBridge bridge;
  static NoWatchdog dog;
  static bool bridge_started = false;
  if (!bridge_started) {
    bridge.init(board::kPwmPeriodCounts);
    bridge_started = true;
  }
  // A fresh App per plant (the previous one is left latched in the fault state, bridge off).
  alignas(SecondApp) static unsigned char storage[sizeof(SecondApp)];
  static Model held;
  held = model.value();
  static Built built;
  if (short_moves) {
    built = short_retargets(held, limit);
    if (!built.ok) {
      sh::write("  FAIL the short-move sequence could not be planned\n");
      ++failures;
      return;
    }
    seq = built.seq;
    run_ticks = built.run_ticks;
  }
  AppConfig config = board::application_config();
  config.limit = limit;
  SecondApp* app = new (storage) SecondApp{bridge, dog, lock, held, config};
  app->start();
  g_second = app;
  g_second_player = Player<SecondApp>{app, seq, 0};
  g_can_work.store(second_can, std::memory_order_release);
  g_tick_work.store(second_tick, std::memory_order_release);
  run(name, *app, run_ticks);
}

}  // namespace

int main() {
  sh::write("test_plan_deadline on ");
  sh::write(board::kName);
  sh::write(": -icount shift=4 (62.5 million instructions per second), SysTick at ");
  sh::write_dec(board::kTickHz);
  sh::write(" Hz, lead ");
  sh::write_dec(board::application_config().lead.count());
  sh::write(" ticks\n");
  board::init_clocks();
  board::start_cycle_counter();

  // The rate really is 62.5 MIPS: 1000 nops take 16 us of virtual time.
  const std::uint32_t empty = Counter::measure([] {});
  const std::uint32_t nops = Counter::measure([] { asm volatile(".rept 1000\n\tnop\n\t.endr"); }) - empty;
  figure_in_range("virtual_ns_per_1000_instructions", nops, "ns", 1000 * kNsPerInstruction - 100,
                  1000 * kNsPerInstruction + 100);

  board::Application& app = board::make_application();
  app.start();
  g_board_player = Player<board::Application>{&app, trace::kSequence, 0};
  g_can_work.store(board_can, std::memory_order_release);
  g_tick_work.store(board::application_tick, std::memory_order_release);
  start_can_interrupt();
  board::start_tick(scenario_tick);
  run("application, trace sequence", app, trace::kRunTicks);

  const Duty limit = board::kDefaultLimit;
  run_second("w 5 rad/s, zeta 0.3, full strokes and retargets", 5'000'000, 300'000, limit, kSlowSequence,
             kSlowRunTicks);
  run_second("w 5 rad/s, zeta 1.5 (heavy damping)", 5'000'000, 1'500'000, limit, kSlowSequence,
             kSlowRunTicks);
  run_second("w 5 rad/s, zeta 0 (undamped)", 5'000'000, 0, limit, kUndampedSequence, kSlowRunTicks);
  run_second("w 5 rad/s, zeta 0.3, limit 100 %, short moves retargeted back", 5'000'000, 300'000,
             Duty::full(), {}, 0, true);
  run_second("w 12 rad/s, zeta 1.25, limit 100 %, short moves retargeted back", 12'000'000, 1'250'000,
             Duty::full(), {}, 0, true);
  board::TickSource::stop();
  scs::nvic_disable(kCanIrq);

  sh::write("CAN interrupts taken: ");
  sh::write_dec(g_can_interrupts);
  sh::write("; plans outdated (planned again): ");
  sh::write_dec(g_totals.outdated);
  sh::write("\n");
  figure("stale_plans_realistic_rate", g_totals.late, "plans", 0);
  // Every move of the four runs is planned at least once (replans come on top).
  constexpr std::uint32_t kMovesToPlan = moves_to_plan(trace::kSequence) + 2 * moves_to_plan(kSlowSequence) +
                                         moves_to_plan(kUndampedSequence) + 2 * (1 + 2 * kShortMoves);
  figure_at_least("plans_realistic_rate", g_totals.plans, "plans", kMovesToPlan);
  figure("plan_time_worst_realistic_rate", g_totals.worst_poll_ns / 1000, "us", kPlanDeadlineUs);
  check_eq("commands refused (queue full, in fault, plan failed)", g_totals.rejected, 0);
  finish("test_plan_deadline");
}
