// QEMU image (netduino2, Cortex-M3): instruction budgets of the time-optimal generator, whole and
// per stage (frame, first sign, switch search, end search, one trim solve, profile), and of the
// model's one-tick step, counted by TIM2 under -icount shift=0. The sweep covers w 5..500 rad/s,
// zeta 0..1.5, gains 1 um..2^29 nm, ticks 20..1000 us and limits 1..100 %, with moves from rest
// and retargets from moving states: a grid over the edges plus seeded random plans. Prints one
// `figure NAME VALUE UNIT (limit LIMIT)` line per checked figure; fails over any limit, on any
// refused plan and when the probed run disagrees with the plain one.
#include <cstdint>

#include "board.hpp"
#include "ldm/hal/cortexm/semihosting.hpp"
#include "ldm/model.hpp"
#include "ldm/planner.hpp"

namespace {

using namespace ldm;
namespace sh = hal::cortexm::semihosting;
using Counter = board::CycleCounter;
using planner::PlanStage;

constexpr std::uint32_t kPlanBudget = 20'000;
constexpr int kRandomPlants = 3000;
constexpr int kStages = 6;
constexpr const char* kStageNames[kStages] = {"frame",      "first_sign", "switch_search",
                                              "end_search", "trim_solve", "profile"};
// Per call of the stage (switch and end search: per first sign tried; trim solve: one cell).
constexpr std::uint32_t kStageBudget[kStages] = {500, 1'200, 14'000, 14'000, 3'500, 700};
constexpr std::uint32_t kTrimsBudget = 24;      // trim solves in one plan
constexpr std::uint32_t kStepBudget = 24;       // Model::step, the estimator's per-tick product
constexpr std::uint32_t kModelBudget = 80'000;  // make_model, once per calibration

std::uint32_t g_overhead = 0;
bool g_ok = true;

template <class F>
std::uint32_t count(F&& f) {
  const std::uint32_t n = Counter::measure(f);
  return n > g_overhead ? n - g_overhead : 0;
}

void figure(const char* name, std::uint32_t value, const char* unit, std::uint32_t limit) {
  sh::write("figure ");
  sh::write(name);
  sh::write(" ");
  sh::write_dec(value);
  sh::write(" ");
  sh::write(unit);
  sh::write(" (limit ");
  sh::write_dec(limit);
  sh::write(value <= limit ? ")\n" : ") OVER LIMIT\n");
  g_ok = g_ok && value <= limit;
}

// Counts instructions per stage: the worst single call of each, and trim solves per plan.
struct Worst {
  std::uint32_t n = 0;
  ModelSpec spec{};
  std::int32_t limit = 0, from = 0, y = 0, to = 0;
};

struct StageProbe {
  std::uint32_t started[kStages]{};
  std::uint32_t worst[kStages]{};
  Worst worst_case[kStages]{};
  Worst current{};
  std::uint32_t trims = 0;
  std::uint32_t overhead = 0;  // an empty enter/leave pair
  void enter(PlanStage s) {
    asm volatile("" ::: "memory");
    started[static_cast<int>(s)] = Counter::now();
    asm volatile("" ::: "memory");
  }
  void leave(PlanStage s) {
    asm volatile("" ::: "memory");
    const std::uint32_t now = Counter::now();
    asm volatile("" ::: "memory");
    const int i = static_cast<int>(s);
    std::uint32_t n = now - started[i];
    n = n > overhead ? n - overhead : 0;
    if (n > worst[i]) {
      worst[i] = n;
      worst_case[i] = current;
      worst_case[i].n = n;
    }
    if (s == PlanStage::trim_solve) ++trims;
  }
};

// A deterministic generator for the random part of the sweep (xorshift32).
struct Rng {
  std::uint32_t s = 0x2545F491u;
  std::uint32_t next() {
    s ^= s << 13;
    s ^= s >> 17;
    s ^= s << 5;
    return s;
  }
  std::uint32_t below(std::uint32_t n) { return next() % n; }
  // Roughly log-uniform in [lo, hi] (lo > 0): lo * 2^(u * log2(hi / lo)), piecewise linear.
  std::uint32_t log_between(std::uint32_t lo, std::uint32_t hi) {
    std::uint64_t v = lo;
    while (v * 2 <= hi && below(2) == 0) v *= 2;
    const std::uint64_t top = v * 2 < hi ? v * 2 : hi;
    return static_cast<std::uint32_t>(v + (top > v ? next() % (top - v + 1) : 0));
  }
};

struct Sweep {
  std::uint32_t plans = 0;
  std::uint32_t refusals = 0;  // no_trim_solution for a move the sweep builds as valid
  std::uint32_t mismatches = 0;
  std::uint32_t trims_worst = 0;
  Worst worst;
  StageProbe probe;
};

// The state after `ticks` ticks of `p` from `s`, played stage by stage on the model.
State play(const Model& m, State s, const Profile& p, std::uint32_t ticks) {
  for (std::size_t i = 0; i < p.size() && ticks > 0; ++i) {
    const bool last = i + 1 == p.size();
    std::uint32_t n = last ? ticks : p[i].length.count();
    if (n > ticks) n = ticks;
    s = m.advance(s, m.rest_nm(p[i].duty), n);
    ticks -= n;
  }
  return s;
}

void plan_one(Sweep& sw, const Model& m, State start, PositionNm target, Duty limit) {
  Expected<OptimalPlan, PlanError> plain =
      Expected<OptimalPlan, PlanError>::failure(PlanError::duty_limit_invalid);
  const std::uint32_t n = count([&] { plain = plan_optimal(m, start, target, limit); });
  ++sw.plans;
  sw.probe.trims = 0;
  sw.probe.current = Worst{0, m.spec(), limit.q16(), start.x_nm, start.y_nm, target.nm()};
  const auto probed = plan_optimal(m, start, target, limit, sw.probe);
  if (sw.probe.trims > sw.trims_worst) sw.trims_worst = sw.probe.trims;
  if (plain.ok() != probed.ok() || (plain.ok() && !(plain.value().profile == probed.value().profile))) {
    ++sw.mismatches;
  }
  if (!plain.ok()) {
    // The sweep only builds holdable targets from in-range starts whose arcs fit the powers.
    if (plain.error() != PlanError::move_too_long) {
      ++sw.refusals;
      sh::write("refused: w ");
      sh::write_dec(m.spec().omega_urad_s);
      sh::write(" zeta ");
      sh::write_dec(m.spec().zeta_ppm);
      sh::write(" gain ");
      sh::write_signed(m.spec().gain_nm_per_duty);
      sh::write(" tick ");
      sh::write_dec(m.spec().tick_us);
      sh::write(" limit ");
      sh::write_signed(limit.q16());
      sh::write(" from ");
      sh::write_signed(start.x_nm);
      sh::write(",");
      sh::write_signed(start.y_nm);
      sh::write(" to ");
      sh::write_signed(target.nm());
      sh::write(": ");
      sh::write(to_string(plain.error()));
      sh::write("\n");
    }
    return;
  }
  if (n > sw.worst.n) sw.worst = Worst{n, m.spec(), limit.q16(), start.x_nm, start.y_nm, target.nm()};
}

// A move from rest at `from` to `to` (permille of the reach), and a retarget back to `from`
// from a third of the way into it.
void plan_pair(Sweep& sw, const Model& m, Duty limit, std::int32_t from_pm, std::int32_t to_pm) {
  const std::int64_t reach = m.rest_nm(limit);
  const auto at = [reach](std::int32_t pm) { return static_cast<std::int32_t>(reach * pm / 1000); };
  const State rest{at(from_pm), 0};
  plan_one(sw, m, rest, PositionNm{at(to_pm)}, limit);
  const auto first = plan_optimal(m, rest, PositionNm{at(to_pm)}, limit);
  if (!first.ok() || first.value().end_tick < 3) return;
  const State moving = play(m, rest, first.value().profile, first.value().end_tick / 3);
  plan_one(sw, m, moving, PositionNm{at(from_pm)}, limit);
}

void sweep_plant(Sweep& sw, const ModelSpec& spec, const std::int32_t (*moves)[2], int n_moves,
                 const std::int32_t* limits, int n_limits) {
  const auto made = make_model(spec);
  if (!made.ok()) return;
  for (int l = 0; l < n_limits; ++l)
    for (int i = 0; i < n_moves; ++i)
      plan_pair(sw, made.value(), Duty::from_q16(limits[l]), moves[i][0], moves[i][1]);
}

void print_case(const char* what, const Worst& w) {
  sh::write("  ");
  sh::write(what);
  sh::write(": w ");
  sh::write_dec(w.spec.omega_urad_s);
  sh::write(" urad/s, zeta ");
  sh::write_dec(w.spec.zeta_ppm);
  sh::write(" ppm, gain ");
  sh::write_signed(w.spec.gain_nm_per_duty);
  sh::write(" nm, tick ");
  sh::write_dec(w.spec.tick_us);
  sh::write(" us, limit ");
  sh::write_signed(w.limit);
  sh::write(", from ");
  sh::write_signed(w.from);
  sh::write(" nm (y ");
  sh::write_signed(w.y);
  sh::write(" nm) to ");
  sh::write_signed(w.to);
  sh::write(" nm\n");
}

}  // namespace

