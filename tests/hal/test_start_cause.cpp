// Why the firmware starts, decoded from the reset flags (F1 and F2/F4 RCC_CSR) and the fault
// handler's record: power-on and the reset pin start idle, a watchdog reset or a processor fault
// starts latched in the fault state (boards/common/start_cause.hpp, fault_record.hpp).
#include <gtest/gtest.h>

#include <cstdint>

#include "fault_record.hpp"
#include "ldm/hal/stm32/reset_flags.hpp"
#include "start_cause.hpp"

namespace {

using ldm::StartCause;
using ldm::board::decode_start_cause;
using ldm::hal::stm32::f1_reset_flags;
using ldm::hal::stm32::f2f4_reset_flags;
using ldm::hal::stm32::ResetFlags;
namespace f1 = ldm::hal::stm32::f1;
namespace f2f4 = ldm::hal::stm32::f2f4;

constexpr std::uint32_t kLsiOn = 0x3;  // LSION | LSIRDY: set while the watchdog runs, not a flag

TEST(ResetFlags, F1BitsDecode) {
  EXPECT_EQ(f1_reset_flags(kLsiOn), ResetFlags{});
  EXPECT_TRUE(f1_reset_flags(1u << 27).power_on);
  EXPECT_TRUE(f1_reset_flags(1u << 26).pin);
  EXPECT_TRUE(f1_reset_flags(1u << 28).software);
  EXPECT_TRUE(f1_reset_flags(1u << 29).watchdog);  // IWDG
  EXPECT_TRUE(f1_reset_flags(1u << 30).watchdog);  // WWDG
  EXPECT_TRUE(f1_reset_flags(1u << 31).low_power);
  EXPECT_EQ(f1_reset_flags(1u << 25), ResetFlags{});  // reserved on F1 (BORRSTF on F2/F4)
  EXPECT_EQ(f1_reset_flags(f1::CSR_RMVF), ResetFlags{});
}

TEST(ResetFlags, F2F4BitsDecodeWithBrownOutAsPowerOn) {
  EXPECT_EQ(f2f4_reset_flags(kLsiOn), ResetFlags{});
  EXPECT_TRUE(f2f4_reset_flags(f2f4::CSR_BORRSTF).power_on);
  EXPECT_TRUE(f2f4_reset_flags(f2f4::CSR_PORRSTF).power_on);
  EXPECT_TRUE(f2f4_reset_flags(f2f4::CSR_PINRSTF).pin);
  EXPECT_TRUE(f2f4_reset_flags(f2f4::CSR_SFTRSTF).software);
  EXPECT_TRUE(f2f4_reset_flags(f2f4::CSR_IWDGRSTF).watchdog);
  EXPECT_TRUE(f2f4_reset_flags(f2f4::CSR_WWDGRSTF).watchdog);
  EXPECT_TRUE(f2f4_reset_flags(f2f4::CSR_LPWRRSTF).low_power);
}

// The CSR values a real reset leaves (every internal reset pulses NRST, so PINRSTF comes along).
constexpr std::uint32_t kF1PowerOn = f1::CSR_PORRSTF | f1::CSR_PINRSTF;
constexpr std::uint32_t kF1Pin = f1::CSR_PINRSTF;
constexpr std::uint32_t kF1Watchdog = f1::CSR_IWDGRSTF | f1::CSR_PINRSTF;
constexpr std::uint32_t kF1Software = f1::CSR_SFTRSTF | f1::CSR_PINRSTF;

TEST(StartCause, PowerOnAndTheResetPinStartIdle) {
  EXPECT_EQ(decode_start_cause(f1_reset_flags(kF1PowerOn), false), StartCause::power_on);
  EXPECT_EQ(decode_start_cause(f1_reset_flags(kF1Pin), false), StartCause::power_on);
  EXPECT_EQ(
      decode_start_cause(f2f4_reset_flags(f2f4::CSR_PORRSTF | f2f4::CSR_BORRSTF | f2f4::CSR_PINRSTF), false),
      StartCause::power_on);
}

TEST(StartCause, AWatchdogResetStartsLatched) {
  EXPECT_EQ(decode_start_cause(f1_reset_flags(kF1Watchdog), false), StartCause::watchdog_reset);
  EXPECT_EQ(decode_start_cause(f2f4_reset_flags(f2f4::CSR_IWDGRSTF | f2f4::CSR_PINRSTF), false),
            StartCause::watchdog_reset);
  EXPECT_EQ(decode_start_cause(f1_reset_flags(f1::CSR_WWDGRSTF | f1::CSR_PINRSTF), false),
            StartCause::watchdog_reset);
}

TEST(StartCause, TheFaultHandlersRecordAndResetStartLatched) {
  EXPECT_EQ(decode_start_cause(f1_reset_flags(kF1Software), true), StartCause::fault_reset);
  // The watchdog may finish what the handler began: the record says why.
  EXPECT_EQ(decode_start_cause(f1_reset_flags(kF1Watchdog), true), StartCause::fault_reset);
  // QEMU's RCC reads 0: the record alone.
  EXPECT_EQ(decode_start_cause(f2f4_reset_flags(0), true), StartCause::fault_reset);
}

TEST(StartCause, ARequestedResetWithoutARecordStartsIdle) {
  // A debugger's or a firmware update's SYSRESETREQ, a low-power reset, or no flag at all.
  EXPECT_EQ(decode_start_cause(f1_reset_flags(kF1Software), false), StartCause::power_on);
  EXPECT_EQ(decode_start_cause(f1_reset_flags(f1::CSR_LPWRRSTF | f1::CSR_PINRSTF), false),
            StartCause::power_on);
  EXPECT_EQ(decode_start_cause(f2f4_reset_flags(0), false), StartCause::power_on);
}

TEST(StartCause, PowerOnWinsOverEverythingRamHoldsNoiseThen) {
  EXPECT_EQ(decode_start_cause(f1_reset_flags(kF1PowerOn | f1::CSR_IWDGRSTF), true), StartCause::power_on);
  EXPECT_EQ(decode_start_cause(f2f4_reset_flags(f2f4::CSR_BORRSTF), true), StartCause::power_on);
}

TEST(FaultRecord, OnlyAnIntactRecordIsValid) {
  using ldm::board::FaultRecord;
  using ldm::board::make_fault_record;
  using ldm::board::valid;
  const FaultRecord r = make_fault_record(3, 0x0001'0000);
  EXPECT_TRUE(valid(r));
  FaultRecord bad = r;
  bad.magic ^= 1;
  EXPECT_FALSE(valid(bad));
  bad = r;
  bad.exception = 4;  // the check word no longer matches
  EXPECT_FALSE(valid(bad));
  bad = r;
  bad.cfsr = 0;
  EXPECT_FALSE(valid(bad));
  EXPECT_FALSE(valid(FaultRecord{}));              // zeroed RAM (QEMU's first boot)
  EXPECT_FALSE(valid(make_fault_record(600, 0)));  // no such exception number
}

}  // namespace
