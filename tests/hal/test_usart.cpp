// The USART driver at register level, on the host: a fake register block that does what the
// driver relies on (RM0008 section 27, RM0033 section 24, RM0090 section 30): RXNE set by a byte
// arriving and cleared by the DR read, ORE when a byte arrives while RXNE is still set (that byte
// lost), the error flags cleared only by a read of SR followed by a read of DR, TXE cleared by a
// DR write and set again when the byte moves on to the line, and the interrupt line as CR1's
// enables and SR's flags make it. Also an emulator's USART (QEMU 7.2's: transmit synchronous,
// no TXE interrupt). Checks the baud divider, init, receive, every error, the rings' limits,
// interrupt-driven transmission, and an interrupt coming into write()'s read-modify-write.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstdio>
#include <deque>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "ldm/hal/stm32/usart.hpp"

namespace {

namespace stm32 = ldm::hal::stm32;
namespace u = ldm::hal::stm32::usart;
using stm32::BaudError;

// ---------------------------------------------------------------------------------------------
// The baud divider.

static_assert(stm32::usart_brr(72'000'000, 115'200).value() == 625);  // RM0008: USARTDIV 39.0625
static_assert(stm32::usart_brr(60'000'000, 115'200).value() == 521);
static_assert(stm32::usart_brr(84'000'000, 115'200).value() == 729);
static_assert(stm32::usart_brr(72'000'000, 0).error() == BaudError::out_of_range);

// The baud a BRR value makes, and its error against `baud` in percent.
double made_baud(std::uint32_t bus_hz, std::uint16_t brr) { return static_cast<double>(bus_hz) / brr; }
double error_percent(std::uint32_t bus_hz, std::uint16_t brr, std::uint32_t baud) {
  return 100.0 * (made_baud(bus_hz, brr) - baud) / baud;
}

TEST(UsartBaud, TheNearestDividerForEachBoardsBusClock) {
  struct Case {
    const char* board;
    std::uint32_t bus_hz;
  };
  // APB2: bluepill 72 MHz, netduino2 60 MHz, netduinoplus2 84 MHz; HSI 16 MHz (QEMU's F2/F4).
  for (const Case c : {Case{"bluepill_f103", 72'000'000}, Case{"netduino2", 60'000'000},
                       Case{"netduinoplus2", 84'000'000}, Case{"hsi_16MHz", 16'000'000}}) {
    for (const std::uint32_t baud : {9'600u, 115'200u, 230'400u}) {
      const auto brr = stm32::usart_brr(c.bus_hz, baud);
      ASSERT_TRUE(brr.ok()) << c.board << " " << baud;
      // No other divider is nearer.
      const double e = error_percent(c.bus_hz, brr.value(), baud);
      const double below = error_percent(c.bus_hz, static_cast<std::uint16_t>(brr.value() - 1), baud);
      const double above = error_percent(c.bus_hz, static_cast<std::uint16_t>(brr.value() + 1), baud);
      EXPECT_LE(std::abs(e), std::abs(below) + 1e-12);
      EXPECT_LE(std::abs(e), std::abs(above) + 1e-12);
      EXPECT_LE(std::abs(e), 2.0);
      if (baud == 115'200u) {
        std::printf("figure usart_baud_error_%s_115200 %.3f %% (limit -2..2)\n", c.board, e);
      }
    }
  }
}

TEST(UsartBaud, FailsWhereNoDividerMakesTheBaud) {
  EXPECT_EQ(stm32::usart_brr(72'000'000, 0).error(), BaudError::out_of_range);
  EXPECT_EQ(stm32::usart_brr(1'000'000, 115'200).error(), BaudError::out_of_range);  // BRR 9 < 16
  EXPECT_EQ(stm32::usart_brr(72'000'000, 1'000).error(), BaudError::out_of_range);   // BRR 72,000
  EXPECT_EQ(stm32::usart_brr(2'000'000, 115'200).error(), BaudError::inexact);       // 17: +2.1 %
  EXPECT_TRUE(stm32::usart_brr(16 * 115'200, 115'200).ok());                         // USARTDIV 1
}

// ---------------------------------------------------------------------------------------------
// The fake register block.

// One register: a stored value, and what the hardware does on a read (before the value is
// returned) and on a write (instead of storing it).
class FakeReg {
 public:
  FakeReg() = default;
  FakeReg(const FakeReg&) = delete;
  FakeReg& operator=(const FakeReg&) = delete;

  operator std::uint32_t() {  // NOLINT(google-explicit-constructor): reads like the word it fakes
    if (on_read) on_read();
    return value;
  }
  FakeReg& operator=(std::uint32_t v) {
    if (on_write) {
      on_write(v);
    } else {
      value = v;
    }
    return *this;
  }

  std::uint32_t value = 0;
  std::function<void()> on_read;
  std::function<void(std::uint32_t)> on_write;
};

class FakeUsart {
 public:
  FakeReg SR, DR, BRR, CR1, CR2, CR3, GTPR;

  // true: QEMU 7.2's model: a DR write goes out at once (TXE never clears) and TXE raises no
  // interrupt (only RXNE does).
  bool emulator = false;

  std::vector<std::uint8_t> sent;  // what went out on the line, in order
  int dr_overwrites = 0;           // DR written while TXE was clear (a byte lost)
  int pends = 0;                   // the interrupt pended by software (Access::pend)

  FakeUsart() {
    SR.value = u::SR_TXE | u::SR_TC;  // the reset value
    SR.on_read = [this] { sr_read_ = true; };
    SR.on_write = [](std::uint32_t) { ADD_FAILURE() << "the driver never writes SR"; };
    DR.on_read = [this] {
      DR.value = rdr_;
      SR.value &= ~u::SR_RXNE;
      if (sr_read_) SR.value &= ~u::SR_ERRORS;  // the SR-then-DR sequence
      sr_read_ = false;
    };
    DR.on_write = [this](std::uint32_t v) {
      if (emulator) {
        sent.push_back(static_cast<std::uint8_t>(v));
        return;
      }
      if ((SR.value & u::SR_TXE) == 0) {
        ++dr_overwrites;
        return;
      }
      tdr_.push_back(static_cast<std::uint8_t>(v));
      SR.value &= ~(u::SR_TXE | u::SR_TC);
    };
  }

  // A byte completes at the receiver, with the error flags `flags` (FE, NE): into DR, or lost
  // with ORE set when DR still holds one.
  void arrive(std::uint8_t b, std::uint32_t flags = 0) {
    if ((SR.value & u::SR_RXNE) != 0) {
      SR.value |= u::SR_ORE;
      return;
    }
    rdr_ = b;
    SR.value |= u::SR_RXNE | flags;
  }
  // One byte time on the line: the byte in DR moves on and goes out; DR is free again.
  void shift_out() {
    if (tdr_.empty()) return;
    sent.push_back(tdr_.front());
    tdr_.clear();
    SR.value |= u::SR_TXE | u::SR_TC;
  }
  // The interrupt line (what the NVIC sees), from CR1's enables and SR's flags.
  bool irq() const {
    const std::uint32_t sr = SR.value, cr1 = CR1.value;
    const bool rx = (cr1 & u::CR1_RXNEIE) != 0 && (sr & (u::SR_RXNE | u::SR_ORE)) != 0;
    const bool tx = !emulator && (cr1 & u::CR1_TXEIE) != 0 && (sr & u::SR_TXE) != 0;
    return rx || tx;
  }
  bool dr_full() const { return !tdr_.empty(); }

 private:
  bool sr_read_ = false;
  std::uint8_t rdr_ = 0;
  std::deque<std::uint8_t> tdr_;
};

FakeUsart* g_fake = nullptr;

struct FakeAccess {
  static FakeUsart& regs() { return *g_fake; }
  static void pend() { ++g_fake->pends; }
};

using TestUsart = stm32::Usart<FakeAccess, 16, 32>;

// The NVIC and the line around the driver: runs the handler while its line is up or it was
// pended; each handler run may be followed by one byte time on the line.
struct Rig {
  FakeUsart fake;
  TestUsart usart;
  int interrupts = 0;
  int pends_taken = 0;

  Rig() {
    g_fake = &fake;
    usart.init(625);
  }
  ~Rig() { g_fake = nullptr; }

  // Handler runs until the line is low and nothing is pended (bounded).
  void service() {
    for (int i = 0; i < 10'000; ++i) {
      const bool pended = fake.pends > pends_taken;
      if (!fake.irq() && !pended) return;
      pends_taken = fake.pends;
      ++interrupts;
      usart.on_interrupt();
    }
    FAIL() << "the interrupt never went quiet";
  }
  // Sends whatever is queued: handler, byte time, handler, ... until the line is idle.
  void drain_tx() {
    for (int i = 0; i < 10'000; ++i) {
      service();
      if (!fake.dr_full()) return;
      fake.shift_out();
    }
    FAIL() << "the transmitter never went idle";
  }
  std::string received() {
    std::string s;
    std::uint8_t b;
    while (usart.read(b)) s.push_back(static_cast<char>(b));
    return s;
  }
  bool write(const std::string& s) {
    return usart.write(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
  }
  std::string sent() const { return std::string(fake.sent.begin(), fake.sent.end()); }
};

// ---------------------------------------------------------------------------------------------

TEST(Usart, InitIs8N1WithTheReceiveInterruptOn) {
  FakeUsart fake;
  g_fake = &fake;
  std::vector<std::string> writes;
  fake.CR1.on_write = [&](std::uint32_t v) {
    writes.push_back("CR1=" + std::to_string(v));
    fake.CR1.value = v;
  };
  fake.BRR.on_write = [&](std::uint32_t v) {
    writes.push_back("BRR=" + std::to_string(v));
    fake.BRR.value = v;
  };
  fake.CR2.value = 0xFFFF;
  fake.CR3.value = 0xFFFF;
  TestUsart usart;
  usart.init(521);
  // Off first, the divider while off, then on.
  ASSERT_EQ(writes.size(), 3u);
  EXPECT_EQ(writes[0], "CR1=0");
  EXPECT_EQ(writes[1], "BRR=521");
  const std::uint32_t cr1 = fake.CR1.value;
  EXPECT_EQ(cr1, u::CR1_UE | u::CR1_TE | u::CR1_RE | u::CR1_RXNEIE);
  EXPECT_EQ(cr1 & (u::CR1_M | u::CR1_PCE | u::CR1_OVER8 | u::CR1_TXEIE | u::CR1_TCIE), 0u);
  EXPECT_EQ(fake.CR2.value & u::CR2_STOP_MASK, 0u);
  EXPECT_EQ(fake.CR2.value, 0u);
  EXPECT_EQ(fake.CR3.value, 0u);
  g_fake = nullptr;
}

TEST(Usart, ReceivesEveryByteInOrder) {
  Rig r;
  const std::string line = "t0225040000000000\r";  // longer than the ring: read as it comes
  std::string got;
  for (char c : line) {
    r.fake.arrive(static_cast<std::uint8_t>(c));
    r.service();
    got += r.received();
  }
  EXPECT_EQ(got, line);
  EXPECT_FALSE(r.fake.irq());
  const auto c = r.usart.counters();
  EXPECT_EQ(c.overruns + c.framing_errors + c.noise_errors + c.rx_dropped, 0u);
}

TEST(Usart, AnOverrunIsCountedClearedAndTheReceiverGoesOn) {
  Rig r;
  r.fake.arrive('a');
  r.fake.arrive('b');  // before the interrupt ran: lost, ORE
  ASSERT_NE(r.fake.SR.value & u::SR_ORE, 0u);
  r.service();
  EXPECT_EQ(r.fake.SR.value & u::SR_ORE, 0u) << "the SR-then-DR read clears ORE";
  EXPECT_EQ(r.usart.counters().overruns, 1u);
  r.fake.arrive('c');
  r.service();
  EXPECT_EQ(r.received(), "ac");  // DR kept the byte before the overrun
}

TEST(Usart, AnOverrunWithoutRxneReadsAStaleByteAndDropsIt) {
  Rig r;
  r.fake.arrive('x');
  r.service();
  EXPECT_EQ(r.received(), "x");
  // RM0090: ORE with RXNE clear (the byte was read as the next one came): DR holds nothing new.
  r.fake.SR.value |= u::SR_ORE;
  ASSERT_TRUE(r.fake.irq()) << "ORE interrupts with RXNEIE";
  r.service();
  EXPECT_FALSE(r.fake.irq());
  EXPECT_EQ(r.received(), "");
  EXPECT_EQ(r.usart.counters().overruns, 1u);
}

TEST(Usart, AFramingErrorDropsTheByteNoiseKeepsIt) {
  Rig r;
  r.fake.arrive('a', u::SR_FE);
  r.service();
  r.fake.arrive('b', u::SR_NE);
  r.service();
  r.fake.arrive('c');
  r.service();
  EXPECT_EQ(r.received(), "bc");
  EXPECT_EQ(r.usart.counters().framing_errors, 1u);
  EXPECT_EQ(r.usart.counters().noise_errors, 1u);
  EXPECT_EQ(r.fake.SR.value & u::SR_ERRORS, 0u);
}

TEST(Usart, AFullReceiveRingCountsWhatItDrops) {
  Rig r;
  for (int i = 0; i < 20; ++i) {
    r.fake.arrive(static_cast<std::uint8_t>('a' + i));
    r.service();
  }
  const std::string got = r.received();
  EXPECT_EQ(got, std::string("abcdefghijklmno"));  // capacity 15
  EXPECT_EQ(r.usart.counters().rx_dropped, 5u);
  EXPECT_EQ(r.usart.counters().overruns, 0u);
}

TEST(Usart, TransmitsTheRingFromTheInterruptThenGoesQuiet) {
  Rig r;
  ASSERT_TRUE(r.write("O\r"));
  EXPECT_NE(r.fake.CR1.value & u::CR1_TXEIE, 0u);
  EXPECT_EQ(r.fake.pends, 1);
  r.drain_tx();
  ASSERT_TRUE(r.write("t0224\r"));
  r.drain_tx();
  EXPECT_EQ(r.sent(), "O\rt0224\r");
  EXPECT_EQ(r.fake.CR1.value & u::CR1_TXEIE, 0u) << "the TXE interrupt off once the ring is empty";
  EXPECT_FALSE(r.fake.irq());
  EXPECT_EQ(r.fake.dr_overwrites, 0);
  EXPECT_EQ(r.usart.tx_free(), 31u);
}

TEST(Usart, WriteTakesAllOrNothing) {
  Rig r;
  const std::string twenty(20, 'x');
  ASSERT_TRUE(r.write(twenty));
  EXPECT_EQ(r.usart.tx_free(), 11u);
  EXPECT_FALSE(r.write(std::string(12, 'y')));
  EXPECT_EQ(r.usart.tx_free(), 11u) << "nothing of a refused write is queued";
  EXPECT_TRUE(r.write(std::string(11, 'z')));
  EXPECT_EQ(r.usart.tx_free(), 0u);
  r.drain_tx();
  EXPECT_EQ(r.sent(), twenty + std::string(11, 'z'));
}

TEST(Usart, OnAnEmulatorWithoutTxeInterruptsThePendSendsTheWholeRing) {
  Rig r;
  r.fake.emulator = true;
  ASSERT_TRUE(r.write("t0224\r"));
  ASSERT_FALSE(r.fake.irq()) << "this model raises no TXE interrupt";
  r.service();  // the pended interrupt
  EXPECT_EQ(r.sent(), "t0224\r");
  EXPECT_EQ(r.interrupts, 1);
  EXPECT_EQ(r.fake.CR1.value & u::CR1_TXEIE, 0u);
}

TEST(Usart, AnInterruptInsideWritesReadModifyWriteLosesNothing) {
  Rig r;
  ASSERT_TRUE(r.write("ab"));
  r.drain_tx();
  // The next write's CR1 read is interrupted by the handler, which sends the byte just queued
  // and turns TXEIE off; write() then sets it again on its stale value.
  bool once = true;
  r.fake.CR1.on_read = [&] {
    if (!once) return;
    once = false;
    r.fake.CR1.on_read = nullptr;
    r.usart.on_interrupt();
    r.fake.shift_out();
    r.usart.on_interrupt();
  };
  ASSERT_TRUE(r.write("c"));
  r.drain_tx();
  EXPECT_EQ(r.sent(), "abc");
  EXPECT_EQ(r.fake.CR1.value & u::CR1_TXEIE, 0u);
  EXPECT_FALSE(r.fake.irq());
  EXPECT_EQ(r.fake.CR1.value & (u::CR1_UE | u::CR1_RE | u::CR1_TE | u::CR1_RXNEIE),
            u::CR1_UE | u::CR1_RE | u::CR1_TE | u::CR1_RXNEIE);
}

// The ring across two threads: every byte once, in order (also meaningful under TSan).
TEST(ByteRing, CarriesEveryByteInOrderBetweenTwoThreads) {
  stm32::ByteRing<64> ring;
  constexpr int kBytes = 200'000;
  // A side that finds the ring full (empty) yields after a few tries: on one processor (a
  // loaded machine) the other side needs it, and spinning costs a whole time slice.
  const auto wait = [](int& tries) {
    if (++tries % 64 == 0) std::this_thread::yield();
  };
  std::thread producer([&] {
    int tries = 0;
    for (int i = 0; i < kBytes;) {
      const int before = i;
      if (i % 7 == 0) {
        const std::uint8_t block[5] = {static_cast<std::uint8_t>(i), static_cast<std::uint8_t>(i + 1),
                                       static_cast<std::uint8_t>(i + 2), static_cast<std::uint8_t>(i + 3),
                                       static_cast<std::uint8_t>(i + 4)};
        if (i + 5 <= kBytes && ring.push_all(block, 5))
          i += 5;
        else if (ring.push(static_cast<std::uint8_t>(i)))
          ++i;
      } else if (ring.push(static_cast<std::uint8_t>(i))) {
        ++i;
      }
      if (i == before) wait(tries);
    }
  });
  int bad = 0, tries = 0;
  for (int i = 0; i < kBytes;) {
    std::uint8_t b;
    if (!ring.pop(b)) {
      wait(tries);
      continue;
    }
    if (b != static_cast<std::uint8_t>(i)) ++bad;
    ++i;
  }
  producer.join();
  EXPECT_EQ(bad, 0);
  EXPECT_TRUE(ring.empty());
  EXPECT_EQ(ring.free(), ring.capacity());
}

}  // namespace
