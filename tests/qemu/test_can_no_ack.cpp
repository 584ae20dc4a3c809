// The CAN application image when its controller never acknowledges: QEMU models no bxCAN (CAN1
// reads 0), so init() never sees INAK, as on a board whose CAN1 is unclocked. The image is
// boards/common/app_main.cpp exactly as ldm-app-can-<board> builds it (LDM_TRANSPORT_CAN=1),
// with two test settings: LDM_ALLOW_HSI=1, since QEMU's RCC locks no PLL and the image would
// otherwise stop at the clock check before the CAN (its own safe state), and
// LDM_SAFE_STATE_HOOK=1, which calls the hook below on every pass of the safe state's loop.
// Reaching the hook shows that init() returned (its waits bounded); after kPasses passes (the
// loop runs on, feeding the watchdog) the hook checks what the image left: the report saying
// no_init_ack after the whole bound of polls, the receive interrupt off, no tick, the App idle
// and never ticked, the bridge off and its compares 0; then it exits with the verdict.
// The register-level behaviour of the driver is tested on the host (tests/hal/test_bxcan.cpp).
#include <cstdint>

#include "application.hpp"
#include "can_line.hpp"
#include "check.hpp"
#include "ldm/hal/stm32/scs.hpp"

// app_main.cpp's reports, for a debugger and for this test.
extern ldm::board::ClockReport g_clock_report;
extern ldm::board::CanReport g_can_report;

namespace {

using namespace ldm;
using namespace ldm::qemu_test;
namespace scs = hal::stm32::scs;
using Timer = board::Bridge::OutputsType::TimerType;

constexpr std::uint32_t kPasses = 1000;
std::uint32_t g_passes = 0;

}  // namespace

extern "C" void ldm_safe_state_hook() noexcept {
  if (++g_passes < kPasses) return;
  section("test_can_no_ack: the CAN image, its controller never acknowledging (QEMU: no bxCAN)");
  check_eq("PLL locked (QEMU: no, the HSI allowed for this test)", g_clock_report.pll_ready ? 1 : 0, 0);
  check_eq("CAN init attempted", g_can_report.attempted ? 1 : 0, 1);
  check_eq("CAN init status (2: no_init_ack)", static_cast<std::uint32_t>(g_can_report.status),
           static_cast<std::uint32_t>(hal::stm32::BxcanStatus::no_init_ack));
  check_eq("CAN usable", g_can_report.usable() ? 1 : 0, 0);
  figure("can_no_ack_init_polls", g_can_report.init_polls, "polls", hal::stm32::kBxcanModePolls);
  check_eq("init polls: the whole bound, then it gave up", g_can_report.init_polls,
           hal::stm32::kBxcanModePolls);
  const unsigned irq = hal::stm32::bxcan::IRQ_CAN1_RX0;
  check_eq("CAN1 RX0 interrupt enabled in the NVIC", (scs::nvic().ISER[irq / 32] >> (irq % 32)) & 1u, 0);
  check_eq("SysTick running (the tick)", scs::systick().CSR & scs::SYST_CSR_ENABLE, 0);
  check_eq("App state (0: idle)", static_cast<std::uint32_t>(board::g_application->status().state),
           static_cast<std::uint32_t>(AppState::idle));
  check_eq("App ticks played", board::g_application->status().tick, 0);
  check_eq("bridge enabled", board::bridge().enabled() ? 1 : 0, 0);
  check_eq("TIM CCR1", Timer::regs().CCR1, 0);
  check_eq("TIM CCR2", Timer::regs().CCR2, 0);
  check_eq("safe state loop passes", g_passes, kPasses);
  finish("test_can_no_ack");
}
