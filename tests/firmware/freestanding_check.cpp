// Compiled with -ffreestanding -fno-exceptions -fno-rtti -mgeneral-regs-only: proves the core
// (generator, scheduler, estimator, application) needs no floating point, exceptions or RTTI.
#include "ldm/app.hpp"
#include "ldm/planner.hpp"

namespace {

struct NullBridge {
  std::uint32_t period_counts() const noexcept { return 3600; }
  ldm::hal::Status set_compare(std::uint32_t) noexcept { return ldm::hal::Status::ok; }
  ldm::hal::Status set_direction(ldm::hal::Direction) noexcept { return ldm::hal::Status::ok; }
  ldm::hal::Status enable() noexcept { return ldm::hal::Status::ok; }
  void disable() noexcept {}
};

struct NullDog {
  void start() noexcept {}
  void feed() noexcept {}
};

NullBridge bridge;
NullDog dog;
ldm::hal::SpinLock lock;
const ldm::Model model = ldm::make_model(ldm::ModelSpec{50'000'000, 700'000, 66'666'667, 100}).value();
ldm::App<NullBridge, NullDog, ldm::hal::SpinLock> app{bridge, dog, lock, model, ldm::AppConfig{}};

}  // namespace

extern "C" void ldm_check_app_tick() {
  app.on_tick();
  app.poll();
}
extern "C" int ldm_check_app_move(int target_nm) {
  ldm::Command c;
  c.target = ldm::PositionNm{target_nm};
  return app.submit(c) == ldm::Reject::none ? 1 : 0;
}
extern "C" int ldm_check_plan(int target_nm) {
  return ldm::plan_optimal(model, ldm::State{}, ldm::PositionNm{target_nm}, ldm::Duty::full()).ok() ? 1 : 0;
}
