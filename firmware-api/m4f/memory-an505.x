/* MPS2-AN505 (Cortex-M33) as QEMU models it. The core resets in the Secure state, so the image
   lives in the Secure aliases: 4 MiB of SSRAM1 (code) at 0x10000000, and SSRAM2 + SSRAM3 (2 MiB
   each, contiguous) at 0x38000000 for data and stack. */
MEMORY
{
  FLASH : ORIGIN = 0x10000000, LENGTH = 4M
  RAM   : ORIGIN = 0x38000000, LENGTH = 4M
}
