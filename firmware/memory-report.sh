#!/bin/sh
# Flash and RAM of the firmware images from their ELF section headers, against the LM4F120's
# 256 KB flash and 32 KB SRAM (memory.x).
#   flash = every allocated section with contents (.vector_table, .text, .rodata, .data's image)
#   RAM   = every allocated writable section (.data, .bss, .uninit) + the stack reserve
# The stack reserve is a budget (STACK_RESERVE bytes, default 8192), not a measurement: the QEMU
# binary prints its measured stack high-water mark, which must stay below it.
# Usage: ./memory-report.sh [ELF ...]   (default: both release images; build them first with
#        `cargo build --release` in this directory)
set -eu
cd "$(dirname "$0")"
[ $# -gt 0 ] || set -- target/thumbv7em-none-eabihf/release/lm4f120 target/thumbv7em-none-eabihf/release/qemu
exec python3 - "${STACK_RESERVE:-8192}" "$@" <<'PY'
import struct, sys

FLASH, RAM = 256 * 1024, 32 * 1024
SHF_WRITE, SHF_ALLOC, SHT_NOBITS = 0x1, 0x2, 8

def sections(path):
    data = open(path, "rb").read()
    if data[:4] != b"\x7fELF" or data[4] != 1 or data[5] != 1:
        sys.exit(f"{path}: not a little-endian ELF32 file")
    shoff, = struct.unpack_from("<I", data, 0x20)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x2E)
    hdrs = [struct.unpack_from("<IIIIII", data, shoff + i * shentsize) for i in range(shnum)]
    strtab = hdrs[shstrndx][4]
    for name, typ, flags, addr, off, size in hdrs:
        end = data.index(b"\0", strtab + name)
        yield data[strtab + name:end].decode(), typ, flags, addr, size

stack = int(sys.argv[1])
status = 0
for path in sys.argv[2:]:
    flash = ram = 0
    parts = []
    for name, typ, flags, addr, size in sections(path):
        if not flags & SHF_ALLOC or size == 0:
            continue
        if typ != SHT_NOBITS:
            flash += size
        if flags & SHF_WRITE:
            ram += size
        parts.append(f"{name} {size}")
    ram_total = ram + stack
    print(f"{path}: {', '.join(parts)}")
    for what, used, cap in (("flash", flash, FLASH), ("RAM", ram_total, RAM)):
        note = f" (static {ram} + stack reserve {stack})" if what == "RAM" else ""
        print(f"  {what:5} {used:7} B of {cap} B = {100 * used / cap:5.1f} % "
              f"(headroom {100 * (cap - used) / cap:5.1f} %){note}")
        if used > cap:
            status = 1
sys.exit(status)
PY
