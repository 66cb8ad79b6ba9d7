/* Memory of QEMU's `mps2-an500` machine (ARM AN500: Cortex-M7 on an MPS2 board), as
   `info mtree` in the QEMU 7.2 monitor lists it:

     0x0000_0000  4 MiB  ZBT SSRAM1    code; QEMU's -kernel loads the ELF here (our "flash")
     0x2000_0000  4 MiB  ZBT SSRAM2/3  data RAM
     0x6000_0000 16 MiB  PSRAM         external RAM

   Only the first 1 MiB of SSRAM2/3 is declared as RAM: every static of the firmware
   (the whole Compact pipeline state among them) and the stack must fit in it, so the
   linker itself proves the 1 MiB goal, and the firmware measures the stack's high-water
   mark inside it at run time. The input frame buffer is not pipeline state: it lives in
   PSRAM, as a camera's frame buffer would live in external SDRAM on a real board. */
MEMORY
{
  FLASH  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM    : ORIGIN = 0x20000000, LENGTH = 1M
  EXTRAM : ORIGIN = 0x60000000, LENGTH = 16M
}

/* Never loaded, never zeroed: only `MaybeUninit` statics may be placed here. */
SECTIONS
{
  .extram (NOLOAD) : ALIGN(4)
  {
    *(.extram .extram.*);
  } > EXTRAM
} INSERT BEFORE .got;
