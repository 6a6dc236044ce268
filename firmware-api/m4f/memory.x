/* MPS2-AN386 (Cortex-M4F) and MPS2-AN385 (Cortex-M3) as QEMU models them: 4 MiB of code memory at 0, 4 MiB of SRAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
