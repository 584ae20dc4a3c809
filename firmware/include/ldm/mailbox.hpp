// A lock-free, wait-free mailbox of N slots between one writer context and one reader context:
// the latest value the writer published is the one the reader takes. Each side owns its slots;
// one atomic exchange of the `ready` index hands a slot over, so no slot is ever read while it
// is written (no tearing, no data race) and neither side ever waits for the other.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>

namespace ldm {

// Slot 0 starts as the writer's, slot N - 1 as the ready one, slots 1 .. N - 2 as the reader's
// (a reader that keeps k values at once, e.g. the one playing and the one waiting, needs
// N = k + 2).
template <class T, std::size_t N = 3>
class Mailbox {
  static_assert(N >= 3 && N <= 64, "a mailbox needs the writer's, the ready and a reader's slot");

 public:
  static constexpr std::uint8_t kReaderFirst = 1;

  // Writer: the slot to fill, then publish() it.
  [[gnu::always_inline]] T& writer_slot() { return slots_[writer_]; }
  // Writer: makes the filled slot the latest; a value published earlier and not yet taken is
  // replaced (its slot becomes the writer's next one).
  [[gnu::always_inline]] void publish() {
    const std::uint8_t prev =
        ready_.exchange(static_cast<std::uint8_t>(writer_ | kFresh), std::memory_order_acq_rel);
    writer_ = prev & kIndexMask;
  }

  // Writer: whether the value last published is still waiting for the reader.
  bool unread() const { return has_fresh(); }

  // Reader: whether a value was published since the last take (a cheap check, for the tick).
  bool has_fresh() const { return (ready_.load(std::memory_order_acquire) & kFresh) != 0; }
  // Reader: when a value was published since the last take, hands `mine` (a slot the reader
  // owns) to the writer's side and sets it to the slot of the latest value; true then.
  bool take(std::uint8_t& mine) {
    if (!has_fresh()) return false;
    mine = ready_.exchange(mine, std::memory_order_acq_rel) & kIndexMask;
    return true;
  }
  // Reader: a slot it owns.
  T& slot(std::uint8_t i) { return slots_[i]; }
  const T& slot(std::uint8_t i) const { return slots_[i]; }

 private:
  static constexpr std::uint8_t kFresh = 0x80;
  static constexpr std::uint8_t kIndexMask = 0x3F;

  std::array<T, N> slots_{};
  std::atomic<std::uint8_t> ready_{static_cast<std::uint8_t>(N - 1)};
  std::uint8_t writer_ = 0;
};

}  // namespace ldm
