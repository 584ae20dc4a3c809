// Netduino Plus 2 clock tree: 25 MHz HSE / 25 * 336 / 2 -> SYSCLK 168 MHz (48 MHz USB from /7);
// AHB 168, APB1 42, APB2 84 MHz (their maxima); RM0090 flash latency: 5 wait states for
// 150..168 MHz at 2.7..3.6 V (the regulator already runs in scale 1, PWR_CR.VOS's reset value).
#include "../common/clock_f2f4.hpp"
#include "board.hpp"

namespace ldm::board {

static_assert(kHseHz / 25 * 336 / 2 == kCoreHz);

ClockReport init_clocks() noexcept { return init_clocks_f2f4(F2F4Pll{25, 336, 2, 7}, 5); }

}  // namespace ldm::board
