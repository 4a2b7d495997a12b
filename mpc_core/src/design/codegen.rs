//! Code generation (`fgmpc codegen`): the controller data of a design as f32 Rust constants for the firmware
//! (`firmware/src/generated/{quadrotor,ph}.rs`).
//!
//! The output is a pure function of the configuration: every number is printed with Rust's
//! shortest round-trip formatting of the f32 value, arrays six to a line, in a fixed order, so
//! the same design always gives the same bytes. Matrices go out as `static` arrays (they end up
//! in flash: `.rodata` on the Cortex-M4), scalars as `const`. Nothing mutable is generated: the
//! controller state and workspace are arrays the firmware owns in RAM.
//!
//! Each file carries `CONTROLLER_HASH`, a CRC-32 over its dimensions, scalars and the
//! little-endian bytes of every array in file order; the board announces it in its Hello so the
//! host can check that both ends run the same data.
//!
//! `tests/tests/firmware_qemu.rs` regenerates both files with [`render`] and fails with
//! [`describe_difference`] when the committed ones differ (`UPDATE_GOLDEN=1` rewrites them).

use super::config::ModelConfig;
use super::fuzzy::ph_fuzzy_design;
use super::{ControllerConfig, ControllerSpec, PhFuzzyConfig};
use crate::link::crc32;
use crate::plant::{PhParams, QuadrotorParams};
use std::fmt::Write as _;

/// Which controller to generate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// A linear MPC (default: the quadrotor of method §3.1) → `quadrotor.rs`.
    Quadrotor,
    /// The six-model fuzzy pH MPC of method §3.3 → `ph.rs`.
    Ph,
}

impl Target {
    /// The generated file's name.
    pub fn file_name(self) -> &'static str {
        match self {
            Self::Quadrotor => "quadrotor.rs",
            Self::Ph => "ph.rs",
        }
    }
}

/// Why a controller could not be turned into firmware constants.
#[derive(Clone, Debug, PartialEq)]
pub struct CodegenError(pub String);

impl core::fmt::Display for CodegenError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "codegen: {}", self.0)
    }
}

impl std::error::Error for CodegenError {}

type Result<T> = core::result::Result<T, CodegenError>;

impl Target {
    /// The generated file a specification goes to.
    pub fn of(spec: &ControllerSpec) -> Self {
        match spec {
            ControllerSpec::Linear(_) => Self::Quadrotor,
            ControllerSpec::PhFuzzy(_) => Self::Ph,
        }
    }
}

/// The generated Rust source of `spec`: `quadrotor.rs` for a linear MPC, `ph.rs` for the
/// fuzzy pH MPC (see [`Target::of`]).
///
/// # Errors
/// The design fails.
pub fn render(spec: &ControllerSpec) -> Result<String> {
    match spec {
        ControllerSpec::Linear(c) => render_linear(c),
        ControllerSpec::PhFuzzy(c) => render_ph(c),
    }
}

/// The `CONTROLLER_HASH` the generated file of `spec` carries (what a board built from it
/// announces in its Hello).
///
/// # Errors
/// As [`render`].
pub fn controller_hash(spec: &ControllerSpec) -> Result<u32> {
    let text = render(spec)?;
    text.lines()
        .find_map(|l| l.strip_prefix("pub const CONTROLLER_HASH: u32 = 0x"))
        .and_then(|h| u32::from_str_radix(h.trim_end_matches(';'), 16).ok())
        .ok_or_else(|| CodegenError("no CONTROLLER_HASH in the rendering".into()))
}

