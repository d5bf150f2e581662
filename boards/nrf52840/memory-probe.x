/* nRF52840 without a bootloader (flashed by a debug probe): the image
   from 0, the settings map at 0xF0000..0xF4000 (src/store.rs) kept out of
   it, the UF2 bootloader's pages from 0xF4000 left alone. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 0xF0000
  RAM : ORIGIN = 0x20000000, LENGTH = 256K
}
