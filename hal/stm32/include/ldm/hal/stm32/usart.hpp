// The USART of the STM32F103 (RM0008 section 27), F205 (RM0033 section 24) and F405 (RM0090
// section 30): one register layout (SR, DR, BRR, CR1, CR2, CR3, GTPR), USART1 at 0x40013800 on
// the F1 and 0x40011000 on F2/F4. The registers and fields, the baud divider computed at compile
// time, and Usart: 8N1 with an interrupt-driven receiver and transmitter, each through a byte
// ring (ByteRing, single producer and single consumer).
//
// What the board does (pins, clocks and the NVIC are not the driver's business):
// - Clock: RCC APB2ENR |= USART1EN (bit 14 on F1, bit 4 on F2/F4) before init(). USART1 runs on
//   APB2: 72 MHz on the bluepill, 60 MHz on the F205 (120 / 2), 84 MHz on the F405 (168 / 2).
// - Pins, F103: TX PA9 (alternate function push-pull), RX PA10 (input, floating or pull-up), or
//   remapped with AFIO MAPR USART1_REMAP (bit 2) to TX PB6 / RX PB7.
// - Pins, F205 / F405: TX PA9, RX PA10 (or TX PB6, RX PB7), alternate function AF7 (kAfUsart1).
// - Interrupt: USART1 is IRQ 37 on all three; its handler calls on_interrupt().
//
// Contexts. on_interrupt() is the interrupt's: it is the receive ring's producer and the transmit
// ring's consumer. read() (the receive ring's consumer) and write() (the transmit ring's
// producer) belong to one other context, the main loop. init() runs before the interrupt is
// enabled. Integer-only, no heap.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>

#include "ldm/expected.hpp"
#include "ldm/hal/stm32/mmio.hpp"
#include "ldm/hal/stm32/scs.hpp"

namespace ldm::hal::stm32 {

namespace usart {

struct Registers {
  Reg SR;    // 0x00 status
  Reg DR;    // 0x04 data (a read takes the received byte, a write queues one to send)
  Reg BRR;   // 0x08 baud rate: USARTDIV x 16 (mantissa 15:4, fraction 3:0)
  Reg CR1;   // 0x0C
  Reg CR2;   // 0x10 stop bits
  Reg CR3;   // 0x14 flow control, DMA, error interrupt
  Reg GTPR;  // 0x18 guard time and prescaler (smartcard, IrDA)
};
static_assert(offsetof(Registers, BRR) == 0x08);
static_assert(offsetof(Registers, CR1) == 0x0C);
static_assert(offsetof(Registers, GTPR) == 0x18);

inline constexpr std::uintptr_t F1_USART1_BASE = 0x4001'3800;
inline constexpr std::uintptr_t F2F4_USART1_BASE = 0x4001'1000;
inline constexpr unsigned IRQ_USART1 = 37;  // F103, F205 and F405
inline constexpr std::uint32_t F1_RCC_APB2ENR_USART1EN = 1u << 14;
inline constexpr std::uint32_t F2F4_RCC_APB2ENR_USART1EN = 1u << 4;
inline constexpr unsigned kAfUsart1 = 7;                                  // F2/F4 GPIO alternate function
inline constexpr std::uintptr_t F1_AFIO_MAPR_ADDR = 0x4001'0004;          // AFIO (0x40010000) MAPR
inline constexpr std::uint32_t F1_AFIO_MAPR_USART1_REMAP = 1u << 2;       // TX PB6, RX PB7
inline constexpr std::uint32_t F1_AFIO_MAPR_SWJ_CFG_MASK = 0b111u << 24;  // write-only
inline constexpr std::uint32_t F1_RCC_APB2ENR_AFIOEN = 1u << 0;

inline constexpr std::uint32_t SR_PE = 1u << 0;   // parity error
inline constexpr std::uint32_t SR_FE = 1u << 1;   // framing error (no stop bit: a break, a wrong baud)
inline constexpr std::uint32_t SR_NE = 1u << 2;   // noise on a sample of the byte
inline constexpr std::uint32_t SR_ORE = 1u << 3;  // overrun: a byte lost, DR was still full
inline constexpr std::uint32_t SR_IDLE = 1u << 4;
inline constexpr std::uint32_t SR_RXNE = 1u << 5;  // a received byte in DR
inline constexpr std::uint32_t SR_TC = 1u << 6;    // transmission complete
inline constexpr std::uint32_t SR_TXE = 1u << 7;   // DR free for the next byte to send
// PE, FE, NE and ORE clear by a read of SR followed by a read of DR; RXNE by the read of DR.
inline constexpr std::uint32_t SR_ERRORS = SR_PE | SR_FE | SR_NE | SR_ORE;

inline constexpr std::uint32_t CR1_RE = 1u << 2;      // receiver on
inline constexpr std::uint32_t CR1_TE = 1u << 3;      // transmitter on
inline constexpr std::uint32_t CR1_RXNEIE = 1u << 5;  // interrupt on RXNE and on ORE
inline constexpr std::uint32_t CR1_TCIE = 1u << 6;
inline constexpr std::uint32_t CR1_TXEIE = 1u << 7;          // interrupt while TXE
inline constexpr std::uint32_t CR1_PCE = 1u << 10;           // parity on (0: none)
inline constexpr std::uint32_t CR1_M = 1u << 12;             // 9 data bits (0: 8)
inline constexpr std::uint32_t CR1_UE = 1u << 13;            // USART on
inline constexpr std::uint32_t CR1_OVER8 = 1u << 15;         // F2/F4 only: oversampling by 8 (0: 16)
inline constexpr std::uint32_t CR2_STOP_MASK = 0b11u << 12;  // 00: 1 stop bit

}  // namespace usart

enum class BaudError : std::uint8_t {
  out_of_range,  // baud 0, or a divider outside 1..4095.9375 (BRR 16..0xFFFF) for this clock
  inexact,       // the nearest divider misses the baud by more than kMaxBaudErrorPermille
};

// A receiver samples the middle of each bit from the start bit's edge: over the 9.5 bits to the
// stop bit's sample the two ends may drift apart by about 5 %; half of it for each side.
inline constexpr std::uint32_t kMaxBaudErrorPermille = 20;

// The BRR value for `baud` from the USART's bus clock with oversampling by 16 (the F1's only
// mode, and F2/F4's at reset): USARTDIV = bus / (16 baud), and BRR holds USARTDIV x 16 with 4
// fraction bits, so BRR is bus / baud rounded to the nearest.
constexpr Expected<std::uint16_t, BaudError> usart_brr(std::uint32_t bus_hz, std::uint32_t baud) {
  using R = Expected<std::uint16_t, BaudError>;
  if (baud == 0) return R::failure(BaudError::out_of_range);
  const std::uint64_t brr = (std::uint64_t{bus_hz} + baud / 2) / baud;
  if (brr < 16 || brr > 0xFFFF) return R::failure(BaudError::out_of_range);
  // The baud it makes, bus / brr, against the one asked: |bus - brr baud| / (brr baud).
  const std::uint64_t made = brr * baud;
  const std::uint64_t diff = made > bus_hz ? made - bus_hz : bus_hz - made;
  if (diff * 1000 > made * kMaxBaudErrorPermille) return R::failure(BaudError::inexact);
  return static_cast<std::uint16_t>(brr);
}

// Bytes from one context to another: capacity N - 1 (N a power of two). push() from the
// producer, pop() from the consumer; each index is written by one side only, published with
// release and read with acquire (the discipline of ldm::SpscRing, which the HAL cannot include).
template <std::size_t N>
class ByteRing {
  static_assert(N >= 2 && N <= 65536 && (N & (N - 1)) == 0, "capacity must be a power of two");
  static constexpr std::uint32_t kMask = static_cast<std::uint32_t>(N - 1);

