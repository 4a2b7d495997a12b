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
