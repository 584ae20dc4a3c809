// An SLCAN adapter on a serial line (Linux only): a USB-CAN adapter that speaks Lawicel's ASCII
// protocol (a CANable with its slcan firmware, a Lawicel CANUSB, a board running slcan.hpp on a
// USART), or a pseudo-terminal, as a hal::CanPort. The line protocol is slcan.hpp's (the subset
// it documents); this is the tty around it.
//
// Opening: the tty in raw mode (8N1, no flow control, the given baud rate), locked with flock()
// against a second program, its old input dropped; then an empty line (ending whatever a
// previous program left in the adapter's buffer), "C" (close; BEL when it was closed already),
// "S<n>" (the bit rate) and "O" (open), each answer awaited in turn. Errors become
// std::runtime_error naming the device and why: missing, busy, permission, not a tty, no
// answer (not an SLCAN adapter, or another baud rate), a refused bit rate or open.
//
// Running: try_send() writes one frame's line; the adapter's answers to it ("z" CR, or a bare
// CR as CANable's firmware sends) are taken by try_receive(), and a BEL counts as a refused frame
// (refused(): the adapter did not put it on the bus). bus_state() is `gone` once the device
// hangs up or reports an I/O error (a USB adapter unplugged, a pty's other side closed); SLCAN
// has no bus-off report in this subset, so the state is otherwise `active`. The destructor closes
// the channel ("C") and restores the tty's settings.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "ldm/hal/can.hpp"

namespace ldm::hal::linux_can {

struct SlcanOptions {
  unsigned baud = 115200;        // the serial line's (a USB adapter ignores it)
  unsigned bitrate_kbit = 500;   // the CAN bus's: 10, 20, 50, 100, 125, 250, 500, 800 or 1000
  int answer_timeout_ms = 1000;  // for each answer of the opening sequence
};

class SlcanSerial {
 public:
  // Opens, sets up and opens the channel; throws std::runtime_error naming the device and the
  // reason (std::invalid_argument for a baud rate or bit rate there is no setting for).
  explicit SlcanSerial(const std::string& device, const SlcanOptions& options = {});
  ~SlcanSerial();
  SlcanSerial(const SlcanSerial&) = delete;
  SlcanSerial& operator=(const SlcanSerial&) = delete;

  // hal::CanPort. try_send: false when the tty's output is full or the device is gone.
  // try_receive: one frame from the lines read so far (it reads what has arrived).
  bool try_send(const CanFrame& f);
  bool try_receive(CanFrame& out);
  CanBusState bus_state() const { return state_; }

  // Blocks until a frame can be taken or the device hangs up, or `timeout_ms` passes (-1:
  // forever). False on timeout or when a signal interrupted the wait.
  bool wait_readable(int timeout_ms);
  int fd() const { return fd_; }
  const std::string& device() const { return device_; }
  // The last error, as a sentence naming the device (empty when none).
  const std::string& last_error() const { return last_error_; }

  // Frames the adapter refused (answered BEL): not on the bus.
  std::uint32_t refused() const { return refused_; }
  // Lines from the adapter that were not SLCAN, or 29-bit frames (skipped).
  std::uint32_t malformed() const { return malformed_; }
  // Frames lost because too many were read and not taken.
  std::uint32_t overruns() const { return overruns_; }

  // Whether the serial line can be set to `baud` (9600 .. 4000000, the termios rates).
  static bool baud_supported(unsigned baud);

 private:
  struct Impl;  // the parser, the frames read, the tty's old settings: kept out of this header

  bool read_available();  // false once the device is gone
  void take_lines();
  void gone(const std::string& why);
  bool flush_output();
  void expect_answer(const std::string& command, bool bell_is_ok, int timeout_ms);
  void write_setup(const std::string& line, int timeout_ms);
  [[noreturn]] void fail(const std::string& why);

  int fd_ = -1;
  std::string device_;
  CanBusState state_ = CanBusState::active;
  std::string last_error_;
  std::unique_ptr<Impl> impl_;
  std::string pending_out_;  // the unwritten end of the last line
  std::uint32_t refused_ = 0, malformed_ = 0, overruns_ = 0;
};

}  // namespace ldm::hal::linux_can