int main() {
  board::init_clocks();
  board::start_cycle_counter();
  g_overhead = Counter::measure([] {});
  Sweep sw;
  {
    StageProbe p;
    const std::uint32_t empty = count([&] {
      p.enter(PlanStage::frame);
      p.leave(PlanStage::frame);
    });
    sw.probe.overhead = empty;
  }

  // The grid: the edges of every range.
  const std::uint32_t omegas[] = {5'000'000, 12'000'000, 41'265'760, 150'000'000, 500'000'000};
  const std::uint32_t zetas[] = {0, 50'000, 700'000, 1'000'000, 1'500'000};
  const std::int32_t gains[] = {1'000, 66'666'667, 1 << 29};
  const std::uint32_t ticks[] = {20, 100, 1000};
  const std::int32_t limits[] = {655, 22'938, 65'536};  // 1 %, 35 %, 100 %
  const std::int32_t moves[][2] = {{0, 500},   {0, -900},   {800, -800}, {-300, 200},
                                   {600, 620}, {-900, 990}, {400, 401}};
  std::uint32_t model_worst = 0;
  for (std::uint32_t w : omegas)
    for (std::uint32_t z : zetas)
      for (std::int32_t g : gains)
        for (std::uint32_t t : ticks) {
          if (std::uint64_t{w} * t > 500'000'000'000u) continue;
          const ModelSpec spec{w, z, g, t};
          Expected<Model, ModelError> made =
              Expected<Model, ModelError>::failure(ModelError::omega_out_of_range);
          ModelSpec opaque = spec;
          const std::uint32_t mm = count([&] {
            asm volatile("" : "+m"(opaque));
            made = make_model(opaque);
            asm volatile("" : : "m"(made) : "memory");
          });
          if (mm > model_worst) model_worst = mm;
          sweep_plant(sw, spec, moves, 7, limits, 3);
        }
  // Random plants, limits and moves (seeded, the same every run).
  Rng rng;
  for (int i = 0; i < kRandomPlants; ++i) {
    const std::uint32_t w = rng.log_between(5'000'000, 500'000'000);
    const std::uint32_t z = rng.below(1'500'001);
    const auto g = static_cast<std::int32_t>(rng.log_between(1'000, 1u << 29));
    std::uint32_t t = rng.log_between(20, 1000);
    if (std::uint64_t{w} * t > 500'000'000'000u) t = static_cast<std::uint32_t>(500'000'000'000u / w);
    const std::int32_t lim[] = {static_cast<std::int32_t>(rng.log_between(655, 65'536))};
    const std::int32_t a = static_cast<std::int32_t>(rng.below(1999)) - 999;
    const std::int32_t b =
        rng.below(4) == 0 ? (a < 998 ? a + 1 : a - 1) : static_cast<std::int32_t>(rng.below(1999)) - 999;
    const std::int32_t mv[][2] = {{a, b}};
    sweep_plant(sw, ModelSpec{w, z, g, t}, mv, 1, lim, 1);
  }

  // Model::step as the estimator uses it (k = 0), and make_model.
  std::uint32_t step_worst = 0;
  {
    const Model m = make_model(ModelSpec{41'265'760, 790'000, 66'666'667, 100}).value();
    State s{-3'000'000, 1'000'000};
    volatile std::int32_t eq_in = 5'000'000;
    const std::int32_t eq = eq_in;
    for (int i = 0; i < 50; ++i) {
      const std::uint32_t n = count([&] {
        s = m.step(s, eq, 0);
        asm volatile("" : : "r"(s.x_nm), "r"(s.y_nm));
      });
      if (n > step_worst) step_worst = n;
    }
  }

  sh::write("test_planner_budget on ");
  sh::write(board::kName);
  sh::write(": ");
  sh::write_dec(sw.plans);
  sh::write(" plans\n");
  figure("planner_worst_instructions", sw.worst.n, "instructions", kPlanBudget);
  for (int i = 0; i < kStages; ++i) {
    char name[64] = "planner_stage_";
    int k = 14;
    for (const char* c = kStageNames[i]; *c != '\0'; ++c) name[k++] = *c;
    for (const char* c = "_worst_instructions"; *c != '\0'; ++c) name[k++] = *c;
    name[k] = '\0';
    figure(name, sw.probe.worst[i], "instructions", kStageBudget[i]);
  }
  figure("planner_trim_solves_per_plan_worst", sw.trims_worst, "solves", kTrimsBudget);
  figure("planner_refusals", sw.refusals, "plans", 0);
  figure("planner_probe_mismatches", sw.mismatches, "plans", 0);
  figure("model_step_instructions", step_worst, "instructions", kStepBudget);
  figure("model_build_worst_instructions", model_worst, "instructions", kModelBudget);
  print_case("worst plan", sw.worst);
  for (int i = 0; i < kStages; ++i) print_case(kStageNames[i], sw.probe.worst_case[i]);
  sh::exit(g_ok ? 0 : 1);
}
