// A recording CAN port for host tests and the fuzzer: what a node sends, kept in order; it can
// be made full (try_send refuses) or put in any bus state.
#pragma once

#include <vector>

#include "ldm/hal/can.hpp"

namespace ldm::hal {

struct FakeCanPort {
  std::vector<CanFrame> sent;
  bool full = false;
  CanBusState state = CanBusState::active;
  bool try_send(const CanFrame& f) {
    if (full) return false;
    sent.push_back(f);
    return true;
  }
  bool try_receive(CanFrame&) { return false; }
  CanBusState bus_state() const { return state; }
};
static_assert(CanPort<FakeCanPort>);

}  // namespace ldm::hal
