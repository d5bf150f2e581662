/* nRF52840 with Adafruit's UF2 bootloader: MBR and SoftDevice area below
   0x26000, the image from there, the settings map at 0xF0000..0xF4000
   (src/store.rs), the bootloader from 0xF4000. */
MEMORY
{
  FLASH : ORIGIN = 0x00026000, LENGTH = 0xF0000 - 0x26000
  RAM : ORIGIN = 0x20000000, LENGTH = 256K
}
