// A classic CAN 2.0 frame (11-bit identifier, 0..8 data bytes, or a remote frame) and the
// capability of a CAN port: every transport (bxCAN, SLCAN on a USART, SocketCAN, the simulated
// node's Unix socket) moves these and nothing else, so the protocol above them is one.
#pragma once

#include <array>
#include <concepts>
#include <cstdint>

namespace ldm::hal {

struct CanFrame {
  static constexpr std::uint16_t kMaxId = 0x7FF;  // 11-bit identifiers only
  std::uint16_t id = 0;                           // 0 .. kMaxId
  std::uint8_t len = 0;                           // 0 .. 8 (a remote frame's requested length)
  bool remote = false;                            // a remote (RTR) frame: no data
  std::array<std::uint8_t, 8> data{};             // bytes past len are 0

  friend constexpr bool operator==(const CanFrame&, const CanFrame&) = default;
};

// Why a port stopped carrying frames; reported once per change.
enum class CanBusState : std::uint8_t {
  active,   // sending and receiving
  passive,  // error passive (more than 127 errors counted): still working, someone is failing
  bus_off,  // the controller left the bus (more than 255 transmit errors)
  gone,     // the interface vanished (a USB adapter unplugged, a link set down)
};

constexpr const char* to_string(CanBusState s) {
  switch (s) {
    case CanBusState::active: return "error active";
    case CanBusState::passive: return "error passive";
    case CanBusState::bus_off: return "bus-off";
    case CanBusState::gone: return "interface gone";
  }
  return "unknown";
}

// A port: try_send() queues one frame for transmission (false, and nothing queued, when the
// transmit queue is full or the bus is off); try_receive() takes one received frame (false when
// there is none). Neither blocks. bus_state() is the latest state.
template <class P>
concept CanPort = requires(P& p, const P& cp, const CanFrame& f, CanFrame& out) {
  { p.try_send(f) } -> std::same_as<bool>;
  { p.try_receive(out) } -> std::same_as<bool>;
  { cp.bus_state() } -> std::same_as<CanBusState>;
};

}  // namespace ldm::hal
