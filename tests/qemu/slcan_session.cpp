// ldm-slcan-session: the firmware's serial path end to end under QEMU. Starts qemu-system-arm
// with the SLCAN session image (slcan_session_image.cpp), its USART1 (QEMU's first -serial)
// connected to a Unix socket this program listens on, semihosting for the image's report, and
// speaks SLCAN to it as a host would to an adapter: C, V, S6, O with their answers, then frames
// built with the protocol's codec (ldm::can::encode) for node 1: parameters set and read, a move
// retargeted mid-move, a move stopped mid-move, status by remote frame, an e-stop, a move while
// faulted, the clearing and a move after it, a save the board cannot do, bad frames of every
// kind (each answered by an Error with its reason, or by the adapter's BEL for a bad line), a
// frame for another node (ignored). Every answer is checked, every Error accounted for, and the
// heartbeats counted (their seq counting up by one, their state and fault consistent, the
// session's states seen in order).
//
// The session ends with a GetParam of the reserved parameter 0xFFFF: the image then prints the
// frames its node was handed, each with the tick it was handed at, and the bridge calls it made,
// and exits. This program replays the same frames at the same ticks through the same Node and
// App on the fake bridge (the way ldm-trace-host plays the trace sequence), and requires the two
// lists of bridge calls and the final status to be identical, and the calls at least as many as
// the session's accepted commands must make (trace::min_trace_events): prints
// `figure slcan_session_bridge_events N events (limit >= MIN)`.
//
// Time. Under -icount shift=0,sleep=off the guest's time is its instruction count, unrelated to
// when this program's bytes arrive; nothing here depends on it: every wait is for an answer or a
// state, bounded in wall-clock time (a failure says what was awaited and shows QEMU's output;
// QEMU is killed), and the recorded ticks make the replay exact. Only the mid-move steps care
// where the coil is when a frame lands; they try again when it landed too late. Without qemu-system-arm the
// test fails, saying to install it.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/can_protocol.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/hal/slcan.hpp"
#include "ldm/hal/trace.hpp"
#include "node_params.hpp"
#include "trace_sequence.hpp"

namespace {

using namespace ldm;
using Clock = std::chrono::steady_clock;
using hal::CanFrame;

constexpr std::uint8_t kNode = board::kNodeId;
constexpr std::uint16_t kEndParam = 0xFFFF;  // slcan_session_image.cpp: no parameter has it
constexpr double kWaitS = 10.0;              // any one answer or state
constexpr double kExitWaitS = 15.0;          // the image's report and exit
constexpr std::size_t kMaxFrames = 1000;     // the image records 1024

struct Failure : std::runtime_error {
  using std::runtime_error::runtime_error;
};
[[noreturn]] void fail(const std::string& what) { throw Failure(what); }

std::string hex_line(std::string_view s) {
  std::string out;
  for (char c : s) {
    if (c == '\r') {
      out += "\\r";
    } else if (c == '\a') {
      out += "\\a";
    } else {
      out += c;
    }
  }
  return out;
}

std::string find_on_path(const char* name) {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path != nullptr ? path : "/usr/bin:/bin");
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    const std::string candidate = (dir.empty() ? "." : dir) + "/" + name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return {};
}

// qemu-system-arm with the image; its stdout and stderr (where semihosting writes) to a pipe.
class Qemu {
 public:
  Qemu(const std::string& qemu, const std::string& machine, const std::string& image,
       const std::string& socket_path) {
    int fds[2];
    if (::pipe(fds) != 0) fail(std::string("pipe: ") + std::strerror(errno));
    const std::string chardev = "socket,id=slcan,path=" + socket_path;
    std::vector<std::string> args = {qemu,
                                     "-M",
                                     machine,
                                     "-nographic",
                                     "-monitor",
                                     "none",
                                     "-chardev",
                                     chardev,
                                     "-serial",
                                     "chardev:slcan",
                                     "-semihosting-config",
                                     "enable=on,target=native",
                                     "-icount",
                                     "shift=0,sleep=off",
                                     "-kernel",
                                     image};
    pid_ = ::fork();
    if (pid_ < 0) fail(std::string("fork: ") + std::strerror(errno));
    if (pid_ == 0) {
      // QEMU goes when this program goes, however it ends (a ctest timeout kills it).
      ::prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (::getppid() == 1) ::_exit(127);
      ::dup2(fds[1], 1);
      ::dup2(fds[1], 2);
      ::close(fds[0]);
      ::close(fds[1]);
      const int devnull = ::open("/dev/null", O_RDONLY);
      if (devnull >= 0) ::dup2(devnull, 0);
      std::vector<char*> argv;
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(argv[0], argv.data());
      std::fprintf(stderr, "exec %s: %s\n", argv[0], std::strerror(errno));
      ::_exit(127);
    }
    ::close(fds[1]);
    out_ = fds[0];
    ::fcntl(out_, F_SETFL, O_NONBLOCK);
  }
  ~Qemu() {
    kill();
    if (out_ >= 0) ::close(out_);
  }
  Qemu(const Qemu&) = delete;
  Qemu& operator=(const Qemu&) = delete;

