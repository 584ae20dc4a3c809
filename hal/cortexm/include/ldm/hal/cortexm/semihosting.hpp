// ARM semihosting (bkpt 0xAB) for test images under QEMU or a debugger: console output and the
// exit status. On a board with no debugger attached the breakpoint faults: test images only.
#pragma once

#include <cstdint>

namespace ldm::hal::cortexm::semihosting {

inline constexpr std::uint32_t SYS_WRITEC = 0x03;
inline constexpr std::uint32_t SYS_WRITE0 = 0x04;
inline constexpr std::uint32_t SYS_EXIT_EXTENDED = 0x20;
inline constexpr std::uint32_t ADP_Stopped_ApplicationExit = 0x20026;

// One semihosting call: operation in r0, argument block address in r1, result in r0.
inline std::uint32_t call(std::uint32_t op, const void* arg) noexcept {
  std::uint32_t result;
  asm volatile(
      "mov r0, %1\n\t"
      "mov r1, %2\n\t"
      "bkpt 0xAB\n\t"
      "mov %0, r0"
      : "=r"(result)
      : "r"(op), "r"(arg)
      : "r0", "r1", "memory");
  return result;
}

inline void write_char(char c) noexcept { call(SYS_WRITEC, &c); }
inline void write(const char* text) noexcept { call(SYS_WRITE0, text); }

// Decimal, for the figures tests print.
inline void write_dec(std::uint32_t value) noexcept {
  char buf[11];
  char* p = buf + sizeof buf;
  *--p = '\0';
  do {
    *--p = static_cast<char>('0' + value % 10);
    value /= 10;
  } while (value != 0);
  write(p);
}
inline void write_signed(std::int32_t value) noexcept {
  if (value < 0) {
    write_char('-');
    write_dec(static_cast<std::uint32_t>(-(value + 1)) + 1u);
  } else {
    write_dec(static_cast<std::uint32_t>(value));
  }
}
inline void write_hex(std::uint32_t value) noexcept {
  char buf[11] = {'0', 'x'};
  for (int i = 0; i < 8; ++i) {
    const std::uint32_t d = (value >> (28 - 4 * i)) & 0xFu;
    buf[2 + i] = static_cast<char>(d < 10 ? '0' + d : 'a' + d - 10);
  }
  buf[10] = '\0';
  write(buf);
}

// Ends the program with `status` as the emulator's exit status (QEMU: -semihosting).
[[noreturn]] inline void exit(int status) noexcept {
  const std::uint32_t block[2] = {ADP_Stopped_ApplicationExit, static_cast<std::uint32_t>(status)};
  call(SYS_EXIT_EXTENDED, block);
  for (;;) {
  }
}

}  // namespace ldm::hal::cortexm::semihosting
