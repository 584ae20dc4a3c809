// Google Benchmark figures for the firmware core on the host: the time-optimal generator
// (short and long moves, a moving start) and one application tick (scheduler + estimator).
#include <benchmark/benchmark.h>

#include "ldm/app.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/planner.hpp"

namespace {

using namespace ldm;

Model model(std::uint32_t w_urad, std::uint32_t zeta_ppm) {
  return make_model(ModelSpec{w_urad, zeta_ppm, 66'666'667, 100}).value();
}

// Inputs pass through DoNotOptimize so the constexpr generator cannot be folded at compile time.
void plan_loop(benchmark::State& state, const Model& m, State start, std::int32_t target_nm) {
  for (auto _ : state) {
    benchmark::DoNotOptimize(start);
    benchmark::DoNotOptimize(target_nm);
    auto plan = plan_optimal(m, start, PositionNm{target_nm}, Duty::full());
    benchmark::DoNotOptimize(plan);
  }
}

void BM_PlanOptimal_Default10mm(benchmark::State& state) {
  plan_loop(state, model(50'000'000, 700'000), State{}, 10'000'000);
}
BENCHMARK(BM_PlanOptimal_Default10mm);

void BM_PlanOptimal_SlowOverdampedFullStroke(benchmark::State& state) {
  plan_loop(state, model(5'000'000, 1'500'000), State{-60'000'000, 0}, 60'000'000);
}
BENCHMARK(BM_PlanOptimal_SlowOverdampedFullStroke);

void BM_PlanOptimal_MovingStartUndamped(benchmark::State& state) {
  plan_loop(state, model(200'000'000, 0), State{3'000'000, 9'000'000}, -20'000'000);
}
BENCHMARK(BM_PlanOptimal_MovingStartUndamped);

void BM_MakeModel(benchmark::State& state) {
  ModelSpec spec{50'000'000, 700'000, 66'666'667, 100};
  for (auto _ : state) {
    benchmark::DoNotOptimize(spec);
    auto m = make_model(spec);
    benchmark::DoNotOptimize(m);
  }
}
BENCHMARK(BM_MakeModel);

struct NullBridge {
  std::uint32_t period_counts() const noexcept { return 3600; }
  hal::Status set_compare(std::uint32_t c) noexcept {
    last = c;
    return hal::Status::ok;
  }
  hal::Status set_direction(hal::Direction) noexcept { return hal::Status::ok; }
  hal::Status enable() noexcept { return hal::Status::ok; }
  void disable() noexcept {}
  std::uint32_t last = 0;
};

struct NullDog {
  void start() noexcept {}
  void feed() noexcept {}
};

// The application's tick while a move plays (no command that tick): what the interrupt runs.
void BM_AppTick(benchmark::State& state) {
  const Model m = model(50'000'000, 700'000);
  NullBridge bridge;
  NullDog dog;
  hal::SpinLock lock;
  App<NullBridge, NullDog, hal::SpinLock> app{bridge, dog, lock, m, AppConfig{}};
  app.start();
  Command c;
  c.target = PositionNm{10'000'000};
  (void)app.submit(c);
  for (int i = 0; i < 8; ++i) {
    app.on_tick();
    app.poll();
  }
  for (auto _ : state) {
    app.on_tick();
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_AppTick);

}  // namespace
