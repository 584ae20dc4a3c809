// SocketCAN: a raw CAN socket (PF_CAN, SOCK_RAW, CAN_RAW) as a hal::CanPort. Every Linux header
// stays in this file: socketcan.hpp is included by code that must stay portable.
#include "ldm/hal/linux/socketcan.hpp"

#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <net/if_arp.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <stdexcept>

namespace ldm::hal::linux_can {
namespace {

std::string errno_text(int e) { return std::strerror(e); }

// The standard-frame filter of one IdFilter: the identifier bits under the mask, and the
// extended-frame flag required to be 0 so that no 29-bit frame passes. Remote and data frames
// alike (CAN_RTR_FLAG is not in the mask).
can_filter kernel_filter(const IdFilter& f) {
  can_filter k{};
  k.can_id = f.id & f.mask & CAN_SFF_MASK;
  k.can_mask = (f.mask & CAN_SFF_MASK) | CAN_EFF_FLAG;
  return k;
}

// The errno values that mean the interface is not there to carry frames any more: deleted
// (ENODEV), set down (ENETDOWN), its device gone (ENXIO).
bool interface_gone(int e) { return e == ENODEV || e == ENETDOWN || e == ENXIO; }

// The hint for an interface that does not exist.
std::string missing_hint(const std::string& name) {
  if (name.rfind("vcan", 0) == 0) return "ip link add dev " + name + " type vcan";
  return "`ip link` lists the interfaces; is the adapter plugged in? a virtual one: ip link add dev " + name +
         " type vcan";
}

// Closes the half-made socket and throws the sentence that names the interface.
[[noreturn]] void give_up(int& fd, const std::string& name, const std::string& why) {
  if (fd >= 0) ::close(fd);
  fd = -1;
  throw std::runtime_error(name + ": " + why);
}

}  // namespace

std::vector<IdFilter> node_filters(std::uint8_t node) {
  return {IdFilter{static_cast<std::uint16_t>((node & 0x3F) << 5), 0x7E0}, IdFilter{0, 0x7E0}};
}

SocketCan::SocketCan(const std::string& interface, const std::vector<IdFilter>& filters)
    : interface_{interface} {
  const std::string& name = interface_;
  auto fail = [&](const std::string& why) { give_up(fd_, name, why); };
  if (name.empty()) throw std::runtime_error("empty CAN interface name");
  if (name.size() >= IFNAMSIZ)
    fail("interface name longer than " + std::to_string(IFNAMSIZ - 1) + " characters");

  fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd_ < 0) {
    const int e = errno;
    if (e == EAFNOSUPPORT)
      fail("this kernel has no CAN support (AF_CAN: " + errno_text(e) +
           "); run it on a kernel with can and can-raw, e.g. in user-mode Linux (tests/can/uml-run.sh)");
    if (e == EPROTONOSUPPORT)
      fail("this kernel has CAN but no raw CAN sockets (CAN_RAW: " + errno_text(e) +
           "); load the can-raw module (modprobe can-raw)");
    if (e == EACCES || e == EPERM) fail("not permitted to open a raw CAN socket (" + errno_text(e) + ")");
    fail("cannot open a raw CAN socket (" + errno_text(e) + ")");
  }

  ifreq ifr{};
  std::memcpy(ifr.ifr_name, name.c_str(), name.size() + 1);
  if (::ioctl(fd_, SIOCGIFINDEX, &ifr) < 0) {
    const int e = errno;
    if (e == ENODEV) fail("no such CAN interface (" + missing_hint(name) + ")");
    fail("cannot look the interface up (SIOCGIFINDEX: " + errno_text(e) + ")");
  }
  const int index = ifr.ifr_ifindex;
  // A CAN interface is of link type ARPHRD_CAN (bind would refuse another with a bare ENODEV).
  if (::ioctl(fd_, SIOCGIFHWADDR, &ifr) == 0 && ifr.ifr_hwaddr.sa_family != ARPHRD_CAN)
    fail("not a CAN interface (link type " + std::to_string(ifr.ifr_hwaddr.sa_family) + ", CAN is " +
         std::to_string(ARPHRD_CAN) + ")");
  // The kernel binds to a down interface and reports ENETDOWN only at the first read: say so now.
  if (::ioctl(fd_, SIOCGIFFLAGS, &ifr) == 0 && (ifr.ifr_flags & IFF_UP) == 0)
    fail("interface is down (ip link set " + name + " up)");

