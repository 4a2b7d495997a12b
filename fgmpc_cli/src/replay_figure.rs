//! `fgmpc replay FILE --plot PNG`: a recorded closed loop as a figure, drawn from the bag alone
//! (the states the controller received, the references it was given, the commands it sent):
//! every output against its reference and, where the controller limits it, its limits; every
//! input against its box; and, for a controller with input-rate bounds, every move
//! u(k) − u(k−1) against ±δ.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use mpc_core::design::fuzzy::ph_fuzzy_design;
use mpc_core::design::{ControllerSpec, Preconditioner};
use mpc_core::plant::PhParams;
use mpc_ros::convert::PlantKind;

use crate::plot::{Figure, Panel, Series, Stroke};

/// What the figure needs of a recording, decoded by `replay`.
pub(crate) struct RecordedRun<'a> {
    /// The plant of the bag.
    pub plant: PlantKind,
    /// The controller stored in the bag.
    pub controller: &'a ControllerSpec,
    /// Measured outputs y by stamp (ns).
    pub outputs: BTreeMap<i64, Vec<f64>>,
    /// References in force from each stamp on.
    pub references: Vec<(i64, Vec<f64>)>,
    /// Commands by stamp.
    pub commands: &'a BTreeMap<i64, Vec<f64>>,
    /// u(−1): the input before the first command.
    pub initial_input: Vec<f64>,
    /// Input names.
    pub input_names: Vec<String>,
}

/// The limits a controller enforces, as drawable lines.
struct Limits {
    u_min: Vec<f64>,
    u_max: Vec<f64>,
    rate: Option<Vec<f64>>,
    y_min: Vec<Option<f64>>,
    y_max: Vec<Option<f64>>,
}

fn limits(spec: &ControllerSpec, ny: usize) -> Result<Limits> {
    Ok(match spec {
        ControllerSpec::Linear(c) => {
            let design = c.design()?;
            let (mut y_min, mut y_max) = (vec![None; ny], vec![None; ny]);
            // Limits on outputs of the model only (not on other combinations of the state).
            if let Some(l) = c.output_limits.as_deref() {
                if l.constrained_outputs.is_none() {
                    for (i, v) in l.min.iter().flatten().enumerate().take(ny) {
                        y_min[i] = v.filter(|v| v.is_finite());
                    }
                    for (i, v) in l.max.iter().flatten().enumerate().take(ny) {
                        y_max[i] = v.filter(|v| v.is_finite());
                    }
                }
            }
            Limits {
                u_min: design.problem.u_min.iter().copied().collect(),
                u_max: design.problem.u_max.iter().copied().collect(),
                rate: c.input_rate_max.as_deref().map(<[f64]>::to_vec),
                y_min,
                y_max,
            }
        }
        ControllerSpec::PhFuzzy(c) => {
            let design = ph_fuzzy_design(
                &PhParams::default(),
                c.fuzzy.clone(),
                Preconditioner::Jacobi,
            )?;
            Limits {
                u_min: design.u_min.iter().copied().collect(),
                u_max: design.u_max.iter().copied().collect(),
                rate: c.fuzzy.input_rate_max.clone(),
                y_min: vec![None; ny],
                y_max: vec![None; ny],
            }
        }
    })
}

