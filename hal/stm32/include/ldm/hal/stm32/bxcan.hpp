// bxCAN, the CAN 2.0 controller of the STM32F103 (RM0008 section 24), F205 (RM0033 section 24)
// and F405 (RM0090 section 32): one register layout, CAN1 at the same address on all three. The
// registers and fields, the bit timing computed at compile time, the hardware filters for the
// protocol's identifiers, and Bxcan, the port (hal::CanPort) over a register block.
//
// What the board does (pins, clocks and interrupts are not the driver's business):
// - Clock: RCC APB1ENR |= RCC_APB1ENR_CAN1EN (bit 25 on F1, F2 and F4) before init().
// - Pins, F103: CAN_RX PA11 (input, floating or pull-up), CAN_TX PA12 (alternate function
//   push-pull), or remapped with AFIO (APB2ENR AFIOEN) MAPR CAN_REMAP (bits 14:13) = 0b10 to
//   RX PB8 / TX PB9, 0b11 to RX PD0 / TX PD1 (100- and 144-pin packages). The F103's CAN shares
//   its 512-byte message SRAM with USB: the two cannot run at once.
// - Pins, F205 / F405: CAN1_RX PA11, PB8 or PD0; CAN1_TX PA12, PB9 or PD1; all alternate
//   function AF9 (kAfCan1).
// - Interrupts: the RX0 line for on_rx_interrupt() (IRQ 20: USB_LP_CAN1_RX0 on the F103, shared
//   with USB's low-priority interrupt; CAN1_RX0 on F2/F4) and, with error_interrupt set, the
//   status-change line for on_error_interrupt() (IRQ 22, CAN1_SCE, on all three). TX (19) and
//   RX1 (21) are not used: nothing is assigned to FIFO1 and no TX interrupt is enabled.
// - The APB1 clock: 36 MHz on the bluepill (72 / 2), 30 MHz on the F205 (120 / 4), 42 MHz on
//   the F405 (168 / 4); bxcan_bit_timing(apb1_hz, bit_rate) at compile time gives BxcanConfig's
//   timing, or a reason why that clock cannot make that bit rate exactly.
//
// Integer-only, no heap, no exceptions. Contexts: on_rx_interrupt() from the RX0 interrupt and
// try_receive() are two ways of reading FIFO0; a board uses one of them, from one context.
// try_send() is for one context too (it picks a free mailbox, then fills it). init() runs
// before the interrupts are enabled.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>

#include "ldm/expected.hpp"
#include "ldm/hal/can.hpp"
#include "ldm/hal/stm32/mmio.hpp"

