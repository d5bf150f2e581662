/* QEMU mps2-an386 (Cortex-M4F): 4 MiB of SSRAM1 at 0 holds the image (as
   flash), 4 MiB of SSRAM2/3 at 0x20000000 the RAM. cortex-m-rt's `.uninit`
   section (after .bss, neither zeroed nor loaded) holds what survives a
   system reset (src/noinit.rs). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4096K
  RAM   : ORIGIN = 0x20000000, LENGTH = 4096K
}
