#!/bin/sh
# Flash and RAM of the firmware images from their ELF section headers, against the LM4F120's
# 256 KB flash and 32 KB SRAM (memory.x).
#   flash = every allocated section with contents (.vector_table, .text, .rodata, .data's image)
#   RAM   = every allocated writable section (.data, .bss, .uninit) + the stack reserve
# The stack reserve is a budget (STACK_RESERVE bytes, default 16384), not a measurement: the QEMU
# binary's `bench` mode prints the measured stack high-water mark of the link application with
# both controllers (figure in firmware/README.md), which must stay below it. The controllers' RAM (state and
# workspace) lives in that stack frame; their constants are `static`s in .rodata (flash), listed
# per controller from the ELF symbol table next to the paper's eq. 30–32 (quadrotor H, K, L) and
# eq. 48 (fuzzy pH) figures for the same dimensions. The linear law's generated file is
# src/generated/quadrotor.rs, or the one FGMPC_CONTROLLER names (as for `cargo build`); the pH
# law's src/generated/ph.rs, or the one FGMPC_PH_CONTROLLER names.
# Checks (exit 1 if broken): flash ≤ 256 KB and RAM ≤ 32 KB, each with ≥ 25 % headroom.
# Usage: ./memory-report.sh [ELF ...]   (default: both release images; build them first with
#        `cargo build --release` in this directory)
set -eu
cd "$(dirname "$0")"
[ $# -gt 0 ] || set -- target/thumbv7em-none-eabihf/release/lm4f120 target/thumbv7em-none-eabihf/release/qemu
exec python3 - "${STACK_RESERVE:-16384}" "$@" <<'PY'
import os, re, struct, sys

FLASH, RAM = 256 * 1024, 32 * 1024
SHF_WRITE, SHF_ALLOC, SHT_NOBITS = 0x1, 0x2, 8

def consts(path):
    return {m[0]: int(m[1]) for m in re.findall(r"pub const (\w+): usize = (\d+);", open(path).read())}

def symbols(path):
    """(name, size) of every object symbol (STT_OBJECT) in the ELF's .symtab."""
    data = open(path, "rb").read()
    shoff, = struct.unpack_from("<I", data, 0x20)
    shentsize, shnum, _ = struct.unpack_from("<HHH", data, 0x2E)
    hdrs = [struct.unpack_from("<IIIIIIIIII", data, shoff + i * shentsize) for i in range(shnum)]
    for h in hdrs:
        if h[1] != 2:  # SHT_SYMTAB
            continue
        strtab = hdrs[h[6]][4]
        for off in range(h[4], h[4] + h[5], 16):
            name, value, size, info, _, _ = struct.unpack_from("<IIIBBH", data, off)
            if info & 0xF == 1 and size:
                end = data.index(b"\0", strtab + name)
                yield data[strtab + name:end].decode(errors="replace"), size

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
        if used > 0.75 * cap:
            print(f"  FAILED: {what} headroom below 25 %")
            status = 1
    syms = list(symbols(path))
    linear_file = os.environ.get("FGMPC_CONTROLLER") or "src/generated/quadrotor.rs"
    ph_file = os.environ.get("FGMPC_PH_CONTROLLER") or "src/generated/ph.rs"
    for module, path, paper in (("linear", linear_file, "eq. 30-32"), ("ph", ph_file, "eq. 48")):
        c = consts(path)
        tag = f"9generated{len(module)}{module}"
        size = sum(s for n, s in syms if tag in n)
        count = sum(1 for n, _ in syms if tag in n)
        nb, nx, nu, ny, np_, nc = 4, c["NX"], c["NU"], c["NY"], c["NP"], c["NC"]
        if module == "linear":
            ns = nx + ny  # augmented state (method §2.1)
            h, k, l = nu * nu * nc * nc * nb, ns * ny * np_ * nb, nu * ny * np_ * nc * nb
            ref = f"H {h} + K {k} + L {l} = {h + k + l} B"
            name = re.search(r'pub const NAME: &str = "(\w+)";', open(path).read())
            label = name[1] if name else module
        else:
            ns, m = nx, c["MODELS"]
            ref = f"m·nb·Np·no·(Np·no + ns + Nc·ni) = {m * nb * np_ * ny * (np_ * ny + nx + nc * nu)} B"
            label = module
        print(f"  {label:9} constants in flash: {size:6} B in {count} statics;  paper {paper} (f32): {ref}")
sys.exit(status)
PY
