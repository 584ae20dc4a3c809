// SocketCAN (Linux only): a raw CAN socket on one interface as a hal::CanPort. Errors from the
// kernel become std::runtime_error with a message that names the interface and says why
// (missing, down, no AF_CAN in this kernel, permission). Error frames are asked for: bus-off and
// error-passive become bus_state(); an interface that vanishes or goes down becomes `gone`.
//
// Restart: the kernel leaves a bus-off interface off unless `ip link set IF type can restart-ms
// N` was given; this port reports bus_off until frames flow again, and never restarts the
// interface itself (that needs CAP_NET_ADMIN).
#pragma once

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "ldm/hal/can.hpp"

namespace ldm::hal::linux_can {

// A kernel receive filter: a frame passes when (id & mask) == (this id & mask). Remote and data
// frames alike.
struct IdFilter {
  std::uint16_t id = 0;
  std::uint16_t mask = 0;
};

// The filters of one protocol node: its own ids and the broadcast's (node << 5 | command).
std::vector<IdFilter> node_filters(std::uint8_t node);

class SocketCan {
 public:
  // Opens and binds a raw socket on `interface` (non-blocking). No filters: every frame. Only
  // standard (11-bit) frames ever pass: the filters require the extended-frame flag clear.
  // Throws std::runtime_error naming the interface and the reason.
  explicit SocketCan(const std::string& interface, const std::vector<IdFilter>& filters = {});
  ~SocketCan();
  SocketCan(const SocketCan&) = delete;
  SocketCan& operator=(const SocketCan&) = delete;

  // hal::CanPort. try_send: false when the kernel's queue is full (ENOBUFS) or the bus is off or
  // gone (bus_state() says which). try_receive: one data or remote frame; error frames are
  // consumed here and update bus_state().
  bool try_send(const CanFrame& f);
  bool try_receive(CanFrame& out);
  CanBusState bus_state() const { return state_; }

  // Blocks until a frame (or an error frame) can be read, or `timeout_ms` passes (-1: forever).
  // False on timeout.
  bool wait_readable(int timeout_ms);
  // The same with a finer timeout (a scheduler tick of 100 us); negative: forever. False on
  // timeout or when a signal interrupted the wait.
  bool wait_readable_for(std::chrono::microseconds timeout);
  int fd() const { return fd_; }
  const std::string& interface() const { return interface_; }
  // The last error the kernel reported on this socket, as a sentence (empty when none).
  const std::string& last_error() const { return last_error_; }

 private:
  void note_error(const char* what, int error_number);  // last_error_, and `gone` when it says so
  void take_error_frame(std::uint32_t can_id, std::uint8_t controller_status);

  int fd_ = -1;
  std::string interface_;
  CanBusState state_ = CanBusState::active;
  std::string last_error_;
};

}  // namespace ldm::hal::linux_can
