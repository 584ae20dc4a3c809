// What two contexts share, on real threads: the mailbox and ring that carry values between
// contexts, the scheduler's fault latch against the tick, and the whole application with its
// tick, its planning and a command producer each on a thread of its own. Built and run under
// ThreadSanitizer too (the tsan preset), where a data race fails the test.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <random>
#include <thread>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/command.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/mailbox.hpp"
#include "ldm/scheduler.hpp"

namespace {

using namespace ldm;

// Sanitizers slow threads down by 5 to 20 times: fewer rounds there, the same checks.
// Every wait yields its processor: the tests must finish when their threads share one core (a
// loaded CI machine; the test concurrency_one_core runs them so), where a busy wait spins
// through whole time slices while the thread it waits for has no processor.
#if defined(__SANITIZE_THREAD__) || defined(__SANITIZE_ADDRESS__)
constexpr int kScale = 10;
#else
constexpr int kScale = 1;
#endif

void print_figure(const char* name, long long value, const char* unit, const char* limit) {
  std::printf("figure %s %lld %s (limit %s)\n", name, value, unit, limit);
}

// A bridge whose every call is counted with atomics (calls come from several threads, under
// the scheduler's lock), and that counts writes made while the test holds the fault latched.
struct CountingBridge {
  std::uint32_t period_counts() const noexcept { return 1000; }
  hal::Status set_compare(std::uint32_t c) noexcept {
    note_write();
    compare.store(c);
    return hal::Status::ok;
  }
  hal::Status set_direction(hal::Direction) noexcept {
    note_write();
    return hal::Status::ok;
  }
  hal::Status enable() noexcept {
    note_write();
    enabled.store(true);
    return hal::Status::ok;
  }
  void disable() noexcept { enabled.store(false); }
  void note_write() noexcept {
    writes.fetch_add(1);
    if (latched.load()) writes_while_latched.fetch_add(1);
  }
  std::atomic<std::uint32_t> compare{0};
  std::atomic<bool> enabled{false};
  std::atomic<std::uint64_t> writes{0};
  std::atomic<bool> latched{false};  // set by the test between fault() and clear_fault()
  std::atomic<std::uint64_t> writes_while_latched{0};
};

struct NullDog {
  void start() noexcept {}
  void feed() noexcept { feeds.fetch_add(1, std::memory_order_relaxed); }
  std::atomic<std::uint64_t> feeds{0};
};

// A value whose words must always agree: a torn read shows as a mismatch.
struct Words {
  std::uint64_t seq = 0;
  std::uint64_t copy[6] = {};
};

TEST(Mailbox, ReaderSeesWholeValuesInPublicationOrder) {
  Mailbox<Words, 3> box;
  const std::uint64_t n = 400'000 / kScale;
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (std::uint64_t i = 1; i <= n; ++i) {
      Words& w = box.writer_slot();
      w.seq = i;
      for (auto& c : w.copy) c = i * 2654435761u;
      box.publish();
    }
    done = true;
  });
  std::uint8_t mine = Mailbox<Words, 3>::kReaderFirst;
  std::uint64_t last = 0, taken = 0, torn = 0, backwards = 0;
  for (;;) {
    const bool finished = done.load();
    while (box.take(mine)) {
      const Words& w = box.slot(mine);
      for (auto c : w.copy) torn += c != w.seq * 2654435761u ? 1 : 0;
      backwards += w.seq <= last ? 1 : 0;
      last = w.seq;
      ++taken;
    }
    if (finished) break;
    std::this_thread::yield();
  }
  writer.join();
  print_figure("mailbox_torn_values", static_cast<long long>(torn), "values", "0");
  EXPECT_EQ(torn, 0u);
  EXPECT_EQ(backwards, 0u);
  EXPECT_EQ(last, n);  // the latest value is never lost
  EXPECT_GT(taken, 0u);
}

TEST(SpscRing, EveryValueArrivesOnceInOrder) {
  SpscRing<std::uint32_t, 8> ring;
  const std::uint32_t n = 1'000'000 / kScale;
  std::thread producer([&] {
    for (std::uint32_t i = 1; i <= n;) {
      if (ring.push(i))
        ++i;
      else
        std::this_thread::yield();  // full
    }
  });
  std::uint32_t expect = 1, wrong = 0, v = 0;
  while (expect <= n) {
    if (ring.pop(v)) {
      wrong += v != expect ? 1 : 0;
      ++expect;
    } else {
      std::this_thread::yield();  // empty
    }
  }
  producer.join();
  EXPECT_EQ(wrong, 0u);
  EXPECT_FALSE(ring.pop(v));
}

