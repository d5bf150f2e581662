/* A Cortex-M4F part with 1 MiB flash and 256 KiB RAM (nRF52840 layout,
   no radio stack reserved), for the footprint example. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 256K
}
