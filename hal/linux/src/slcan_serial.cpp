// An SLCAN adapter on a tty as a hal::CanPort: termios, the opening sequence and its answers,
// lines in and out through slcan.hpp. Every Linux header stays in this file.
#include "ldm/hal/linux/slcan_serial.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/file.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <deque>
#include <stdexcept>

#include "ldm/hal/slcan.hpp"

namespace ldm::hal::linux_can {
namespace {

using Clock = std::chrono::steady_clock;

std::string errno_text(int e) { return std::strerror(e); }

// The termios setting of a baud rate; B0 when there is none.
speed_t speed_of(unsigned baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 500000: return B500000;
    case 576000: return B576000;
    case 921600: return B921600;
    case 1000000: return B1000000;
    case 1152000: return B1152000;
    case 1500000: return B1500000;
    case 2000000: return B2000000;
#ifdef B2500000
    case 2500000: return B2500000;
#endif
#ifdef B3000000
    case 3000000: return B3000000;
#endif
#ifdef B3500000
    case 3500000: return B3500000;
#endif
#ifdef B4000000
    case 4000000: return B4000000;
#endif
    default: return B0;
  }
}

// Whole milliseconds to `deadline`, rounded up (0 once it has passed): a poll() never spins.
int ms_left(Clock::time_point deadline) {
  const auto left = deadline - Clock::now();
  if (left <= Clock::duration::zero()) return 0;
  return static_cast<int>(std::chrono::ceil<std::chrono::milliseconds>(left).count());
}

// Frames kept for try_receive(); beyond, the oldest go (counted as overruns).
constexpr std::size_t kMaxFrames = 4096;
// How long the opening listens after its empty line, for whatever an adapter answers to it.
constexpr int kSettleMs = 30;
// How long the destructor may wait to write its close command.
constexpr int kCloseMs = 100;

}  // namespace

struct SlcanSerial::Impl {
  slcan::Parser parser;
  std::string input;  // bytes read and not parsed yet
  std::deque<CanFrame> frames;
  termios saved{};
  bool restore = false;  // `saved` holds the settings to put back
  unsigned baud = 0;
  // The opening: lines seen while waiting for an answer that were not one.
  std::uint32_t echoed = 0, garbage = 0;

  // The next whole line of `input`, which loses its bytes.
  bool next_line(slcan::Line& line) {
    std::size_t i = 0;
    bool got = false;
    while (!got && i < input.size()) got = parser.feed(input[i++], line);
    input.erase(0, i);
    return got;
  }
};

bool SlcanSerial::baud_supported(unsigned baud) { return speed_of(baud) != B0; }