/// What differs between a committed generated file and a fresh rendering, item by item
/// (`NAME[index]: committed → fresh` for array entries, the whole line otherwise); `None` if
/// they are identical.
pub fn describe_difference(committed: &str, fresh: &str) -> Option<String> {
    if committed == fresh {
        return None;
    }
    let (a, b) = (items(committed), items(fresh));
    let mut lines: Vec<String> = Vec::new();
    for (name, old) in &a {
        match b.iter().find(|(n, _)| n == name) {
            None => lines.push(format!("  {name}: removed")),
            Some((_, new)) if new != old => {
                if let ([x], [y]) = (old.as_slice(), new.as_slice()) {
                    lines.push(format!("  {name}: {x} → {y}"));
                    continue;
                }
                if old.len() != new.len() {
                    lines.push(format!("  {name}: {} → {} entries", old.len(), new.len()));
                }
                for (i, (x, y)) in old.iter().zip(new).enumerate() {
                    if x != y {
                        lines.push(format!("  {name}[{i}]: {x} → {y}"));
                    }
                }
            }
            Some(_) => {}
        }
    }
    for (name, _) in &b {
        if !a.iter().any(|(n, _)| n == name) {
            lines.push(format!("  {name}: added"));
        }
    }
    if lines.is_empty() {
        // Same items and values: the prose (comments, layout) changed.
        let first = committed
            .lines()
            .zip(fresh.lines())
            .position(|(x, y)| x != y)
            .unwrap_or(committed.lines().count().min(fresh.lines().count()));
        lines.push(format!(
            "  line {}: {:?} → {:?}",
            first + 1,
            committed.lines().nth(first).unwrap_or(""),
            fresh.lines().nth(first).unwrap_or("")
        ));
    }
    const SHOWN: usize = 40;
    let mut out = String::new();
    for l in lines.iter().take(SHOWN) {
        out.push_str(l);
        out.push('\n');
    }
    if lines.len() > SHOWN {
        let _ = writeln!(out, "  … {} more differences", lines.len() - SHOWN);
    }
    Some(out)
}

/// `(name, values)` of every `pub const`/`pub static` item of a generated file.
fn items(text: &str) -> Vec<(String, Vec<String>)> {
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    let mut in_array = false;
    for line in text.lines() {
        let t = line.trim();
        if in_array {
            if t == "];" {
                in_array = false;
            } else if let Some((_, v)) = out.last_mut() {
                v.extend(
                    t.split(',')
                        .map(str::trim)
                        .filter(|s| !s.is_empty())
                        .map(String::from),
                );
            }
            continue;
        }
        let Some(rest) = t
            .strip_prefix("pub const ")
            .or_else(|| t.strip_prefix("pub static "))
        else {
            continue;
        };
        let name = rest.split(':').next().unwrap_or("").trim().to_string();
        let value = rest.split('=').nth(1).unwrap_or("").trim();
        if value == "[" {
            in_array = true;
            out.push((name, Vec::new()));
        } else {
            out.push((name, vec![value.trim_end_matches(';').to_string()]));
        }
    }
    out
}

/// One generated array: name, doc line, values.
type Array<'a> = (&'a str, &'a str, &'a [f32]);

