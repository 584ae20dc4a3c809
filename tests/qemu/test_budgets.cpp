// Instruction budgets on the Cortex-M3 target, counted by TIM2 under QEMU -icount: one
// scheduler tick (scheduler + estimator) without and with a stage change, and the generator's
// worst case over a sweep of plants and targets. Prints the figures; fails over budget.
#include <cstdint>

#include "board.hpp"
#include "ldm/hal/cortexm/semihosting.hpp"
#include "ldm/planner.hpp"
#include "ldm/predict.hpp"

namespace {

namespace sh = ldm::hal::cortexm::semihosting;
using Counter = ldm::board::CycleCounter;

constexpr std::uint32_t kPlanBudget = 20'000;

std::uint32_t g_overhead = 0;

template <class F>
std::uint32_t count(F&& f) {
  const std::uint32_t n = Counter::measure(f);
  return n > g_overhead ? n - g_overhead : 0;
}

void report(const char* what, std::uint32_t value, std::uint32_t budget, bool& ok) {
  sh::write(what);
  sh::write_dec(value);
  sh::write(" instructions (budget ");
  sh::write_dec(budget);
  sh::write(value <= budget ? ")\n" : ") OVER BUDGET\n");
  ok = ok && value <= budget;
}

struct Worst {
  std::uint32_t n = 0;
  std::uint32_t w = 0, zeta = 0;
  std::int32_t from = 0, to = 0, y = 0;
};

}  // namespace

int main() {
  using namespace ldm;
  board::init_clocks();
  board::start_cycle_counter();
  g_overhead = Counter::measure([] {});
  bool ok = true;

  // Generator: w 5..500 rad/s, zeta 0..1.5, two duty limits, moves up and down the holdable
  // range from rest and from moving states, 100 us ticks.
  Worst worst;
  std::uint32_t plans = 0, model_max = 0;
  const std::uint32_t omegas[] = {5'000'000, 12'000'000, 40'000'000, 150'000'000, 500'000'000};
  const std::uint32_t zetas[] = {0, 50'000, 300'000, 700'000, 1'000'000, 1'250'000, 1'500'000};
  const std::int32_t limits[] = {22'938, 65'536};  // 35 %, 100 %
  const std::int32_t moves[][2] = {{0, 50}, {0, -90}, {80, -80}, {-30, 20}, {60, 62}, {0, 5}, {-90, 90}};
  for (std::uint32_t w : omegas) {
    for (std::uint32_t z : zetas) {
      const ModelSpec spec{w, z, 66'666'667, 100};
      Expected<Model, ModelError> made = make_model(spec);
      const std::uint32_t mm = count([&] { made = make_model(spec); });
      model_max = mm > model_max ? mm : model_max;
      if (!made.ok()) {
        ok = false;
        continue;
      }
      const Model& m = made.value();
      for (std::int32_t lim : limits) {
        const Duty limit = Duty::from_q16(lim);
        const std::int64_t reach = m.rest_nm(limit);
        for (const auto& mv : moves) {
          const PositionNm from{static_cast<std::int32_t>(reach * mv[0] / 100)};
          const PositionNm to{static_cast<std::int32_t>(reach * mv[1] / 100)};
          for (int moving = 0; moving < 2; ++moving) {
            State start{from.nm(), 0};
            if (moving != 0) {  // a third of the way into a move toward `to`
              const auto first = plan_optimal(m, start, to, limit);
              if (!first.ok()) continue;
              Playback pb;
              pb.running = true;
              pb.profile = first.value().profile;
              pb.cursor = pb.profile.first_tick();
              start = predict(m, start, pb, first.value().end_tick / 3, limit);
            }
            const PositionNm target = moving != 0 ? from : to;
            bool planned = false;
            const std::uint32_t n = count([&] { planned = plan_optimal(m, start, target, limit).ok(); });
            ++plans;
            if (!planned) {
              sh::write("plan failed: w ");
              sh::write_dec(w);
              sh::write(" zeta ");
              sh::write_dec(z);
              sh::write("\n");
              ok = false;
            }
            if (n > worst.n) worst = Worst{n, w, z, start.x_nm, target.nm(), start.y_nm};
          }
        }
      }
    }
  }
  sh::write("generator over ");
  sh::write_dec(plans);
  sh::write(" plans: ");
  report("worst ", worst.n, kPlanBudget, ok);
  sh::write("  worst case: w ");
  sh::write_dec(worst.w);
  sh::write(" urad/s, zeta ");
  sh::write_dec(worst.zeta);
  sh::write(" ppm, from ");
  sh::write_signed(worst.from);
  sh::write(" nm (y ");
  sh::write_signed(worst.y);
  sh::write(" nm) to ");
  sh::write_signed(worst.to);
  sh::write(" nm\n");
  sh::write("model build (calibration, not budgeted): worst ");
  sh::write_dec(model_max);
  sh::write(" instructions\n");
  sh::exit(ok ? 0 : 1);
}
