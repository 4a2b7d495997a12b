//! Code generation (`fgmpc codegen`): the controller data of a design as f32 Rust constants for the firmware
//! (`firmware/src/generated/{quadrotor,ph}.rs`, or `linear.rs` / `ph_config.rs` for a
//! configuration file's own linear model or fuzzy pH design).
//!
//! A fuzzy pH file with `fuzzy.input_rate_max` adds `RATE_LIMITED`, `RATE_MAX` and the local
//! dual active-set solves' options (`CONSTRAINT_*`); its hash covers `RATE_MAX`, so a board
//! built from the box-only file is refused by a host that wants the bounds.
//!
//! The output is a pure function of the configuration: every number is printed with Rust's
//! shortest round-trip formatting of the f32 value, arrays six to a line, in a fixed order, so
//! the same design always gives the same bytes. Matrices go out as `static` arrays (they end up
//! in flash: `.rodata` on the Cortex-M4), scalars as `const`. Nothing mutable is generated: the
//! controller state and workspace are arrays the firmware owns in RAM (their lengths,
//! `STATE_LEN` and `WORK_LEN`, are generated).
//!
//! A linear controller's file holds every slice of [`crate::controller::ControllerParts`] and,
//! for a configuration with input-rate bounds or output limits, those of
//! [`crate::qp::MpcConstraintParts`] (`CONSTRAINED`, `DUAL_*`, `RATE_MAX`, `OUTPUT_*`; D and
//! the input box are shared with the box QP). It is refused when the image would not fit the
//! board ([`budget::BoardFootprint::check`]: flash and RAM from the dimensions).
//!
//! Each file carries `CONTROLLER_HASH`, a CRC-32 over its dimensions, scalars and the
//! little-endian bytes of every array in file order; the board announces it in its Hello so the
//! host can check that both ends run the same data.
//!
//! `tests/tests/firmware_qemu.rs` regenerates both files with [`render`] and fails with
//! [`describe_difference`] when the committed ones differ (`UPDATE_GOLDEN=1` rewrites them).

use super::config::{budget, ModelConfig};
use super::constraints::ConstraintBuffers;
use super::fuzzy::ph_fuzzy_design;
use super::quadrotor;
use super::structure::BoxBlocksBuffers;
use super::{ControllerConfig, ControllerSpec, PhFuzzyConfig};
use crate::link::crc32;
use crate::plant::{PhParams, QuadrotorParams};
use crate::qp::QpSettings;
use std::fmt::Write as _;

/// Which controller to generate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// The linear MPC of the firmware's default image (the quadrotor of method §3.1 unless a
    /// configuration says otherwise) → `quadrotor.rs`.
    Quadrotor,
    /// The linear MPC of a configuration file (any linear model, `fgmpc codegen --config`) →
    /// `linear.rs`; the same rendering as [`Target::Quadrotor`] under another name, so that the
    /// committed default stays in place.
    Linear,
    /// The six-model fuzzy pH MPC of method §3.3 → `ph.rs`.
    Ph,
    /// The fuzzy pH MPC of a configuration file (`fgmpc codegen --config`, e.g. with input-rate
    /// bounds) → `ph_config.rs`; the same rendering as [`Target::Ph`] under another name, so
    /// that the committed default stays in place (the firmware builds it with
    /// `FGMPC_PH_CONTROLLER`).
    PhConfig,
}

impl Target {
    /// The generated file's name.
    pub fn file_name(self) -> &'static str {
        match self {
            Self::Quadrotor => "quadrotor.rs",
            Self::Linear => "linear.rs",
            Self::Ph => "ph.rs",
            Self::PhConfig => "ph_config.rs",
        }
    }

    /// Whether `spec` is the kind of controller this target holds (a linear MPC for
    /// [`Target::Quadrotor`] and [`Target::Linear`], the fuzzy pH MPC for [`Target::Ph`] and
    /// [`Target::PhConfig`]).
    pub fn holds(self, spec: &ControllerSpec) -> bool {
        matches!(
            (self, spec),
            (Self::Quadrotor | Self::Linear, ControllerSpec::Linear(_))
                | (Self::Ph | Self::PhConfig, ControllerSpec::PhFuzzy(_))
        )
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
    /// The generated file a configuration file's controller goes to: [`Target::Linear`] for a
    /// linear MPC, [`Target::PhConfig`] for the fuzzy pH MPC.
    pub fn of(spec: &ControllerSpec) -> Self {
        match spec {
            ControllerSpec::Linear(_) => Self::Linear,
            ControllerSpec::PhFuzzy(_) => Self::PhConfig,
        }
    }
}

/// The generated Rust source of `spec`: the linear file (`quadrotor.rs` or `linear.rs`) for a
/// linear MPC, `ph.rs` for the fuzzy pH MPC.
///
/// # Errors
/// The design fails, or a linear controller does not fit the board (the message gives its
/// computed flash and RAM against the board's).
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

