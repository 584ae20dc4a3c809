// The clock setup's only kind of wait: poll a ready flag a bounded number of times, because
// hardware may never raise it (a missing crystal) and QEMU never does (its RCC reads 0).
#pragma once

#include <cstdint>

namespace ldm::board {

// Polls `ready()` up to `max_polls` times, adding the polls made to `polls_spent`.
template <class Ready>
bool bounded_wait(Ready ready, std::uint32_t max_polls, std::uint32_t& polls_spent) noexcept {
  for (std::uint32_t i = 0; i < max_polls; ++i) {
    ++polls_spent;
    if (ready()) return true;
  }
  return false;
}

}  // namespace ldm::board
