// Netduino 2 clock tree: 25 MHz HSE / 25 * 240 / 2 -> SYSCLK 120 MHz (48 MHz USB from /5);
// AHB 120, APB1 30, APB2 60 MHz (their maxima); RM0033 flash latency: 3 wait states for
// 90..120 MHz at 2.7..3.6 V.
#include "../common/clock_f2f4.hpp"
#include "board.hpp"

namespace ldm::board {

static_assert(kHseHz / 25 * 240 / 2 == kCoreHz);

ClockReport init_clocks() noexcept { return init_clocks_f2f4(F2F4Pll{25, 240, 2, 5}, 3); }

}  // namespace ldm::board
