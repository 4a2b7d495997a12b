//! `fgmpc simulate`, `fgmpc info ph` and `fgmpc fig8`: the offline closed loops of the paper's
//! Fig. 3 (quadrotor) and Fig. 9 (fuzzy pH), the fuzzy design's figures, and the execution
//! time per control step against i_max (Fig. 8), all measured on the machine running them.

use crate::plot::{Figure, Panel, Series, Stroke};
use anyhow::{anyhow, Context, Result};
use mpc_core::controller::Settings;
use mpc_core::design::fuzzy::{ph_fuzzy_design, FuzzyConfig, HostFuzzy};
use mpc_core::design::Preconditioner;
use mpc_core::design::{ControllerSpec, PhFuzzyConfig};
use mpc_core::fgm::FgmSettings;
use mpc_core::kalman_design::QuadrotorNoise;
use mpc_core::plant::quadrotor::{QuadrotorParams, NU, NX, NY};
use mpc_core::plant::PhParams;
use mpc_core::sim::closed_loop::{
    ph_fig9, quadrotor_fig3, KalmanOption, PhController, Sample, Trajectory,
};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of `fgmpc simulate`.
#[derive(Clone, Debug)]
pub struct SimulateOptions {
    /// FGM iterations per solve (per local model for the fuzzy controller).
    pub iterations: u32,
    /// Directory for the CSV and PNG files (created if missing).
    pub out_dir: PathBuf,
    /// Quadrotor: add the run with noisy measurements and the steady-state Kalman filter.
    pub kalman: bool,
}

/// Quadrotor flight of Fig. 3: 6 s at Ts = 50 ms.
pub const QUADROTOR_STEPS: usize = 120;

/// FGM iterations per solve of `fgmpc simulate` without `--iterations` (the README's figures).
pub const DEFAULT_ITERATIONS: u32 = 30;

/// The "exact QP per step" solver: Jacobi-scaled FGM, 400 iterations, active-set finish
/// (optimality proved at every step of the scenario; checked against Clarabel in the tests).
pub fn exact_settings() -> Settings<f64> {
    Settings {
        fgm: FgmSettings {
            max_iterations: 400,
            tolerance: 0.0,
        },
        warm_start: false,
        polish_rounds: 12,
    }
}

/// The filter's noise model in the `--kalman` run: 2 cm / 0.01 rad measurement noise, 1/20 of
/// the default acceleration noise (smooth rate estimates; see the closed-loop tests).
pub fn kalman_noise() -> QuadrotorNoise {
    let mut noise = QuadrotorNoise::default();
    for a in noise.acceleration_std.iter_mut() {
        *a *= 0.05;
    }
    noise
}

/// The settling criterion of the quadrotor summary: within 1 cm of (0, 0, 1) and 0.01 rad of
/// level flight with zero yaw.
pub fn hover_settled(s: &Sample) -> bool {
    let e = [s.output[0], s.output[1], s.output[2] - 1.0];
    e.iter().all(|v| v.abs() <= 0.01) && s.output[3..].iter().all(|v| v.abs() <= 0.01)
}

fn final_error(t: &Trajectory) -> f64 {
    t.samples.last().map_or(f64::NAN, |s| {
        s.output
            .iter()
            .zip(&s.reference)
            .map(|(y, r)| (y - r).abs())
            .fold(0.0, f64::max)
    })
}

fn median_us(values: impl Iterator<Item = u64>) -> f64 {
    let mut v: Vec<u64> = values.collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_unstable();
    v[v.len() / 2] as f64 / 1e3
}

fn fmt_time(t: Option<f64>) -> String {
    t.map_or("—".into(), |t| format!("{t:.2}"))
}

