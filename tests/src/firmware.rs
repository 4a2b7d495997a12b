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
        // Cargo reads .cargo/config.toml (target, rustflags, linker script) from the current
        // directory, so the build must run inside firmware/ with its own target directory.
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .args(["build", "--release", "--locked"])
            .current_dir(&dir)
            .env("CARGO_TARGET_DIR", dir.join("target"))
            // Flags from the environment would replace the config's (-Tlink.x, target-cpu).
            .env_remove("RUSTFLAGS")
            .env_remove("CARGO_ENCODED_RUSTFLAGS")
            .env_remove("CARGO_BUILD_RUSTFLAGS")
            .env_remove("CARGO_BUILD_TARGET")
            .status()
            .expect("run cargo in firmware/");
        assert!(status.success(), "firmware build failed");
        dir.join("target/thumbv7em-none-eabihf/release/qemu")
    })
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
