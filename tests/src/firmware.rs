//! The firmware workspace as the tests see it: where it is, and its QEMU image built once per
//! test process.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// `firmware/`, the board's own Cargo workspace.
pub fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware")
}

/// Builds both firmware binaries (release) once per test process and returns the QEMU image.
///
/// # Panics
/// If cargo cannot run or the build fails (a test precondition).
pub fn qemu_image() -> &'static Path {
    static IMAGE: OnceLock<PathBuf> = OnceLock::new();
    IMAGE.get_or_init(|| {
        let dir = firmware_dir();
        build_firmware(&dir.join("target"), None);
        dir.join("target/thumbv7em-none-eabihf/release/qemu")
    })
}

/// `cargo build --release --locked` of both firmware binaries into `target_dir`, with the
/// linear law's constants from `controller` (a file written by `fgmpc codegen --config`; the
/// committed `src/generated/quadrotor.rs` if `None`): the build's `FGMPC_CONTROLLER`.
///
/// # Panics
/// If cargo cannot run or the build fails (a test precondition).
pub fn build_firmware(target_dir: &Path, controller: Option<&Path>) {
    build_firmware_with(target_dir, controller, None);
}

/// [`build_firmware`] with the fuzzy pH law's constants from `ph` too (a `ph_config.rs`
/// written by `fgmpc codegen --config` of a fuzzy pH file; the committed `src/generated/ph.rs`
/// if `None`): the build's `FGMPC_PH_CONTROLLER`.
///
/// # Panics
/// As [`build_firmware`].
pub fn build_firmware_with(target_dir: &Path, controller: Option<&Path>, ph: Option<&Path>) {
    // Cargo reads .cargo/config.toml (target, rustflags, linker script) from the current
    // directory, so the build must run inside firmware/ with its own target directory.
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = Command::new(cargo);
    build
        .args(["build", "--release", "--locked"])
        .current_dir(firmware_dir())
        .env("CARGO_TARGET_DIR", target_dir)
        // Flags from the environment would replace the config's (-Tlink.x, target-cpu).
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET");
    match controller {
        Some(file) => build.env("FGMPC_CONTROLLER", file),
        None => build.env_remove("FGMPC_CONTROLLER"),
    };
    match ph {
        Some(file) => build.env("FGMPC_PH_CONTROLLER", file),
        None => build.env_remove("FGMPC_PH_CONTROLLER"),
    };
    let status = build.status().expect("run cargo in firmware/");
    assert!(
        status.success(),
        "firmware build failed (FGMPC_CONTROLLER={controller:?}, FGMPC_PH_CONTROLLER={ph:?})"
    );
}

/// Set to `1` to skip the tests that boot the firmware on QEMU (a machine that cannot have
/// `qemu-system-arm`); nothing else skips them.
pub const SKIP_QEMU_VAR: &str = "FGMPC_SKIP_QEMU";

/// Whether a QEMU test should run: `true` if `qemu-system-arm` runs; `false` (after saying so on
/// stderr) if `FGMPC_SKIP_QEMU=1`. Use it through [`require_qemu!`](crate::require_qemu).
///
/// # Panics
/// If `qemu-system-arm` does not run and the variable is not set: a missing tool fails the test
/// with the install line instead of letting it pass without having run.
pub fn qemu_or_skip() -> bool {
    if std::env::var_os(SKIP_QEMU_VAR).is_some_and(|v| v == "1") {
        let test = std::thread::current()
            .name()
            .unwrap_or("this test")
            .to_string();
        // Straight to the stderr handle: libtest captures eprintln! of passing tests, and a
        // skip must be seen.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED {test}: {SKIP_QEMU_VAR}=1 is set, so the firmware is not booted on QEMU"
        );
        return false;
    }
    match Command::new("qemu-system-arm").arg("--version").output() {
        Ok(out) if out.status.success() => true,
        Ok(out) => panic!(
            "qemu-system-arm --version failed ({}): {}\n(set {SKIP_QEMU_VAR}=1 to skip the QEMU \
             tests)",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ),
        Err(e) => panic!(
            "qemu-system-arm not found ({e}): install it with `apt-get install qemu-system-arm` \
             (./run-tests does), or set {SKIP_QEMU_VAR}=1 to skip the QEMU tests"
        ),
    }
}

/// First line of a QEMU test: returns from it if [`qemu_or_skip`] says skip, panics if QEMU is
/// missing.
#[macro_export]
macro_rules! require_qemu {
    () => {
        if !$crate::firmware::qemu_or_skip() {
            return;
        }
    };
}

/// Flash and static RAM of a firmware ELF, by `firmware/memory-report.sh`'s rule: flash = every
/// allocated section with contents, static RAM = every allocated writable section (`.data`,
/// `.bss`; the stack comes on top).
///
/// # Panics
/// If the file cannot be read or is not a little-endian ELF32 file.
pub fn image_memory(elf: &Path) -> (u64, u64) {
    const SHF_WRITE: u32 = 0x1;
    const SHF_ALLOC: u32 = 0x2;
    const SHT_NOBITS: u32 = 8;
    let data = std::fs::read(elf).unwrap_or_else(|e| panic!("{}: {e}", elf.display()));
    assert!(
        data.starts_with(b"\x7fELF") && data[4] == 1 && data[5] == 1,
        "{}: not a little-endian ELF32 file",
        elf.display()
    );
    let u32_at = |at: usize| u32::from_le_bytes(data[at..at + 4].try_into().unwrap());
    let u16_at = |at: usize| u16::from_le_bytes(data[at..at + 2].try_into().unwrap());
    let (shoff, shentsize, shnum) = (
        u32_at(0x20) as usize,
        usize::from(u16_at(0x2E)),
        usize::from(u16_at(0x30)),
    );
    let (mut flash, mut ram) = (0u64, 0u64);
    for i in 0..shnum {
        let h = shoff + i * shentsize;
        let (kind, flags, size) = (u32_at(h + 4), u32_at(h + 8), u64::from(u32_at(h + 20)));
        if flags & SHF_ALLOC == 0 || size == 0 {
            continue;
        }
        if kind != SHT_NOBITS {
            flash += size;
        }
        if flags & SHF_WRITE != 0 {
            ram += size;
        }
    }
    (flash, ram)
}