 public:
  bool push(std::uint8_t b) noexcept {
    const std::uint32_t head = head_.load(std::memory_order_relaxed);
    const std::uint32_t next = (head + 1) & kMask;
    if (next == tail_.load(std::memory_order_acquire)) return false;
    bytes_[head] = b;
    head_.store(next, std::memory_order_release);
    return true;
  }
  // Producer: `n` bytes at once, or none (false) when fewer than n are free. The consumer sees
  // them all with one release.
  bool push_all(const std::uint8_t* data, std::size_t n) noexcept {
    const std::uint32_t head = head_.load(std::memory_order_relaxed);
    const std::uint32_t tail = tail_.load(std::memory_order_acquire);
    const std::uint32_t room = (tail - head - 1) & kMask;
    if (n > room) return false;
    std::uint32_t h = head;
    for (std::size_t i = 0; i < n; ++i) {
      bytes_[h] = data[i];
      h = (h + 1) & kMask;
    }
    head_.store(h, std::memory_order_release);
    return true;
  }
  bool pop(std::uint8_t& out) noexcept {
    const std::uint32_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) return false;
    out = bytes_[tail];
    tail_.store((tail + 1) & kMask, std::memory_order_release);
    return true;
  }
  // Producer: bytes push_all() could take now (only the producer can make it fuller).
  std::size_t free() const noexcept {
    return (tail_.load(std::memory_order_acquire) - head_.load(std::memory_order_relaxed) - 1) & kMask;
  }
  // Consumer: whether nothing is queued.
  bool empty() const noexcept {
    return tail_.load(std::memory_order_relaxed) == head_.load(std::memory_order_acquire);
  }
  static constexpr std::size_t capacity() { return N - 1; }

 private:
  std::array<std::uint8_t, N> bytes_{};
  std::atomic<std::uint32_t> head_{0};
  std::atomic<std::uint32_t> tail_{0};
};

