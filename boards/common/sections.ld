/* Output sections shared by every board. The board's linker.ld defines MEMORY (FLASH, RAM) and
   __stack_min (the stack the program must keep free above .bss), then INCLUDEs this file. */
ENTRY(Reset_Handler)

SECTIONS
{
  /* The vector table first: the core fetches SP and PC from the start of flash at reset. */
  .isr_vector ORIGIN(FLASH) :
  {
    KEEP(*(.isr_vector))
  } > FLASH

  .text : ALIGN(4)
  {
    *(.text .text.*)
    *(.rodata .rodata.*)
    KEEP(*(.init))
    KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH

  /* libgcc's helpers carry unwind tables even though firmware code is built without exceptions. */
  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

  .preinit_array : ALIGN(4)
  {
    __preinit_array_start = .;
    KEEP(*(.preinit_array))
    __preinit_array_end = .;
  } > FLASH
  .init_array : ALIGN(4)
  {
    __init_array_start = .;
    KEEP(*(SORT(.init_array.*)))
    KEEP(*(.init_array))
    __init_array_end = .;
  } > FLASH

  /* Initialised data: runs in RAM, stored in flash; Reset_Handler copies it. */
  .data : ALIGN(4)
  {
    _sdata = .;
    *(.data .data.*)
    . = ALIGN(4);
    _edata = .;
  } > RAM AT > FLASH
  _sidata = LOADADDR(.data);

  .bss (NOLOAD) : ALIGN(4)
  {
    _sbss = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(4);
    _ebss = .;
  } > RAM

  /* Kept across resets: Reset_Handler neither copies nor zeroes it (the fault handler's record
     for the next boot, boards/common/fault_record.hpp). */
  .noinit (NOLOAD) : ALIGN(4)
  {
    *(.noinit .noinit.*)
    . = ALIGN(4);
    _enoinit = .;
  } > RAM

  /* The main stack grows down from the top of RAM. */
  _estack = ORIGIN(RAM) + LENGTH(RAM);
  /* Only so an image that pulls in malloc links and fails the symbol check with a clear message. */
  PROVIDE(end = _enoinit);
  ASSERT(_enoinit + __stack_min <= _estack, "RAM overflow: data + bss + noinit leave less than __stack_min for the stack")
}
