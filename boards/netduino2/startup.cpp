// Netduino 2 vector table: STM32F205 has 81 device interrupts (RM0033 vector table, up to HASH_RNG).
#include "../common/startup.hpp"

namespace {
constexpr std::size_t kIrqCount = 81;
}

extern "C"
    __attribute__((section(".isr_vector"), used)) constinit const ldm::board::startup::VectorTable<kIrqCount>
        vector_table = ldm::board::startup::make_vector_table<kIrqCount>();