  int output_fd() const { return out_; }
  // QEMU's exit status once it has exited (-1: killed by a signal), else nothing.
  std::optional<int> exited() {
    if (status_) return status_;
    if (pid_ <= 0) return status_;
    int st = 0;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
      pid_ = -1;
      status_ = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    }
    return status_;
  }
  void kill() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    int st = 0;
    ::waitpid(pid_, &st, 0);
    pid_ = -1;
    status_ = -1;
  }

 private:
  pid_t pid_ = -1;
  int out_ = -1;
  std::optional<int> status_;
};

// The SLCAN session over the socket: what the adapter answered (CR, BEL, z, V...), in order,
// and the node's frames, decoded and sorted by message.
class Session {
 public:
  Session(int sock, Qemu& qemu) : sock_{sock}, qemu_{qemu} {}

  const std::string& qemu_output() const { return output_; }

  // Reads what arrives within `timeout_ms` from the socket and QEMU's output.
  void pump(int timeout_ms) {
    pollfd fds[2] = {{sock_, POLLIN, 0}, {qemu_.output_fd(), POLLIN, 0}};  // a closed line: fd -1
    if (::poll(fds, 2, timeout_ms) < 0 && errno != EINTR) fail(std::string("poll: ") + std::strerror(errno));
    if (sock_ >= 0 && (fds[0].revents & (POLLIN | POLLHUP | POLLERR)) != 0) {
      char buf[4096];
      const ssize_t got = ::read(sock_, buf, sizeof buf);
      if (got > 0) {
        serial_.append(buf, static_cast<std::size_t>(got));
        parser_.feed(buf, static_cast<std::size_t>(got), [&](const slcan::Line& l) { take(l); });
      } else {
        ::close(sock_);
        sock_ = -1;  // QEMU closed the line (it exited)
      }
    }
    read_output();
  }

