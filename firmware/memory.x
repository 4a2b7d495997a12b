/* Stellaris LM4F120H5QR (TM4C123GH6PM family). QEMU mps2-an386 runs the same image: its code
   RAM at 0x0 and SRAM at 0x2000_0000 are larger, so QEMU cannot catch overflows past these sizes;
   the linker (and memory-report.sh) does. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 32K
}
