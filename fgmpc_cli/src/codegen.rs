//! `fgmpc codegen`: which controller to generate and where the file goes. The rendering itself
//! (and the check that a linear controller fits the board) is [`mpc_core::design::codegen`].

use anyhow::{bail, Context, Result};
use mpc_core::design::codegen::{render, Target};
use mpc_core::design::ControllerSpec;
use mpc_core::plant::PlantKind;
use std::path::{Path, PathBuf};

/// Where the firmware keeps its generated constants, relative to the repository root.
pub const FIRMWARE_GENERATED_DIR: &str = "firmware/src/generated";

/// The controller a target is generated from: the default of the target, or a YAML file
/// (a `ControllerConfig` for `quadrotor` and `linear`, a fuzzy pH file for `ph`).
///
/// # Errors
/// The file cannot be read or parsed, it is the other kind of controller, or `linear` has no
/// file (a linear model only comes from a configuration).
pub fn load_config(target: Target, config: Option<&Path>) -> Result<ControllerSpec> {
    let Some(path) = config else {
        return Ok(ControllerSpec::default_for(match target {
            Target::Quadrotor => PlantKind::Quadrotor,
            Target::Ph | Target::PhConfig => PlantKind::Ph,
            Target::Linear => bail!("`linear` needs --config FILE (the model is in the file)"),
        }));
    };
    let spec = read_config(path)?;
    if !target.holds(&spec) {
        match target {
            Target::Quadrotor | Target::Linear => bail!(
                "--config {}: a fuzzy pH configuration; generate it with `fgmpc codegen ph`",
                path.display()
            ),
            Target::Ph | Target::PhConfig => bail!(
                "--config {}: a linear controller configuration; `fgmpc codegen ph` needs a \
                 fuzzy pH file (top-level `fuzzy:` key)",
                path.display()
            ),
        }
    }
    Ok(spec)
}

/// A configuration file's controller and the target it goes to ([`Target::of`]: `linear.rs`
/// for a linear MPC, `ph_config.rs` for the fuzzy pH MPC, e.g. one with input-rate bounds):
/// `fgmpc codegen --config FILE`.
///
/// # Errors
/// The file cannot be read or parsed.
pub fn load_file(path: &Path) -> Result<(Target, ControllerSpec)> {
    let spec = read_config(path)?;
    Ok((Target::of(&spec), spec))
}

fn read_config(path: &Path) -> Result<ControllerSpec> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--config: reading {}", path.display()))?;
    Ok(ControllerSpec::from_yaml(
        &text,
        &path.display().to_string(),
    )?)
}

/// Renders `spec` into `out_dir` as `target`'s file. Returns the path and whether its content
/// changed.
///
/// # Errors
/// As [`render`] (a linear controller that does not fit the board is refused, with its
/// computed flash and RAM), or the file cannot be written.
pub fn write_spec(
    target: Target,
    spec: &ControllerSpec,
    out_dir: &Path,
) -> Result<(PathBuf, bool)> {
    let text = render(spec)?;
    let path = out_dir.join(target.file_name());
    let old = std::fs::read_to_string(&path).ok();
    let changed = old.as_deref() != Some(text.as_str());
    if changed {
        std::fs::create_dir_all(out_dir)
            .with_context(|| format!("creating {}", out_dir.display()))?;
        std::fs::write(&path, &text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok((path, changed))
}

/// Renders `target` from `config` (default if `None`) and writes it into `out_dir`.
/// Returns the path and whether its content changed.
///
/// # Errors
/// As [`load_config`] and [`write_spec`].
pub fn write(target: Target, config: Option<&Path>, out_dir: &Path) -> Result<(PathBuf, bool)> {
    write_spec(target, &load_config(target, config)?, out_dir)
}