  // Pumps until done() holds, at most kWaitS; fails naming `what`.
  void wait(const std::string& what, const std::function<bool()>& done, double seconds = kWaitS) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(seconds);
    while (!done()) {
      if (Clock::now() > deadline) fail("timed out (" + std::to_string(seconds) + " s) waiting for " + what);
      if (qemu_.exited() && sock_ < 0 && !done()) fail("QEMU exited while waiting for " + what);
      pump(20);
    }
  }

  void send_text(const std::string& text) {
    if (sock_ < 0) {
      const std::optional<int> st = qemu_.exited();
      fail("QEMU closed the serial line" +
           (st ? " (it exited with status " + std::to_string(*st) + ")" : std::string()) + " before " +
           hex_line(text) + " could be sent");
    }
    std::size_t off = 0;
    while (off < text.size()) {
      const ssize_t n = ::send(sock_, text.data() + off, text.size() - off, MSG_NOSIGNAL);
      if (n <= 0) fail("writing to the serial line: " + std::string(std::strerror(errno)));
      off += static_cast<std::size_t>(n);
    }
  }
  // Until the board's USART is on (QEMU drops what arrives before, as a real USART would), a
  // probe: CR (ending whatever came before it) and V, every 100 ms until an answer comes. Then N,
  // and every answer up to N's is a probe's: after it the line is in step.
  void sync() {
    const auto deadline = Clock::now() + std::chrono::duration<double>(kWaitS);
    int probes = 0;
    while (answers_.empty()) {
      if (Clock::now() > deadline)
        fail("no answer to " + std::to_string(probes) + " V probes: the serial line is dead");
      send_text("\rV\r");
      ++probes;
      const auto next = Clock::now() + std::chrono::milliseconds(100);
      while (answers_.empty() && Clock::now() < next) pump(10);
    }
    send_text("N\r");
    for (;;) {
      const slcan::Line l = answer("N");
      if (l.kind == slcan::Kind::serial) break;
      if (l.kind != slcan::Kind::version && l.kind != slcan::Kind::bell)
        fail("a probe answered with another line");
    }
    std::printf("  ok   in step after %d V probe(s), N answered\n", probes);
  }
  // The adapter's next answer line.
  slcan::Line answer(const std::string& to) {
    wait("the adapter's answer to " + hex_line(to), [&] { return !answers_.empty(); });
    const slcan::Line l = answers_.front();
    answers_.pop_front();
    return l;
  }
  // A command line and its answer, which must be of kind `want` (or `also`).
  slcan::Line command(const std::string& text, slcan::Kind want, std::optional<slcan::Kind> also = {}) {
    send_text(text);
    const slcan::Line l = answer(text);
    if (l.kind != want && (!also || l.kind != *also)) {
      fail("the adapter answered '" + hex_line(text) + "' with a line of kind " +
           std::to_string(static_cast<int>(l.kind)) + ", want " + std::to_string(static_cast<int>(want)));
    }
    std::printf("  ok   %-26s answered %s\n", hex_line(text).c_str(), kind_name(l.kind));
    return l;
  }
  // A frame to the node: its line, the adapter's "z" answer.
  void frame(const CanFrame& f) {
    const slcan::Text t = slcan::encode(f);
    const std::string text(t.data(), t.size);
    if (sent_.size() == kMaxFrames)
      fail("more frames than the image records (" + std::to_string(kMaxFrames) + ")");
    send_text(text);
    const slcan::Line l = answer(text);
    if (l.kind != slcan::Kind::sent) fail("the adapter did not answer z to the frame " + hex_line(text));
    sent_.push_back(f);
  }
  template <class T>
  void send(const T& msg, std::uint8_t to = kNode) {
    frame(can::encode(to, msg));
  }

  // The next Error frame, which must be exactly `want`.
  void expect_error(const std::string& what, const can::Error& want) {
    wait("Error for " + what, [&] { return !errors_.empty(); });
    const can::Error e = errors_.front();
    errors_.pop_front();
    if (e.command != want.command || e.reason != want.reason || e.detail != want.detail) {
      fail(what + ": Error command " + std::to_string(e.command) + " reason " +
           std::to_string(static_cast<int>(e.reason)) + " detail " + std::to_string(e.detail) + ", want " +
           std::to_string(want.command) + " " + std::to_string(static_cast<int>(want.reason)) + " " +
           std::to_string(want.detail));
    }
    const char* reason = can::name_of(can::kReasonNames, static_cast<std::int64_t>(e.reason));
    std::printf("  ok   %-26s Error %s detail %u\n", what.c_str(), reason, e.detail);
  }
  void expect_no_error(const std::string& when) {
    if (!errors_.empty()) {
      const can::Error& e = errors_.front();
      fail("an unexpected Error frame " + when + ": command " + std::to_string(e.command) + " reason " +
           std::to_string(static_cast<int>(e.reason)) + " detail " + std::to_string(e.detail));
    }
  }
  can::ParamValue expect_param(const std::string& what, std::uint16_t param, std::int32_t value) {
    wait("ParamValue for " + what, [&] { return !params_.empty() || !errors_.empty(); });
    expect_no_error("for " + what);
    const can::ParamValue v = params_.front();
    params_.pop_front();
    if (v.param != param || v.value != value) {
      fail(what + ": ParamValue " + std::to_string(v.param) + " = " + std::to_string(v.value) + ", want " +
           std::to_string(param) + " = " + std::to_string(value));
    }
    std::printf("  ok   %-26s ParamValue %u = %d\n", what.c_str(), v.param, v.value);
    return v;
  }
  // The node's Status, asked for with a remote frame.
  can::Status status() {
    CanFrame f;
    f.id = can::frame_id(kNode, can::Cmd::status);
    f.len = 8;
    f.remote = true;
    frame(f);
    wait("a Status answer", [&] { return !statuses_.empty() || !errors_.empty(); });
    expect_no_error("for a remote Status frame");
    const can::Status s = statuses_.front();
    statuses_.pop_front();
    return s;
  }
  // Asks for the status until `moved` holds for it (the coil under way), at most kWaitS.
  can::Status status_until(const std::string& what, const std::function<bool(const can::Status&)>& moved) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(kWaitS);
    for (;;) {
      const can::Status s = status();
      if (moved(s)) return s;
      if (Clock::now() > deadline) fail("timed out waiting for " + what);
      pump(1);  // about 1 ms between the questions
    }
  }
  // A heartbeat from now on satisfying `ok`.
  can::Heartbeat heartbeat(const std::string& what, const std::function<bool(const can::Heartbeat&)>& ok) {
    const std::size_t from = heartbeats_.size();
    std::size_t seen = from;
    std::optional<can::Heartbeat> found;
    wait("a heartbeat with " + what, [&] {
      for (; seen < heartbeats_.size(); ++seen) {
        if (ok(heartbeats_[seen])) {
          found = heartbeats_[seen];
          return true;
        }
      }
      return false;
    });
    ++milestones_;
    std::printf("  ok   heartbeat %-16s state %s fault %s move_done %d seq %u\n", what.c_str(),
                can::name_of(can::kStateNames, static_cast<std::int64_t>(found->state)),
                can::name_of(can::kFaultNames, static_cast<std::int64_t>(found->fault)),
                found->move_done ? 1 : 0, found->seq);
    return *found;
  }
  const std::vector<can::Heartbeat>& heartbeats() const { return heartbeats_; }
  int milestones() const { return milestones_; }  // heartbeats waited for
  unsigned seq_gaps() const { return seq_gaps_; }
  const std::vector<CanFrame>& sent() const { return sent_; }
  std::size_t pending_errors() const { return errors_.size(); }
  bool line_closed() const { return sock_ < 0; }
  // The last bytes the board sent (for a failure's report).
  std::string tail(std::size_t n = 60) const {
    return serial_.size() > n ? serial_.substr(serial_.size() - n) : serial_;
  }

  static const char* kind_name(slcan::Kind k) {
    switch (k) {
      case slcan::Kind::empty: return "CR";
      case slcan::Kind::bell: return "BEL";
      case slcan::Kind::sent: return "z";
      case slcan::Kind::version: return "V";
      case slcan::Kind::serial: return "N";
      case slcan::Kind::flags: return "F";
      default: return "another line";
    }
  }

 private:
  void read_output() {
    char buf[4096];
    for (;;) {
      const ssize_t got = ::read(qemu_.output_fd(), buf, sizeof buf);
      if (got <= 0) return;
      output_.append(buf, static_cast<std::size_t>(got));
    }
  }

  void take(const slcan::Line& l) {
    if (l.kind != slcan::Kind::frame) {
      if (l.kind == slcan::Kind::invalid) fail("the board sent a malformed line: " + hex_line(tail()));
      answers_.push_back(l);
      return;
    }
    const CanFrame& f = l.frame;
    if (can::node_of(f.id) != kNode || f.remote) fail("a frame not from node 1: id " + std::to_string(f.id));
    switch (static_cast<can::Cmd>(can::command_of(f.id))) {
      case can::Cmd::heartbeat: return take_heartbeat(decoded<can::Heartbeat>(f));
      case can::Cmd::error: errors_.push_back(decoded<can::Error>(f)); return;
      case can::Cmd::param_value: params_.push_back(decoded<can::ParamValue>(f)); return;
      case can::Cmd::status: statuses_.push_back(decoded<can::Status>(f)); return;
      default: fail("an unexpected frame from the node: id " + std::to_string(f.id));
    }
  }
  template <class T>
  static T decoded(const CanFrame& f) {
    const can::Decoded<T> d = can::decode<T>(f);
    if (!d.ok()) fail("the node sent a frame its own codec refuses: id " + std::to_string(f.id));
    return d.msg;
  }
  void take_heartbeat(const can::Heartbeat& hb) {
    // seq counts up by one a heartbeat; one the node replaced by a newer one while the port was
    // full never goes out (counted as a gap).
    if (!heartbeats_.empty()) {
      const auto step = static_cast<std::uint8_t>(hb.seq - heartbeats_.back().seq);
      if (step == 0 || step > 8)
        fail("heartbeat seq " + std::to_string(hb.seq) + " after " + std::to_string(heartbeats_.back().seq));
      seq_gaps_ += step - 1u;
    }
    if ((hb.state == can::NodeState::fault) != (hb.fault != can::FaultCode::none))
      fail("a heartbeat whose state and fault disagree: state " + std::to_string(static_cast<int>(hb.state)) +
           " fault " + std::to_string(static_cast<int>(hb.fault)));
    heartbeats_.push_back(hb);
  }

  int sock_;
  Qemu& qemu_;
  std::string output_;
  std::string serial_;  // everything the board sent
  slcan::Parser parser_;
  std::deque<slcan::Line> answers_;
  std::vector<can::Heartbeat> heartbeats_;
  std::deque<can::Error> errors_;
  std::deque<can::ParamValue> params_;
  std::deque<can::Status> statuses_;
  std::vector<CanFrame> sent_;
  int milestones_ = 0;
  unsigned seq_gaps_ = 0;
};