fn output_names(plant: PlantKind, ny: usize) -> Vec<String> {
    match plant {
        PlantKind::Quadrotor => [
            "x (m)",
            "y (m)",
            "z (m)",
            "θ pitch (rad)",
            "φ roll (rad)",
            "ψ yaw (rad)",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        PlantKind::Ph => vec!["pH".into()],
        PlantKind::Linear => (0..ny).map(|i| format!("y{i}")).collect(),
    }
}

fn constant(name: &str, value: f64, t0: f64, t1: f64, color: usize) -> Series {
    Series {
        name: name.into(),
        points: vec![(t0, value), (t1, value)],
        stroke: Stroke::Dashed,
        color,
    }
}

/// Draws `run` to `path`; returns whether text could be drawn (see [`Figure::render`]).
///
/// # Errors
/// The controller does not design, or the file cannot be written.
pub(crate) fn render(run: &RecordedRun<'_>, title: &str, path: &Path) -> Result<bool> {
    let ny = run.outputs.values().next().map_or(0, Vec::len);
    let limits = limits(run.controller, ny)?;
    let end_ns = run
        .outputs
        .keys()
        .chain(run.commands.keys())
        .max()
        .copied()
        .unwrap_or(0);
    // Minutes for long runs (the pH reactor), seconds otherwise.
    let (scale, unit) = if end_ns as f64 * 1e-9 > 600.0 {
        (1e-9 / 60.0, "t (min)")
    } else {
        (1e-9, "t (s)")
    };
    let t = |ns: i64| ns as f64 * scale;
    let (t0, t1) = (0.0, t(end_ns));
    let mut panels = Vec::new();
    for (i, name) in output_names(run.plant, ny).into_iter().enumerate() {
        let mut series = vec![Series {
            name: "measured".into(),
            points: run.outputs.iter().map(|(k, y)| (t(*k), y[i])).collect(),
            stroke: Stroke::Solid,
            color: 0,
        }];
        // The reference as a staircase.
        let mut points = Vec::new();
        for (j, (k, r)) in run.references.iter().enumerate() {
            if j > 0 {
                points.push((t(*k), run.references[j - 1].1[i]));
            }
            points.push((t(*k), r[i]));
        }
        if let Some((_, r)) = run.references.last() {
            points.push((t1, r[i]));
        }
        series.push(Series {
            name: "reference".into(),
            points,
            stroke: Stroke::Dashed,
            color: 1,
        });
        if let Some(v) = limits.y_min[i] {
            series.push(constant("lower limit", v, t0, t1, 5));
        }
        if let Some(v) = limits.y_max[i] {
            series.push(constant("upper limit", v, t0, t1, 5));
        }
        panels.push(Panel {
            title: name,
            series,
        });
    }
    for (i, name) in run.input_names.iter().enumerate() {
        let mut series = vec![Series {
            name: "command".into(),
            points: run.commands.iter().map(|(k, u)| (t(*k), u[i])).collect(),
            stroke: Stroke::Solid,
            color: 2,
        }];
        for (bound, v) in [
            ("lower bound", limits.u_min[i]),
            ("upper bound", limits.u_max[i]),
        ] {
            if v.is_finite() {
                series.push(constant(bound, v, t0, t1, 5));
            }
        }
        panels.push(Panel {
            title: name.clone(),
            series,
        });
    }
    if let Some(rate) = &limits.rate {
        for (i, name) in run.input_names.iter().enumerate() {
            let mut previous = run.initial_input.get(i).copied().unwrap_or(0.0);
            let points = run
                .commands
                .iter()
                .map(|(k, u)| {
                    let m = u[i] - previous;
                    previous = u[i];
                    (t(*k), m)
                })
                .collect();
            let mut series = vec![Series {
                name: "move u(k) − u(k−1)".into(),
                points,
                stroke: Stroke::Solid,
                color: 3,
            }];
            if rate[i].is_finite() {
                series.push(constant("+δ", rate[i], t0, t1, 5));
                series.push(constant("−δ", -rate[i], t0, t1, 5));
            }
            panels.push(Panel {
                title: format!("move of {name}"),
                series,
            });
        }
    }
    let figure = Figure {
        caption: title.to_string(),
        x_label: unit.into(),
        columns: 2,
        panel_size: (560, 300),
        panels,
    };
    figure.render(path)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    /// The golden quadrotor bag drawn: 6 outputs and 4 inputs (box only: no move panels) in two
    /// columns of 560 × 300 px.
    #[test]
    fn golden_bag_figure() {
        let bag = Path::new(env!("CARGO_MANIFEST_DIR")).join("../bags/quadrotor_hover.mcap");
        let dir = std::env::temp_dir().join(format!("fgmpc_replay_figure_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("hover.png");
        let text = crate::replay::plot(&bag, &out).unwrap();
        let png = std::fs::read(&out).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        // IHDR: width and height, big-endian, at bytes 16..24.
        let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
        let header = if text { 40 } else { 10 };
        assert_eq!((width, height), (2 * 560, 5 * 300 + header));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