fn write_csv(path: &Path, header: &[String], rows: &[Vec<f64>]) -> Result<()> {
    let mut text = header.join(",") + "\n";
    for r in rows {
        let line: Vec<String> = r.iter().map(|v| format!("{v:.9e}")).collect();
        text += &(line.join(",") + "\n");
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

fn series(
    name: &str,
    t: &Trajectory,
    stroke: Stroke,
    color: usize,
    f: impl Fn(&Sample) -> f64,
) -> Series {
    Series {
        name: name.into(),
        points: t.samples.iter().map(|s| (s.time_s, f(s))).collect(),
        stroke,
        color,
    }
}

/// The closed loops behind `fgmpc simulate quadrotor` (and the README's figures).
#[derive(Clone, Debug)]
pub struct QuadrotorRuns {
    /// The exact QP per step ([`exact_settings`], Jacobi scaling).
    pub exact: Trajectory,
    /// The paper's plain FGM, cold start.
    pub plain_cold: Trajectory,
    /// Plain FGM, warm start.
    pub plain_warm: Trajectory,
    /// Jacobi-scaled FGM, cold start.
    pub jacobi_cold: Trajectory,
    /// The exact QP on noisy measurements through the Kalman filter (seed 7), if asked for.
    pub kalman: Option<Trajectory>,
}

/// Runs the quadrotor closed loops of Fig. 3 ([`QUADROTOR_STEPS`] samples) with `iterations`
/// FGM iterations per solve for the FGM variants.
///
/// # Errors
/// Design or simulation errors.
pub fn quadrotor_runs(iterations: u32, kalman: bool, measure_time: bool) -> Result<QuadrotorRuns> {
    let n = iterations;
    let run = |pre, settings, kalman| {
        quadrotor_fig3(pre, settings, QUADROTOR_STEPS, kalman, measure_time)
            .map_err(|e| anyhow!("{e}"))
    };
    Ok(QuadrotorRuns {
        exact: run(Preconditioner::Jacobi, exact_settings(), None)?,
        plain_cold: run(Preconditioner::None, Settings::plain(n), None)?,
        plain_warm: run(
            Preconditioner::None,
            Settings {
                warm_start: true,
                ..Settings::plain(n)
            },
            None,
        )?,
        jacobi_cold: run(Preconditioner::Jacobi, Settings::plain(n), None)?,
        kalman: if kalman {
            let option = KalmanOption {
                noise: kalman_noise(),
                seed: 7,
            };
            Some(run(Preconditioner::Jacobi, exact_settings(), Some(option))?)
        } else {
            None
        },
    })
}

/// Runs the quadrotor closed loops, writes `quadrotor.csv` and `quadrotor.png`, returns the
/// summary table.
///
/// # Errors
/// Design, simulation or file errors.
pub fn quadrotor(options: &SimulateOptions) -> Result<String> {
    let n = options.iterations;
    let QuadrotorRuns {
        exact,
        plain_cold,
        plain_warm,
        jacobi_cold,
        kalman,
    } = quadrotor_runs(n, options.kalman, true)?;
    let mut runs = vec![
        (format!("paper: plain FGM-{n}, cold"), plain_cold),
        (format!("plain FGM-{n}, warm start"), plain_warm),
        (format!("Jacobi FGM-{n}, cold"), jacobi_cold),
    ];
    if let Some(t) = kalman {
        runs.push(("exact QP + Kalman filter (noisy y, seed 7)".into(), t));
    }
    let params = QuadrotorParams::default();
    let (lo, hi) = (params.input_lower(), params.input_upper());
    let mut out = String::new();
    writeln!(
        out,
        "Quadrotor closed loop (paper Fig. 3, method §3.1): nonlinear plant, {QUADROTOR_STEPS} samples \
         × 50 ms, from x0 of method §3.1 to hover at (0, 0, 1)."
    )?;
    writeln!(
        out,
        "Settling: |x|, |y|, |z − 1| ≤ 1 cm and |θ|, |φ|, |ψ| ≤ 0.01 rad from then on. Deviation: \
         max over samples and outputs of |y − y_exact|."
    )?;
    writeln!(
        out,
        "{:<44} {:>10} {:>12} {:>12} {:>8} {:>14}",
        "solver", "settling s", "final error", "max dev", "in box", "median step µs"
    )?;
    let mut line = |name: &str, t: &Trajectory, dev: Option<(f64, usize)>| -> Result<()> {
        let dev = dev.map_or("—".into(), |(d, i)| {
            format!("{d:.4} ({})", ["x", "y", "z", "θ", "φ", "ψ"][i])
        });
        writeln!(
            out,
            "{:<44} {:>10} {:>12.2e} {:>12} {:>8} {:>14.1}",
            name,
            fmt_time(t.settling_time(hover_settled)),
            final_error(t),
            dev,
            if t.inputs_within(&lo, &hi) {
                "yes"
            } else {
                "NO"
            },
            median_us(t.timing.iter().map(|s| s.control_ns))
        )?;
        Ok(())
    };
    line(
        "exact QP (Jacobi FGM-400 + active-set finish)",
        &exact,
        None,
    )?;
    for (name, t) in &runs {
        line(name, t, Some(t.max_output_deviation(&exact)))?;
    }
    if let Some((_, t)) = runs.iter().find(|(name, _)| name.contains("Kalman")) {
        let n_dec = 12;
        let kalman_macs = NX * NX + NX * NU + 2 * NX * NY;
        let solver_macs = n_dec * (NX + NY + NU) + 400 * (n_dec * n_dec + 3 * n_dec);
        let fgm30_macs = n_dec * (NX + NY + NU) + 30 * (n_dec * n_dec + 3 * n_dec);
        writeln!(
            out,
            "Kalman filter per step: {kalman_macs} multiply-adds, median {:.2} µs; the solver: \
             {fgm30_macs} multiply-adds at 30 FGM iterations ({solver_macs} at 400, median {:.1} µs \
             here with the finish).",
            median_us(t.timing.iter().map(|s| s.estimator_ns)),
            median_us(t.timing.iter().map(|s| s.control_ns))
        )?;
    }
    std::fs::create_dir_all(&options.out_dir)
        .with_context(|| format!("creating {}", options.out_dir.display()))?;
    let mut header = vec!["t_s".to_string()];
    let names = ["x", "y", "z", "theta", "phi", "psi"];
    let all: Vec<(&str, &Trajectory)> = std::iter::once(("exact", &exact))
        .chain(runs.iter().map(|(n, t)| (n.as_str(), t)))
        .collect();
    for (k, _) in all.iter().enumerate() {
        for o in names {
            header.push(format!("run{k}_{o}"));
        }
        for i in 1..=NU {
            header.push(format!("run{k}_u{i}"));
        }
    }
    let rows: Vec<Vec<f64>> = (0..QUADROTOR_STEPS)
        .map(|k| {
            let mut r = vec![exact.samples[k].time_s];
            for (_, t) in &all {
                r.extend(&t.samples[k].output);
                r.extend(&t.samples[k].input);
            }
            r
        })
        .collect();
    let csv = options.out_dir.join("quadrotor.csv");
    write_csv(&csv, &header, &rows)?;
    let legend: Vec<String> = all
        .iter()
        .enumerate()
        .map(|(k, (n, _))| format!("run{k} = {n}"))
        .collect();
    let titles = [
        "x [m]",
        "y [m]",
        "z [m]",
        "θ pitch [rad]",
        "φ roll [rad]",
        "ψ yaw [rad]",
        "u1 thrust [N]",
        "u2 pitch torque [N·m]",
        "u3 roll torque [N·m]",
        "u4 yaw torque [N·m]",
    ];
    let panels = titles
        .iter()
        .enumerate()
        .map(|(p, title)| Panel {
            title: (*title).into(),
            series: all
                .iter()
                .enumerate()
                .filter(|(k, _)| *k <= 1 || *k == 3)
                .map(|(k, (name, t))| {
                    let stroke = if k == 0 {
                        Stroke::Solid
                    } else {
                        Stroke::Dashed
                    };
                    series(name, t, stroke, k, move |s| {
                        if p < NY {
                            s.output[p]
                        } else {
                            s.input[p - NY]
                        }
                    })
                })
                .collect(),
        })
        .collect();
    let png = options.out_dir.join("quadrotor.png");
    let text = Figure {
        caption: format!(
            "Quadrotor: exact QP (solid) vs the paper's plain FGM-{n} and Jacobi FGM-{n} (dashed)"
        ),
        x_label: "t [s]".into(),
        panels,
        columns: 2,
        panel_size: (520, 230),
    }
    .render(&png)?;
    writeln!(
        out,
        "wrote {} ({}) and {}{}",
        csv.display(),
        legend.join("; "),
        png.display(),
        if text {
            ""
        } else {
            " (no font: drawn without text)"
        }
    )?;
    Ok(out)
}

/// The closed loops behind `fgmpc simulate ph` (and the README's figures).
#[derive(Clone, Debug)]
pub struct PhRuns {
    /// The six-model fuzzy MPC.
    pub fuzzy: Trajectory,
    /// One linear MPC designed at pH 7.
    pub linear: Trajectory,
    /// The fuzzy design's settings (the default controller's).
    pub config: FuzzyConfig,
}

/// Runs the fuzzy pH controller and the single-model baseline on the Fig. 9 programme, cold
/// start, `iterations` FGM iterations per local model, the default controller's settings.
///
/// # Errors
/// Design or simulation errors.
pub fn ph_runs(iterations: u32, measure_time: bool) -> Result<PhRuns> {
    ph_runs_with(&PhFuzzyConfig::default(), iterations, measure_time)
}

/// As [`ph_runs`] with the fuzzy controller of `spec` (its fuzzy section, input-rate bounds
/// included, and its preconditioner); the baseline is designed with the same horizons and
/// weights (box only).
///
/// # Errors
/// Design or simulation errors.
pub fn ph_runs_with(spec: &PhFuzzyConfig, iterations: u32, measure_time: bool) -> Result<PhRuns> {
    let settings = Settings::plain(iterations);
    let (config, pre) = (spec.fuzzy.clone(), spec.preconditioner());
    let run = |controller| {
        ph_fig9(controller, config.clone(), pre, settings, measure_time).map_err(|e| anyhow!("{e}"))
    };
    Ok(PhRuns {
        fuzzy: run(PhController::Fuzzy)?,
        linear: run(PhController::Linear(7.0))?,
        config,
    })
}

/// Runs the fuzzy pH controller and the single-model baseline (designed at pH 7) on the Fig. 9
/// programme, writes `ph.csv` and `ph.png`, returns the per-step table.
///
/// # Errors
/// Design, simulation or file errors.
pub fn ph(options: &SimulateOptions) -> Result<String> {
    ph_with_config(options, None)
}

/// As [`ph`] with the fuzzy controller of the configuration file `config_file` (`fgmpc simulate ph
/// --config FILE`: a fuzzy pH file, e.g. `examples/ph_rate_limited.yaml`; its fuzzy section,
/// input-rate bounds included, and its preconditioner; `options.iterations` still sets the FGM
/// budget), or the default one. The files are named after the configuration file
/// (`ph_rate_limited.csv` / `.png`), or `ph.csv` / `ph.png`.
///
/// # Errors
/// As [`ph`], and [`load_ph_config`]'s.
pub fn ph_with_config(options: &SimulateOptions, config_file: Option<&Path>) -> Result<String> {
    let spec = match config_file {
        None => PhFuzzyConfig::default(),
        Some(path) => load_ph_config(path)?,
    };
    // With input-rate bounds the comparison is the same fuzzy controller without them (what the
    // bounds cost), otherwise the single linear MPC at pH 7 (what the fuzzy blend buys).
    let rate_limited = spec.fuzzy.input_rate_max.is_some();
    let (fuzzy, linear, config) = if rate_limited {
        let settings = Settings::plain(options.iterations);
        let run = |config: FuzzyConfig| {
            ph_fig9(
                PhController::Fuzzy,
                config,
                spec.preconditioner(),
                settings,
                true,
            )
            .map_err(|e| anyhow!("{e}"))
        };
        let free = FuzzyConfig {
            input_rate_max: None,
            ..spec.fuzzy.clone()
        };
        (run(spec.fuzzy.clone())?, run(free)?, spec.fuzzy.clone())
    } else {
        let r = ph_runs_with(&spec, options.iterations, true)?;
        (r.fuzzy, r.linear, r.config)
    };
    let (other_title, other_legend, other_column, other_name) = if rate_limited {
        (
            "fuzzy, box only (FGM)",
            "fuzzy MPC, box only",
            "box_only",
            "box only",
        )
    } else {
        (
            "single linear MPC at pH 7",
            "linear MPC at pH 7",
            "linear",
            "linear",
        )
    };
    let fuzzy_legend = match &spec.fuzzy.input_rate_max {
        Some(rate) => format!("fuzzy MPC, |ΔqB| ≤ {}", rate[0]),
        None => "fuzzy MPC".to_string(),
    };
    let p = PhParams::default();
    let mut out = String::new();
    writeln!(
        out,
        "pH neutralisation (paper Fig. 9, method §3.3): exact plant, Ts = 30 s, {} samples ({:.1} h); \
         {}, cold start, {:?} scaling; Np = Nc = {}, ρ = {}, \
         scheduling φ = (1 − α)·pH + α·pHʳ with α = {}.",
        fuzzy.samples.len(),
        fuzzy.samples.len() as f64 * 0.5 / 60.0,
        if rate_limited {
            format!(
                "the local QPs by the dual active-set method (box only: FGM {} iterations per \
                 local model)",
                options.iterations
            )
        } else {
            format!("FGM {} iterations per local model", options.iterations)
        },
        spec.preconditioner(),
        config.prediction_horizon,
        config.rate_weight_scale,
        config.schedule_reference_weight
    )?;
    if let Some(rate) = &config.input_rate_max {
        // The largest move of each loop, from the initial input (the plant's at pH 7).
        let q0 = p
            .base_flow_for_ph(mpc_core::sim::closed_loop::PH_PROGRAMME[0].0)
            .unwrap_or(0.0);
        let largest = |t: &Trajectory| {
            let mut previous = q0;
            t.samples.iter().fold(0.0f64, |m, s| {
                let d = (s.input[0] - previous).abs();
                previous = s.input[0];
                m.max(d)
            })
        };
        writeln!(
            out,
            "fuzzy: hard |ΔqB| ≤ {} L/min per sample (dual active-set solves, method §2.4.3): \
             largest |ΔqB| {:.6} (box only: {:.4})",
            rate[0],
            largest(&fuzzy),
            largest(&linear)
        )?;
    }
    writeln!(
        out,
        "{:<12} | {:>8} {:>9} {:>10} {:>10} | {:>8} {:>9} {:>10} {:>10}",
        "step",
        "rise s",
        "overshoot",
        "IAE pH·min",
        "final err",
        "rise s",
        "overshoot",
        "IAE pH·min",
        "final err"
    )?;
    writeln!(
        out,
        "{:<12} | {:^40} | {:^40}",
        "", "fuzzy (6 models)", other_title
    )?;
    for (f, l) in fuzzy.step_metrics(0).iter().zip(linear.step_metrics(0)) {
        writeln!(
            out,
            "{:<12} | {:>8} {:>8.1}% {:>10.3} {:>10.1e} | {:>8} {:>8.1}% {:>10.3} {:>10.1e}",
            format!("{:.1} → {:.1}", f.from_reference, f.to_reference),
            fmt_time(f.rise_time_s),
            f.overshoot_percent,
            f.iae / 60.0,
            f.final_error,
            fmt_time(l.rise_time_s),
            l.overshoot_percent,
            l.iae / 60.0,
            l.final_error
        )?;
    }
    for (name, t) in [("fuzzy", &fuzzy), (other_name, &linear)] {
        writeln!(
            out,
            "{name}: 0 ≤ qB ≤ 0.5 at every sample: {}; median step {:.1} µs",
            if t.inputs_within(&[p.base_flow_min], &[p.base_flow_max]) {
                "yes"
            } else {
                "NO"
            },
            median_us(t.timing.iter().map(|s| s.control_ns))
        )?;
    }
    std::fs::create_dir_all(&options.out_dir)
        .with_context(|| format!("creating {}", options.out_dir.display()))?;
    let m = fuzzy.samples[0].control.validities.len();
    let mut header: Vec<String> = ["t_s", "reference_ph", "fuzzy_ph", "fuzzy_qb_l_min"]
        .map(String::from)
        .to_vec();
    header.extend((0..m).map(|j| format!("fuzzy_w{j}")));
    header.extend([
        format!("{other_column}_ph"),
        format!("{other_column}_qb_l_min"),
    ]);
    let rows: Vec<Vec<f64>> = fuzzy
        .samples
        .iter()
        .zip(&linear.samples)
        .map(|(f, l)| {
            let mut r = vec![f.time_s, f.reference[0], f.output[0], f.input[0]];
            r.extend(&f.control.validities);
            r.extend([l.output[0], l.input[0]]);
            r
        })
        .collect();
    // The default controller's files are ph.csv / ph.png; a configuration file's are named
    // after it (examples/ph_rate_limited.yaml → ph_rate_limited.csv / .png).
    let stem = config_file
        .and_then(|c| c.file_stem())
        .map_or_else(|| "ph".to_string(), |s| s.to_string_lossy().into_owned());
    let csv = options.out_dir.join(format!("{stem}.csv"));
    write_csv(&csv, &header, &rows)?;
    let minutes = |t: &Trajectory, f: &dyn Fn(&Sample) -> f64, name: &str, stroke, color| Series {
        name: name.into(),
        points: t.samples.iter().map(|s| (s.time_s / 60.0, f(s))).collect(),
        stroke,
        color,
    };
    let panels = vec![
        Panel {
            title: "pH".into(),
            series: vec![
                minutes(&fuzzy, &|s| s.reference[0], "reference", Stroke::Dashed, 5),
                minutes(&fuzzy, &|s| s.output[0], &fuzzy_legend, Stroke::Solid, 0),
                minutes(&linear, &|s| s.output[0], other_legend, Stroke::Solid, 1),
            ],
        },
        Panel {
            title: "qB [L/min]".into(),
            series: vec![
                minutes(&fuzzy, &|s| s.input[0], &fuzzy_legend, Stroke::Solid, 0),
                minutes(&linear, &|s| s.input[0], other_legend, Stroke::Solid, 1),
            ],
        },
        Panel {
            title: "model validities ω".into(),
            series: (0..m)
                .map(|j| {
                    minutes(
                        &fuzzy,
                        &move |s: &Sample| s.control.validities[j],
                        &format!("model {j}"),
                        Stroke::Solid,
                        j,
                    )
                })
                .collect(),
        },
    ];
    let png = options.out_dir.join(format!("{stem}.png"));
    let text = Figure {
        caption: match &config.input_rate_max {
            None => "pH neutralisation: fuzzy multi-model MPC vs one linear MPC (FGM)".into(),
            Some(rate) => format!(
                "pH neutralisation: fuzzy MPC with |ΔqB| ≤ {} L/min per sample vs box only",
                rate[0]
            ),
        },
        x_label: "t [min]".into(),
        panels,
        columns: 1,
        panel_size: (1000, 260),
    }
    .render(&png)?;
    writeln!(
        out,
        "wrote {} and {}{}",
        csv.display(),
        png.display(),
        if text {
            ""
        } else {
            " (no font: drawn without text)"
        }
    )?;
    Ok(out)
}

/// A fuzzy pH configuration file (`fuzzy:` and `solver:` keys, validated and designed once).
///
/// # Errors
/// The file cannot be read, does not validate, or is a linear controller's.
pub fn load_ph_config(path: &Path) -> Result<PhFuzzyConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    match ControllerSpec::from_yaml(&text, &path.display().to_string())? {
        ControllerSpec::PhFuzzy(c) => Ok(c),
        ControllerSpec::Linear(_) => Err(anyhow!(
            "{}: a linear controller's file; `fgmpc simulate ph --config` takes a fuzzy pH file \
             (top-level `fuzzy:` key, e.g. examples/ph_rate_limited.yaml)",
            path.display()
        )),
    }
}

/// The fuzzy pH design: centres, gains, per-model Lh, μ, κ and iteration bounds, and the memory
/// of eq 48 against the board.
///
/// # Errors
/// Design errors.
pub fn info_ph() -> Result<String> {
    let spec = PhFuzzyConfig::default();
    let (config, pre) = (spec.fuzzy.clone(), spec.preconditioner());
    let d =
        ph_fuzzy_design(&PhParams::default(), config.clone(), pre).map_err(|e| anyhow!("{e}"))?;
    let mut out = String::new();
    writeln!(
        out,
        "Fuzzy pH MPC (method §3.3): {} local models, Np = {}, Nc = {}, n = {} per model, Q = {:?}, \
         λʲ = ωʲ·ρ·gainⱼ², ρ = {}, {:?} scaling, scheduling φ = (1 − α)·pH + α·pHʳ, α = {}.",
        d.locals.len(),
        config.prediction_horizon,
        config.control_horizon,
        d.n(),
        config.output_weights,
        config.rate_weight_scale,
        pre,
        config.schedule_reference_weight
    )?;
    writeln!(
        out,
        "Centres: fuzzy c-means (fuzzifier 2, deterministic start) of 201 steady-state points over \
         0 ≤ qB ≤ 0.5, equally spaced in arc length of the normalised titration curve."
    )?;
    writeln!(
        out,
        "Lh, μ: Weyl bounds λmax(H₀)+λ·λmax(M), λmin(H₀)+λ·λmin(M) of the scaled Hessian; iterations: \
         certified cold-start count for ε = 1e-6 (method §2.6)."
    )?;
    writeln!(
        out,
        "{:>2} {:>9} {:>7} {:>9} {:>10} {:>11} {:>11} {:>8} {:>8} {:>9} {:>9}",
        "j",
        "qB L/min",
        "pH",
        "gain",
        "λ(ω=1)",
        "Lh(ω=1)",
        "μ(ω=1)",
        "κ(ω=1)",
        "κ(ω→0)",
        "i(ω=1)",
        "i(ω=.1)"
    )?;
    for (j, l) in d.locals.iter().enumerate() {
        let (lh, mu) = l.bounds_at(1.0);
        let (lh0, mu0) = l.bounds_at(0.0);
        let it = |w| {
            l.certified_iterations(w, 1e-6)
                .map_or("—".into(), |i| i.to_string())
        };
        writeln!(
            out,
            "{j:>2} {:>9.4} {:>7.3} {:>9.3} {:>10.3} {:>11.4e} {:>11.4e} {:>8.1} {:>8.1} {:>9} {:>9}",
            l.operating_input,
            l.operating_schedule,
            l.gain,
            l.rate_weight,
            lh,
            mu,
            lh / mu,
            lh0 / mu0,
            it(1.0),
            it(0.1)
        )?;
    }
    let b = d.buffers::<f32>();
    let eq48 = d.paper_memory_bytes(4);
    let flash = 4 * b.constant_len();
    let ram = 4 * b.mutable_len();
    writeln!(
        out,
        "Memory (f32): eq 48 gives {eq48} B of constants ({:.1} % of 256 KB flash); ours hold {flash} B \
         ({:.1} %: H₀ and M per model, gains, bounds, memberships); RAM {ram} B = state + one \
         workspace ({:.1} % of 32 KB; the paper's six work vectors of Nc·ni: {} B).",
        100.0 * eq48 as f64 / 262_144.0,
        100.0 * flash as f64 / 262_144.0,
        100.0 * ram as f64 / 32_768.0,
        6 * config.control_horizon * 4
    )?;
    Ok(out)
}

/// Fig. 8 on this host: mean time of one fuzzy control step (all local models with ω > 0, f32
/// as on the board) against i_max, for Np = Nc ∈ `horizons`, averaged over 20 states.
///
/// # Errors
/// Design errors.
pub fn fig8(horizons: &[usize], iterations: &[u32]) -> Result<String> {
    let params = PhParams::default();
    let mut out = String::new();
    writeln!(
        out,
        "Fig. 8 on this host: µs per fuzzy control step (f32, cold start, Jacobi scaling, 6 local \
         models; models with ω = 0 are skipped: on average {{s}} solved), mean of 20 states × 50 \
         repetitions."
    )?;
    let mut header = format!("{:>8}", "i_max");
    for h in horizons {
        header += &format!(" {:>12}", format!("Np=Nc={h}"));
    }
    let mut table = vec![header];
    let mut solved_total = (0u64, 0u64);
    let mut iterations_run = (0u64, 0u64);
    let mut columns = vec![];
    for &h in horizons {
        let config = FuzzyConfig {
            prediction_horizon: h,
            control_horizon: h,
            ..FuzzyConfig::default()
        };
        let d = ph_fuzzy_design(&params, config, PhFuzzyConfig::default().preconditioner())
            .map_err(|e| anyhow!("Np = Nc = {h}: {e}"))?;
        let b = d.buffers::<f32>();
        let mut col = vec![];
        for &it in iterations {
            let mut c =
                HostFuzzy::new(&b, Settings::plain(it), &[0.3]).map_err(|e| anyhow!("{e}"))?;
            let mut total_ns = 0u128;
            let mut count = 0u128;
            for k in 0..20 {
                // States across the operating range, set-points across the envelope.
                let qb = 0.02 + 0.46 * k as f64 / 19.0;
                let x = params
                    .steady_state(qb)
                    .ok_or_else(|| anyhow!("steady state"))?;
                let y = params.ph(&x).ok_or_else(|| anyhow!("pH"))?;
                // Small set-point changes keep the box inactive, so the FGM runs its full i_max
                // (an all-clamped start is an exact fixed point and exits after one iteration).
                let r = y + if k % 2 == 0 { 0.05 } else { -0.05 };
                let (x32, y32, r32) = (x.map(|v| v as f32), [y as f32], [r as f32]);
                for _ in 0..50 {
                    c.state.restart();
                    let t = Instant::now();
                    let rep = c.step(&x32, &y32, &r32);
                    total_ns += t.elapsed().as_nanos();
                    count += 1;
                    solved_total.0 += u64::from(rep.models_solved);
                    solved_total.1 += 1;
                    iterations_run.0 += u64::from(rep.iterations);
                    iterations_run.1 += u64::from(rep.models_solved) * u64::from(it);
                }
            }
            col.push(total_ns as f64 / count as f64 / 1e3);
        }
        columns.push(col);
    }
    for (i, it) in iterations.iter().enumerate() {
        let mut line = format!("{it:>8}");
        for col in &columns {
            line += &format!(" {:>12.2}", col[i]);
        }
        table.push(line);
    }
    let solved = solved_total.0 as f64 / solved_total.1.max(1) as f64;
    out = out.replace("{s}", &format!("{solved:.2}"));
    writeln!(
        out,
        "set-points pH(x) ± 0.05 (box inactive); iterations run / budgeted: {:.1} %",
        100.0 * iterations_run.0 as f64 / iterations_run.1.max(1) as f64
    )?;
    out += &(table.join("\n") + "\n");
    Ok(out)
}
