// Benchmarks of the host plant model: 1000 ticks of 100 us (0.1 s) per iteration, for the
// exact ideal plant and the full plant with averaged and with 20 kHz switching PWM.
#include <benchmark/benchmark.h>

#include "ldm/host/plant.hpp"

namespace {

constexpr int kTicks = 1000;
constexpr double kTickS = 1e-4;

// A move that exercises friction, reversals and the hold: push, brake, hold.
double staged_duty(int tick) {
  if (tick < 150) return 0.4;
  if (tick < 260) return -0.2;
  return 0.15;
}

void run_ticks(benchmark::State& state, ldm::host::Plant& plant) {
  for (auto _ : state) {
    plant.reset({});
    for (int n = 0; n < kTicks; ++n) {
      plant.advance(kTickS, staged_duty(n));
      benchmark::DoNotOptimize(plant.state());
    }
  }
  state.SetItemsProcessed(state.iterations() * kTicks);
}

void BM_IdealPlant1000Ticks(benchmark::State& state) {
  auto plant = ldm::host::make_ideal_plant(ldm::host::default_plant());
  run_ticks(state, *plant);
}
BENCHMARK(BM_IdealPlant1000Ticks);

void BM_FullPlantAveraged1000Ticks(benchmark::State& state) {
  auto plant = ldm::host::make_full_plant(ldm::host::default_plant(), {ldm::host::PwmModel::averaged});
  run_ticks(state, *plant);
}
BENCHMARK(BM_FullPlantAveraged1000Ticks)->Unit(benchmark::kMicrosecond);

void BM_FullPlantSwitching20kHz1000Ticks(benchmark::State& state) {
  auto plant =
      ldm::host::make_full_plant(ldm::host::default_plant(), {ldm::host::PwmModel::switching, 20000.0});
  run_ticks(state, *plant);
}
BENCHMARK(BM_FullPlantSwitching20kHz1000Ticks)->Unit(benchmark::kMillisecond);

}  // namespace