// The board's register access: Access::regs() is the register block, Access::pend() pends the
// USART's interrupt in the NVIC. For a host test, anything with the same members.
template <std::uintptr_t Base, unsigned Irq>
struct UsartAt {
  static usart::Registers& regs() noexcept { return block_at<usart::Registers>(Base); }
  static void pend() noexcept { scs::nvic().ISPR[Irq / 32] = 1u << (Irq % 32); }
};
using F1Usart1 = UsartAt<usart::F1_USART1_BASE, usart::IRQ_USART1>;
using F2F4Usart1 = UsartAt<usart::F2F4_USART1_BASE, usart::IRQ_USART1>;

struct UsartCounters {
  std::uint32_t overruns = 0;        // ORE seen: the USART lost a byte (the interrupt came late)
  std::uint32_t framing_errors = 0;  // FE seen: the byte was dropped (a break, a wrong baud)
  std::uint32_t noise_errors = 0;    // NE seen: the byte was kept (the majority vote decided it)
  std::uint32_t rx_dropped = 0;      // received bytes lost because the receive ring was full
};

template <class Access, std::size_t RxSize = 64, std::size_t TxSize = 128>
class Usart {
 public:
  static constexpr std::size_t kRxCapacity = RxSize - 1;
  static constexpr std::size_t kTxCapacity = TxSize - 1;

  // 8 data bits, no parity, 1 stop bit, oversampling by 16, at the baud `brr` makes
  // (usart_brr()); receiver and transmitter on, the receive interrupt (RXNE, ORE) on.
  void init(std::uint16_t brr) noexcept {
    namespace u = usart;
    auto& r = Access::regs();
    r.CR1 = 0;  // off while configured
    r.CR2 = 0;  // 1 stop bit, no clock output
    r.CR3 = 0;  // no flow control, no DMA, no error interrupt (it serves DMA reception only)
    r.BRR = brr;
    r.CR1 = u::CR1_UE | u::CR1_TE | u::CR1_RE | u::CR1_RXNEIE;
  }

  // The interrupt handler. Receive: every byte DR holds goes into the receive ring; SR is read
  // first, so the DR read also clears the error flags (an ORE without RXNE reads a stale DR,
  // which is dropped). Transmit: while DR is free, the next queued byte; with none left the TXE
  // interrupt goes off until write() queues more.
  void on_interrupt() noexcept {
    namespace u = usart;
    auto& r = Access::regs();
    std::uint32_t sr = r.SR;
    while ((sr & (u::SR_RXNE | u::SR_ORE)) != 0) {
      const auto b = static_cast<std::uint8_t>(r.DR);
      if ((sr & u::SR_ORE) != 0) bump(overruns_);
      if ((sr & u::SR_NE) != 0) bump(noise_errors_);
      if ((sr & u::SR_FE) != 0) {
        bump(framing_errors_);
      } else if ((sr & u::SR_RXNE) != 0 && !rx_.push(b)) {
        bump(rx_dropped_);
      }
      sr = r.SR;
    }
    while ((sr & u::SR_TXE) != 0) {
      std::uint8_t b;
      if (!tx_.pop(b)) {
        r.CR1 = r.CR1 & ~u::CR1_TXEIE;
        break;
      }
      r.DR = b;
      sr = r.SR;
    }
  }

  // Main loop: the oldest received byte; false when there is none.
  bool read(std::uint8_t& out) noexcept { return rx_.pop(out); }

  // Main loop: queues all `n` bytes for the interrupt to send, or none (false) when fewer than
  // n are free. Then the TXE interrupt on (a read-modify-write of CR1 the interrupt may come
  // into: it changes only TXEIE, and an interrupt that finds the ring empty just turns it off
  // again), and the interrupt pended, which starts the transmission on an emulator that raises
  // no TXE interrupt (QEMU 7.2's STM32F2 USART raises RXNE only; its DR writes are synchronous,
  // so one interrupt sends the whole ring there).
  bool write(const std::uint8_t* data, std::size_t n) noexcept {
    if (!tx_.push_all(data, n)) return false;
    auto& r = Access::regs();
    r.CR1 = r.CR1 | usart::CR1_TXEIE;
    Access::pend();
    return true;
  }
  // Main loop: bytes write() can take now.
  std::size_t tx_free() const noexcept { return tx_.free(); }

  // Any context: the receive side's losses and errors so far.
  UsartCounters counters() const noexcept {
    return UsartCounters{
        overruns_.load(std::memory_order_relaxed), framing_errors_.load(std::memory_order_relaxed),
        noise_errors_.load(std::memory_order_relaxed), rx_dropped_.load(std::memory_order_relaxed)};
  }

 private:
  // Written by the interrupt only: load + store is enough.
  static void bump(std::atomic<std::uint32_t>& c) noexcept {
    c.store(c.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  }

  ByteRing<RxSize> rx_;  // interrupt -> main loop
  ByteRing<TxSize> tx_;  // main loop -> interrupt
  std::atomic<std::uint32_t> overruns_{0};
  std::atomic<std::uint32_t> framing_errors_{0};
  std::atomic<std::uint32_t> noise_errors_{0};
  std::atomic<std::uint32_t> rx_dropped_{0};
};

}  // namespace ldm::hal::stm32
