/* Netduino Plus 2, STM32F405RG: 1 MiB flash, 128 KiB SRAM at 0x20000000 (the 64 KiB CCM RAM at
   0x10000000 is left unused). QEMU's netduinoplus2 maps the same. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}
__stack_min = 4K;
INCLUDE sections.ld
