// The CAN node on a serial line: SLCAN (ldm/hal/slcan.hpp) over a USART, the board acting as its own
// SLCAN adapter, so a host talks to it with Linux's slcan driver (slcand), python-can or a
// terminal as it would to a CAN adapter with the node behind it.
//
// Contexts and rings. The USART's interrupt moves bytes only: received bytes into its receive
// ring, queued bytes out of its transmit ring (hal/stm32/usart.hpp). Everything else runs in
// the main loop, one pass of poll() at a time: the received bytes through the SLCAN parser and
// the adapter's state machine (slcan::Device), its answers (CR, BEL, z CR, V...) into the
// transmit ring, each frame handed to the node (Node::receive), then the node's poll (which
// decodes the frames and submits the commands), then the App's (planning). Parsing in the main
// loop keeps one command producer, the main loop: Node::receive's queue and the App's queue
// each have a single producer and a single consumer, as their rings require. The cost is
// latency: a byte waits for the main loop, which comes round within a plan (kPlanDeadlineUs,
// 0.5 ms) at worst, no longer than a line takes on the wire at 115,200 baud (87 us a byte: 0.5 ms
// for a frame without data, about 1 ms for a typical command, 1.9 ms with 8 bytes); the receive
// ring holds 63 bytes besides.
//
// The node's frames go out as SLCAN lines through SlcanPort, a hal::CanPort whose try_send()
// puts the whole line into the transmit ring or nothing (false: the node keeps the frame).
#pragma once

#include <concepts>
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "ldm/can_node.hpp"
#include "ldm/hal/can.hpp"
#include "ldm/hal/slcan.hpp"

namespace ldm::board {

// The main loop's side of a USART: bytes received, bytes to send (all or none).
template <class U>
concept SerialLine = requires(U& u, std::uint8_t& b, const std::uint8_t* p, std::size_t n) {
  { u.read(b) } -> std::same_as<bool>;
  { u.write(p, n) } -> std::same_as<bool>;
  { u.tx_free() } -> std::convertible_to<std::size_t>;
};

// The node's port: each frame as the adapter's line to the host (stamped when the host asked for
// timestamps). While the channel is closed there is no host to send to: the frame is dropped
// (counted), as a closed adapter drops the bus's frames, and try_send() reports it taken so the
// node's queue does not fill with stale frames. The bus is always active: a serial line has no
// bus state.
template <SerialLine Line>
class SlcanPort {
 public:
  SlcanPort(Line& line, const slcan::Device& device) : line_{line}, device_{device} {}

  bool try_send(const hal::CanFrame& f) {
    if (!device_.is_open()) {
      ++dropped_closed_;
      return true;
    }
    const slcan::Text t = device_.to_host(f, now_ms_);
    if (t.size == 0) return true;  // no 11-bit frame (the node sends none such): nothing to send
    return line_.write(reinterpret_cast<const std::uint8_t*>(t.data()), t.size);
  }
  bool try_receive(hal::CanFrame&) { return false; }  // frames come in through the parser
  hal::CanBusState bus_state() const { return hal::CanBusState::active; }

  void set_time_ms(std::uint32_t ms) { now_ms_ = ms; }
  std::uint32_t dropped_closed() const { return dropped_closed_; }

 private:
  Line& line_;
  const slcan::Device& device_;
  std::uint32_t now_ms_ = 0;
  std::uint32_t dropped_closed_ = 0;
};

// What a pass lets its caller see (a test image records what the node was handed): Guard is
// held over the serial input and the node's poll; on_frame() sees each frame, and the tick it
// was handed to the node at, before the node does.
struct NoSerialHooks {
  struct Guard {};  // nothing held: the tick may come anywhere in the pass
  void on_frame(std::uint32_t, const hal::CanFrame&) {}
};

// Node is a can::Node over AppT. MaxFramesPerPass: frames handed to the node per pass, fewer
// than its receive ring holds (16 by default), so none is lost there; the rest wait in the
// USART's ring for the next pass.
template <class AppT, class NodeT, SerialLine Line, std::size_t MaxFramesPerPass = 8>
class SerialNode {
 public:
  SerialNode(AppT& app, NodeT& node, Line& line, const slcan::DeviceInfo& info = {})
      : app_{app},
        node_{node},
        line_{line},
        device_{info},
        port_{line, device_},
        ticks_per_ms_{ticks_per_ms(app.model().spec().tick_us)} {}

  // One pass of the main loop. The node's poll comes right after the frames it was handed, so
  // their commands reach the App's queue before a plan that may take 0.5 ms; the refusals that
  // plan makes are reported by the next pass's node poll.
  template <class Hooks = NoSerialHooks>
  void poll(Hooks&& hooks = Hooks{}) {
    {
      [[maybe_unused]] typename std::remove_cvref_t<Hooks>::Guard guard;
      const std::uint32_t tick = app_.scheduler().next_tick().raw();
      port_.set_time_ms(tick / ticks_per_ms_);
      serial_in(tick, hooks);
      node_.poll(port_);
    }
    app_.poll();
  }

  const slcan::Device& device() const { return device_; }
  const SlcanPort<Line>& port() const { return port_; }
  std::uint32_t frames_in() const { return frames_in_; }
  std::uint32_t lines_refused() const { return lines_refused_; }  // answered BEL

 private:
  // The longest answer the adapter gives (a line is taken only when its answer fits, so no
  // answer is ever lost; the host waits for them).
  static constexpr std::size_t kLongestAnswer = slcan::Text::kCapacity;

  static constexpr std::uint32_t ticks_per_ms(std::uint32_t tick_us) {
    return tick_us >= 1000 ? 1u : 1000u / tick_us;  // exact when the tick divides 1 ms (100 us)
  }

  template <class Hooks>
  void serial_in(std::uint32_t tick, Hooks& hooks) {
    if constexpr (requires { line_.counters(); }) lost_bytes_raise_flags();
    std::size_t frames = 0;
    std::uint8_t b;
    while (frames < MaxFramesPerPass && line_.tx_free() >= kLongestAnswer && line_.read(b)) {
      slcan::Line l;
      if (!parser_.feed(static_cast<char>(b), l)) continue;
      const slcan::Device::Reply r = device_.on_line(l);
      if (r.deliver) {
        hooks.on_frame(tick, r.frame);
        node_.receive(r.frame);
        ++frames;
        ++frames_in_;
      }
      if (r.answer.size == 1 && r.answer.chars[0] == slcan::kBell) ++lines_refused_;
      if (r.answer.size != 0)
        (void)line_.write(reinterpret_cast<const std::uint8_t*>(r.answer.data()), r.answer.size);
    }
  }

  // Bytes the USART lost (overrun, a full ring, a framing error) show in the F answer.
  void lost_bytes_raise_flags() {
    const auto c = line_.counters();
    const std::uint32_t lost = c.overruns + c.rx_dropped + c.framing_errors;
    if (lost != lost_seen_) device_.raise_flags(slcan::kFlagDataOverrun);
    lost_seen_ = lost;
  }

  AppT& app_;
  NodeT& node_;
  Line& line_;
  slcan::Parser parser_;
  slcan::Device device_;
  SlcanPort<Line> port_;
  const std::uint32_t ticks_per_ms_;
  std::uint32_t frames_in_ = 0;
  std::uint32_t lines_refused_ = 0;
  std::uint32_t lost_seen_ = 0;
};

}  // namespace ldm::board