namespace ldm::hal::stm32 {

namespace bxcan {

struct TxMailbox {
  Reg TIR;   // +0x0: identifier, RTR, IDE, TXRQ
  Reg TDTR;  // +0x4: DLC
  Reg TDLR;  // +0x8: data bytes 0..3, byte 0 in bits 7:0
  Reg TDHR;  // +0xC: data bytes 4..7
};
struct RxMailbox {
  Reg RIR;   // +0x0: identifier, RTR, IDE
  Reg RDTR;  // +0x4: DLC, filter match index, time stamp
  Reg RDLR;  // +0x8: data bytes 0..3
  Reg RDHR;  // +0xC: data bytes 4..7
};
struct FilterBank {
  Reg FR1;  // 16-bit mask mode: bits 15:0 the identifier of filter 2n, 31:16 its mask
  Reg FR2;  // likewise for filter 2n + 1
};

struct Registers {
  Reg MCR;   // 0x000 master control
  Reg MSR;   // 0x004 master status
  Reg TSR;   // 0x008 transmit status
  Reg RF0R;  // 0x00C receive FIFO 0
  Reg RF1R;  // 0x010 receive FIFO 1
  Reg IER;   // 0x014 interrupt enable
  Reg ESR;   // 0x018 error status
  Reg BTR;   // 0x01C bit timing (written in initialization mode only)
  Reg reserved0[88];
  TxMailbox TX[3];  // 0x180, 0x190, 0x1A0
  RxMailbox RX[2];  // 0x1B0 FIFO0, 0x1C0 FIFO1
  Reg reserved1[12];
  Reg FMR;   // 0x200 filter master: FINIT, CAN2SB (F2/F4)
  Reg FM1R;  // 0x204 filter mode: bit n 0 mask, 1 list
  Reg reserved2;
  Reg FS1R;  // 0x20C filter scale: bit n 0 two 16-bit, 1 one 32-bit
  Reg reserved3;
  Reg FFA1R;  // 0x214 filter FIFO assignment: bit n 0 FIFO0, 1 FIFO1
  Reg reserved4;
  Reg FA1R;  // 0x21C filter activation
  Reg reserved5[8];
  FilterBank FB[28];  // 0x240: 14 banks on the F103, 28 (shared with CAN2) on F2/F4
};
static_assert(offsetof(Registers, BTR) == 0x01C);
static_assert(offsetof(Registers, TX) == 0x180);
static_assert(offsetof(Registers, RX) == 0x1B0);
static_assert(offsetof(Registers, FMR) == 0x200);
static_assert(offsetof(Registers, FS1R) == 0x20C);
static_assert(offsetof(Registers, FFA1R) == 0x214);
static_assert(offsetof(Registers, FA1R) == 0x21C);
static_assert(offsetof(Registers, FB) == 0x240);
static_assert(sizeof(Registers) == 0x320);

inline constexpr std::uintptr_t CAN1_BASE = 0x4000'6400;  // F103, F205 and F405

// What the board needs around the driver.
inline constexpr std::uint32_t RCC_APB1ENR_CAN1EN = 1u << 25;    // F1 (0x1C) and F2/F4 (0x40)
inline constexpr std::uint32_t RCC_APB1RSTR_CAN1RST = 1u << 25;  // F1 (0x10) and F2/F4 (0x20)
inline constexpr unsigned IRQ_CAN1_TX = 19;                      // F103: USB_HP_CAN1_TX (shared with USB)
inline constexpr unsigned IRQ_CAN1_RX0 = 20;                     // F103: USB_LP_CAN1_RX0 (shared with USB)
inline constexpr unsigned IRQ_CAN1_RX1 = 21;
inline constexpr unsigned IRQ_CAN1_SCE = 22;  // status change and error
inline constexpr unsigned kAfCan1 = 9;        // F2/F4 GPIO alternate function of CAN1_RX/TX
// F103 AFIO_MAPR (AFIO at 0x40010000, MAPR at +0x04) CAN_REMAP, bits 14:13.
inline constexpr std::uint32_t F1_AFIO_MAPR_CAN_REMAP_MASK = 0b11u << 13;
inline constexpr std::uint32_t F1_AFIO_MAPR_CAN_REMAP_PA11_PA12 = 0b00u << 13;
inline constexpr std::uint32_t F1_AFIO_MAPR_CAN_REMAP_PB8_PB9 = 0b10u << 13;
inline constexpr std::uint32_t F1_AFIO_MAPR_CAN_REMAP_PD0_PD1 = 0b11u << 13;

inline constexpr std::uint32_t MCR_INRQ = 1u << 0;   // initialization request
inline constexpr std::uint32_t MCR_SLEEP = 1u << 1;  // sleep request (set at reset)
inline constexpr std::uint32_t MCR_TXFP = 1u << 2;   // 1: transmit in request order
inline constexpr std::uint32_t MCR_RFLM = 1u << 3;   // 1: a full FIFO drops the new frame
inline constexpr std::uint32_t MCR_NART = 1u << 4;   // 1: no automatic retransmission
inline constexpr std::uint32_t MCR_AWUM = 1u << 5;   // wake from sleep on bus activity
inline constexpr std::uint32_t MCR_ABOM = 1u << 6;   // leave bus-off by itself (128 x 11 bits)
inline constexpr std::uint32_t MCR_TTCM = 1u << 7;   // time-triggered mode
inline constexpr std::uint32_t MCR_RESET = 1u << 15;
inline constexpr std::uint32_t MCR_DBF = 1u << 16;  // frozen while the core is halted (reset 1)

inline constexpr std::uint32_t MSR_INAK = 1u << 0;  // in initialization mode
inline constexpr std::uint32_t MSR_SLAK = 1u << 1;  // in sleep mode
inline constexpr std::uint32_t MSR_ERRI = 1u << 2;  // error interrupt flag (write 1 to clear)
inline constexpr std::uint32_t MSR_WKUI = 1u << 3;
inline constexpr std::uint32_t MSR_SLAKI = 1u << 4;

inline constexpr std::uint32_t TSR_RQCP0 = 1u << 0;  // mailbox n: RQCPn << 8n, TXOKn << 8n, ...
inline constexpr std::uint32_t TSR_TXOK0 = 1u << 1;
inline constexpr std::uint32_t TSR_ALST0 = 1u << 2;
inline constexpr std::uint32_t TSR_TERR0 = 1u << 3;
inline constexpr std::uint32_t TSR_ABRQ0 = 1u << 7;
inline constexpr unsigned TSR_TME_SHIFT = 26;  // TME0..2: mailbox n empty is bit 26 + n
inline constexpr std::uint32_t TSR_TME_MASK = 0b111u << TSR_TME_SHIFT;

inline constexpr std::uint32_t RF0R_FMP0_MASK = 0b11u << 0;  // frames pending, 0..3
inline constexpr std::uint32_t RF0R_FULL0 = 1u << 3;         // write 1 to clear
inline constexpr std::uint32_t RF0R_FOVR0 = 1u << 4;         // overrun: write 1 to clear
inline constexpr std::uint32_t RF0R_RFOM0 = 1u << 5;         // release the output mailbox

inline constexpr std::uint32_t IER_TMEIE = 1u << 0;
inline constexpr std::uint32_t IER_FMPIE0 = 1u << 1;  // RX0 line: FIFO0 not empty
inline constexpr std::uint32_t IER_FFIE0 = 1u << 2;
inline constexpr std::uint32_t IER_FOVIE0 = 1u << 3;
inline constexpr std::uint32_t IER_EWGIE = 1u << 8;
inline constexpr std::uint32_t IER_EPVIE = 1u << 9;   // SCE line, with ERRIE: error passive
inline constexpr std::uint32_t IER_BOFIE = 1u << 10;  // SCE line, with ERRIE: bus-off
inline constexpr std::uint32_t IER_LECIE = 1u << 11;
inline constexpr std::uint32_t IER_ERRIE = 1u << 15;

inline constexpr std::uint32_t ESR_EWGF = 1u << 0;  // warning: an error counter >= 96
inline constexpr std::uint32_t ESR_EPVF = 1u << 1;  // error passive: an error counter > 127
inline constexpr std::uint32_t ESR_BOFF = 1u << 2;  // bus-off: the transmit counter > 255
inline constexpr unsigned ESR_LEC_SHIFT = 4;        // last error code, 3 bits
inline constexpr unsigned ESR_TEC_SHIFT = 16;       // transmit error counter, 8 bits
inline constexpr unsigned ESR_REC_SHIFT = 24;       // receive error counter, 8 bits

// BTR fields hold each length minus 1.
inline constexpr unsigned BTR_BRP_SHIFT = 0;         // prescaler - 1, 10 bits
inline constexpr unsigned BTR_TS1_SHIFT = 16;        // segment 1 - 1, 4 bits
inline constexpr unsigned BTR_TS2_SHIFT = 20;        // segment 2 - 1, 3 bits
inline constexpr unsigned BTR_SJW_SHIFT = 24;        // jump width - 1, 2 bits
inline constexpr std::uint32_t BTR_LBKM = 1u << 30;  // loopback: transmitted frames received
inline constexpr std::uint32_t BTR_SILM = 1u << 31;  // silent: never drives the bus

// TIxR / RIxR.
inline constexpr std::uint32_t TIR_TXRQ = 1u << 0;
inline constexpr std::uint32_t IR_RTR = 1u << 1;
inline constexpr std::uint32_t IR_IDE = 1u << 2;
inline constexpr unsigned IR_STID_SHIFT = 21;  // standard identifier in bits 31:21
inline constexpr std::uint32_t DTR_DLC_MASK = 0xFu;

inline constexpr std::uint32_t FMR_FINIT = 1u << 0;  // filter registers writable, reception off
// The banks CAN1 owns with the reset split (F2/F4 CAN2SB = 14; the F103 has 14 in all).
inline constexpr std::uint32_t kCan1BanksMask = (1u << 14) - 1;

// One 16-bit filter's image of a frame (the incoming identifier as the filter sees it): the
// standard identifier in bits 15:5, RTR bit 4, IDE bit 3, extended identifier bits 17:15 in 2:0.
inline constexpr unsigned F16_STID_SHIFT = 5;
inline constexpr std::uint32_t F16_RTR = 1u << 4;
inline constexpr std::uint32_t F16_IDE = 1u << 3;

// The protocol's identifiers: node << 5 | command, node 1..63, node 0 the broadcast.
inline constexpr unsigned kNodeShift = 5;
inline constexpr std::uint8_t kMaxNode = 63;

// A 16-bit identifier-mask filter passing standard frames (IDE compared, must be 0) whose
// identifier's node bits (10:5) are `node`, any command, data or remote (RTR not compared).
constexpr std::uint32_t node_filter16(std::uint8_t node) {
  const std::uint32_t id = std::uint32_t{node} << (kNodeShift + F16_STID_SHIFT);
  const std::uint32_t mask = (std::uint32_t{kMaxNode} << (kNodeShift + F16_STID_SHIFT)) | F16_IDE;
  return mask << 16 | id;
}

// The TIR word that sends `f` (TXRQ set): standard identifier, RTR for a remote frame.
constexpr std::uint32_t tir_of(const CanFrame& f) {
  return std::uint32_t{f.id} << IR_STID_SHIFT | (f.remote ? IR_RTR : 0u) | TIR_TXRQ;
}
// Data bytes 0..3 (`first` 0) or 4..7 (`first` 4) as one little-endian mailbox word.
constexpr std::uint32_t data_word(const CanFrame& f, unsigned first) {
  std::uint32_t w = 0;
  for (unsigned i = 0; i < 4; ++i) w |= std::uint32_t{f.data[first + i]} << (8 * i);
  return w;
}

// A receive mailbox as a frame: the standard identifier (RIR 31:21), RTR, the DLC clamped to 8
// (a DLC of 9..15 means 8 bytes), the first len data bytes (none for a remote frame, whose len
// is the requested length) and 0 in the rest.
constexpr CanFrame frame_of(std::uint32_t rir, std::uint32_t rdtr, std::uint32_t rdlr, std::uint32_t rdhr) {
  CanFrame f;
  f.id = static_cast<std::uint16_t>((rir >> IR_STID_SHIFT) & CanFrame::kMaxId);
  f.remote = (rir & IR_RTR) != 0;
  const std::uint32_t dlc = rdtr & DTR_DLC_MASK;
  f.len = static_cast<std::uint8_t>(dlc > 8 ? 8 : dlc);
  if (!f.remote) {
    for (unsigned i = 0; i < f.len; ++i) {
      f.data[i] = static_cast<std::uint8_t>((i < 4 ? rdlr : rdhr) >> (8 * (i % 4)));
    }
  }
  return f;
}

}  // namespace bxcan

// One bit: the sync quantum, segment 1 (propagation and phase 1; the sample point at its end),
// segment 2 (phase 2). A quantum is `prescaler` APB1 clocks.
struct BxcanBitTiming {
  std::uint16_t prescaler = 1;  // 1..1024
  std::uint8_t bs1 = 1;         // 1..16 quanta
  std::uint8_t bs2 = 1;         // 1..8 quanta
  std::uint8_t sjw = 1;         // 1..4 quanta, at most bs2: the resynchronisation jump width

