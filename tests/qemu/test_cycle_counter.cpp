// QEMU image: calibrates the TIM2 cycle counter under -icount shift=0 (one count per
// instruction) on fixed nop sequences, and checks the SysTick tick rate against it.
#include <atomic>
#include <cstdint>

#include "board.hpp"
#include "check.hpp"

namespace {

using namespace ldm::qemu_test;
using Counter = ldm::board::CycleCounter;

std::atomic<std::uint32_t> g_ticks{0};
void on_tick() noexcept {
  g_ticks.store(g_ticks.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
}

void print_count(const char* what, std::uint32_t value) {
  sh::write("  ");
  sh::write(what);
  sh::write(": ");
  sh::write_dec(value);
  sh::write("\n");
}

}  // namespace

int main() {
  namespace board = ldm::board;
  sh::write("test_cycle_counter on ");
  sh::write(board::kName);
  sh::write("\n");
  board::start_cycle_counter();

  // The same measurements twice: under -icount they must repeat exactly.
  const std::uint32_t empty = Counter::measure([] {});
  const std::uint32_t nop100 = Counter::measure([] { asm volatile(".rept 100\n\tnop\n\t.endr"); });
  const std::uint32_t nop1000 = Counter::measure([] { asm volatile(".rept 1000\n\tnop\n\t.endr"); });
  const std::uint32_t empty2 = Counter::measure([] {});
  const std::uint32_t nop100_2 = Counter::measure([] { asm volatile(".rept 100\n\tnop\n\t.endr"); });

  section("raw counts between two reads of TIM2 CNT:");
  print_count("empty", empty);
  print_count("100 nops", nop100);
  print_count("1000 nops", nop1000);
  section("calibration (overhead = empty measurement):");
  print_count("overhead, counts", empty);
  print_count("100 nops minus overhead", nop100 - empty);
  print_count("1000 nops minus overhead", nop1000 - empty);
  figure_in_range("cycle_counter_100_nops", nop100 - empty, "counts", 99, 101);
  figure_in_range("cycle_counter_1000_nops", nop1000 - empty, "counts", 999, 1001);
  figure_in_range("cycle_counter_overhead", empty, "counts", 1, 8);
  check_eq("empty measurement repeats", empty2, empty);
  check_eq("100-nop measurement repeats", nop100_2, nop100);

  // SysTick at kTickHz from kCoreHz: QEMU advances 1 ns per instruction (shift=0) and TIM2
  // counts at 1 GHz, so a tick is 1e9 / kTickHz counts of virtual time.
  section("tick rate against the counter:");
  board::start_tick(on_tick);
  constexpr std::uint32_t kTicks = 10;
  constexpr std::uint32_t kSpinLimit = 100'000'000;
  std::uint32_t spins = 0;
  while (g_ticks.load() < 1 && ++spins < kSpinLimit) {
  }
  const std::uint32_t t0 = Counter::now();
  while (g_ticks.load() < 1 + kTicks && ++spins < kSpinLimit) {
  }
  const std::uint32_t t1 = Counter::now();
  board::TickSource::stop();
  check_range("ticks seen", g_ticks.load(), 1 + kTicks, 1 + kTicks);
  constexpr std::uint32_t kCountsPerTick = 1'000'000'000u / board::kTickHz;
  figure_in_range("cycle_counter_per_tick", (t1 - t0) / kTicks, "counts",
                  kCountsPerTick - kCountsPerTick / 100, kCountsPerTick + kCountsPerTick / 100);
  check_eq("TickSource::now() counted every interrupt", board::TickSource{}.now().raw(), g_ticks.load());
  finish("test_cycle_counter");
}