// A writer thread posts profiles as fast as it can while the "tick" plays. Profile i plays
// i*8, i*8+1, ..., i*8+7 (held): any torn read would break that sequence.
TEST(Scheduler, MailboxNeverTearsAProfileUnderConcurrentSubmission) {
  CountingBridge bridge;
  hal::SpinLock lock;
  Scheduler<CountingBridge, hal::SpinLock> sched{bridge, lock, Duty::full()};
  const int n = 3000;
  std::atomic<bool> done{false};
  std::atomic<bool> ticking{false};
  std::thread writer([&] {
    while (!ticking.load()) std::this_thread::yield();
    for (int i = 1; i <= n; ++i) {
      Profile p;
      for (int k = 0; k < 7; ++k) p.push(Duty::from_q16(i * 8 + k), Ticks{1});
      p.push(Duty::from_q16(i * 8 + 7), Ticks{0});
      sched.submit_asap(p);
    }
    done = true;
  });
  std::int32_t prev = -1;
  int swaps = 0;
  int after_done = 16;  // ticks after the writer finished: the last profile must play
  ticking = true;
  while (!done.load() || after_done-- > 0) {
    const std::int32_t d = sched.on_tick().q16();
    if (d == 0 && prev == -1) continue;  // nothing queued yet
    const bool next_in_profile = d == prev + 1 && d % 8 != 0;
    const bool held = d == prev && d % 8 == 7;
    const bool new_profile = d % 8 == 0 && d / 8 > prev / 8;
    ASSERT_TRUE(next_in_profile || held || new_profile) << "prev " << prev << " got " << d;
    swaps += new_profile ? 1 : 0;
    prev = d;
  }
  writer.join();
  EXPECT_GT(swaps, 0);
  EXPECT_EQ(prev, n * 8 + 7);
}