  constexpr bool valid() const {
    return prescaler >= 1 && prescaler <= 1024 && bs1 >= 1 && bs1 <= 16 && bs2 >= 1 && bs2 <= 8 && sjw >= 1 &&
           sjw <= 4 && sjw <= bs2;
  }
  constexpr std::uint32_t quanta() const { return 1u + bs1 + bs2; }
  // The BTR value (without the test mode bits).
  constexpr std::uint32_t btr() const {
    return std::uint32_t{prescaler - 1u} << bxcan::BTR_BRP_SHIFT |
           std::uint32_t{bs1 - 1u} << bxcan::BTR_TS1_SHIFT | std::uint32_t{bs2 - 1u} << bxcan::BTR_TS2_SHIFT |
           std::uint32_t{sjw - 1u} << bxcan::BTR_SJW_SHIFT;
  }
  // Sample point in tenths of a percent of the bit, rounded down.
  constexpr std::uint32_t sample_point_permille() const { return 1000u * (1u + bs1) / quanta(); }
};

enum class BitTimingError : std::uint8_t {
  bit_rate_out_of_range,      // 0, or above CAN's 1 Mbit/s
  no_exact_timing,            // no prescaler and 8..25 quanta make the bit rate exactly
  sample_point_out_of_range,  // the exact timings' sample points all lie outside 75..90 %
};

// The sample point aimed at (CiA's 87.5 %) and the window a timing must fall in (CiA 301's
// table goes down to 75 % at 1 Mbit/s).
inline constexpr std::uint32_t kBxcanSamplePointPermille = 875;
inline constexpr std::uint32_t kBxcanMinSamplePointPermille = 750;
inline constexpr std::uint32_t kBxcanMaxSamplePointPermille = 900;
inline constexpr std::uint32_t kBxcanMaxBitRate = 1'000'000;

// The bit timing making exactly `bit_rate` from `apb1_hz`, with the sample point nearest 87.5 %:
// over every bit length of 8..25 quanta whose prescaler divides exactly, and every split with
// segment 2 of at least 2 quanta (ISO 11898-1's phase segment 2 floor, the information
// processing time); ties go to more quanta per bit (finer resynchronisation), then to the
// earlier sample point. The jump width is min(segment 2, 4), the most the standard allows.
constexpr Expected<BxcanBitTiming, BitTimingError> bxcan_bit_timing(std::uint32_t apb1_hz,
                                                                    std::uint32_t bit_rate) {
  using R = Expected<BxcanBitTiming, BitTimingError>;
  if (bit_rate == 0 || bit_rate > kBxcanMaxBitRate || apb1_hz == 0) {
    return R::failure(BitTimingError::bit_rate_out_of_range);
  }
  bool exact = false;
  bool found = false;
  BxcanBitTiming best{};
  // A sample point after `before` of `n` quanta is |1000 before - 875 n| / 1000 n from 87.5 %:
  // the numerators are compared across bit lengths by cross-multiplying with the other's n.
  std::uint32_t best_error = 0;
  std::uint32_t best_n = 1;
  for (std::uint32_t n = 25; n >= 8; --n) {
    const std::uint32_t per_prescaler = bit_rate * n;  // at most 25 M: no overflow
    if (apb1_hz % per_prescaler != 0) continue;
    const std::uint32_t prescaler = apb1_hz / per_prescaler;
    if (prescaler < 1 || prescaler > 1024) continue;
    exact = true;
    for (std::uint32_t bs1 = 1; bs1 <= 16; ++bs1) {
      if (1 + bs1 + 2 > n) break;  // segment 2 of 2 quanta at least
      const std::uint32_t bs2 = n - 1 - bs1;
      if (bs2 > 8) continue;
      const std::uint32_t sample = 1000u * (1 + bs1) / n;
      if (sample < kBxcanMinSamplePointPermille || sample > kBxcanMaxSamplePointPermille) continue;
      const std::uint32_t before = 1000u * (1 + bs1);
      const std::uint32_t target = kBxcanSamplePointPermille * n;
      const std::uint32_t error = before > target ? before - target : target - before;
      if (!found || error * best_n < best_error * n) {
        found = true;
        best_error = error;
        best_n = n;
        best.prescaler = static_cast<std::uint16_t>(prescaler);
        best.bs1 = static_cast<std::uint8_t>(bs1);
        best.bs2 = static_cast<std::uint8_t>(bs2);
        best.sjw = static_cast<std::uint8_t>(bs2 < 4 ? bs2 : 4);
      }
    }
  }
  if (!exact) return R::failure(BitTimingError::no_exact_timing);
  if (!found) return R::failure(BitTimingError::sample_point_out_of_range);
  return best;
}

// Bring-up modes (BTR LBKM / SILM): loopback receives its own frames (through the filters) and
// ignores the acknowledge; silent only listens; both together need no bus at all.
enum class BxcanMode : std::uint8_t { normal, loopback, silent, silent_loopback };

// Reads of MSR per mode change: each crosses the APB1 bridge, so 100,000 take 10 ms or more at
// 72 MHz. Entering initialization waits for the frame on the bus to end (about 1 ms at 125
// kbit/s), leaving it for 11 recessive bits (88 us), which a bus stuck dominant never gives.
inline constexpr std::uint32_t kBxcanModePolls = 100'000;

struct BxcanConfig {
  BxcanBitTiming timing;  // from bxcan_bit_timing(), at compile time
  std::uint8_t node = 1;  // 1..63: the filters pass node << 5 | any command, and node 0's
  BxcanMode mode = BxcanMode::normal;
  bool error_interrupt = false;  // the SCE line on error passive and bus-off (on_error_interrupt)
  std::uint32_t max_polls = kBxcanModePolls;  // for each of the two mode changes
};

enum class [[nodiscard]] BxcanStatus : std::uint8_t{
    ok,
    bad_config,    // timing fields outside BTR's ranges, or node outside 1..63: nothing written
    no_init_ack,   // INAK never set (the controller unclocked, or QEMU, which reads 0)
    no_leave_ack,  // INAK never cleared: no 11 recessive bits seen (no transceiver, bus dominant);
                   // the request stays, the controller joins the bus once it sees them
};

constexpr const char* to_string(BxcanStatus s) {
  switch (s) {
    case BxcanStatus::ok: return "ok";
    case BxcanStatus::bad_config: return "bad configuration";
    case BxcanStatus::no_init_ack: return "no initialization acknowledge";
    case BxcanStatus::no_leave_ack: return "did not leave initialization (bus never idle)";
  }
  return "unknown";
}

// The board's register access: Access::regs() is the register block (block_at at the base), or
// for a host test anything with the same members.
template <std::uintptr_t Base>
struct BxcanAt {
  static bxcan::Registers& regs() noexcept { return block_at<bxcan::Registers>(Base); }
};
using Can1Registers = BxcanAt<bxcan::CAN1_BASE>;

template <class Access>
class Bxcan {
 public:
  // Initialization mode (out of sleep), the controller's options (automatic bus-off recovery,
  // automatic wake-up, retransmission, transmit in request order, a full FIFO keeps the newest),
  // the bit timing and test mode, filter bank 0 (two 16-bit mask filters: the node's identifiers
  // and the broadcast's, standard data and remote frames, into FIFO0; every other CAN1 bank off,
  // so everything else is dropped in hardware), the FIFO0 message-pending interrupt (and the
  // error ones on request), then normal mode. Each mode change is waited for at most
  // config.max_polls reads of MSR.
  BxcanStatus init(const BxcanConfig& config) noexcept {
    namespace b = bxcan;
    polls_ = 0;
    if (!config.timing.valid() || config.node < 1 || config.node > b::kMaxNode) {
      return BxcanStatus::bad_config;
    }
    auto& r = Access::regs();

    r.MCR = (r.MCR & ~b::MCR_SLEEP) | b::MCR_INRQ;
    if (!wait_msr(b::MSR_INAK | b::MSR_SLAK, b::MSR_INAK, config.max_polls)) return BxcanStatus::no_init_ack;

    // DBF keeps its reset value (frozen while the core is halted by a debugger).
    r.MCR = (r.MCR & ~(b::MCR_SLEEP | b::MCR_TTCM | b::MCR_NART | b::MCR_RFLM)) | b::MCR_INRQ | b::MCR_ABOM |
            b::MCR_AWUM | b::MCR_TXFP;
    std::uint32_t btr = config.timing.btr();
    if (config.mode == BxcanMode::loopback || config.mode == BxcanMode::silent_loopback) btr |= b::BTR_LBKM;
    if (config.mode == BxcanMode::silent || config.mode == BxcanMode::silent_loopback) btr |= b::BTR_SILM;
    r.BTR = btr;

    // Filters: FINIT makes the mode, scale and assignment registers writable (CAN2SB kept).
    r.FMR = r.FMR | b::FMR_FINIT;
    r.FA1R = r.FA1R & ~b::kCan1BanksMask;
    r.FM1R = r.FM1R & ~1u;    // bank 0: identifier mask mode
    r.FS1R = r.FS1R & ~1u;    // two 16-bit filters
    r.FFA1R = r.FFA1R & ~1u;  // into FIFO0
    r.FB[0].FR1 = b::node_filter16(config.node);
    r.FB[0].FR2 = b::node_filter16(0);
    r.FA1R = (r.FA1R & ~b::kCan1BanksMask) | 1u;
    r.FMR = r.FMR & ~b::FMR_FINIT;

    r.IER = b::IER_FMPIE0 | (config.error_interrupt ? b::IER_ERRIE | b::IER_EPVIE | b::IER_BOFIE : 0u);

    r.MCR = r.MCR & ~b::MCR_INRQ;
    if (!wait_msr(b::MSR_INAK, 0, config.max_polls)) return BxcanStatus::no_leave_ack;
    return BxcanStatus::ok;
  }

