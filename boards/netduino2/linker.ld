/* Netduino 2, STM32F205RF: 768 KiB flash, 128 KiB SRAM (SRAM1 + SRAM2, contiguous). QEMU's
   netduino2 maps 1 MiB of flash and 128 KiB of SRAM, so the same image runs on both. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 768K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}
__stack_min = 4K;
INCLUDE sections.ld
