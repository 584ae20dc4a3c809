// ldm-bluepill-f103-idle: clocks up, bridge off, watchdog fed forever. The smallest useful
// image: it proves the board boots safe, and it is the size baseline for the application.
#include "board.hpp"

int main() {
  (void)ldm::board::init_clocks();
  (void)ldm::board::bridge();
  ldm::board::Watchdog& watchdog = ldm::board::watchdog();
  watchdog.start();
  for (;;) watchdog.feed();
}