  // From the RX0 interrupt: every frame FIFO0 holds, oldest first, to sink(const CanFrame&),
  // each mailbox released before the sink runs; an overrun flag found set is counted and
  // cleared. Returns the frames handed on.
  template <class Sink>
  std::uint32_t on_rx_interrupt(Sink&& sink) noexcept {
    std::uint32_t n = 0;
    CanFrame f;
    while (take(f)) {
      sink(static_cast<const CanFrame&>(f));
      ++n;
    }
    return n;
  }

  // From the SCE interrupt (with error_interrupt): clears its flag, counts an entry into
  // bus-off, returns the state now.
  CanBusState on_error_interrupt() noexcept {
    auto& r = Access::regs();
    r.MSR = bxcan::MSR_ERRI;  // write 1 to clear (WKUI, SLAKI get 0: kept; INAK, SLAK read-only)
    const CanBusState s = bus_state();
    if (s == CanBusState::bus_off && last_error_state_ != CanBusState::bus_off) {
      bus_off_events_.store(bus_off_events_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    }
    last_error_state_ = s;
    return s;
  }

  // Queues `f` in a free transmit mailbox (the lowest-numbered free one; TXFP sends them in
  // request order). False, nothing queued, when all three are pending, when the controller is
  // bus-off, or when `f` is no classic standard frame (id above 0x7FF, len above 8).
  bool try_send(const CanFrame& f) noexcept {
    if (f.id > CanFrame::kMaxId || f.len > 8) return false;
    auto& r = Access::regs();
    if ((r.ESR & bxcan::ESR_BOFF) != 0) return false;
    const std::uint32_t empty = (r.TSR & bxcan::TSR_TME_MASK) >> bxcan::TSR_TME_SHIFT;
    if (empty == 0) return false;
    const unsigned m = (empty & 1u) != 0 ? 0 : (empty & 2u) != 0 ? 1 : 2;
    auto& box = r.TX[m];
    box.TDTR = f.len;
    box.TDLR = f.remote ? 0u : bxcan::data_word(f, 0);
    box.TDHR = f.remote ? 0u : bxcan::data_word(f, 4);
    box.TIR = bxcan::tir_of(f);  // last: TXRQ hands the mailbox to the controller
    return true;
  }

  // Polled alternative to on_rx_interrupt(): the oldest frame of FIFO0, if any.
  bool try_receive(CanFrame& out) noexcept { return take(out); }

  // From ESR: bus-off, error passive, else active (the warning level counts as active).
  CanBusState bus_state() const noexcept {
    const std::uint32_t esr = Access::regs().ESR;
    if ((esr & bxcan::ESR_BOFF) != 0) return CanBusState::bus_off;
    if ((esr & bxcan::ESR_EPVF) != 0) return CanBusState::passive;
    return CanBusState::active;
  }
  std::uint8_t transmit_error_count() const noexcept {
    return static_cast<std::uint8_t>(Access::regs().ESR >> bxcan::ESR_TEC_SHIFT);
  }
  std::uint8_t receive_error_count() const noexcept {
    return static_cast<std::uint8_t>(Access::regs().ESR >> bxcan::ESR_REC_SHIFT);
  }
  // Times FIFO0's overrun flag was found set (each time one or more frames were lost).
  std::uint32_t fifo_overruns() const noexcept { return overruns_.load(std::memory_order_relaxed); }
  // Entries into bus-off seen by on_error_interrupt().
  std::uint32_t bus_off_events() const noexcept { return bus_off_events_.load(std::memory_order_relaxed); }
  // MSR reads the last init() made waiting for the mode changes.
  std::uint32_t init_polls() const noexcept { return polls_; }

 private:
  // Polls MSR until (MSR & mask) == want, at most max_polls times (boards/common/bounded_wait).
  bool wait_msr(std::uint32_t mask, std::uint32_t want, std::uint32_t max_polls) noexcept {
    auto& r = Access::regs();
    for (std::uint32_t i = 0; i < max_polls; ++i) {
      ++polls_;
      if ((r.MSR & mask) == want) return true;
    }
    return false;
  }

  // Reads FIFO0's oldest frame into `out` and releases its mailbox; false when FIFO0 is empty.
  // An extended frame (the filters pass none) is released and skipped.
  bool take(CanFrame& out) noexcept {
    auto& r = Access::regs();
    for (;;) {
      const std::uint32_t rf = r.RF0R;
      if ((rf & bxcan::RF0R_FOVR0) != 0) {
        r.RF0R = bxcan::RF0R_FOVR0;  // a plain write: RF0R's flags clear on 1, RFOM0 acts on 1
        overruns_.store(overruns_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
      }
      if ((rf & bxcan::RF0R_FMP0_MASK) == 0) return false;
      auto& box = r.RX[0];
      const std::uint32_t rir = box.RIR;
      const std::uint32_t rdtr = box.RDTR;
      const std::uint32_t rdlr = box.RDLR;
      const std::uint32_t rdhr = box.RDHR;
      r.RF0R = bxcan::RF0R_RFOM0;
      if ((rir & bxcan::IR_IDE) != 0) continue;
      out = bxcan::frame_of(rir, rdtr, rdlr, rdhr);
      return true;
    }
  }

  std::atomic<std::uint32_t> overruns_{0};
  std::atomic<std::uint32_t> bus_off_events_{0};
  CanBusState last_error_state_ = CanBusState::active;
  std::uint32_t polls_ = 0;
};

static_assert(CanPort<Bxcan<Can1Registers>>);

}  // namespace ldm::hal::stm32