fn hash(dims: &[usize], scalars: &[f32], arrays: &[Array<'_>]) -> u32 {
    let mut bytes = Vec::new();
    for &d in dims {
        bytes.extend_from_slice(&(d as u32).to_le_bytes());
    }
    for v in scalars {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    for (_, _, a) in arrays {
        for v in *a {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    crc32(&bytes)
}

fn push_arrays(s: &mut String, arrays: &[Array<'_>]) {
    for (name, doc, a) in arrays {
        let _ = write!(
            s,
            "\n/// {doc}\npub static {name}: [f32; {}] = [\n",
            a.len()
        );
        for row in a.chunks(6) {
            let items: Vec<String> = row.iter().map(|v| format!("{v:?}")).collect();
            let _ = writeln!(s, "    {},", items.join(", "));
        }
        s.push_str("];\n");
    }
}

const LINT_HEADER: &str =
    "// Exact f32 values as printed (some happen to be within an ulp of π).\n\
     #![allow(clippy::excessive_precision, clippy::unreadable_literal, clippy::approx_constant)]\n";

/// The linear controller (by default the quadrotor of method §3.1 with the default solver).
fn render_linear(config: &ControllerConfig) -> Result<String> {
    let design = config.design().map_err(|e| CodegenError(e.to_string()))?;
    let b = design.buffers::<f32>();
    let c = &design.problem.model.c;
    let output_matrix: Vec<f32> = (0..c.nrows())
        .flat_map(|i| (0..c.ncols()).map(move |j| c[(i, j)] as f32))
        .collect();
    let u_initial: Vec<f32> = match config.model {
        ModelConfig::Quadrotor => QuadrotorParams::default()
            .hover_input()
            .iter()
            .map(|&u| u as f32)
            .collect(),
        // Another linear model: u = 0 moved into the bounds.
        ModelConfig::Linear { .. } => b
            .u_min
            .iter()
            .zip(&b.u_max)
            .map(|(&lo, &hi)| 0f32.max(lo).min(hi))
            .collect(),
    };
    let settings = config.settings::<f32>();
    let arrays: [Array<'_>; 14] = [
        (
            "HESSIAN",
            "Scaled Hessian `D H_U D`, n × n, row-major.",
            &b.hessian,
        ),
        (
            "HESSIAN_INVERSE",
            "Its inverse, n × n (face solves of the active-set finish; empty if unused).",
            &b.hessian_inverse,
        ),
        ("STATE_GAIN", "`F_Δx`, n × NX.", &b.state_gain),
        (
            "ERROR_GAIN",
            "`G`, n × NY (applied to `yʳ − y`).",
            &b.error_gain,
        ),
        (
            "INPUT_GAIN",
            "`P`, n × NU (applied to `u(k−1)`).",
            &b.input_gain,
        ),
        (
            "SCALING",
            "Diagonal scaling `D` (`U = D z`), n.",
            &b.scaling,
        ),
        ("U_MIN", "Input lower bounds, NU.", &b.u_min),
        ("U_MAX", "Input upper bounds, NU.", &b.u_max),
        ("LOWER", "Scaled box lower bounds, n.", &b.lower),
        ("UPPER", "Scaled box upper bounds, n.", &b.upper),
        (
            "REFERENCE_MIN",
            "Lowest admissible reference, NY.",
            &b.reference_min,
        ),
        (
            "REFERENCE_MAX",
            "Highest admissible reference, NY.",
            &b.reference_max,
        ),
        ("OUTPUT_MATRIX", "`C`, NY × NX: y = C x.", &output_matrix),
        (
            "U_INITIAL",
            "Input before the first step (hover), NU.",
            &u_initial,
        ),
    ];
    let controller_hash = hash(
        &[b.nx, b.nu, b.ny, b.nc],
        &[b.inv_lipschitz, b.momentum],
        &arrays,
    );
    let mut s = String::new();
    let _ = write!(
        s,
        "//! Quadrotor controller constants (f32) for the firmware: method §3.1 design with the default\n\
         //! solver settings. Generated by `fgmpc codegen quadrotor`; do not edit: the test\n\
         //! `firmware_qemu` regenerates this file and diffs it (`UPDATE_GOLDEN=1` rewrites it).\n\
         {LINT_HEADER}\n\
         /// Plant states.\npub const NX: usize = {};\n\
         /// Inputs.\npub const NU: usize = {};\n\
         /// Outputs.\npub const NY: usize = {};\n\
         /// Prediction horizon (design only: folded into the gains).\npub const NP: usize = {};\n\
         /// Control horizon.\npub const NC: usize = {};\n\
         /// Decision variables NC · NU.\npub const N: usize = {};\n\
         /// `1/Lh` of the scaled Hessian.\npub const INV_LIPSCHITZ: f32 = {:?};\n\
         /// Momentum `c` of the scaled Hessian.\npub const MOMENTUM: f32 = {:?};\n\
         /// FGM iterations per step.\npub const ITERATIONS: u32 = {};\n\
         /// Early-exit tolerance (0 = fixed count).\npub const TOLERANCE: f32 = {:?};\n\
         /// Warm start from the shifted previous solution.\npub const WARM_START: bool = {};\n\
         /// Active-set finish rounds.\npub const POLISH_ROUNDS: u32 = {};\n\
         /// Sample period in microseconds.\npub const SAMPLE_PERIOD_US: u32 = {};\n\
         /// CRC-32 of this data (see the generator).\npub const CONTROLLER_HASH: u32 = {:#010x};\n",
        b.nx,
        b.nu,
        b.ny,
        config.prediction_horizon,
        b.nc,
        b.nc * b.nu,
        b.inv_lipschitz,
        b.momentum,
        settings.fgm.max_iterations,
        settings.fgm.tolerance,
        settings.warm_start,
        settings.polish_rounds,
        (config.sample_time * 1e6).round() as u32,
        controller_hash,
    );
    push_arrays(&mut s, &arrays);
    Ok(s)
}

/// The fuzzy pH controller (method §3.3).
fn render_ph(config: &PhFuzzyConfig) -> Result<String> {
    let params = PhParams::default();
    let design = ph_fuzzy_design(&params, config.fuzzy.clone(), config.preconditioner())
        .map_err(|e| CodegenError(format!("fuzzy design: {e}")))?;
    let b = design.buffers::<f32>();
    // The sim's default start (pH 7 at steady state); the host restarts it with its own input.
    let u_initial = [params
        .base_flow_for_ph(7.0)
        .ok_or_else(|| CodegenError("pH 7 is not reachable".into()))? as f32];
    let solver = &config.solver;
    let arrays: [Array<'_>; 22] = [
        (
            "MEMBERSHIP_LEFT",
            "Left foot of each triangular membership (m).",
            &b.membership_left,
        ),
        (
            "MEMBERSHIP_PEAK",
            "Peak of each membership (m), increasing.",
            &b.membership_peak,
        ),
        (
            "MEMBERSHIP_RIGHT",
            "Right foot of each membership (m).",
            &b.membership_right,
        ),
        (
            "HESSIAN_BASE",
            "Scaled output-tracking Hessians `D H₀ D` (m · n²).",
            &b.hessian_base,
        ),
        (
            "HESSIAN_RATE",
            "Scaled unit move-penalty Hessians `D M D` (m · n²).",
            &b.hessian_rate,
        ),
        (
            "LIPSCHITZ_BASE",
            "`λmax(D H₀ D)` (m), rounded up.",
            &b.lipschitz_base,
        ),
        (
            "LIPSCHITZ_RATE",
            "`λmax(D M D)` (m), rounded up.",
            &b.lipschitz_rate,
        ),
        (
            "CONVEXITY_BASE",
            "`λmin(D H₀ D)` (m), rounded down.",
            &b.convexity_base,
        ),
        (
            "CONVEXITY_RATE",
            "`λmin(D M D)` (m), rounded down.",
            &b.convexity_rate,
        ),
        (
            "RATE_WEIGHT",
            "Move weight per unit validity `ρ gainⱼ²` (m), eqs 46–47.",
            &b.rate_weight,
        ),
        (
            "STATE_GAIN",
            "`F_Δx` per model (m · n · NX).",
            &b.state_gain,
        ),
        (
            "ERROR_GAIN",
            "`G` per model (m · n · NY), applied to `yʳ − y`.",
            &b.error_gain,
        ),
        (
            "INPUT_GAIN_BASE",
            "`P₀` per model (m · n · NU), applied to `u(k−1)`.",
            &b.input_gain_base,
        ),
        (
            "INPUT_GAIN_RATE",
            "`P_M` per model (m · n · NU): `P(λ) = P₀ + λ P_M`.",
            &b.input_gain_rate,
        ),
        ("SCALING", "Diagonal scalings `D` (m · n).", &b.scaling),
        ("LOWER", "Scaled lower bounds (m · n).", &b.lower),
        ("UPPER", "Scaled upper bounds (m · n).", &b.upper),
        ("U_MIN", "Input lower bound (L/min), NU.", &b.u_min),
        ("U_MAX", "Input upper bound (L/min), NU.", &b.u_max),
        (
            "REFERENCE_MIN",
            "Lowest admissible pH reference, NY.",
            &b.reference_min,
        ),
        (
            "REFERENCE_MAX",
            "Highest admissible pH reference, NY.",
            &b.reference_max,
        ),
        (
            "U_INITIAL",
            "Input before the first step (steady state at pH 7), NU.",
            &u_initial,
        ),
    ];
    let tolerance = solver.tolerance as f32;
    let controller_hash = hash(
        &[b.nx, b.nu, b.ny, b.nc, b.models, b.schedule_output],
        &[b.schedule_reference_weight],
        &arrays,
    );
    let mut s = String::new();
    let _ = write!(
        s,
        "//! Fuzzy pH controller constants (f32) for the firmware: method §3.3 design (six local models)\n\
         //! with the default pH solver settings. Generated by `fgmpc codegen ph`; do not edit: the\n\
         //! test `firmware_qemu` regenerates this file and diffs it (`UPDATE_GOLDEN=1` rewrites it).\n\
         {LINT_HEADER}\n\
         /// Plant states (acid, base, buffer concentrations).\npub const NX: usize = {};\n\
         /// Inputs (base flow).\npub const NU: usize = {};\n\
         /// Outputs (pH).\npub const NY: usize = {};\n\
         /// Prediction horizon (design only: folded into the gains).\npub const NP: usize = {};\n\
         /// Control horizon.\npub const NC: usize = {};\n\
         /// Decision variables per model NC · NU.\npub const N: usize = {};\n\
         /// Local models m.\npub const MODELS: usize = {};\n\
         /// Index of the scheduling output.\npub const SCHEDULE_OUTPUT: usize = {};\n\
         /// α of the scheduling variable `φ = (1 − α)·y + α·yʳ`.\n\
         pub const SCHEDULE_REFERENCE_WEIGHT: f32 = {:?};\n\
         /// FGM iterations per step and local model.\npub const ITERATIONS: u32 = {};\n\
         /// Early-exit tolerance (0 = fixed count).\npub const TOLERANCE: f32 = {:?};\n\
         /// Warm start from the shifted previous solutions.\npub const WARM_START: bool = {};\n\
         /// Sample period in microseconds.\npub const SAMPLE_PERIOD_US: u32 = {};\n\
         /// CRC-32 of this data (see the generator).\npub const CONTROLLER_HASH: u32 = {:#010x};\n",
        b.nx,
        b.nu,
        b.ny,
        config.fuzzy.prediction_horizon,
        b.nc,
        b.nc * b.nu,
        b.models,
        b.schedule_output,
        b.schedule_reference_weight,
        solver.iterations,
        tolerance,
        solver.warm_start,
        (params.sample_time_s * 1e6).round() as u32,
        controller_hash,
    );
    push_arrays(&mut s, &arrays);
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::SolverConfig;
    use crate::plant::PlantKind;

    #[test]
    fn rendering_is_deterministic_and_hash_tracks_the_data() {
        for plant in [PlantKind::Quadrotor, PlantKind::Ph] {
            let c = ControllerSpec::default_for(plant);
            let a = render(&c).unwrap();
            assert_eq!(a, render(&c).unwrap());
            assert!(describe_difference(&a, &a).is_none());
        }
        let solver = SolverConfig {
            iterations: 31,
            ..SolverConfig::default()
        };
        let other = render_linear(&ControllerConfig::quadrotor(solver)).unwrap();
        let base = render(&ControllerSpec::default_for(PlantKind::Quadrotor)).unwrap();
        let d = describe_difference(&base, &other).unwrap();
        assert_eq!(d, "  ITERATIONS: 30 → 31\n");
    }

    #[test]
    fn difference_names_the_array_entry() {
        let a = "pub const N: usize = 2;\npub static X: [f32; 2] = [\n    1.0, 2.0,\n];\n";
        let b = "pub const N: usize = 2;\npub static X: [f32; 2] = [\n    1.0, 2.5,\n];\n";
        assert_eq!(describe_difference(a, b).unwrap(), "  X[1]: 2.0 → 2.5\n");
    }
}