SlcanSerial::SlcanSerial(const std::string& device, const SlcanOptions& options)
    : device_{device}, impl_{std::make_unique<Impl>()} {
  if (device.empty()) throw std::invalid_argument("empty serial device name");
  const speed_t speed = speed_of(options.baud);
  if (speed == B0)
    throw std::invalid_argument(device + ": no serial line setting for " + std::to_string(options.baud) +
                                " baud (the termios rates 9600 .. 4000000, e.g. 115200)");
  const int code = slcan::bitrate_code(options.bitrate_kbit);
  if (code < 0)
    throw std::invalid_argument(device + ": SLCAN has no bit rate of " +
                                std::to_string(options.bitrate_kbit) +
                                " kbit/s (10, 20, 50, 100, 125, 250, 500, 800 or 1000)");
  impl_->baud = options.baud;

  fd_ = ::open(device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) {
    const int e = errno;
    switch (e) {
      case ENOENT:
        fail(
            "no such device (is the adapter plugged in? USB adapters appear as /dev/ttyACM<n> or "
            "/dev/ttyUSB<n>)");
      case EACCES:
      case EPERM:
        fail("permission denied (" + errno_text(e) +
             "): join the device's group (often dialout: sudo usermod -aG dialout $USER, then log in again)");
      case EBUSY: fail("busy: another program has it open exclusively");
      case ENXIO:
      case ENODEV: fail("no device behind it (" + errno_text(e) + "): unplugged?");
      case EISDIR: fail("a directory, not a serial device");
      default: fail("cannot open it (" + errno_text(e) + ")");
    }
  }
  if (::isatty(fd_) != 1) fail("not a serial device (not a tty)");
  if (::flock(fd_, LOCK_EX | LOCK_NB) < 0) {
    const int e = errno;
    if (e == EWOULDBLOCK) fail("busy: another program has it open (it holds the device's lock)");
    fail("cannot lock it (" + errno_text(e) + ")");
  }
  termios t{};
  if (::tcgetattr(fd_, &t) < 0) fail("cannot read the line's settings (" + errno_text(errno) + ")");
  impl_->saved = t;
  ::cfmakeraw(&t);
  t.c_cflag &= ~static_cast<tcflag_t>(CSTOPB | PARENB | CRTSCTS | CSIZE);
  t.c_cflag |= CS8 | CLOCAL | CREAD;
  t.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  // With O_NONBLOCK: EAGAIN when nothing has come, and 0 from read() only at a hang-up.
  t.c_cc[VMIN] = 1;
  t.c_cc[VTIME] = 0;
  if (::cfsetispeed(&t, speed) < 0 || ::cfsetospeed(&t, speed) < 0 || ::tcsetattr(fd_, TCSANOW, &t) < 0)
    fail("cannot set the line to raw 8N1 at " + std::to_string(options.baud) + " baud (" + errno_text(errno) +
         ")");
  impl_->restore = true;
  ::tcflush(fd_, TCIOFLUSH);  // what came before is no answer to us

  // An empty line ends whatever a previous program left in the adapter's buffer; what the
  // adapter answers to it (nothing, CR or BEL, by make) is dropped.
  write_setup("\r", options.answer_timeout_ms);
  const auto settled = Clock::now() + std::chrono::milliseconds(kSettleMs);
  for (int left = ms_left(settled); left > 0; left = ms_left(settled)) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, left) > 0 && !read_available()) fail(last_error_.substr(device_.size() + 2));
  }
  impl_->input.clear();
  impl_->parser.reset();

  write_setup("C\r", options.answer_timeout_ms);
  expect_answer("C", true, options.answer_timeout_ms);      // BEL: it was closed (Lawicel)
  const std::string s{'S', static_cast<char>('0' + code)};  // S0 .. S8
  write_setup(s + "\r", options.answer_timeout_ms);
  expect_answer(s, false, options.answer_timeout_ms);
  write_setup("O\r", options.answer_timeout_ms);
  expect_answer("O", false, options.answer_timeout_ms);
  take_lines();  // what came after the answer to O is traffic
}

SlcanSerial::~SlcanSerial() {
  if (fd_ < 0) return;
  if (state_ != CanBusState::gone) {
    pending_out_ += "C\r";  // close the channel: the adapter stops sending us the bus
    const auto deadline = Clock::now() + std::chrono::milliseconds(kCloseMs);
    while (!flush_output() && state_ != CanBusState::gone) {
      const int left = ms_left(deadline);
      if (left == 0) break;
      pollfd p{fd_, POLLOUT, 0};
      ::poll(&p, 1, left);
    }
  }
  if (impl_->restore) ::tcsetattr(fd_, state_ == CanBusState::gone ? TCSANOW : TCSADRAIN, &impl_->saved);
  ::close(fd_);
}

void SlcanSerial::fail(const std::string& why) {
  if (fd_ >= 0) {
    if (impl_->restore) ::tcsetattr(fd_, TCSANOW, &impl_->saved);
    ::close(fd_);
    fd_ = -1;
  }
  throw std::runtime_error(device_ + ": " + why);
}

void SlcanSerial::gone(const std::string& why) {
  state_ = CanBusState::gone;
  last_error_ = device_ + ": " + why;
}

bool SlcanSerial::read_available() {
  if (state_ == CanBusState::gone) return false;
  char buf[4096];
  for (;;) {
    const ssize_t n = ::read(fd_, buf, sizeof buf);
    if (n > 0) {
      impl_->input.append(buf, static_cast<std::size_t>(n));
      continue;
    }
    if (n == 0) {
      gone("the device hung up: it went away (unplugged, or the other end of the pty closed)");
      return false;
    }
    const int e = errno;
    if (e == EINTR) continue;
    if (e == EAGAIN || e == EWOULDBLOCK) return true;
    gone(e == EIO ? "I/O error: the device went away (unplugged, or the other end of the pty closed)"
                  : "cannot read (" + errno_text(e) + ")");
    return false;
  }
}

void SlcanSerial::take_lines() {
  slcan::Line l;
  while (impl_->next_line(l)) {
    switch (l.kind) {
      case slcan::Kind::frame:
        if (impl_->frames.size() >= kMaxFrames) {
          impl_->frames.pop_front();
          ++overruns_;
        }
        impl_->frames.push_back(l.frame);
        break;
      case slcan::Kind::bell:
        ++refused_;
        last_error_ = device_ + ": the adapter refused a frame (BEL): not sent";
        break;
      case slcan::Kind::invalid: ++malformed_; break;
      default: break;  // CR and z CR: a frame sent; answers we did not ask for
    }
  }
}