can::Error error_of(can::Cmd cmd, can::Reason why, std::uint16_t detail) {
  return can::Error{static_cast<std::uint8_t>(cmd), why, detail};
}
bool done_at_rest(const can::Heartbeat& h) { return h.state == can::NodeState::idle && h.move_done; }
std::int32_t distance(std::int32_t a, std::int32_t b) { return a > b ? a - b : b - a; }
std::uint16_t param_id(can::Param p) { return static_cast<std::uint16_t>(p); }

Command command_of_kind(CommandKind k) {
  Command c;
  c.kind = k;
  return c;
}

// The session. `accepted` gets the commands the App accepted (moves, a stop, the e-stop, the
// clearing, the move refused in the fault state), for the bridge calls they must make.
void run_session(Session& s, std::vector<TimedCommand>& accepted) {
  using can::Cmd;
  using can::Reason;
  using slcan::Kind;
  const auto accept = [&](CommandKind k) { accepted.push_back(TimedCommand{0, command_of_kind(k)}); };

  std::printf("the adapter\n");
  s.sync();
  s.command("C\r", Kind::empty, Kind::bell);  // as slcand starts: closes a channel left open
  const slcan::Line v = s.command("V\r", Kind::version);
  if (!v.answer) fail("V answered without its version");
  s.command("S6\r", Kind::empty);
  s.command("O\r", Kind::empty);
  s.command("O\r", Kind::bell);   // already open
  s.command("S4\r", Kind::bell);  // the bit rate only while closed
  const can::Heartbeat first = s.heartbeat("power-on", [](const can::Heartbeat&) { return true; });
  if (first.state != can::NodeState::safe || first.fault != can::FaultCode::none)
    fail("the first heartbeat is not safe with no fault");

  std::printf("parameters\n");
  s.send(can::SetParam{param_id(can::Param::heartbeat_ms), 20});
  s.expect_param("SetParam heartbeat_ms 20", param_id(can::Param::heartbeat_ms), 20);
  s.send(can::GetParam{param_id(can::Param::heartbeat_ms)});
  s.expect_param("GetParam heartbeat_ms", param_id(can::Param::heartbeat_ms), 20);
  s.send(can::GetParam{param_id(can::Param::node_id)});
  s.expect_param("GetParam node_id", param_id(can::Param::node_id), kNode);
  s.send(can::GetParam{param_id(can::Param::duty_limit_pct_x100)});
  s.expect_param("GetParam duty_limit", param_id(can::Param::duty_limit_pct_x100),
                 board::centi_pct_of_q16(board::kDefaultLimitQ16));

  // Mid-move: the guest runs on its own clock, far from this program's, so a move may end before
  // the frame meant to catch it under way arrives (a loaded host); then the pair is played again,
  // up to kMidMoveTries times (each attempt's frames are replayed like any others).
  constexpr int kMidMoveTries = 5;
  std::printf("a move, retargeted mid-move\n");
  for (int attempt = 1;; ++attempt) {
    const int from = s.status().position_um;
    s.send(can::Move{8000, 0});
    accept(CommandKind::move);
    const can::Status under_way = s.status_until("the move to 8 mm under way", [from](const can::Status& st) {
      return st.position_um >= from + 1000;
    });
    s.send(can::Move{2000, 0});
    accept(CommandKind::move);
    s.heartbeat("the move done", done_at_rest);
    const can::Status at_2 = s.status();
    if (at_2.target_um != 2000 || distance(at_2.position_um, 2000) > 5)
      fail("after the retarget: position " + std::to_string(at_2.position_um) + " um, target " +
           std::to_string(at_2.target_um) + ", want 2000");
    s.expect_no_error("during the move");
    if (under_way.position_um < 7900) {
      std::printf("  ok   retargeted to 2 mm at %d um, on the way to 8 mm; at rest at %d um\n",
                  under_way.position_um, at_2.position_um);
      break;
    }
    if (attempt == kMidMoveTries)
      fail("the move to 8 mm had ended before its retarget, " + std::to_string(kMidMoveTries) + " times");
    std::printf("  note the move to 8 mm had ended before its retarget (attempt %d): again\n", attempt);
  }

  std::printf("a move, stopped mid-move\n");
  for (int attempt = 1;; ++attempt) {
    if (attempt > 1) {  // back above 0 first
      s.send(can::Move{2000, 0});
      accept(CommandKind::move);
      s.heartbeat("back at 2 mm", done_at_rest);
    }
    s.send(can::Move{-5000, 0});
    accept(CommandKind::move);
    const can::Status going_down = s.status_until("the move to -5 mm under way",
                                                  [](const can::Status& st) { return st.position_um <= 0; });
    s.send(can::Stop{});
    accept(CommandKind::move);
    s.heartbeat("the stop done", done_at_rest);
    const can::Status stopped = s.status();
    s.expect_no_error("during the stop");
    if (going_down.position_um <= -4500) {
      if (attempt == kMidMoveTries)
        fail("the move to -5 mm had ended before its stop, " + std::to_string(kMidMoveTries) + " times");
      std::printf("  note the move to -5 mm had ended before its stop (attempt %d): again\n", attempt);
      continue;
    }
    // Stopped where the estimate was when the stop came: below where the status saw it, well
    // short of -5 mm, and at rest there.
    if (stopped.target_um <= -4500 || stopped.target_um > going_down.position_um + 5 ||
        distance(stopped.position_um, stopped.target_um) > 5)
      fail("after the stop: position " + std::to_string(stopped.position_um) + " um, target " +
           std::to_string(stopped.target_um) + " (stop sent at " + std::to_string(going_down.position_um) +
           " um)");
    std::printf("  ok   stop sent at %d um: at rest at %d um\n", going_down.position_um, stopped.position_um);
    break;
  }

  std::printf("e-stop, a move while faulted, clear, a move again\n");
  s.send(can::Estop{});
  accept(CommandKind::estop);
  s.heartbeat("the e-stop", [](const can::Heartbeat& h) {
    return h.state == can::NodeState::fault && h.fault == can::FaultCode::estop;
  });
  s.send(can::Move{1000, 0});
  accept(CommandKind::move);  // refused in the fault state: makes no bridge call
  s.expect_error("Move while faulted", error_of(Cmd::move, Reason::faulted, 0));
  s.send(can::ClearFault{});
  accept(CommandKind::clear_fault);
  s.heartbeat("the clearing", [](const can::Heartbeat& h) {
    return h.state == can::NodeState::safe && h.fault == can::FaultCode::none;
  });
  s.send(can::Move{3000, 0});
  accept(CommandKind::move);
  s.heartbeat("the move done", done_at_rest);
  const can::Status at_3 = s.status();
  if (at_3.target_um != 3000 || distance(at_3.position_um, 3000) > 5)
    fail("after the move to 3 mm: position " + std::to_string(at_3.position_um) + " um");
  std::printf("  ok   at rest at %d um\n", at_3.position_um);
  s.expect_no_error("during the move after the clearing");

  std::printf("save, bad frames, bad lines\n");
  s.send(can::SaveParams{});
  s.expect_error("SaveParams",
                 error_of(Cmd::save_params, Reason::save_failed, can::NoParamStore::kNotSupported));
  CanFrame short_move = can::encode(kNode, can::Move{1000, 0});
  short_move.len = 4;
  short_move.data[4] = 0;
  s.frame(short_move);
  s.expect_error("Move of 4 bytes", error_of(Cmd::move, Reason::wrong_length, 4));
  CanFrame unknown;
  unknown.id = static_cast<std::uint16_t>(kNode << 5 | 0x1F);
  s.frame(unknown);
  s.expect_error("command 0x1F", can::Error{0x1F, Reason::unknown_command, 0x1F});
  s.send(can::Move{2'000'000, 0});
  s.expect_error("Move to 2 m", error_of(Cmd::move, Reason::out_of_range, 0));
  s.send(can::SetParam{param_id(can::Param::heartbeat_ms), 5});
  s.expect_error("SetParam heartbeat_ms 5", error_of(Cmd::set_param, Reason::out_of_range, 1));
  s.send(can::GetParam{77});
  s.expect_error("GetParam 77", error_of(Cmd::get_param, Reason::unknown_param, 77));
  s.send(can::Move{1000, 0}, can::kBroadcast);
  s.expect_error("Move to the broadcast", error_of(Cmd::move, Reason::not_broadcast, 0));
  s.send(can::Move{60'000, 0});  // 60 mm: beyond what the limit holds (38.6 mm), refused by the planner
  s.expect_error("Move to 60 mm", error_of(Cmd::move, Reason::not_holdable,
                                           static_cast<std::uint16_t>(PlanError::target_not_holdable)));
  s.send(can::Move{1000, 0}, kNode + 1);  // another node's: ignored, no answer
  s.send(can::GetParam{param_id(can::Param::node_id)});
  s.expect_param("GetParam after node 2's", param_id(can::Param::node_id), kNode);
  s.command("t12\r", Kind::bell);            // too short
  s.command("t0228\r", Kind::bell);          // a length of 8 with no data
  s.command("T000000211122\r", Kind::bell);  // 29-bit
  s.command("X\r", Kind::bell);              // no such command
  s.command("Z1\r", Kind::bell);             // timestamps only while closed
  s.expect_no_error("after the bad lines");
  const can::Status still = s.status();
  if (distance(still.position_um, 3000) > 5) fail("a refused command moved the coil");
  // Holding at 3 mm. (move_done stays 0 and Status.target_um says 60 mm: the App counts the move
  // the planner refused as the latest accepted one.)
  const can::Heartbeat holding =
      s.heartbeat("still holding", [](const can::Heartbeat& h) { return h.state == can::NodeState::idle; });
  std::printf("  note after the refused 60 mm move: target_um %d, move_done %d\n", still.target_um,
              holding.move_done ? 1 : 0);
}

// The image's report.
struct Report {
  std::uint32_t period = 0, tick_us = 0, limit_q16 = 0, lead = 0, wake = 0, ticks = 0;
  struct Frame {
    std::uint32_t tick;
    CanFrame frame;
  };
  std::vector<Frame> frames;
  std::vector<std::string> events;  // "TICK KIND VALUE"
  std::string status;               // the status line
  std::string counters;
};

bool is_event(const std::string& line) {
  std::istringstream in(line);
  std::uint32_t tick = 0, value = 0;
  std::string kind;
  if (!(in >> tick >> kind >> value)) return false;
  std::string rest;
  return kind.size() == 1 && std::string_view("CDEX").find(kind[0]) != std::string_view::npos &&
         !(in >> rest);
}

Report parse_report(const std::string& out) {
  Report r;
  std::istringstream in(out);
  std::string line;
  bool begun = false, ended = false;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string first;
    words >> first;
    if (first == "session") {
      std::string k;
      std::uint32_t* fields[] = {&r.period, &r.tick_us, &r.limit_q16, &r.lead, &r.wake, &r.ticks};
      const char* names[] = {"period", "tick_us", "limit_q16", "lead", "wake", "ticks"};
      for (int i = 0; i < 6; ++i) {
        if (!(words >> k >> *fields[i]) || k != names[i]) fail("a malformed session line: " + line);
      }
      begun = true;
    } else if (first == "frame") {
      Report::Frame f{};
      unsigned id = 0, len = 0, rtr = 0;
      if (!(words >> f.tick >> id >> len >> rtr)) fail("a malformed frame line: " + line);
      f.frame.id = static_cast<std::uint16_t>(id);
      f.frame.len = static_cast<std::uint8_t>(len);
      f.frame.remote = rtr != 0;
      for (std::uint8_t& b : f.frame.data) {
        unsigned v = 0;
        if (!(words >> v)) fail("a malformed frame line: " + line);
        b = static_cast<std::uint8_t>(v);
      }
      r.frames.push_back(f);
    } else if (first == "status") {
      r.status = line;
    } else if (first == "counters") {
      r.counters = line;
    } else if (first == "session_end") {
      ended = true;
    } else if (begun && is_event(line)) {
      r.events.push_back(line);
    }
  }
  if (!begun || !ended || r.status.empty())
    fail("the image's report is incomplete (no session line, status or session_end)");
  return r;
}

// The same frames at the same ticks through the same Node and App on the fake bridge.
struct Replay {
  std::vector<std::string> events;
  std::string status;
};

struct NoDog {
  void start() noexcept {}
  void feed() noexcept {}
};
struct NullPort {
  bool try_send(const CanFrame&) { return true; }
  bool try_receive(CanFrame&) { return false; }
  hal::CanBusState bus_state() const { return hal::CanBusState::active; }
};

Replay replay(const Report& r) {
  using Traced = hal::TracingBridge<hal::FakeBridge, 4096>;
  using ReplayApp = App<Traced, NoDog, hal::SpinLock>;
  using ReplayNode = can::Node<ReplayApp, can::NoParamStore>;
  const auto model = make_model(board::default_model(r.tick_us));
  if (!model.ok()) fail(std::string("the replay's model: ") + to_string(model.error()));
  const AppConfig config{Duty::from_q16(static_cast<std::int32_t>(r.limit_q16)), Ticks{r.lead},
                         Ticks{r.wake}};
  hal::FakeClock clock;
  hal::FakeBridge fake{clock, r.period};
  Traced bridge{fake};
  NoDog dog;
  hal::SpinLock lock;
  ReplayApp app{bridge, dog, lock, model.value(), config};
  app.start();
  can::NoParamStore store;
  ReplayNode node{app, board::default_node_params(r.tick_us, config.limit), store};
  NullPort port;
  std::size_t k = 0;
  const auto hand_over = [&](std::uint32_t t) {
    while (k < r.frames.size() && r.frames[k].tick == t) node.receive(r.frames[k++].frame);
    node.poll(port);
  };
  for (std::uint32_t t = 0; t < r.ticks; ++t) {
    if (k < r.frames.size() && r.frames[k].tick < t) fail("the image's frames are not in tick order");
    hand_over(t);
    bridge.set_tick(t);
    app.on_tick();
    app.poll();
    clock.advance();
  }
  hand_over(r.ticks);
  if (k != r.frames.size()) fail("frames recorded after the image's last tick");
  Replay out;
  char line[32];
  for (std::size_t i = 0; i < bridge.size(); ++i) {
    hal::format_event(bridge[i], line);
    std::string s(line);
    if (!s.empty() && s.back() == '\n') s.pop_back();
    out.events.push_back(s);
  }
  char status[160];
  trace::format_status(app.status(), bridge.overflowed(), status);
  out.status = status;
  if (!out.status.empty() && out.status.back() == '\n') out.status.pop_back();
  return out;
}

int usage(int status) {
  std::fprintf(status == 0 ? stdout : stderr,
               "usage: ldm-slcan-session --machine MACHINE --image IMAGE.elf [--qemu PATH]\n"
               "Runs the SLCAN session image under qemu-system-arm -M MACHINE, speaks SLCAN to its\n"
               "USART1, then replays the frames it received on the host and compares the bridge calls.\n");
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  std::string machine, image, qemu_path;
  for (int i = 1; i < argc; ++i) {
    const std::string_view a = argv[i];
    if (a == "--help") return usage(0);
    if (i + 1 >= argc) return usage(2);
    if (a == "--machine") {
      machine = argv[++i];
    } else if (a == "--image") {
      image = argv[++i];
    } else if (a == "--qemu") {
      qemu_path = argv[++i];
    } else {
      return usage(2);
    }
  }
  if (machine.empty() || image.empty()) return usage(2);
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  if (qemu_path.empty()) qemu_path = find_on_path("qemu-system-arm");
  if (qemu_path.empty() || ::access(qemu_path.c_str(), X_OK) != 0) {
    std::fprintf(stderr,
                 "ldm-slcan-session: qemu-system-arm not found: install qemu-system-arm "
                 "(apt-get install qemu-system-arm, or scripts/setup-debian.sh)\n");
    return 2;
  }
  if (::access(image.c_str(), R_OK) != 0) {
    std::fprintf(stderr, "ldm-slcan-session: no image at %s\n", image.c_str());
    return 2;
  }

  char dir_template[] = "/tmp/ldm-slcan-XXXXXX";
  const char* dir = ::mkdtemp(dir_template);
  if (dir == nullptr) {
    std::perror("ldm-slcan-session: mkdtemp");
    return 2;
  }
  const std::string socket_path = std::string(dir) + "/serial.sock";
  int status = 1;
  std::unique_ptr<Qemu> qemu;
  std::unique_ptr<Session> session;
  int listener = -1;
  try {
    listener = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", socket_path.c_str());
    if (listener < 0 || ::bind(listener, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 ||
        ::listen(listener, 1) != 0)
      fail("the serial line's socket " + socket_path + ": " + std::strerror(errno));

    // QEMU connects to the socket as it starts (a client chardev), before the guest runs.
    qemu = std::make_unique<Qemu>(qemu_path, machine, image, socket_path);
    pollfd pf{listener, POLLIN, 0};
    const auto deadline = Clock::now() + std::chrono::seconds(10);
    while (::poll(&pf, 1, 50) == 0) {
      if (qemu->exited()) fail("QEMU exited before it connected its serial line");
      if (Clock::now() > deadline) fail("QEMU did not connect its serial line within 10 s");
    }
    const int sock = ::accept4(listener, nullptr, nullptr, SOCK_CLOEXEC);
    if (sock < 0) fail(std::string("accept: ") + std::strerror(errno));
    session = std::make_unique<Session>(sock, *qemu);
    Session& s = *session;

    std::vector<TimedCommand> accepted;
    run_session(s, accepted);

    std::printf("the end of the session\n");
    s.send(can::GetParam{kEndParam});
    s.expect_error("GetParam 0xFFFF (the end)",
                   error_of(can::Cmd::get_param, can::Reason::unknown_param, kEndParam));
    s.wait(
        "the image's report and exit", [&] { return qemu->exited().has_value(); }, kExitWaitS);
    for (int i = 0; i < 20 && !s.line_closed(); ++i) s.pump(10);
    s.pump(0);
    if (*qemu->exited() != 0) fail("the image exited with status " + std::to_string(*qemu->exited()));
    s.expect_no_error("at the end");

    // At least one for each state the session waited for (each a later heartbeat than the last).
    const std::size_t heartbeats = s.heartbeats().size();
    std::printf("figure slcan_session_heartbeats %zu frames (limit >= %d)\n", heartbeats, s.milestones());
    std::printf("heartbeat seq counted up by one each, %u skipped\n", s.seq_gaps());
    if (heartbeats < static_cast<std::size_t>(s.milestones()))
      fail("fewer heartbeats than the states awaited");

    const Report report = parse_report(s.qemu_output());
    std::printf("%s\n", report.counters.c_str());
    // The frames the node was handed are the frames sent, in order: nothing lost on the line.
    if (report.frames.size() != s.sent().size())
      fail("the node was handed " + std::to_string(report.frames.size()) + " frames, the session sent " +
           std::to_string(s.sent().size()));
    for (std::size_t i = 0; i < report.frames.size(); ++i) {
      if (!(report.frames[i].frame == s.sent()[i])) fail("frame " + std::to_string(i) + " arrived changed");
    }
    const Replay host = replay(report);
    const std::uint32_t min_events = trace::min_trace_events(accepted);
    std::printf("figure slcan_session_bridge_events %zu events (limit >= %u)\n", report.events.size(),
                min_events);
    if (report.events.size() < min_events || host.events.size() < min_events)
      fail("fewer bridge calls than the session's commands must make: QEMU " +
           std::to_string(report.events.size()) + ", host " + std::to_string(host.events.size()));
    for (std::size_t i = 0; i < report.events.size() && i < host.events.size(); ++i) {
      if (report.events[i] != host.events[i])
        fail("bridge calls differ at " + std::to_string(i + 1) + ": QEMU '" + report.events[i] + "', host '" +
             host.events[i] + "'");
    }
    if (report.events.size() != host.events.size())
      fail("bridge calls differ in number: QEMU " + std::to_string(report.events.size()) + ", host " +
           std::to_string(host.events.size()));
    if (report.status != host.status)
      fail("final status differs: QEMU '" + report.status + "', host '" + host.status + "'");
    std::printf("%s\n", report.status.c_str());
    std::printf("identical: %zu bridge calls over %u ticks, %zu frames replayed, and the final status\n",
                report.events.size(), report.ticks, report.frames.size());
    status = 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "FAIL: %s\n", e.what());
    if (qemu) qemu->kill();
    if (session) {
      session->pump(0);
      std::fprintf(stderr, "%zu heartbeats; the serial line's last bytes: %s\n", session->heartbeats().size(),
                   hex_line(session->tail(200)).c_str());
      const std::string& out = session->qemu_output();
      std::fprintf(stderr, "QEMU's output (%zu bytes)%s\n%s\n", out.size(), out.empty() ? "" : ":",
                   out.size() > 4000 ? out.substr(out.size() - 4000).c_str() : out.c_str());
    }
  }
  session.reset();
  qemu.reset();
  if (listener >= 0) ::close(listener);
  ::unlink(socket_path.c_str());
  ::rmdir(dir);
  return status;
}