// Issue: a fault arriving between the tick's state check and the bridge enable pulsed the
// enable after the fault had returned. Here a thread faults and clears while the tick starts
// profiles from idle (each start enables the bridge): after fault() returns and until
// clear_fault() is called, the bridge must see no enable and no write at all.
TEST(Scheduler, AFaultWinsNoBridgeWriteAfterItHasLatched) {
  CountingBridge bridge;
  hal::SpinLock lock;
  Scheduler<CountingBridge, hal::SpinLock> sched{bridge, lock, Duty::full()};
  const int rounds = 200'000 / kScale;
  std::atomic<bool> stop{false};
  std::atomic<std::uint64_t> enabled_while_latched{0};
  std::thread tick([&] {
    Profile p;
    p.push(Duty::from_centi_pct(4000), Ticks{1});
    p.push(Duty::from_centi_pct(-2000), Ticks{1});
    p.push(Duty::from_centi_pct(1000), Ticks{0});
    std::uint32_t k = 0;
    while (!stop.load(std::memory_order_relaxed)) {
      if (++k % 3 == 0) sched.submit(p, sched.next_tick(), sched.basis());
      sched.on_tick();
      // Every round waits for this thread to enable the bridge: on one core, without the
      // yield, each round would cost a whole time slice of ticks.
      if (k % 64 == 0) std::this_thread::yield();
    }
  });
  std::mt19937 rng{7};
  int rounds_enabled = 0;  // rounds that found the tick driving: the race windows were open
  for (int i = 0; i < rounds; ++i) {
    for (int wait = 0; wait < 100'000 && !bridge.enabled.load(); ++wait) std::this_thread::yield();
    rounds_enabled += bridge.enabled.load() ? 1 : 0;
    for (int spin = static_cast<int>(rng() % 256); spin > 0; --spin)
      std::atomic_signal_fence(std::memory_order_seq_cst);
    sched.fault(Fault::external);
    bridge.latched = true;
    if (bridge.enabled.load()) enabled_while_latched.fetch_add(1);
    for (int spin = static_cast<int>(rng() % 64); spin > 0; --spin)
      std::atomic_signal_fence(std::memory_order_seq_cst);
    if (bridge.enabled.load()) enabled_while_latched.fetch_add(1);
    bridge.latched = false;
    sched.clear_fault();
  }
  stop = true;
  tick.join();
  print_figure("bridge_writes_after_fault", static_cast<long long>(bridge.writes_while_latched.load()),
               "writes", "0");
  EXPECT_EQ(bridge.writes_while_latched.load(), 0u);
  EXPECT_EQ(enabled_while_latched.load(), 0u);
  EXPECT_GT(rounds_enabled, rounds / 2) << "the tick hardly ran: proves nothing";
}

// Issue: a clear racing a fault could leave the latch set with reason `none`. Each round one
// thread faults and another clears at the same moment; whatever the order, a latched fault
// keeps its reason.
TEST(Scheduler, AClearRacingAFaultNeverLosesTheReason) {
  CountingBridge bridge;
  hal::SpinLock lock;
  Scheduler<CountingBridge, hal::SpinLock> sched{bridge, lock, Duty::full()};
  const int rounds = 100'000 / kScale;
  // A random delay before each side acts, so both orders (and the overlap) occur.
  const auto spin = [](std::uint64_t n) {
    for (; n > 0; --n) std::atomic_signal_fence(std::memory_order_seq_cst);
  };
  std::atomic<int> go{0};
  std::atomic<int> finished{0};
  std::thread clearer([&] {
    std::mt19937 rng{5};
    for (int i = 1; i <= rounds; ++i) {
      while (go.load() != i) std::this_thread::yield();
      spin(i % 2 == 0 ? rng() % 400 : rng() % 50);
      sched.clear_fault();
      finished.store(i);
    }
  });
  std::mt19937 rng{3};
  int lost = 0, latched = 0, cleared = 0;
  for (int i = 1; i <= rounds; ++i) {
    if (i % 2 == 0) sched.fault(Fault::bridge_io);  // sometimes already latched when the race starts
    go.store(i);
    spin(i % 2 == 0 ? rng() % 50 : rng() % 400);
    sched.fault(Fault::external);
    while (finished.load() != i) std::this_thread::yield();
    if (sched.state() == SchedulerState::fault) {
      ++latched;
      lost += sched.fault_reason() == Fault::none ? 1 : 0;
    } else {
      ++cleared;
    }
  }
  clearer.join();
  print_figure("fault_reasons_lost", lost, "rounds", "0");
  std::printf("%d rounds ended latched, %d cleared\n", latched, cleared);
  EXPECT_EQ(lost, 0);
  // (Which side wins depends on the scheduling: on a loaded machine the two threads may hardly
  // overlap, so the split is printed, not asserted.)
}

// The application as Linux runs it: the tick on one thread, planning on another, commands from
// a third. Every command is executed or refused with a reason; afterwards a last move lands.
TEST(App, TickPlanningAndCommandsOnThreeThreads) {
  CountingBridge bridge;
  NullDog dog;
  hal::SpinLock lock;
  const Model model = make_model(ModelSpec{50'000'000, 300'000, 66'666'667, 100}).value();
  // A tick of at least 20 us (a sleep: the threads share two cores) and a lead of 100 ticks:
  // plenty for a plan even under a sanitizer; a plan that is late anyway is made again.
  App<CountingBridge, NullDog, hal::SpinLock> app{
      bridge, dog, lock, model, AppConfig{Duty::from_centi_pct(6000), Ticks{100}, Ticks{2}}};
  app.start();
  const int commands = 20'000 / kScale;
  std::atomic<bool> stop{false};
  std::atomic<std::uint64_t> refused_reported{0};
  std::thread tick([&] {
    while (!stop.load(std::memory_order_relaxed)) {
      std::this_thread::sleep_for(std::chrono::microseconds{20});
      app.on_tick();
    }
  });
  std::thread main_loop([&] {
    Refusal r;
    while (!stop.load(std::memory_order_relaxed)) {
      app.poll();
      while (app.next_refusal(r)) refused_reported.fetch_add(1);
      std::this_thread::yield();
    }
  });
  std::mt19937 rng{11};
  std::uint64_t refused_at_submit = 0;
  const auto send = [&](const Command& c) {
    const Reject why = app.submit(c);
    if (why != Reject::none) ++refused_at_submit;
    return why == Reject::none;
  };
  for (int i = 0; i < commands; ++i) {
    Command c;
    const unsigned pick = rng() % 16;
    c.kind = pick == 0 ? CommandKind::estop : pick == 1 ? CommandKind::clear_fault : CommandKind::move;
    c.target = PositionNm{static_cast<std::int32_t>(rng() % 7'000'000)};
    if (pick == 2) c.target = PositionNm{60'000'000};  // not holdable: refused by the planner
    send(c);
    if (rng() % 4 == 0) std::this_thread::sleep_for(std::chrono::microseconds{rng() % 100});
  }
  Command clear;
  clear.kind = CommandKind::clear_fault;
  while (!send(clear)) std::this_thread::yield();
  Command last;
  last.target = PositionNm{3'000'000};
  while (!send(last)) std::this_thread::yield();
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds{20};
  while (!app.status().move_done && std::chrono::steady_clock::now() < give_up)
    std::this_thread::sleep_for(std::chrono::milliseconds{1});
  stop = true;
  tick.join();
  main_loop.join();
  Refusal r;
  while (app.next_refusal(r)) refused_reported.fetch_add(1);
  const Status st = app.status();
  EXPECT_TRUE(st.move_done) << "the last move never finished";
  EXPECT_EQ(st.target.nm(), 3'000'000);
  EXPECT_EQ(st.fault, Fault::none);
  // Every refusal is counted, and each one not returned to the producer is reported.
  EXPECT_EQ(st.rejected, refused_at_submit + refused_reported.load() + st.refusals_lost);
  EXPECT_GT(st.plans, 0u);
  std::printf("%u commands refused (%u not reported one by one: the main loop fell behind)\n", st.rejected,
              st.refusals_lost);
}

}  // namespace
