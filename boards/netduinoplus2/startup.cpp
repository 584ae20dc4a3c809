// Netduino Plus 2 vector table: STM32F405 has 82 device interrupts (RM0090 vector table, up to FPU).
#include "../common/startup.hpp"

namespace {
constexpr std::size_t kIrqCount = 82;
}

extern "C"
    __attribute__((section(".isr_vector"), used)) constinit const ldm::board::startup::VectorTable<kIrqCount>
        vector_table = ldm::board::startup::make_vector_table<kIrqCount>();