  // Receive filters: the given ones on standard frames, or every standard frame.
  std::vector<can_filter> kernel;
  kernel.reserve(filters.empty() ? 1 : filters.size());
  for (const IdFilter& f : filters) kernel.push_back(kernel_filter(f));
  if (kernel.empty()) kernel.push_back(kernel_filter(IdFilter{0, 0}));
  if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, kernel.data(),
                   static_cast<socklen_t>(kernel.size() * sizeof(can_filter))) < 0)
    fail("cannot set the receive filters (CAN_RAW_FILTER: " + errno_text(errno) + ")");
  // Error frames: bus-off, the controller's error states, and the restart after a bus-off.
  const can_err_mask_t err_mask = CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_RESTARTED;
  if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) < 0)
    fail("cannot ask for error frames (CAN_RAW_ERR_FILTER: " + errno_text(errno) + ")");

  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = index;
  if (::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) < 0) {
    const int e = errno;
    if (e == ENODEV) fail("no such CAN interface (" + missing_hint(name) + ")");
    fail("cannot bind to the interface (" + errno_text(e) + ")");
  }
  // SOCK_NONBLOCK already; made sure of, as the header promises a non-blocking port.
  const int flags = ::fcntl(fd_, F_GETFL);
  if (flags < 0 || ::fcntl(fd_, F_SETFL, flags | O_NONBLOCK) < 0)
    fail("cannot make the socket non-blocking (" + errno_text(errno) + ")");
}

SocketCan::~SocketCan() {
  if (fd_ >= 0) ::close(fd_);
}

void SocketCan::note_error(const char* what, int e) {
  last_error_ = interface_ + ": " + what + ": " + errno_text(e);
  if (interface_gone(e)) state_ = CanBusState::gone;
}

bool SocketCan::try_send(const CanFrame& f) {
  if (state_ == CanBusState::bus_off || state_ == CanBusState::gone) return false;
  can_frame k{};
  k.can_id = f.id & CAN_SFF_MASK;
  if (f.remote) k.can_id |= CAN_RTR_FLAG;
  k.can_dlc = f.len > 8 ? 8 : f.len;
  if (!f.remote) std::memcpy(k.data, f.data.data(), k.can_dlc);
  for (;;) {
    const ssize_t n = ::write(fd_, &k, sizeof k);
    if (n == static_cast<ssize_t>(sizeof k)) return true;
    if (n >= 0) {
      last_error_ = interface_ + ": short write of a CAN frame";
      return false;
    }
    const int e = errno;
    if (e == EINTR) continue;
    if (e == EAGAIN || e == EWOULDBLOCK || e == ENOBUFS) return false;  // the queue is full
    note_error("send", e);
    return false;
  }
}

bool SocketCan::try_receive(CanFrame& out) {
  for (;;) {
    can_frame k{};
    const ssize_t n = ::read(fd_, &k, sizeof k);
    if (n < 0) {
      const int e = errno;
      if (e == EINTR) continue;
      if (e == EAGAIN || e == EWOULDBLOCK) return false;
      note_error("receive", e);
      return false;
    }
    if (n != static_cast<ssize_t>(sizeof k)) continue;  // not a classic frame (none is asked for)
    if ((k.can_id & CAN_ERR_FLAG) != 0) {
      take_error_frame(k.can_id, k.data[1]);
      continue;
    }
    if ((k.can_id & CAN_EFF_FLAG) != 0) continue;  // 29-bit: the filters keep them out; never ours
    // A frame came: the bus works again (after a bus-off the kernel may restart the controller
    // without telling, and a link set down and up again carries frames again).
    if (state_ == CanBusState::bus_off || state_ == CanBusState::gone) state_ = CanBusState::active;
    out = CanFrame{};
    out.id = static_cast<std::uint16_t>(k.can_id & CAN_SFF_MASK);
    out.remote = (k.can_id & CAN_RTR_FLAG) != 0;
    out.len = k.can_dlc > 8 ? 8 : k.can_dlc;
    if (!out.remote) std::memcpy(out.data.data(), k.data, out.len);
    return true;
  }
}

void SocketCan::take_error_frame(std::uint32_t can_id, std::uint8_t controller) {
  if ((can_id & CAN_ERR_BUSOFF) != 0) {
    state_ = CanBusState::bus_off;
    return;
  }
  if ((can_id & CAN_ERR_RESTARTED) != 0) state_ = CanBusState::active;
  if ((can_id & CAN_ERR_CRTL) != 0) {
    if ((controller & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0) {
      state_ = CanBusState::passive;
    }
#ifdef CAN_ERR_CRTL_ACTIVE
    else if ((controller & CAN_ERR_CRTL_ACTIVE) != 0 && state_ == CanBusState::passive) {
      state_ = CanBusState::active;  // back to error active (kernels since 4.x say so)
    }
#endif
  }
}

bool SocketCan::wait_readable(int timeout_ms) {
  pollfd p{fd_, POLLIN, 0};
  const int n = ::poll(&p, 1, timeout_ms < 0 ? -1 : timeout_ms);
  return n > 0;  // POLLERR too: try_receive() then reads the error
}

bool SocketCan::wait_readable_for(std::chrono::microseconds timeout) {
  if (timeout.count() < 0) return wait_readable(-1);
  pollfd p{fd_, POLLIN, 0};
  const timespec ts{static_cast<std::time_t>(timeout.count() / 1'000'000),
                    static_cast<long>((timeout.count() % 1'000'000) * 1000)};
  const int n = ::ppoll(&p, 1, &ts, nullptr);
  return n > 0;
}

}  // namespace ldm::hal::linux_can
