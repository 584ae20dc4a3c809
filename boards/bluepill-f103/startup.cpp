// Blue Pill vector table: STM32F103 medium density has 43 device interrupts (RM0008 vector
// table, up to USBWakeUp).
#include "../common/startup.hpp"

namespace {
constexpr std::size_t kIrqCount = 43;
}

extern "C"
    __attribute__((section(".isr_vector"), used)) constinit const ldm::board::startup::VectorTable<kIrqCount>
        vector_table = ldm::board::startup::make_vector_table<kIrqCount>();