/// One generated `u16` array (row indices): name, doc line, values.
type IndexArray<'a> = (&'a str, &'a str, &'a [u16]);

fn hash(dims: &[usize], scalars: &[f32], arrays: &[Array<'_>]) -> u32 {
    hash_with_indices(dims, scalars, arrays, &[])
}

/// [`hash`] over the f32 arrays, then the little-endian bytes of the `u16` arrays.
fn hash_with_indices(
    dims: &[usize],
    scalars: &[f32],
    arrays: &[Array<'_>],
    indices: &[IndexArray<'_>],
) -> u32 {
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
    for (_, _, a) in indices {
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
            let items: Vec<String> = row.iter().map(|&v| literal(v)).collect();
            let _ = writeln!(s, "    {},", items.join(", "));
        }
        s.push_str("];\n");
    }
}

/// An f32 as a Rust literal: shortest round-trip digits, `f32::INFINITY` for ±∞ (unbounded
/// references and output limits). The data never holds NaN (the design refuses it).
fn literal(v: f32) -> String {
    if v == f32::INFINITY {
        "f32::INFINITY".into()
    } else if v == f32::NEG_INFINITY {
        "f32::NEG_INFINITY".into()
    } else {
        format!("{v:?}")
    }
}

fn push_index_arrays(s: &mut String, arrays: &[IndexArray<'_>]) {
    for (name, doc, a) in arrays {
        let _ = write!(
            s,
            "\n/// {doc}\npub static {name}: [u16; {}] = [\n",
            a.len()
        );
        for row in a.chunks(12) {
            let items: Vec<String> = row.iter().map(u16::to_string).collect();
            let _ = writeln!(s, "    {},", items.join(", "));
        }
        s.push_str("];\n");
    }
}

const LINT_HEADER: &str =
    "// Exact f32 values as printed (some happen to be within an ulp of π).\n\
     #![allow(clippy::excessive_precision, clippy::unreadable_literal, clippy::approx_constant)]\n";

/// `text` as `//` comment lines of at most 100 characters.
fn comment_lines(text: &str) -> String {
    let mut out = String::new();
    let mut line = String::from("//");
    for word in text.split_whitespace() {
        if line.len() + 1 + word.len() > 100 && line.len() > 2 {
            out.push_str(&line);
            out.push('\n');
            line = String::from("//");
        }
        line.push(' ');
        line.push_str(word);
    }
    out.push_str(&line);
    out.push('\n');
    out
}

/// What a linear controller's generated file holds beyond the box QP: the constrained QP's
/// data (method §2.4.3) of a configuration with input-rate bounds or output limits.
struct ConstraintArrays {
    buffers: ConstraintBuffers<f32>,
    /// E and V dense (what the hash covers, whichever form the buffers carry them in).
    gains: (Vec<f32>, Vec<f32>),
    /// [`ConstraintBuffers::block_width`].
    block_width: usize,
    settings: QpSettings<f32>,
}

/// The linear controller: the quadrotor of method §3.1 or any linear model of a configuration
/// file, with its constraints if it has any. Refused when it does not fit the board
/// ([`budget::BoardFootprint::check`]).
fn render_linear(config: &ControllerConfig) -> Result<String> {
    let design = config.design().map_err(|e| CodegenError(e.to_string()))?;
    let b = design.buffers::<f32>();
    let constraints = config
        .constraints(&design)
        .map_err(|e| CodegenError(e.to_string()))?
        .map(|c| {
            let buffers = c.buffers::<f32>();
            ConstraintArrays {
                gains: c.output_gains::<f32>(),
                block_width: buffers.block_width(),
                buffers,
                settings: config.qp_settings::<f32>(),
            }
        });
    let footprint = budget::LM4F120.footprint(&budget::LinearFootprint::of(
        &b,
        constraints.as_ref().map(|c| &c.buffers),
    ));
    footprint.check().map_err(CodegenError)?;
    let c = &design.problem.model.c;
    let output_matrix: Vec<f32> = (0..c.nrows())
        .flat_map(|i| (0..c.ncols()).map(move |j| c[(i, j)] as f32))
        .collect();
    let (name, u_initial, scenario_state, scenario_reference): (_, Vec<f32>, Vec<f32>, Vec<f32>) =
        match config.model {
            ModelConfig::Quadrotor => {
                let params = QuadrotorParams::default();
                let s = quadrotor::paper_scenario(&params);
                (
                    "quadrotor",
                    params.hover_input().iter().map(|&u| u as f32).collect(),
                    s.x0.iter().map(|&v| v as f32).collect(),
                    s.reference.iter().map(|&v| v as f32).collect(),
                )
            }
            // Another linear model: u = 0 moved into the bounds; the benchmark's scenario is a
            // unit step on every output (moved into the reference envelope) from rest.
            ModelConfig::Linear { .. } => (
                "linear",
                b.u_min
                    .iter()
                    .zip(&b.u_max)
                    .map(|(&lo, &hi)| 0f32.max(lo).min(hi))
                    .collect(),
                vec![0.0; b.nx],
                b.reference_min
                    .iter()
                    .zip(&b.reference_max)
                    .map(|(&lo, &hi)| 1f32.max(lo).min(hi))
                    .collect(),
            ),
        };
    let settings = config.settings::<f32>();
    let n = b.nc * b.nu;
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
            if name == "quadrotor" {
                "Input before the first step (hover), NU."
            } else {
                "Input before the first step (0 moved into the bounds), NU."
            },
            &u_initial,
        ),
    ];
    let constraint_arrays: Vec<Array<'_>> = match &constraints {
        None => Vec::new(),
        Some(c) => {
            let cb = &c.buffers;
            // The constrained QP shares D and the input box with the box QP: the firmware
            // passes SCALING, U_MIN and U_MAX to both.
            if cb.scaling != b.scaling || cb.u_min != b.u_min || cb.u_max != b.u_max {
                return Err(CodegenError(
                    "the constraints' scaling or input box differ from the controller's".into(),
                ));
            }
            vec![
                (
                    "DUAL_FACTOR",
                    "Upper Cholesky factor R of the scaled Hessian (H = Rᵀ R), n × n; with \
                     DUAL_BLOCKS, each block's R_b (n_b × n_b) one after another.",
                    &cb.qp.factor,
                ),
                (
                    "DUAL_ROWS",
                    "M = A R⁻¹, m × n: the rows box, rate, soft output in the dual metric; with \
                     DUAL_BLOCKS, each block's M_b (m_b × n_b) one after another.",
                    &cb.qp.rows,
                ),
                (
                    "DUAL_PENALTY",
                    "Exact-penalty weight ρ of each soft row, m − CONSTRAINT_HARD_ROWS (in block \
                     order with DUAL_BLOCKS).",
                    &cb.qp.penalty,
                ),
                (
                    "RATE_MAX",
                    "Input-rate bounds δ per sample, NU (+∞ = none; empty: no rate rows).",
                    &cb.rate_max,
                ),
                (
                    "OUTPUT_MAP",
                    "C_c, NYC × NX (empty: the constrained outputs are y).",
                    &cb.output_map,
                ),
                (
                    "OUTPUT_MIN",
                    "Soft output limits, lower, NYC (−∞ = none).",
                    &cb.output_min,
                ),
                (
                    "OUTPUT_MAX",
                    "Soft output limits, upper, NYC (+∞ = none).",
                    &cb.output_max,
                ),
            ]
        }
    };
    // E and V: hashed dense (what boards and bags announce), written as the runtime data carries
    // them (dense, or empty beside their pattern's listed entries, OUTPUT_TERMS).
    let (hashed_gains, written_gains): (Vec<Array<'_>>, Vec<Array<'_>>) = match &constraints {
        None => (Vec::new(), Vec::new()),
        Some(c) => (
            vec![
                ("OUTPUT_STATE_GAIN", "", &c.gains.0),
                ("OUTPUT_INPUT_GAIN", "", &c.gains.1),
            ],
            vec![
                (
                    "OUTPUT_STATE_GAIN",
                    "E: free response of each soft row to Δx, soft rows × NX (empty: listed in \
                     OUTPUT_TERMS).",
                    &c.buffers.output_state_gain,
                ),
                (
                    "OUTPUT_INPUT_GAIN",
                    "V: free response of each soft row to u(k−1), soft rows × NU (empty: listed \
                     in OUTPUT_TERMS).",
                    &c.buffers.output_input_gain,
                ),
            ],
        ),
    };
    let index_arrays: Vec<IndexArray<'_>> = match &constraints {
        None => Vec::new(),
        Some(c) => vec![
            (
                "OUTPUT_INDEX",
                "The constrained output (index into y_c) of each soft row.",
                &c.buffers.output_index,
            ),
            (
                "DUAL_BLOCKS",
                "The QP's decoupled blocks, solved one by one (qp::DualQpParts::blocks: \
                 [B, (n_b, m_b, h_b) per block, variables, rows]); empty: one dense block.",
                &c.buffers.qp.blocks,
            ),
        ],
    };
    // The box QP's decoupled blocks (method §2.5.1); empty arrays when it is one dense block
    // (they add nothing to the hash, so a dense controller's hash is unchanged).
    let none = (Vec::new(), Vec::new());
    let kb = b.blocks.as_ref();
    let block = |f: fn(&BoxBlocksBuffers<f32>) -> &Vec<f32>| kb.map_or(&none.0, f);
    let block_arrays: [Array<'_>; 6] = [
        (
            "BLOCK_HESSIANS",
            "The box QP's decoupled blocks (BOX_BLOCKS): each block's scaled Hessian H_b \
             (n_b × n_b) one after another; empty: one dense FGM.",
            block(|k| &k.hessians),
        ),
        (
            "BLOCK_INVERSES",
            "Each block's H_b⁻¹ likewise (its exact finish).",
            block(|k| &k.inverses),
        ),
        (
            "BLOCK_INV_LIPSCHITZ",
            "`1/L_b` of each block.",
            block(|k| &k.inv_lipschitz),
        ),
        (
            "BLOCK_MOMENTUM",
            "Momentum `c_b` of each block.",
            block(|k| &k.momentum),
        ),
        (
            "BLOCK_LOWER",
            "Scaled box lower bounds in block order, n.",
            block(|k| &k.lower),
        ),
        (
            "BLOCK_UPPER",
            "Scaled box upper bounds in block order, n.",
            block(|k| &k.upper),
        ),
    ];
    let box_block_list: Vec<IndexArray<'_>> = vec![(
        "BOX_BLOCKS",
        "The box QP's decoupled blocks (box_blocks::BoxBlocksParts::blocks: [B, n_b per \
         block, variables]); empty: one dense FGM.",
        kb.map_or(&none.1, |k| &k.blocks),
    )];
    let index_arrays: Vec<IndexArray<'_>> =
        index_arrays.into_iter().chain(box_block_list).collect();
    let all_arrays: Vec<Array<'_>> = arrays
        .iter()
        .chain(&constraint_arrays)
        .chain(&hashed_gains)
        .chain(&block_arrays)
        .copied()
        .collect();
    let mut dims = vec![b.nx, b.nu, b.ny, b.nc];
    if let Some(c) = &constraints {
        // Without constraints the hash is the box-only one (what older boards announce).
        dims.extend([c.buffers.qp.m, c.buffers.qp.hard_rows]);
    }
    let controller_hash = hash_with_indices(
        &dims,
        &[b.inv_lipschitz, b.momentum],
        &all_arrays,
        &index_arrays,
    );
    let default = *config == ControllerConfig::quadrotor(super::SolverConfig::default());
    let suffix = if constraints.is_some() {
        "_constrained"
    } else {
        ""
    };
    let mut s = String::new();
    if default {
        s.push_str(
            "// Quadrotor controller constants (f32) for the firmware: method §3.1 design with the default\n\
             // solver settings. Generated by `fgmpc codegen quadrotor`; do not edit: the test\n\
             // `firmware_qemu` regenerates this file and diffs it (`UPDATE_GOLDEN=1` rewrites it).\n",
        );
    } else {
        s.push_str(&comment_lines(&format!(
            "Linear MPC controller constants (f32) for the firmware, from a controller \
             configuration ({} model, NX = {}, NU = {}, NY = {}, Np = {}, Nc = {}; {}). Generated \
             by `fgmpc codegen --config FILE`; do not edit: regenerate from the configuration.",
            if name == "quadrotor" {
                "the quadrotor"
            } else {
                "a linear"
            },
            b.nx,
            b.nu,
            b.ny,
            config.prediction_horizon,
            b.nc,
            match &constraints {
                None => String::from("input box only"),
                Some(c) => format!(
                    "input box{}{}",
                    if c.buffers.rate_max.is_empty() {
                        ""
                    } else {
                        ", input-rate bounds"
                    },
                    if c.buffers.output_index.is_empty() {
                        ""
                    } else {
                        ", soft output limits"
                    }
                ),
            },
        )));
    }
    let _ = write!(
        s,
        "// The firmware includes it as `generated::linear` (firmware/src/generated/mod.rs, which holds\n\
         // the lint allowances for its literals); `FGMPC_CONTROLLER=FILE cargo build` in firmware/\n\
         // selects a file other than src/generated/quadrotor.rs.\n\
         {}\
         \n\
         /// `quadrotor` (the built-in model) or `linear` (a model of a configuration file); the\n\
         /// firmware's benchmark names start with it.\npub const NAME: &str = {name:?};\n\
         /// Plant states.\npub const NX: usize = {};\n\
         /// Inputs.\npub const NU: usize = {};\n\
         /// Outputs.\npub const NY: usize = {};\n\
         /// Prediction horizon (design only: folded into the gains).\npub const NP: usize = {};\n\
         /// Control horizon.\npub const NC: usize = {};\n\
         /// Decision variables NC · NU.\npub const N: usize = {};\n\
         /// Floats of the law's state in RAM (`mpc_core::controller::state_len{suffix}`).\n\
         pub const STATE_LEN: usize = {};\n\
         /// Floats of the law's workspace in RAM (`mpc_core::controller::workspace_len{suffix}`).\n\
         pub const WORK_LEN: usize = {};\n\
         /// `1/Lh` of the scaled Hessian.\npub const INV_LIPSCHITZ: f32 = {:?};\n\
         /// Momentum `c` of the scaled Hessian.\npub const MOMENTUM: f32 = {:?};\n\
         /// FGM iterations per step.\npub const ITERATIONS: u32 = {};\n\
         /// Early-exit tolerance (0 = fixed count).\npub const TOLERANCE: f32 = {:?};\n\
         /// Warm start from the shifted previous solution.\npub const WARM_START: bool = {};\n\
         /// Active-set finish rounds.\npub const POLISH_ROUNDS: u32 = {};\n\
         /// Sample period in microseconds.\npub const SAMPLE_PERIOD_US: u32 = {};\n\
         /// CRC-32 of this data (see the generator).\npub const CONTROLLER_HASH: u32 = {:#010x};\n",
        comment_lines(&format!(
            "On the {} (estimated from the dimensions by mpc_core::design::config::budget): \
             {footprint}.",
            footprint.board.name
        )),
        b.nx,
        b.nu,
        b.ny,
        config.prediction_horizon,
        b.nc,
        n,
        footprint.law.state_len(),
        footprint.law.workspace_len(),
        b.inv_lipschitz,
        b.momentum,
        settings.fgm.max_iterations,
        settings.fgm.tolerance,
        settings.warm_start,
        settings.polish_rounds,
        (config.sample_time * 1e6).round() as u32,
        controller_hash,
    );
    if let Some(c) = &constraints {
        let cb = &c.buffers;
        let _ = write!(
            s,
            "\n/// Constraints beyond the input box (method §2.4.3): the law solves the constrained QP\n\
             /// (`ControllerData::with_constraints`) instead of the box QP.\n\
             pub const CONSTRAINED: bool = true;\n\
             /// Rows m of the constrained QP (box, rate, soft output).\n\
             pub const CONSTRAINT_ROWS: usize = {};\n\
             /// Hard rows (box and rate): n + (NC − 1)·NU with rate bounds, n without.\n\
             pub const CONSTRAINT_HARD_ROWS: usize = {};\n\
             /// Constrained outputs NYC.\npub const NYC: usize = {};\n\
             /// Iteration cap of the dual active-set solve.\n\
             pub const CONSTRAINT_ITERATIONS: u32 = {};\n\
             /// Its relative feasibility tolerance.\npub const CONSTRAINT_TOLERANCE: f32 = {:?};\n\
             /// Variables of each of the QP's blocks (its n without blocks; 0: they differ): the\n\
             /// width the firmware compiles the solve for (`LinearMpc::for_block_width`).\n\
             pub const DUAL_BLOCK_WIDTH: usize = {};\n",
            cb.qp.m,
            cb.qp.hard_rows,
            cb.output_min.len(),
            c.settings.max_iterations,
            c.settings.tolerance,
            c.block_width,
        );
    }
    push_arrays(&mut s, &arrays);
    push_arrays(&mut s, &constraint_arrays);
    push_arrays(&mut s, &written_gains);
    push_arrays(&mut s, &block_arrays);
    push_index_arrays(&mut s, &index_arrays);
    // Derived from E and V (their entries that are not exactly 0), so not hashed: the hash
    // stays the one boards and bags of the same controller announce.
    if let Some(c) = &constraints {
        push_index_arrays(
            &mut s,
            &[(
                "OUTPUT_PATTERN",
                "The columns of [E V] that are not exactly 0, per soft row \
                 (qp::MpcConstraintParts::output_pattern: [running ends, columns]); empty: dense.",
                &c.buffers.output_pattern,
            )],
        );
        push_arrays(
            &mut s,
            &[(
                "OUTPUT_TERMS",
                "The entries of [E V] that OUTPUT_PATTERN lists, in its order \
                 (qp::MpcConstraintParts::output_terms); empty: dense.",
                &c.buffers.output_terms,
            )],
        );
    }
    let scenario: [Array<'_>; 2] = [
        (
            "SCENARIO_STATE",
            "The benchmarks' k = 0 plant state, NX (not controller data: not in the hash).",
            &scenario_state,
        ),
        (
            "SCENARIO_REFERENCE",
            "The benchmarks' reference, NY (not controller data).",
            &scenario_reference,
        ),
    ];
    push_arrays(&mut s, &scenario);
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
    // With input-rate bounds (method §2.4.3): δ per input, hashed after the box-only arrays (so
    // the box-only hash is the one boards and bags already announce).
    let rate_arrays: Vec<Array<'_>> = if b.rate_max.is_empty() {
        Vec::new()
    } else {
        vec![(
            "RATE_MAX",
            "Hard input-rate bounds δ per sample, NU (+∞ = none on that input).",
            &b.rate_max,
        )]
    };
    let hashed: Vec<Array<'_>> = arrays.iter().chain(&rate_arrays).copied().collect();
    let controller_hash = hash(
        &[b.nx, b.nu, b.ny, b.nc, b.models, b.schedule_output],
        &[b.schedule_reference_weight],
        &hashed,
    );
    let mut s = String::new();
    let header = if b.rate_max.is_empty() {
        "//! Fuzzy pH controller constants (f32) for the firmware: method §3.3 design (six local models)\n\
         //! with the default pH solver settings. Generated by `fgmpc codegen ph`; do not edit: the\n\
         //! test `firmware_qemu` regenerates this file and diffs it (`UPDATE_GOLDEN=1` rewrites it).\n"
    } else {
        "//! Fuzzy pH controller constants (f32) for the firmware: method §3.3 design with hard\n\
         //! input-rate bounds (method §2.4.3). Generated by `fgmpc codegen --config FILE`; do not\n\
         //! edit: regenerate from the configuration. `FGMPC_PH_CONTROLLER=FILE cargo build` in\n\
         //! firmware/ builds the board's pH law from it (see firmware/build.rs).\n"
    };
    let _ = write!(
        s,
        "{header}\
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
    if !b.rate_max.is_empty() {
        // The host's rate-limited fuzzy law solves every local QP with the default options of
        // the dual active-set method in its precision (`FuzzyMpc::new`); the board uses these.
        let qp = QpSettings::<f32>::default();
        let n = b.nc * b.nu;
        let _ = write!(
            s,
            "\n/// Hard input-rate bounds (method §2.4.3): every valid local model solves its QP with the\n\
             /// box and rate rows by the dual active-set method (`FuzzyData::with_input_rate_max`).\n\
             pub const RATE_LIMITED: bool = true;\n\
             /// Hard rows of each local QP: n box rows and (NC − 1)·NU rate rows.\n\
             pub const CONSTRAINT_HARD_ROWS: usize = {};\n\
             /// Iteration cap of each local dual active-set solve.\n\
             pub const CONSTRAINT_ITERATIONS: u32 = {};\n\
             /// Its relative feasibility tolerance.\npub const CONSTRAINT_TOLERANCE: f32 = {:?};\n",
            n + (b.nc - 1) * b.nu,
            qp.max_iterations,
            qp.tolerance,
        );
    }
    push_arrays(&mut s, &arrays);
    push_arrays(&mut s, &rate_arrays);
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

    /// The AFTI-16 of `examples/afti16.yaml` (continuous, NX = 4, NU = 2, NY = 2, Np = 10,
    /// Nc = 3), with its soft attack-angle limit when `limited`.
    fn afti16(limited: bool) -> ControllerConfig {
        let limits = if limited {
            "output_limits: { min: [-0.5, null], max: [0.5, null] }\n"
        } else {
            ""
        };
        let text = format!(
            "model:\n  kind: linear\n  time: continuous\n  a:\n    - [-0.0151, -60.5651, 0.0, -32.174]\n\
             \x20   - [-0.0001, -1.3411, 0.9929, 0.0]\n    - [0.00018, 43.2541, -0.86939, 0.0]\n\
             \x20   - [0.0, 0.0, 1.0, 0.0]\n  b:\n    - [-2.516, -13.136]\n    - [-0.1689, -0.2514]\n\
             \x20   - [-17.251, -1.5766]\n    - [0.0, 0.0]\n  c:\n    - [0.0, 1.0, 0.0, 0.0]\n\
             \x20   - [0.0, 0.0, 0.0, 1.0]\nsample_time: 0.05\nprediction_horizon: 10\n\
             control_horizon: 3\noutput_weights: [1, 1]\ninput_rate_weights: [0.01, 0.01]\n\
             input_min: [-25, -25]\ninput_max: [25, 25]\n{limits}"
        );
        ControllerConfig::from_yaml(&text, "afti16").unwrap()
    }

    /// The rate- and tilt-limited quadrotor of `examples/quadrotor_limited.yaml`.
    fn quadrotor_limited() -> ControllerConfig {
        ControllerConfig {
            input_rate_max: Some(vec![0.1, 0.03, 0.03, 0.01].into_boxed_slice()),
            output_limits: Some(Box::new(crate::design::config::OutputLimitsConfig {
                constrained_outputs: None,
                min: Some(vec![None, None, None, Some(-0.05), Some(-0.05), None]),
                max: Some(vec![None, None, None, Some(0.05), Some(0.05), None]),
                window: None,
                penalty: None,
            })),
            ..ControllerConfig::quadrotor(SolverConfig::default())
        }
    }

    /// Bytes of the `pub static` arrays of a rendering, without the benchmark scenario.
    fn static_bytes(text: &str) -> u64 {
        text.lines()
            .filter_map(|l| l.strip_prefix("pub static "))
            .filter(|l| !l.starts_with("SCENARIO_"))
            .map(|l| {
                let ty = l.split(": [").nth(1).unwrap();
                let (elem, len) = ty.split_once("; ").unwrap();
                let len: u64 = len.split(']').next().unwrap().parse().unwrap();
                len * if elem == "u16" { 2 } else { 4 }
            })
            .sum()
    }

    fn constant(text: &str, name: &str) -> usize {
        text.lines()
            .find_map(|l| l.strip_prefix(&format!("pub const {name}: usize = ")))
            .unwrap_or_else(|| panic!("no {name}"))
            .trim_end_matches(';')
            .parse()
            .unwrap()
    }

    /// The footprint counted from the dimensions equals what the generated file holds (bytes of
    /// every controller array) and what the law asks of its state and workspace, box only and
    /// constrained; the constrained file carries every slice of `MpcConstraintParts`.
    #[test]
    fn footprint_from_the_dimensions_matches_the_generated_file_and_the_law() {
        use crate::controller::LinearMpc;
        use crate::law::ControlLaw;
        let quadrotor = ControllerConfig::quadrotor(SolverConfig::default());
        for (config, constrained) in [
            (quadrotor, false),
            (afti16(false), false),
            (afti16(true), true),
            (quadrotor_limited(), true),
        ] {
            let text = render_linear(&config).unwrap();
            let design = config.design().unwrap();
            let b = design.buffers::<f32>();
            let c = config
                .constraints(&design)
                .unwrap()
                .map(|c| c.buffers::<f32>());
            assert_eq!(c.is_some(), constrained);
            let law = budget::LinearFootprint::of(&b, c.as_ref());
            assert_eq!(law.constant_bytes(), static_bytes(&text), "{text}");
            let data = b.data().unwrap();
            let data = match &c {
                Some(c) => data.with_constraints(c.data().unwrap()).unwrap(),
                None => data,
            };
            assert_eq!(law.state_len(), LinearMpc::<f32>::state_len(&data));
            assert_eq!(law.workspace_len(), LinearMpc::<f32>::workspace_len(&data));
            assert_eq!(constant(&text, "STATE_LEN"), law.state_len());
            assert_eq!(constant(&text, "WORK_LEN"), law.workspace_len());
            assert_eq!(
                text.contains("pub const CONSTRAINED: bool = true;"),
                constrained
            );
            if let Some(c) = &c {
                assert_eq!(constant(&text, "CONSTRAINT_ROWS"), c.qp.m);
                assert_eq!(constant(&text, "CONSTRAINT_HARD_ROWS"), c.qp.hard_rows);
                assert_eq!(constant(&text, "DUAL_BLOCK_WIDTH"), c.block_width());
                for name in [
                    "DUAL_FACTOR",
                    "DUAL_ROWS",
                    "DUAL_PENALTY",
                    "RATE_MAX",
                    "OUTPUT_MAP",
                    "OUTPUT_MIN",
                    "OUTPUT_MAX",
                    "OUTPUT_INDEX",
                    "OUTPUT_STATE_GAIN",
                    "OUTPUT_INPUT_GAIN",
                    "OUTPUT_PATTERN",
                    "OUTPUT_TERMS",
                ] {
                    assert!(text.contains(&format!("pub static {name}: [")), "{name}");
                }
            }
            let footprint = budget::LM4F120.footprint(&law);
            assert!(footprint.check().is_ok(), "{footprint}");
        }
    }

    /// A linear model's unbounded reference envelope and output limits are `f32::INFINITY`
    /// literals; the box-only hash is unchanged by the constraint machinery and the
    /// constrained one covers the constraint data.
    #[test]
    fn linear_models_render_infinite_bounds_and_hash_their_constraints() {
        let open = render_linear(&afti16(false)).unwrap();
        assert!(open.contains("pub const NAME: &str = \"linear\";"));
        assert!(
            open.contains("f32::NEG_INFINITY, f32::NEG_INFINITY,"),
            "{open}"
        );
        assert!(!open.contains("inf,"));
        let limited = render_linear(&afti16(true)).unwrap();
        assert!(limited.contains("-0.5, f32::NEG_INFINITY,"), "{limited}");
        let hash = |c: &ControllerConfig| controller_hash(&ControllerSpec::Linear(c.clone()));
        assert_ne!(hash(&afti16(false)).unwrap(), hash(&afti16(true)).unwrap());
        // The committed quadrotor file's hash (what boards announce): 0x57c2_9cc5 until its
        // box QP's decoupled blocks (BOX_BLOCKS, BLOCK_*) joined the data.
        let q = ControllerConfig::quadrotor(SolverConfig::default());
        assert_eq!(hash(&q).unwrap(), 0xad29_5dfd);
    }

    /// A controller that does not fit the LM4F120 is refused with its flash and RAM computed
    /// from the dimensions against the board's; so is one too wide for the link's frames.
    #[test]
    fn a_controller_too_large_for_the_board_is_refused_with_its_flash_and_ram() {
        let solver = SolverConfig::default();
        // Nc = 20: n = 80, H and H⁻¹ 51 200 B, a 6 400-entry finish factor in RAM.
        let big = ControllerConfig {
            control_horizon: 20,
            ..ControllerConfig::quadrotor(solver.clone())
        };
        let e = render_linear(&big).unwrap_err().to_string();
        // Its box QP has four decoupled blocks, whose data count too.
        let law = budget::LinearFootprint::of(&big.design().unwrap().buffers::<f32>(), None);
        assert_eq!((law.nx, law.nu, law.ny, law.nc), (12, 4, 6, 20));
        assert!(law.box_blocks.is_some());
        let f = budget::LM4F120.footprint(&law);
        assert!(f.ram > 32 * 1024 && f.flash < 256 * 1024, "{f}");
        for part in [
            "does not fit the LM4F120".to_string(),
            format!("flash {} B of 262144 B", f.flash),
            format!("RAM {} B of 32768 B (too large)", f.ram),
            format!("({} B of controller state and workspace)", f.law_ram),
            "Nc = 20".to_string(),
        ] {
            assert!(e.contains(&part), "{part:?} not in {e}");
        }
        assert_eq!(f.law_ram, 4 * (12 + 4 + 80 + 80 * 80 + 7 * 80 + 12 + 6));
        // Nc = 40: over both (H and H⁻¹ alone are 204 800 B).
        let huge = ControllerConfig {
            control_horizon: 40,
            prediction_horizon: 40,
            ..ControllerConfig::quadrotor(solver.clone())
        };
        let e = render_linear(&huge).unwrap_err().to_string();
        assert!(e.contains("B of 262144 B (too large)"), "{e}");
        assert!(e.contains("B of 32768 B (too large)"), "{e}");
        // 17 states: more than a Measurement frame carries.
        let n = 17;
        let rows = |r: usize, c: usize, v: f64| vec![vec![v; c]; r];
        let wide = ControllerConfig {
            model: ModelConfig::Linear {
                a: (0..n)
                    .map(|i| (0..n).map(|j| if i == j { 0.9 } else { 0.0 }).collect())
                    .collect(),
                b: rows(n, 1, 0.1),
                c: rows(1, n, 1.0),
                time: super::super::config::TimeDomain::Discrete,
            },
            output_weights: vec![1.0],
            input_rate_weights: vec![1.0],
            input_min: Some(vec![-1.0]),
            input_max: Some(vec![1.0]),
            ..ControllerConfig::quadrotor(solver)
        };
        let e = render_linear(&wide).unwrap_err().to_string();
        assert!(
            e.contains("plant states NX = 17, a frame carries at most 16"),
            "{e}"
        );
    }

    /// A rate-limited fuzzy pH configuration carries its bounds and the local solves' options
    /// (what the firmware's pH law passes to `with_input_rate_max` and `with_constrained`), and
    /// its hash covers them; the default file and its hash (what boards and bags announce) stay.
    #[test]
    fn a_rate_limited_fuzzy_configuration_renders_its_bounds_and_hashes_them() {
        let plain = PhFuzzyConfig::default();
        let mut limited = plain.clone();
        limited.fuzzy.input_rate_max = Some(vec![0.02]);
        let (a, b) = (
            render(&ControllerSpec::PhFuzzy(plain.clone())).unwrap(),
            render(&ControllerSpec::PhFuzzy(limited.clone())).unwrap(),
        );
        assert!(!a.contains("RATE_LIMITED") && !a.contains("RATE_MAX"));
        assert!(
            a.contains("pub const CONTROLLER_HASH: u32 = 0x1c47effd;"),
            "{a}"
        );
        assert!(b.contains("pub const RATE_LIMITED: bool = true;\n"), "{b}");
        assert!(
            b.contains("pub static RATE_MAX: [f32; 1] = [\n    0.02,\n];\n"),
            "{b}"
        );
        assert!(
            b.contains("pub const CONSTRAINT_HARD_ROWS: usize = 19;\n"),
            "{b}"
        );
        let qp = QpSettings::<f32>::default();
        assert!(b.contains(&format!(
            "pub const CONSTRAINT_ITERATIONS: u32 = {};\n",
            qp.max_iterations
        )));
        assert!(b.contains(&format!(
            "pub const CONSTRAINT_TOLERANCE: f32 = {:?};\n",
            qp.tolerance
        )));
        // Every other item is the box-only file's.
        let d = describe_difference(&a, &b).unwrap();
        for line in d.lines() {
            assert!(
                ["RATE_LIMITED", "RATE_MAX", "CONSTRAINT_", "CONTROLLER_HASH"]
                    .iter()
                    .any(|k| line.contains(k)),
                "{d}"
            );
        }
        let hash = |c: &PhFuzzyConfig| controller_hash(&ControllerSpec::PhFuzzy(c.clone()));
        assert_ne!(hash(&plain).unwrap(), hash(&limited).unwrap());
        let mut other = limited.clone();
        other.fuzzy.input_rate_max = Some(vec![0.03]);
        assert_ne!(hash(&other).unwrap(), hash(&limited).unwrap());
        assert_eq!(
            Target::of(&ControllerSpec::PhFuzzy(limited)).file_name(),
            "ph_config.rs"
        );
    }

    #[test]
    fn difference_names_the_array_entry() {
        let a = "pub const N: usize = 2;\npub static X: [f32; 2] = [\n    1.0, 2.0,\n];\n";
        let b = "pub const N: usize = 2;\npub static X: [f32; 2] = [\n    1.0, 2.5,\n];\n";
        assert_eq!(describe_difference(a, b).unwrap(), "  X[1]: 2.0 → 2.5\n");
    }
}
