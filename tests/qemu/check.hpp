// What the QEMU test images share: checks that print what they compare over semihosting and
// count failures, a fault hook that reports and exits, and the exit with the verdict.
// Include it from one source file per image (it defines ldm_fault_hook, unless the image defines
// LDM_QEMU_OWN_FAULT_HOOK first and its own hook).
#pragma once

#include <cstdint>

#include "ldm/hal/cortexm/semihosting.hpp"

namespace ldm::qemu_test {

namespace sh = hal::cortexm::semihosting;

inline std::uint32_t failures = 0;

// Prints "  ok   <what> = <got>" or "  FAIL <what> = <got>, want <want>".
inline void check_eq(const char* what, std::uint32_t got, std::uint32_t want) noexcept {
  sh::write(got == want ? "  ok   " : "  FAIL ");
  sh::write(what);
  sh::write(" = ");
  sh::write_dec(got);
  if (got != want) {
    sh::write(", want ");
    sh::write_dec(want);
    ++failures;
  }
  sh::write("\n");
}

// Prints "  ok   <what> = <got> (in lo..hi)" or FAIL.
inline void check_range(const char* what, std::uint32_t got, std::uint32_t lo, std::uint32_t hi) noexcept {
  const bool ok = got >= lo && got <= hi;
  sh::write(ok ? "  ok   " : "  FAIL ");
  sh::write(what);
  sh::write(" = ");
  sh::write_dec(got);
  sh::write(" (want ");
  sh::write_dec(lo);
  sh::write("..");
  sh::write_dec(hi);
  sh::write(")\n");
  if (!ok) ++failures;
}

// Prints "figure NAME VALUE UNIT (limit LIMIT)" and counts a failure when VALUE > LIMIT: the
// one form every checked figure takes, for scripts and the README.
inline void figure(const char* name, std::uint32_t value, const char* unit, std::uint32_t limit) noexcept {
  sh::write("figure ");
  sh::write(name);
  sh::write(" ");
  sh::write_dec(value);
  sh::write(" ");
  sh::write(unit);
  sh::write(" (limit ");
  sh::write_dec(limit);
  sh::write(")\n");
  if (value > limit) {
    sh::write("  FAIL ");
    sh::write(name);
    sh::write(" over its limit\n");
    ++failures;
  }
}

// Prints "figure NAME VALUE UNIT (limit >= MIN)" and counts a failure when VALUE < MIN: for
// figures that show a run did what it must (events, plans).
inline void figure_at_least(const char* name, std::uint32_t value, const char* unit,
                            std::uint32_t min) noexcept {
  sh::write("figure ");
  sh::write(name);
  sh::write(" ");
  sh::write_dec(value);
  sh::write(" ");
  sh::write(unit);
  sh::write(" (limit >= ");
  sh::write_dec(min);
  sh::write(")\n");
  if (value < min) {
    sh::write("  FAIL ");
    sh::write(name);
    sh::write(" under its limit\n");
    ++failures;
  }
}

// Prints "figure NAME VALUE UNIT (limit LO..HI)" and counts a failure outside LO..HI.
inline void figure_in_range(const char* name, std::uint32_t value, const char* unit, std::uint32_t lo,
                            std::uint32_t hi) noexcept {
  sh::write("figure ");
  sh::write(name);
  sh::write(" ");
  sh::write_dec(value);
  sh::write(" ");
  sh::write(unit);
  sh::write(" (limit ");
  sh::write_dec(lo);
  sh::write("..");
  sh::write_dec(hi);
  sh::write(")\n");
  if (value < lo || value > hi) {
    sh::write("  FAIL ");
    sh::write(name);
    sh::write(" outside its limits\n");
    ++failures;
  }
}

inline void section(const char* title) noexcept {
  sh::write(title);
  sh::write("\n");
}

// Exit status 0 when every check passed, 1 otherwise.
[[noreturn]] inline void finish(const char* image) noexcept {
  sh::write(image);
  sh::write(failures == 0 ? ": all checks passed\n" : ": checks FAILED: ");
  if (failures != 0) {
    sh::write_dec(failures);
    sh::write("\n");
  }
  sh::exit(failures == 0 ? 0 : 1);
}

}  // namespace ldm::qemu_test

#ifndef LDM_QEMU_OWN_FAULT_HOOK
// An unexpected exception ends the run with status 3 instead of resetting (and running again).
extern "C" void ldm_fault_hook(std::uint32_t exception_number) noexcept {
  ldm::qemu_test::sh::write("unexpected exception ");
  ldm::qemu_test::sh::write_dec(exception_number);
  ldm::qemu_test::sh::write(" (bridge forced off)\n");
  ldm::qemu_test::sh::exit(3);
}
#endif
