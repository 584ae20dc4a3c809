// The bxCAN driver at register level, on the host: a fake register block that does what the
// driver relies on (RM0008 section 24, RM0033 section 24, RM0090 section 32): INAK and SLAK follow
// INRQ and SLEEP (at once, after some reads, or never), BTR writable in initialization mode only,
// the filter mode registers under FINIT only, a three-deep FIFO0 fed through a software model of
// the acceptance filters, RFOM0 releasing its oldest frame, the write-1-to-clear flags, TME bits
// cleared by TXRQ and set again when the test "transmits", ESR states. Checks the bit timing
// (against a brute-force search), the init sequence, the filters over every standard identifier,
// receive, overrun, send and the bus states.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstdio>
#include <deque>
#include <functional>
#include <utility>
#include <vector>

#include "ldm/hal/can.hpp"
#include "ldm/hal/stm32/bxcan.hpp"

namespace {

using ldm::hal::CanBusState;
using ldm::hal::CanFrame;
namespace stm32 = ldm::hal::stm32;
namespace bx = ldm::hal::stm32::bxcan;
using stm32::BitTimingError;
using stm32::BxcanBitTiming;
using stm32::BxcanConfig;
using stm32::BxcanMode;
using stm32::BxcanStatus;

// ---------------------------------------------------------------------------------------------
// Bit timing.

struct TimingCase {
  std::uint32_t apb1_hz;
  std::uint32_t bit_rate;
  std::uint16_t prescaler;
  std::uint8_t bs1;
  std::uint8_t bs2;
  std::uint8_t sjw;
};

// F103 at 72 MHz (APB1 36 MHz), F205 at 120 MHz (30 MHz), F405 at 168 MHz (42 MHz).
constexpr TimingCase kTimings[] = {
    {36'000'000, 1'000'000, 2, 15, 2, 2}, {36'000'000, 500'000, 4, 15, 2, 2},
    {36'000'000, 250'000, 9, 13, 2, 2},   {36'000'000, 125'000, 18, 13, 2, 2},
    {30'000'000, 1'000'000, 2, 12, 2, 2}, {30'000'000, 500'000, 4, 12, 2, 2},
    {30'000'000, 250'000, 8, 12, 2, 2},   {30'000'000, 125'000, 15, 13, 2, 2},
    {42'000'000, 1'000'000, 3, 11, 2, 2}, {42'000'000, 500'000, 6, 11, 2, 2},
    {42'000'000, 250'000, 12, 11, 2, 2},  {42'000'000, 125'000, 21, 13, 2, 2},
};

constexpr bool timing_is(const TimingCase& c) {
  const auto t = stm32::bxcan_bit_timing(c.apb1_hz, c.bit_rate);
  return t.ok() && t.value().prescaler == c.prescaler && t.value().bs1 == c.bs1 && t.value().bs2 == c.bs2 &&
         t.value().sjw == c.sjw;
}
static_assert(timing_is(kTimings[0]) && timing_is(kTimings[1]) && timing_is(kTimings[2]) &&
              timing_is(kTimings[3]));
static_assert(timing_is(kTimings[4]) && timing_is(kTimings[5]) && timing_is(kTimings[6]) &&
              timing_is(kTimings[7]));
static_assert(timing_is(kTimings[8]) && timing_is(kTimings[9]) && timing_is(kTimings[10]) &&
              timing_is(kTimings[11]));
static_assert(stm32::bxcan_bit_timing(36'000'000, 33'333).error() == BitTimingError::no_exact_timing);
static_assert(stm32::bxcan_bit_timing(36'000'000, 2'000'000).error() ==
              BitTimingError::bit_rate_out_of_range);

// What a BTR value makes, decoded from its fields alone.
struct DecodedBtr {
  std::uint32_t prescaler, bs1, bs2, sjw;
  bool loopback, silent;
  std::uint32_t quanta() const { return 1 + bs1 + bs2; }
};
DecodedBtr decode_btr(std::uint32_t btr) {
  return DecodedBtr{(btr & 0x3FF) + 1,       ((btr >> 16) & 0xF) + 1, ((btr >> 20) & 0x7) + 1,
                    ((btr >> 24) & 0x3) + 1, (btr >> 30 & 1) != 0,    (btr >> 31 & 1) != 0};
}

double sample_point_percent(std::uint32_t bs1, std::uint32_t quanta) { return 100.0 * (1 + bs1) / quanta; }

TEST(BxcanBitTiming, ExactRatesWithTheSamplePointNearestCiAs87Point5Percent) {
  for (const TimingCase& c : kTimings) {
    const auto t = stm32::bxcan_bit_timing(c.apb1_hz, c.bit_rate);
    ASSERT_TRUE(t.ok()) << c.apb1_hz << " Hz, " << c.bit_rate << " bit/s";
    const DecodedBtr d = decode_btr(t.value().btr());
    EXPECT_EQ(d.prescaler, c.prescaler);
    EXPECT_EQ(d.bs1, c.bs1);
    EXPECT_EQ(d.bs2, c.bs2);
    EXPECT_EQ(d.sjw, c.sjw);
    EXPECT_LE(d.sjw, d.bs2);
    // Back from the register fields: the bit rate exactly, the sample point in its window.
    EXPECT_EQ(c.apb1_hz % (d.prescaler * d.quanta()), 0u);
    EXPECT_EQ(c.apb1_hz / (d.prescaler * d.quanta()), c.bit_rate);
    const double sp = sample_point_percent(d.bs1, d.quanta());
    EXPECT_GE(sp, 75.0);
    EXPECT_LE(sp, 90.0);
    // No exact timing (any prescaler, 8..25 quanta, segment 2 of 2..8) samples nearer 87.5 %.
    double nearest = 100.0;
    for (std::uint32_t bs1 = 1; bs1 <= 16; ++bs1) {
      for (std::uint32_t bs2 = 2; bs2 <= 8; ++bs2) {
        const std::uint32_t n = 1 + bs1 + bs2;
        if (n < 8 || c.apb1_hz % (c.bit_rate * n) != 0 || c.apb1_hz / (c.bit_rate * n) > 1024) continue;
        const double e = sample_point_percent(bs1, n) - 87.5;
        nearest = std::min(nearest, e < 0 ? -e : e);
      }
    }
    const double err = sp > 87.5 ? sp - 87.5 : 87.5 - sp;
    EXPECT_NEAR(err, nearest, 1e-9) << c.apb1_hz << " Hz, " << c.bit_rate << " bit/s";
    std::printf("figure bxcan_sample_point_%uMHz_%ukbit %.1f %% (limit 75..90)\n", c.apb1_hz / 1'000'000,
                c.bit_rate / 1000, sp);
    std::printf("  %u Hz %u bit/s: prescaler %u, %u quanta (1 + %u + %u), SJW %u, BTR 0x%08X\n", c.apb1_hz,
                c.bit_rate, d.prescaler, d.quanta(), d.bs1, d.bs2, d.sjw, t.value().btr());
  }
}

TEST(BxcanBitTiming, FailsClearlyWhereNoExactTimingExists) {
  EXPECT_EQ(stm32::bxcan_bit_timing(36'000'000, 0).error(), BitTimingError::bit_rate_out_of_range);
  EXPECT_EQ(stm32::bxcan_bit_timing(36'000'000, 1'000'001).error(), BitTimingError::bit_rate_out_of_range);
  EXPECT_EQ(stm32::bxcan_bit_timing(0, 500'000).error(), BitTimingError::bit_rate_out_of_range);
  EXPECT_EQ(stm32::bxcan_bit_timing(36'000'000, 33'333).error(), BitTimingError::no_exact_timing);
  EXPECT_EQ(stm32::bxcan_bit_timing(42'000'000, 800'000).error(), BitTimingError::no_exact_timing);
  EXPECT_EQ(stm32::bxcan_bit_timing(4'000'000, 1'000'000).error(),
            BitTimingError::no_exact_timing);  // 4 quanta
  EXPECT_EQ(stm32::bxcan_bit_timing(36'000'000, 1'000).error(),
            BitTimingError::no_exact_timing);  // prescaler > 1024
  // 9 quanta of one clock: segment 2 of 2 puts the sample point at 7/9 or earlier, 8/9 needs 1.
  EXPECT_TRUE(stm32::bxcan_bit_timing(9'000'000, 1'000'000).ok());
  // 23 quanta: 17 at most before the sample point (segment 1 <= 16), 73.9 %.
  EXPECT_EQ(stm32::bxcan_bit_timing(23'000'000, 1'000'000).error(),
            BitTimingError::sample_point_out_of_range);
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

struct FakeTxMailbox {
  FakeReg TIR, TDTR, TDLR, TDHR;
};
struct FakeRxMailbox {
  FakeReg RIR, RDTR, RDLR, RDHR;
};
struct FakeFilterBank {
  FakeReg FR1, FR2;
};

// A frame as the controller's identifier register holds it (RIR layout): the standard
// identifier in 31:21 (an extended frame's 29 bits in 31:3), IDE bit 2, RTR bit 1.
std::uint32_t standard_image(std::uint32_t id, bool remote) { return id << 21 | (remote ? 2u : 0u); }
std::uint32_t extended_image(std::uint32_t id29, bool remote) { return id29 << 3 | 4u | (remote ? 2u : 0u); }

struct FilterVerdict {
  bool accepted = false;
  unsigned fifo = 0;
  unsigned bank = 0;
  unsigned slot = 0;
};

// The acceptance filter as RM0008 24.7.4 describes it, over the filter registers' values:
// reception is off while FMR.FINIT is set; CAN1 owns banks 0 .. CAN2SB - 1 (FMR 13:8); an
// active bank (FA1R) is one 32-bit filter (FS1R 1) or two 16-bit ones (0), each in identifier
// mask mode (FM1R 0: passes when the identifier agrees with the filter's on every bit its mask
// sets) or list mode (1: two 32-bit or four 16-bit identifiers, which must agree on every bit).
// A 32-bit filter compares bits 31:1 of the RIR layout; a 16-bit one STID 10:0 (15:5), RTR (4),
// IDE (3), EXID 17:15 (2:0), its identifier in bits 15:0 of the register and its mask in 31:16.
// Among passing filters a 32-bit one wins over a 16-bit one, list over mask, then the lower
// number (bank, then place in the bank); the frame goes to the winner's FIFO (FFA1R).
FilterVerdict filter_model(std::uint32_t fmr, std::uint32_t fm1r, std::uint32_t fs1r, std::uint32_t ffa1r,
                           std::uint32_t fa1r, const std::uint32_t (&fr)[28][2], std::uint32_t image) {
  FilterVerdict best;
  if ((fmr & 1) != 0) return best;
  unsigned best_rank = 0;
  const unsigned banks = std::min(28u, (fmr >> 8) & 0x3Fu);
  const std::uint32_t image16 =
      ((image >> 21) << 5) | ((image >> 1) & 1) << 4 | ((image >> 2) & 1) << 3 | ((image >> 18) & 7);
  for (unsigned bank = 0; bank < banks; ++bank) {
    if ((fa1r >> bank & 1) == 0) continue;
    const bool list = (fm1r >> bank & 1) != 0;
    const bool wide = (fs1r >> bank & 1) != 0;
    const std::uint32_t r1 = fr[bank][0];
    const std::uint32_t r2 = fr[bank][1];
    bool pass[4] = {false, false, false, false};
    if (wide) {
      const std::uint32_t m = ~1u;
      if (list) {
        pass[0] = ((image ^ r1) & m) == 0;
        pass[1] = ((image ^ r2) & m) == 0;
      } else {
        pass[0] = ((image ^ r1) & r2 & m) == 0;
      }
    } else if (list) {
      pass[0] = image16 == (r1 & 0xFFFF);
      pass[1] = image16 == (r1 >> 16);
      pass[2] = image16 == (r2 & 0xFFFF);
      pass[3] = image16 == (r2 >> 16);
    } else {
      pass[0] = ((image16 ^ r1) & (r1 >> 16) & 0xFFFF) == 0;
      pass[1] = ((image16 ^ r2) & (r2 >> 16) & 0xFFFF) == 0;
    }
    for (unsigned slot = 0; slot < 4; ++slot) {
      if (!pass[slot]) continue;
      const unsigned rank = (wide ? 0u : 1u) << 12 | (list ? 0u : 1u) << 11 | bank << 2 | slot;
      if (!best.accepted || rank < best_rank) {
        best = FilterVerdict{true, (ffa1r >> bank) & 1, bank, slot};
        best_rank = rank;
      }
    }
  }
  return best;
}

// How INAK follows a mode request.
enum class Ack : std::uint8_t {
  follows,       // after `ack_delay_reads` reads of MSR
  never_enters,  // initialization is never acknowledged (an unclocked controller, QEMU)
  never_leaves,  // the bus is never idle for 11 bits: normal mode is never reached
};

class FakeBxcan {
 public:
  static constexpr std::uint32_t kMcrWritable = 0x000180FF;
  static constexpr std::size_t kFifoDepth = 3;

  FakeReg MCR, MSR, TSR, RF0R, RF1R, IER, ESR, BTR;
  FakeTxMailbox TX[3];
  FakeRxMailbox RX[2];
  FakeReg FMR, FM1R, FS1R, FFA1R, FA1R;
  FakeFilterBank FB[28];

  Ack ack = Ack::follows;
  std::uint32_t ack_delay_reads = 0;
  std::uint32_t msr_reads = 0;
  std::uint32_t ignored_writes = 0;  // to a register its mode write-protects
  std::uint32_t releases = 0;        // RFOM0 set with a frame pending
  std::vector<std::uint32_t> mcr_writes;
  std::vector<unsigned> tx_requests;                   // mailbox numbers, in TXRQ order
  std::vector<std::vector<char>> mailbox_write_order;  // per mailbox: 'I' TIR, 'T', 'L', 'H'
  std::uint32_t fifo1_frames = 0;

  struct Stored {
    std::uint32_t rir, rdtr, rdlr, rdhr;
  };
  std::deque<Stored> fifo0;

  FakeBxcan() {
    reset();
    MCR.on_write = [this](std::uint32_t v) {
      mcr_writes.push_back(v);
      MCR.value = v & kMcrWritable;
      request_mode();
    };
    MSR.on_read = [this] {  // a pending change shows from read ack_delay_reads + 1 on
      ++msr_reads;
      if (!pending_) return;
      if (countdown_ == 0) {
        apply_pending();
      } else {
        --countdown_;
      }
    };
    MSR.on_write = [this](std::uint32_t v) {
      MSR.value &= ~(v & (bx::MSR_ERRI | bx::MSR_WKUI | bx::MSR_SLAKI));
    };
    TSR.on_write = [this](std::uint32_t v) { TSR.value &= ~(v & 0x000F0F0Fu); };  // RQCP, TXOK, ALST, TERR
    BTR.on_write = [this](std::uint32_t v) {
      if (in_init()) {
        BTR.value = v & 0xC37F03FFu;
      } else {
        ++ignored_writes;
      }
    };
    RF0R.on_write = [this](std::uint32_t v) {
      RF0R.value &= ~(v & (bx::RF0R_FULL0 | bx::RF0R_FOVR0));
      if ((v & bx::RF0R_RFOM0) != 0 && !fifo0.empty()) {
        fifo0.pop_front();
        ++releases;
      }
      update_fifo0();
    };
    for (unsigned m = 0; m < 3; ++m) {
      FakeTxMailbox& box = TX[m];
      const auto guarded = [this, m](FakeReg& reg, char name) {
        reg.on_write = [this, m, &reg, name](std::uint32_t v) {
          if (!mailbox_empty(m)) {
            ++ignored_writes;  // a pending mailbox is write-protected
            return;
          }
          mailbox_write_order[m].push_back(name);
          reg.value = v;
          if (name == 'I' && (v & bx::TIR_TXRQ) != 0) {
            TSR.value &= ~(1u << (bx::TSR_TME_SHIFT + m));
            tx_requests.push_back(m);
          }
        };
      };
      guarded(box.TIR, 'I');
      guarded(box.TDTR, 'T');
      guarded(box.TDLR, 'L');
      guarded(box.TDHR, 'H');
    }
    for (FakeReg* r : {&FM1R, &FS1R, &FFA1R}) {
      r->on_write = [this, r](std::uint32_t v) {
        if ((FMR.value & bx::FMR_FINIT) != 0) {
          r->value = v;
        } else {
          ++ignored_writes;
        }
      };
    }
    for (unsigned b = 0; b < 28; ++b) {
      for (FakeReg* r : {&FB[b].FR1, &FB[b].FR2}) {
        r->on_write = [this, r, b](std::uint32_t v) {
          if ((FMR.value & bx::FMR_FINIT) != 0 || (FA1R.value >> b & 1) == 0) {
            r->value = v;
          } else {
            ++ignored_writes;  // an active bank outside filter initialization
          }
        };
      }
    }
  }

  // The reset values of RM0008 24.9 (the filter banks' are undefined: junk here).
  void reset() {
    MCR.value = 0x0001'0002;  // DBF, SLEEP
    MSR.value = 0x0000'0C02;  // SAMP, RX (recessive), SLAK
    TSR.value = 0x1C00'0000;  // TME0..2
    RF0R.value = RF1R.value = IER.value = ESR.value = 0;
    BTR.value = 0x0123'0000;
    FMR.value = 0x2A1C'0E01;  // CAN2SB 14, FINIT
    FM1R.value = FS1R.value = FFA1R.value = FA1R.value = 0;
    for (unsigned b = 0; b < 28; ++b) {
      FB[b].FR1.value = 0xDEAD'0000u + b;
      FB[b].FR2.value = 0xBEEF'0000u + b;
    }
    for (FakeTxMailbox& box : TX) box.TIR.value = box.TDTR.value = box.TDLR.value = box.TDHR.value = 0;
    for (FakeRxMailbox& box : RX) box.RIR.value = box.RDTR.value = box.RDLR.value = box.RDHR.value = 0;
    for (FakeRxMailbox& box : RX) {
      for (FakeReg* r : {&box.RIR, &box.RDTR, &box.RDLR, &box.RDHR}) r->on_read = nullptr;  // a test's hook
    }
    ack = Ack::follows;
    ack_delay_reads = 0;
    msr_reads = ignored_writes = releases = fifo1_frames = 0;
    mcr_writes.clear();
    tx_requests.clear();
    mailbox_write_order.assign(3, {});
    fifo0.clear();
    pending_ = false;
  }

  bool in_init() const { return (MSR.value & bx::MSR_INAK) != 0; }
  bool in_normal() const { return (MSR.value & (bx::MSR_INAK | bx::MSR_SLAK)) == 0; }
  bool mailbox_empty(unsigned m) const { return (TSR.value >> (bx::TSR_TME_SHIFT + m) & 1) != 0; }

  FilterVerdict filter(std::uint32_t image) const {
    std::uint32_t fr[28][2];
    for (unsigned b = 0; b < 28; ++b) {
      fr[b][0] = FB[b].FR1.value;
      fr[b][1] = FB[b].FR2.value;
    }
    return filter_model(FMR.value, FM1R.value, FS1R.value, FFA1R.value, FA1R.value, fr, image);
  }

  // A frame arriving from the bus: through the filters into FIFO0 (false when dropped). A full
  // FIFO0 sets FOVR0 and, with RFLM clear, the new frame replaces the newest stored one.
  bool deliver(std::uint32_t image, std::uint32_t dlc, std::uint32_t rdlr, std::uint32_t rdhr) {
    if (!in_normal()) return false;
    const FilterVerdict v = filter(image);
    if (!v.accepted) return false;
    if (v.fifo == 1) {
      ++fifo1_frames;
      return true;
    }
    const Stored s{image, (0xABCDu << 16) | (v.slot << 8) | (dlc & 0xF), rdlr, rdhr};
    if (fifo0.size() == kFifoDepth) {
      RF0R.value |= bx::RF0R_FOVR0;
      if ((MCR.value & bx::MCR_RFLM) == 0) fifo0.back() = s;
    } else {
      fifo0.push_back(s);
    }
    update_fifo0();
    return true;
  }
  bool deliver(const CanFrame& f, std::uint32_t junk = 0xA5A5'A5A5) {
    std::uint32_t w[2] = {junk, junk};
    if (!f.remote) {
      for (unsigned i = 0; i < f.len; ++i) {
        w[i / 4] = (w[i / 4] & ~(0xFFu << (8 * (i % 4)))) | std::uint32_t{f.data[i]} << (8 * (i % 4));
      }
    }
    return deliver(standard_image(f.id, f.remote), f.len, w[0], w[1]);
  }

  // Mailbox `m` goes out on the bus: the frame it held (decoded here from the register fields),
  // TME, RQCP and TXOK set; in loopback mode it is received too.
  CanFrame transmit(unsigned m) {
    FakeTxMailbox& box = TX[m];
    CanFrame f;
    f.id = static_cast<std::uint16_t>(box.TIR.value >> 21);
    f.remote = (box.TIR.value & 2) != 0;
    f.len = static_cast<std::uint8_t>(std::min(8u, box.TDTR.value & 0xF));
    const std::uint32_t lo = box.TDLR.value;
    const std::uint32_t hi = box.TDHR.value;
    for (unsigned i = 0; i < 8 && !f.remote; ++i) {
      f.data[i] = static_cast<std::uint8_t>(i < f.len ? (i < 4 ? lo : hi) >> (8 * (i % 4)) : 0u);
    }
    box.TIR.value &= ~bx::TIR_TXRQ;
    TSR.value |= 1u << (bx::TSR_TME_SHIFT + m) | (bx::TSR_RQCP0 | bx::TSR_TXOK0) << (8 * m);
    if ((BTR.value & bx::BTR_LBKM) != 0) deliver(box.TIR.value & ~1u, box.TDTR.value, lo, hi);
    return f;
  }

 private:
  void request_mode() {
    const bool inrq = (MCR.value & bx::MCR_INRQ) != 0;
    const bool sleep = (MCR.value & bx::MCR_SLEEP) != 0;
    std::uint32_t target;
    if (inrq && !sleep) {
      if (ack == Ack::never_enters) return;
      target = bx::MSR_INAK;
    } else if (!inrq && sleep) {
      target = bx::MSR_SLAK;
    } else if (!inrq && !sleep) {
      if (ack == Ack::never_leaves && in_init()) return;
      target = 0;
    } else {
      return;  // both requested: the manual's state machine takes neither transition
    }
    if ((MSR.value & (bx::MSR_INAK | bx::MSR_SLAK)) == target) {
      pending_ = false;
      return;
    }
    pending_msr_ = target;
    pending_ = true;
    countdown_ = ack_delay_reads;
    if (countdown_ == 0) apply_pending();
  }
  void apply_pending() {
    MSR.value = (MSR.value & ~(bx::MSR_INAK | bx::MSR_SLAK)) | pending_msr_;
    pending_ = false;
  }
  void update_fifo0() {
    RF0R.value = (RF0R.value & ~bx::RF0R_FMP0_MASK) | static_cast<std::uint32_t>(fifo0.size());
    if (fifo0.size() == kFifoDepth) RF0R.value |= bx::RF0R_FULL0;
    const Stored s = fifo0.empty() ? Stored{0, 0, 0, 0} : fifo0.front();
    RX[0].RIR.value = s.rir;
    RX[0].RDTR.value = s.rdtr;
    RX[0].RDLR.value = s.rdlr;
    RX[0].RDHR.value = s.rdhr;
  }

  bool pending_ = false;
  std::uint32_t pending_msr_ = 0;
  std::uint32_t countdown_ = 0;
};

FakeBxcan g_fake;

struct FakeAccess {
  static FakeBxcan& regs() noexcept { return g_fake; }
};
using Port = stm32::Bxcan<FakeAccess>;
static_assert(ldm::hal::CanPort<Port>);
static_assert(ldm::hal::CanPort<stm32::Bxcan<stm32::Can1Registers>>);

constexpr std::uint16_t id_of(unsigned node, unsigned command) {
  return static_cast<std::uint16_t>(node << 5 | command);
}

BxcanConfig config_for(std::uint8_t node, BxcanMode mode = BxcanMode::normal) {
  BxcanConfig c;
  c.timing = stm32::bxcan_bit_timing(36'000'000, 500'000).value();
  c.node = node;
  c.mode = mode;
  c.max_polls = 1000;
  return c;
}

// A port initialized for `node` on a freshly reset fake.
void start(Port& port, std::uint8_t node, BxcanMode mode = BxcanMode::normal) {
  g_fake.reset();
  ASSERT_EQ(port.init(config_for(node, mode)), BxcanStatus::ok);
}

CanFrame frame(std::uint16_t id, std::uint8_t len, bool remote, std::uint8_t seed = 1) {
  CanFrame f;
  f.id = id;
  f.len = len;
  f.remote = remote;
  for (unsigned i = 0; i < len && !remote; ++i) f.data[i] = static_cast<std::uint8_t>(seed + 17 * i);
  return f;
}

// ---------------------------------------------------------------------------------------------
// init().

TEST(BxcanInit, LeavesNormalModeWithTheRequiredOptionsTimingFiltersAndInterrupt) {
  Port port;
  g_fake.reset();
  const BxcanConfig c = config_for(7);
  ASSERT_EQ(port.init(c), BxcanStatus::ok);

  // The first write asks for initialization and leaves sleep; the last leaves initialization.
  ASSERT_GE(g_fake.mcr_writes.size(), 2u);
  EXPECT_EQ(g_fake.mcr_writes.front() & (bx::MCR_INRQ | bx::MCR_SLEEP), bx::MCR_INRQ);
  EXPECT_EQ(g_fake.mcr_writes.back() & bx::MCR_INRQ, 0u);

  const std::uint32_t mcr = g_fake.MCR.value;
  EXPECT_NE(mcr & bx::MCR_ABOM, 0u);
  EXPECT_NE(mcr & bx::MCR_AWUM, 0u);
  EXPECT_NE(mcr & bx::MCR_TXFP, 0u);
  EXPECT_EQ(mcr & bx::MCR_NART, 0u);
  EXPECT_EQ(mcr & bx::MCR_RFLM, 0u);
  EXPECT_EQ(mcr & bx::MCR_TTCM, 0u);
  EXPECT_EQ(mcr & (bx::MCR_INRQ | bx::MCR_SLEEP), 0u);
  EXPECT_NE(mcr & bx::MCR_DBF, 0u);  // kept at its reset value
  EXPECT_EQ(g_fake.MSR.value & (bx::MSR_INAK | bx::MSR_SLAK), 0u);

  // BTR (written while initialization was acknowledged: nothing ignored).
  EXPECT_EQ(g_fake.ignored_writes, 0u);
  EXPECT_EQ(g_fake.BTR.value, c.timing.btr());
  const DecodedBtr d = decode_btr(g_fake.BTR.value);
  EXPECT_FALSE(d.loopback);
  EXPECT_FALSE(d.silent);
  EXPECT_EQ(36'000'000u % (d.prescaler * d.quanta()), 0u);
  EXPECT_EQ(36'000'000u / (d.prescaler * d.quanta()), 500'000u);
  EXPECT_NEAR(sample_point_percent(d.bs1, d.quanta()), 88.9, 0.05);

  // Filters: out of filter initialization, CAN2SB untouched, bank 0 only, 16-bit mask, FIFO0.
  EXPECT_EQ(g_fake.FMR.value & bx::FMR_FINIT, 0u);
  EXPECT_EQ((g_fake.FMR.value >> 8) & 0x3F, 14u);
  EXPECT_EQ(g_fake.FA1R.value, 1u);
  EXPECT_EQ(g_fake.FM1R.value & 1, 0u);
  EXPECT_EQ(g_fake.FS1R.value & 1, 0u);
  EXPECT_EQ(g_fake.FFA1R.value & 1, 0u);

  EXPECT_EQ(g_fake.IER.value, bx::IER_FMPIE0);
  EXPECT_EQ(port.init_polls(), 2u);  // each mode change acknowledged at the first read
}

TEST(BxcanInit, TestModesSetLoopbackAndSilentAndErrorInterruptsOnRequest) {
  Port port;
  const std::pair<BxcanMode, std::uint32_t> modes[] = {
      {BxcanMode::normal, 0},
      {BxcanMode::loopback, bx::BTR_LBKM},
      {BxcanMode::silent, bx::BTR_SILM},
      {BxcanMode::silent_loopback, bx::BTR_LBKM | bx::BTR_SILM}};
  for (const auto& [mode, bits] : modes) {
    g_fake.reset();
    ASSERT_EQ(port.init(config_for(3, mode)), BxcanStatus::ok);
    EXPECT_EQ(g_fake.BTR.value & (bx::BTR_LBKM | bx::BTR_SILM), bits);
    EXPECT_EQ(g_fake.BTR.value & ~(bx::BTR_LBKM | bx::BTR_SILM), config_for(3).timing.btr());
  }
  g_fake.reset();
  BxcanConfig c = config_for(3);
  c.error_interrupt = true;
  ASSERT_EQ(port.init(c), BxcanStatus::ok);
  EXPECT_EQ(g_fake.IER.value, bx::IER_FMPIE0 | bx::IER_ERRIE | bx::IER_EPVIE | bx::IER_BOFIE);
}

TEST(BxcanInit, RefusesABadConfigurationWithoutTouchingTheController) {
  Port port;
  for (const std::uint8_t node : {std::uint8_t{0}, std::uint8_t{64}, std::uint8_t{255}}) {
    g_fake.reset();
    EXPECT_EQ(port.init(config_for(node)), BxcanStatus::bad_config);
    EXPECT_TRUE(g_fake.mcr_writes.empty());
  }
  BxcanConfig c = config_for(1);
  c.timing.bs1 = 17;
  g_fake.reset();
  EXPECT_EQ(port.init(c), BxcanStatus::bad_config);
  c = config_for(1);
  c.timing.sjw = 3;  // more than segment 2
  EXPECT_EQ(port.init(c), BxcanStatus::bad_config);
  c = config_for(1);
  c.timing.prescaler = 1025;
  EXPECT_EQ(port.init(c), BxcanStatus::bad_config);
  EXPECT_TRUE(g_fake.mcr_writes.empty());
}

TEST(BxcanInit, WaitsABoundedNumberOfPollsForEachModeChange) {
  Port port;
  BxcanConfig c = config_for(5);

  g_fake.reset();
  g_fake.ack = Ack::never_enters;
  EXPECT_EQ(port.init(c), BxcanStatus::no_init_ack);
  EXPECT_EQ(port.init_polls(), c.max_polls);
  EXPECT_EQ(g_fake.msr_reads, c.max_polls);

  g_fake.reset();
  g_fake.ack = Ack::never_leaves;
  EXPECT_EQ(port.init(c), BxcanStatus::no_leave_ack);
  EXPECT_EQ(port.init_polls(), 1 + c.max_polls);
  EXPECT_NE(g_fake.MSR.value & bx::MSR_INAK, 0u);
  EXPECT_EQ(g_fake.MCR.value & bx::MCR_INRQ, 0u);  // the request stays: it joins once the bus idles

  g_fake.reset();
  g_fake.ack_delay_reads = 40;
  EXPECT_EQ(port.init(c), BxcanStatus::ok);
  EXPECT_EQ(port.init_polls(), 2u * 41);
  EXPECT_EQ(g_fake.ignored_writes, 0u);  // BTR waited for INAK

  g_fake.reset();
  g_fake.ack_delay_reads = c.max_polls;  // acknowledged one read too late
  EXPECT_EQ(port.init(c), BxcanStatus::no_init_ack);
  std::printf("figure bxcan_init_polls_without_ack %u polls (limit %u)\n", port.init_polls(), c.max_polls);
}

// ---------------------------------------------------------------------------------------------
// Filters.

TEST(BxcanFilters, PassExactlyTheNodesAndTheBroadcastsStandardIdentifiers) {
  Port port;
  for (const std::uint8_t node : {std::uint8_t{1}, std::uint8_t{2}, std::uint8_t{31}, std::uint8_t{63}}) {
    start(port, node);
    unsigned accepted_ids = 0;
    unsigned accepted_frames = 0;
    for (std::uint32_t id = 0; id <= CanFrame::kMaxId; ++id) {
      const bool wanted = (id >> 5) == node || (id >> 5) == 0;
      bool passed_any = false;
      for (const bool remote : {false, true}) {
        const FilterVerdict v = g_fake.filter(standard_image(id, remote));
        EXPECT_EQ(v.accepted, wanted) << "node " << int{node} << " id " << id << " remote " << remote;
        if (!v.accepted) continue;
        EXPECT_EQ(v.fifo, 0u);
        EXPECT_EQ(v.bank, 0u);
        EXPECT_EQ(v.slot, (id >> 5) == 0 ? 1u : 0u);  // filter 0 the node, filter 1 the broadcast
        ++accepted_frames;
        passed_any = true;
      }
      if (passed_any) ++accepted_ids;
    }
    EXPECT_EQ(accepted_ids, 64u);
    EXPECT_EQ(accepted_frames, 128u);
    std::printf("figure bxcan_filter_accepted_ids_node_%u %u ids (limit 64..64)\n", unsigned{node},
                accepted_ids);

    // Extended frames: a 16-bit filter sees the identifier's top 11 bits, RTR, IDE and bits
    // 17:15, so these cover every extended identifier the bank could tell apart; none passes.
    unsigned accepted_extended = 0;
    for (std::uint32_t top = 0; top <= 0x7FF; ++top) {
      for (std::uint32_t mid = 0; mid < 8; ++mid) {
        for (const std::uint32_t low : {0u, 0x5555u, 0x7FFFu}) {
          for (const bool remote : {false, true}) {
            const std::uint32_t id29 = top << 18 | mid << 15 | low;
            if (g_fake.filter(extended_image(id29, remote)).accepted) ++accepted_extended;
          }
        }
      }
    }
    EXPECT_EQ(accepted_extended, 0u);
    std::printf("figure bxcan_filter_accepted_extended_node_%u %u frames (limit 0)\n", unsigned{node},
                accepted_extended);
  }
}

TEST(BxcanFilters, OnlyTheAcceptedFramesReachTheFifo) {
  Port port;
  start(port, 31);
  unsigned received = 0;
  for (std::uint32_t id = 0; id <= CanFrame::kMaxId; ++id) {
    for (const bool remote : {false, true}) {
      g_fake.deliver(frame(static_cast<std::uint16_t>(id), 2, remote));
      port.on_rx_interrupt([&](const CanFrame& f) {
        EXPECT_EQ(f.id, id);
        EXPECT_TRUE(f.id >> 5 == 31 || f.id >> 5 == 0);
        ++received;
      });
    }
  }
  EXPECT_EQ(received, 128u);
  EXPECT_EQ(g_fake.fifo1_frames, 0u);
  EXPECT_EQ(port.fifo_overruns(), 0u);
}

// ---------------------------------------------------------------------------------------------
// Receive.

TEST(BxcanReceive, DataAndRemoteFramesOfEveryLengthWithUnusedBytesZero) {
  Port port;
  start(port, 9);
  for (const bool remote : {false, true}) {
    for (std::uint8_t len = 0; len <= 8; ++len) {
      const CanFrame sent = frame(id_of(9, len), len, remote, static_cast<std::uint8_t>(40 + len));
      const std::uint32_t releases = g_fake.releases;
      ASSERT_TRUE(g_fake.deliver(sent));
      std::vector<CanFrame> got;
      EXPECT_EQ(port.on_rx_interrupt([&](const CanFrame& f) { got.push_back(f); }), 1u);
      ASSERT_EQ(got.size(), 1u);
      EXPECT_EQ(got[0], sent) << "len " << int{len} << " remote " << remote;  // data past len 0
      EXPECT_EQ(g_fake.releases, releases + 1);
      EXPECT_EQ(g_fake.RF0R.value & bx::RF0R_FMP0_MASK, 0u);
    }
  }
}

TEST(BxcanReceive, ADlcOf9To15IsClampedTo8) {
  Port port;
  start(port, 9);
  for (std::uint32_t dlc = 9; dlc <= 15; ++dlc) {
    for (const bool remote : {false, true}) {
      ASSERT_TRUE(g_fake.deliver(standard_image(id_of(9, 3), remote), dlc, 0x4433'2211, 0x8877'6655));
      CanFrame got;
      ASSERT_TRUE(port.try_receive(got));
      EXPECT_EQ(got.len, 8);
      EXPECT_EQ(got.remote, remote);
      const std::array<std::uint8_t, 8> bytes =
          remote ? std::array<std::uint8_t, 8>{}
                 : std::array<std::uint8_t, 8>{0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88};
      EXPECT_EQ(got.data, bytes);
    }
  }
}

TEST(BxcanReceive, DrainsTheFifoInOrderReleasingEachAndPolledReceiveToo) {
  Port port;
  start(port, 4);
  for (std::uint8_t i = 0; i < 3; ++i) ASSERT_TRUE(g_fake.deliver(frame(id_of(4, i), 1, false, i)));
  EXPECT_NE(g_fake.RF0R.value & bx::RF0R_FULL0, 0u);
  std::vector<std::uint16_t> ids;
  EXPECT_EQ(port.on_rx_interrupt([&](const CanFrame& f) { ids.push_back(f.id); }), 3u);
  EXPECT_EQ(ids, (std::vector<std::uint16_t>{id_of(4, 0), id_of(4, 1), id_of(4, 2)}));
  EXPECT_EQ(g_fake.releases, 3u);
  EXPECT_EQ(port.on_rx_interrupt([](const CanFrame&) { FAIL(); }), 0u);

  ASSERT_TRUE(g_fake.deliver(frame(id_of(0, 2), 0, false)));
  ASSERT_TRUE(g_fake.deliver(frame(id_of(4, 5), 3, true)));
  CanFrame got;
  ASSERT_TRUE(port.try_receive(got));
  EXPECT_EQ(got, frame(id_of(0, 2), 0, false));
  ASSERT_TRUE(port.try_receive(got));
  EXPECT_EQ(got, frame(id_of(4, 5), 3, true));
  EXPECT_FALSE(port.try_receive(got));
  EXPECT_EQ(g_fake.releases, 5u);
}

TEST(BxcanReceive, CountsAndClearsAnOverrun) {
  Port port;
  start(port, 4);
  for (std::uint8_t i = 0; i < 4; ++i) ASSERT_TRUE(g_fake.deliver(frame(id_of(4, i), 1, false, i)));
  EXPECT_NE(g_fake.RF0R.value & bx::RF0R_FOVR0, 0u);
  std::vector<std::uint16_t> ids;
  EXPECT_EQ(port.on_rx_interrupt([&](const CanFrame& f) { ids.push_back(f.id); }), 3u);
  // RFLM clear: the fourth frame took the third's place.
  EXPECT_EQ(ids, (std::vector<std::uint16_t>{id_of(4, 0), id_of(4, 1), id_of(4, 3)}));
  EXPECT_EQ(port.fifo_overruns(), 1u);
  EXPECT_EQ(g_fake.RF0R.value & (bx::RF0R_FOVR0 | bx::RF0R_FMP0_MASK), 0u);

  for (std::uint8_t i = 0; i < 6; ++i) ASSERT_TRUE(g_fake.deliver(frame(id_of(0, i), 0, false)));
  CanFrame got;
  unsigned n = 0;
  while (port.try_receive(got)) ++n;
  EXPECT_EQ(n, 3u);
  EXPECT_EQ(port.fifo_overruns(), 2u);  // one flag seen, however many frames it lost
  std::printf("figure bxcan_fifo_overruns_counted %u overruns (limit 2..2)\n", port.fifo_overruns());
}

// A frame arriving into a full FIFO while the driver reads the output mailbox: the release (a
// plain write of RFOM0, not a read-modify-write of RF0R) leaves FOVR0 set, so it is counted.
TEST(BxcanReceive, AnOverrunDuringAMailboxReadIsCountedNotClearedByTheRelease) {
  Port port;
  start(port, 4);
  for (std::uint8_t i = 0; i < 3; ++i) ASSERT_TRUE(g_fake.deliver(frame(id_of(4, i), 1, false, i)));
  bool arrived = false;
  g_fake.RX[0].RDHR.on_read = [&] {
    if (arrived) return;
    arrived = true;
    EXPECT_TRUE(g_fake.deliver(frame(id_of(4, 9), 1, false)));
  };
  std::vector<std::uint16_t> ids;
  EXPECT_EQ(port.on_rx_interrupt([&](const CanFrame& f) { ids.push_back(f.id); }), 3u);
  EXPECT_TRUE(arrived);
  EXPECT_EQ(ids, (std::vector<std::uint16_t>{id_of(4, 0), id_of(4, 1), id_of(4, 9)}));
  EXPECT_EQ(port.fifo_overruns(), 1u);
  EXPECT_EQ(g_fake.RF0R.value & bx::RF0R_FOVR0, 0u);
}

TEST(BxcanReceive, LoopbackReceivesOwnFramesThroughTheFilters) {
  Port port;
  start(port, 12, BxcanMode::loopback);
  ASSERT_TRUE(port.try_send(frame(id_of(12, 4), 5, false)));
  ASSERT_TRUE(port.try_send(frame(id_of(13, 4), 5, false)));  // another node's: filtered out
  ASSERT_TRUE(port.try_send(frame(id_of(0, 7), 0, true)));
  for (unsigned m = 0; m < 3; ++m) g_fake.transmit(m);
  std::vector<CanFrame> got;
  port.on_rx_interrupt([&](const CanFrame& f) { got.push_back(f); });
  EXPECT_EQ(got, (std::vector<CanFrame>{frame(id_of(12, 4), 5, false), frame(id_of(0, 7), 0, true)}));
}

// ---------------------------------------------------------------------------------------------
// Send and bus state.

TEST(BxcanSend, FillsEachFreeMailboxThenReportsFull) {
  Port port;
  start(port, 2);
  const CanFrame a = frame(id_of(2, 1), 8, false, 3);
  const CanFrame b = frame(id_of(2, 2), 0, false);
  const CanFrame c = frame(id_of(2, 3), 4, true);  // remote: asks for 4 bytes
  EXPECT_TRUE(port.try_send(a));
  EXPECT_TRUE(port.try_send(b));
  EXPECT_TRUE(port.try_send(c));
  EXPECT_EQ(g_fake.tx_requests, (std::vector<unsigned>{0, 1, 2}));
  EXPECT_EQ(g_fake.TSR.value & bx::TSR_TME_MASK, 0u);
  EXPECT_EQ(g_fake.TX[2].TDLR.value | g_fake.TX[2].TDHR.value, 0u);  // a remote frame carries none
  for (unsigned m = 0; m < 3; ++m) {
    EXPECT_EQ(g_fake.mailbox_write_order[m], (std::vector<char>{'T', 'L', 'H', 'I'}));  // TXRQ last
  }

  EXPECT_FALSE(port.try_send(frame(id_of(2, 4), 1, false)));  // all three pending
  EXPECT_EQ(g_fake.ignored_writes, 0u);                       // and nothing written
  EXPECT_EQ(g_fake.tx_requests.size(), 3u);

  EXPECT_EQ(g_fake.transmit(1), b);
  const CanFrame d = frame(id_of(2, 5), 2, false, 9);
  EXPECT_TRUE(port.try_send(d));
  EXPECT_EQ(g_fake.tx_requests.back(), 1u);
  EXPECT_EQ(g_fake.transmit(0), a);
  EXPECT_EQ(g_fake.transmit(2), c);
  EXPECT_EQ(g_fake.transmit(1), d);
  EXPECT_EQ(g_fake.TSR.value & bx::TSR_TME_MASK, bx::TSR_TME_MASK);
}

TEST(BxcanSend, RefusesWhenBusOffAndFramesThatAreNoClassicStandardFrame) {
  Port port;
  start(port, 2);
  g_fake.ESR.value = bx::ESR_BOFF | bx::ESR_EPVF | bx::ESR_EWGF | 255u << bx::ESR_TEC_SHIFT;
  EXPECT_FALSE(port.try_send(frame(id_of(2, 1), 1, false)));
  EXPECT_TRUE(g_fake.tx_requests.empty());
  EXPECT_EQ(g_fake.TSR.value & bx::TSR_TME_MASK, bx::TSR_TME_MASK);
  g_fake.ESR.value = 0;  // recovered (ABOM)
  CanFrame too_long = frame(id_of(2, 1), 8, false);
  too_long.len = 9;
  CanFrame extended_id = frame(0x800, 1, false);
  EXPECT_FALSE(port.try_send(too_long));
  EXPECT_FALSE(port.try_send(extended_id));
  EXPECT_TRUE(g_fake.tx_requests.empty());
  EXPECT_TRUE(port.try_send(frame(id_of(2, 1), 1, false)));
}

TEST(BxcanBusState, FromTheErrorStatusRegister) {
  Port port;
  start(port, 2);
  g_fake.ESR.value = 0;
  EXPECT_EQ(port.bus_state(), CanBusState::active);
  g_fake.ESR.value = bx::ESR_EWGF | 96u << bx::ESR_TEC_SHIFT;
  EXPECT_EQ(port.bus_state(), CanBusState::active);  // warning only
  g_fake.ESR.value = bx::ESR_EWGF | bx::ESR_EPVF | 128u << bx::ESR_TEC_SHIFT | 127u << bx::ESR_REC_SHIFT |
                     3u << bx::ESR_LEC_SHIFT;
  EXPECT_EQ(port.bus_state(), CanBusState::passive);
  EXPECT_EQ(port.transmit_error_count(), 128);
  EXPECT_EQ(port.receive_error_count(), 127);
  g_fake.ESR.value =
      bx::ESR_EWGF | bx::ESR_EPVF | bx::ESR_BOFF | 248u << bx::ESR_TEC_SHIFT | 5u << bx::ESR_REC_SHIFT;
  EXPECT_EQ(port.bus_state(), CanBusState::bus_off);
  EXPECT_EQ(port.transmit_error_count(), 248);
  EXPECT_EQ(port.receive_error_count(), 5);
}

TEST(BxcanBusState, TheErrorInterruptClearsItsFlagAndCountsEachBusOff) {
  Port port;
  start(port, 2);
  g_fake.ESR.value = bx::ESR_EWGF | bx::ESR_EPVF;
  g_fake.MSR.value |= bx::MSR_ERRI;
  EXPECT_EQ(port.on_error_interrupt(), CanBusState::passive);
  EXPECT_EQ(g_fake.MSR.value & bx::MSR_ERRI, 0u);
  g_fake.ESR.value |= bx::ESR_BOFF;
  EXPECT_EQ(port.on_error_interrupt(), CanBusState::bus_off);
  EXPECT_EQ(port.on_error_interrupt(), CanBusState::bus_off);
  EXPECT_EQ(port.bus_off_events(), 1u);
  g_fake.ESR.value = 0;
  EXPECT_EQ(port.on_error_interrupt(), CanBusState::active);
  g_fake.ESR.value = bx::ESR_BOFF;
  EXPECT_EQ(port.on_error_interrupt(), CanBusState::bus_off);
  EXPECT_EQ(port.bus_off_events(), 2u);
}

TEST(BxcanFrames, MailboxWordsRoundTrip) {
  constexpr CanFrame f = [] {
    CanFrame g;
    g.id = 0x7FF;
    g.len = 8;
    g.data = {1, 2, 3, 4, 5, 6, 7, 8};
    return g;
  }();
  static_assert(bx::tir_of(f) == (0x7FFu << 21 | 1u));
  static_assert(bx::data_word(f, 0) == 0x0403'0201u && bx::data_word(f, 4) == 0x0807'0605u);
  static_assert(bx::frame_of(bx::tir_of(f), 0xFFFF'0008u, 0x0403'0201u, 0x0807'0605u) == f);
  static_assert(bx::frame_of(0x123u << 21 | 2u, 3, 0xFFFF'FFFF, 0xFFFF'FFFF).data ==
                std::array<std::uint8_t, 8>{});
  static_assert(bx::node_filter16(1) == (0xFC08u << 16 | 0x0400u));
  static_assert(bx::node_filter16(0) == 0xFC08u << 16);
  SUCCEED();
}

}  // namespace
