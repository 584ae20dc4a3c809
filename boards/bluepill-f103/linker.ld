/* Blue Pill, STM32F103C8: 64 KiB flash, 20 KiB SRAM (RM0008, DS5319). */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 64K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 20K
}
__stack_min = 2K;
INCLUDE sections.ld
