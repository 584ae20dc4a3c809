// Compiled with -ffreestanding -fno-exceptions -fno-rtti -mgeneral-regs-only: proves the core
// (generator, scheduler, estimator, controller, application) needs no floating point, exceptions
// or RTTI.
#include "ldm/app.hpp"
#include "ldm/controller.hpp"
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
NullBridge app_bridge;
NullDog dog;
const ldm::Model model = ldm::make_model(ldm::ModelSpec{50'000'000, 700'000, 66'666'667, 100}).value();
ldm::Controller<NullBridge> controller{bridge, model, ldm::Duty::full()};
ldm::App<NullBridge, NullDog> app{app_bridge, dog, model, ldm::Duty::full()};

}  // namespace

extern "C" void ldm_check_tick() { controller.on_tick(); }
extern "C" int ldm_check_move(int target_nm) {
  return controller.move_to(ldm::PositionNm{target_nm}).ok() ? 1 : 0;
}
extern "C" void ldm_check_app_tick() {
  app.on_tick();
  app.poll();
}
extern "C" int ldm_check_app_move(int target_nm) {
  return app.commands().push({ldm::CommandKind::move, ldm::PositionNm{target_nm}}) ? 1 : 0;
}
