//! `fgmpc codegen`: which controller to generate and where the file goes. The rendering itself
//! is [`mpc_core::design::codegen`].

use anyhow::{bail, Context, Result};
use mpc_core::design::codegen::{render, Target};
use mpc_core::design::ControllerSpec;
use mpc_core::plant::PlantKind;
use std::path::{Path, PathBuf};

/// Where the firmware keeps its generated constants, relative to the repository root.
pub const FIRMWARE_GENERATED_DIR: &str = "firmware/src/generated";

/// The controller a target is generated from: the default of the target, or a YAML file
/// (a `ControllerConfig` for `quadrotor`, a fuzzy pH file for `ph`).
///
/// # Errors
/// The file cannot be read or parsed, or it is the other kind of controller.
pub fn load_config(target: Target, config: Option<&Path>) -> Result<ControllerSpec> {
    let Some(path) = config else {
        return Ok(ControllerSpec::default_for(match target {
            Target::Quadrotor => PlantKind::Quadrotor,
            Target::Ph => PlantKind::Ph,
        }));
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--config: reading {}", path.display()))?;
    let spec = ControllerSpec::from_yaml(&text, &path.display().to_string())?;
    match (target, Target::of(&spec)) {
        (a, b) if a == b => Ok(spec),
        (Target::Quadrotor, _) => bail!(
            "--config {}: a fuzzy pH configuration; generate it with `fgmpc codegen ph`",
            path.display()
        ),
        (Target::Ph, _) => bail!(
            "--config {}: a linear controller configuration; `fgmpc codegen ph` needs a fuzzy \
             pH file (top-level `fuzzy:` key)",
            path.display()
        ),
    }
}

/// Renders `target` from `config` (default if `None`) and writes it into `out_dir`.
/// Returns the path and whether its content changed.
///
/// # Errors
/// As [`load_config`] and [`render`], or the file cannot be written.
pub fn write(target: Target, config: Option<&Path>, out_dir: &Path) -> Result<(PathBuf, bool)> {
    let text = render(&load_config(target, config)?)?;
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