bool SlcanSerial::flush_output() {
  while (!pending_out_.empty()) {
    const ssize_t n = ::write(fd_, pending_out_.data(), pending_out_.size());
    if (n > 0) {
      pending_out_.erase(0, static_cast<std::size_t>(n));
      continue;
    }
    if (n == 0) return false;
    const int e = errno;
    if (e == EINTR) continue;
    if (e == EAGAIN || e == EWOULDBLOCK) return false;
    pending_out_.clear();
    gone(e == EIO ? "I/O error: the device went away (unplugged, or the other end of the pty closed)"
                  : "cannot write (" + errno_text(e) + ")");
    return false;
  }
  return true;
}

void SlcanSerial::write_setup(const std::string& line, int timeout_ms) {
  pending_out_ = line;
  const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  while (!flush_output()) {
    if (state_ == CanBusState::gone) fail(last_error_.substr(device_.size() + 2));
    const int left = ms_left(deadline);
    if (left == 0)
      fail("cannot write to it: its output stayed full for " + std::to_string(timeout_ms) + " ms");
    pollfd p{fd_, POLLOUT, 0};
    ::poll(&p, 1, left);
  }
}

void SlcanSerial::expect_answer(const std::string& command, bool bell_is_ok, int timeout_ms) {
  const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  slcan::Line l;
  for (;;) {
    while (impl_->next_line(l)) {
      switch (l.kind) {
        case slcan::Kind::empty: return;
        case slcan::Kind::bell:
          if (bell_is_ok) return;
          if (command == "O") fail("the adapter refused to open the channel (it answered O with BEL)");
          fail("the adapter refused the bit rate " + command + " (it answered with BEL)");
        case slcan::Kind::frame:  // the traffic of a channel left open, its answers
        case slcan::Kind::sent: break;
        case slcan::Kind::invalid: ++impl_->garbage; break;
        default: ++impl_->echoed; break;  // a command: our own line coming back
      }
    }
    const int left = ms_left(deadline);
    if (left == 0) {
      std::string why = "no answer to '" + command + "' within " + std::to_string(timeout_ms) + " ms (";
      if (impl_->echoed != 0)
        why += "it echoes what it is sent: a terminal or a modem, not an SLCAN adapter)";
      else if (impl_->garbage != 0)
        why += "it sent " + std::to_string(impl_->garbage) +
               " lines that are not SLCAN: another baud rate than " + std::to_string(impl_->baud) + "?)";
      else
        why += "it sent nothing: not an SLCAN adapter, or not at " + std::to_string(impl_->baud) + " baud)";
      fail(why);
    }
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, left) > 0 && !read_available()) fail(last_error_.substr(device_.size() + 2));
  }
}

bool SlcanSerial::try_send(const CanFrame& f) {
  if (state_ == CanBusState::gone) return false;
  if (!flush_output()) return false;  // the last line is still going out
  const slcan::Text t = slcan::encode(f);
  if (t.size == 0) {
    last_error_ = device_ + ": not an 11-bit frame (identifier over 0x7FF or length over 8)";
    return false;
  }
  pending_out_.assign(t.data(), t.size);
  flush_output();  // what the tty does not take now goes out with the next call
  return state_ != CanBusState::gone;
}

bool SlcanSerial::try_receive(CanFrame& out) {
  flush_output();
  if (impl_->frames.empty()) {
    read_available();
    take_lines();
  }
  if (impl_->frames.empty()) return false;
  out = impl_->frames.front();
  impl_->frames.pop_front();
  return true;
}

bool SlcanSerial::wait_readable(int timeout_ms) {
  flush_output();
  if (!impl_->frames.empty() || state_ == CanBusState::gone) return true;
  const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms < 0 ? 0 : timeout_ms);
  for (;;) {
    pollfd p{fd_, POLLIN, 0};
    const int n = ::poll(&p, 1, timeout_ms < 0 ? -1 : ms_left(deadline));
    if (n <= 0) return false;  // the time is up, or a signal came
    if ((p.revents & POLLNVAL) != 0) {
      gone("the descriptor is no longer valid");
      return true;
    }
    read_available();
    take_lines();
    if (!impl_->frames.empty() || state_ == CanBusState::gone) return true;
    if (timeout_ms >= 0 && ms_left(deadline) == 0) return false;
  }
}

}  // namespace ldm::hal::linux_can
