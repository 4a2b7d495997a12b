//! The firmware's benchmark under QEMU: run it, parse its lines, and print them beside the
//! paper's board figures (`fgmpc table1 --target qemu`).

use anyhow::{anyhow, bail, Context, Result};
use mpc_node::link::qemu_link_args;
use std::path::Path;
use std::process::Stdio;

/// One line of the firmware's QEMU benchmark output.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchLine {
    /// Benchmark name (`quadrotor_step_it30`, `ph_step_all6_models_it50`, …).
    pub name: String,
    /// Instructions per call (deterministic under `-icount shift=0`).
    pub instructions: f64,
    /// The CPI factor the firmware assumes for its estimate.
    pub cpi: f64,
}

impl BenchLine {
    /// Estimated milliseconds at 80 MHz with the stated CPI (an assumption, not a measurement).
    pub fn estimated_ms(&self) -> f64 {
        self.instructions * self.cpi / 80e6 * 1e3
    }
}

/// Parses `bench NAME reps=R total=T per_call=P instructions est_at_80MHz_cpiC=Eus` lines.
pub fn parse_bench(text: &str) -> Vec<BenchLine> {
    text.lines()
        .filter_map(|l| {
            let mut w = l.strip_prefix("bench ")?.split_whitespace();
            let name = w.next()?.to_string();
            let mut instructions = None;
            let mut cpi = None;
            let mut instruction_unit = false;
            for t in w {
                if let Some(v) = t.strip_prefix("per_call=") {
                    instructions = v.parse::<f64>().ok();
                } else if t == "instructions" {
                    instruction_unit = true;
                } else if let Some(v) = t.strip_prefix("est_at_80MHz_cpi") {
                    cpi = v.split('=').next().and_then(|c| c.parse::<f64>().ok());
                }
            }
            instruction_unit.then_some(())?;
            Some(BenchLine {
                name,
                instructions: instructions?,
                cpi: cpi?,
            })
        })
        .collect()
}

/// The stack high-water mark of the link application serving both controllers, bytes, from the
/// bench output's `stack high-water of the link app with both controllers: N bytes` line.
pub fn parse_link_stack_high_water(text: &str) -> Option<u64> {
    text.lines().find_map(|l| {
        l.strip_prefix("stack high-water of the link app with both controllers: ")?
            .split_whitespace()
            .next()?
            .parse()
            .ok()
    })
}

/// Runs the firmware's `bench` mode under QEMU (`-icount shift=0`, 120 s at most) and parses it.
///
/// # Errors
/// No image or QEMU, a failing run, or no benchmark lines.
pub fn run_qemu_bench(image: &Path) -> Result<Vec<BenchLine>> {
    let text = qemu_bench_output(image)?;
    let lines = parse_bench(&text);
    if lines.is_empty() {
        return Err(anyhow!("no benchmark lines in:\n{text}"));
    }
    Ok(lines)
}

/// Runs the firmware's `bench` mode under QEMU (`-icount shift=0`, 120 s at most) and returns
/// its output.
///
/// # Errors
/// No image or QEMU, or a failing run.
pub fn qemu_bench_output(image: &Path) -> Result<String> {
    if !image.is_file() {
        bail!(
            "no firmware image at {} (build it: cd firmware && cargo build --release)",
            image.display()
        );
    }
    let mut args = qemu_link_args(image, "bench");
    // The benchmark: exact instruction counting (sleep=on is QEMU's default), no serial port.
    if let Some(i) = args.iter().position(|a| a.starts_with("shift=0")) {
        args[i] = "shift=0".into();
    }
    if let Some(i) = args.iter().position(|a| a == "stdio") {
        args[i] = "null".into();
    }
    let out = std::process::Command::new("timeout")
        .arg("120")
        .arg("qemu-system-arm")
        .args(&args)
        .stdin(Stdio::null())
        .output()
        .context("starting qemu-system-arm (apt-get install qemu-system-arm)")?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    if !out.status.success() {
        bail!("firmware bench under QEMU failed ({}):\n{text}", out.status);
    }
    Ok(text)
}

/// `fgmpc table1 --target qemu`: the QEMU instruction counts of one whole control step and
/// their estimated time at 80 MHz beside the paper's milliseconds on the board.
///
/// # Errors
/// As [`run_qemu_bench`].
pub fn table1_qemu(image: &Path, paper: &[(u32, f64, f64)]) -> Result<String> {
    use std::fmt::Write as _;
    let text = qemu_bench_output(image)?;
    let lines = parse_bench(&text);
    if lines.is_empty() {
        return Err(anyhow!("no benchmark lines in:\n{text}"));
    }
    let cpi = lines.first().map_or(1.5, |l| l.cpi);
    let find = |name: &str| lines.iter().find(|l| l.name == name);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "On target: the firmware under QEMU mps2-an386 (Cortex-M4F, -icount shift=0), one whole \
         control step (y = C x, linear term, cold start, FGM with Jacobi scaling, input) at the \
         k = 0 scenario, f32.\nCounts are instructions (SysTick × 40), deterministic, not cycles; \
         est. ms = instructions × CPI {cpi} / 80 MHz, the CPI an assumption (flash wait states, \
         2-cycle loads, 3-cycle vmla); real cycles come from DWT on the board (`--features \
         board-bench`). The paper's board: double precision in software."
    );
    let _ = writeln!(
        out,
        "  {:>22} | {:>9} | {:>12} {:>10} | {:>7}",
        "iterations", "paper ms", "QEMU instr", "est. ms", "speed-up"
    );
    for &(iterations, _, paper_ms) in paper {
        if let Some(l) = find(&format!("quadrotor_step_it{iterations}")) {
            let ms = l.estimated_ms();
            let _ = writeln!(
                out,
                "  {:>22} | {:>9.2} | {:>12.0} {:>10.3} | {:>6.0}×",
                iterations,
                paper_ms,
                l.instructions,
                ms,
                paper_ms / ms
            );
        }
    }
    for l in &lines {
        let label = if let Some(rest) = l.name.strip_prefix("quadrotor_step_it") {
            match rest.split_once("_finish") {
                Some((it, rounds)) => format!("{it} + finish({rounds})"),
                None => continue,
            }
        } else if let Some(rest) = l.name.strip_prefix("ph_step_") {
            format!("pH {rest}")
        } else {
            continue;
        };
        let _ = writeln!(
            out,
            "  {:>22} | {:>9} | {:>12.0} {:>10.3} |",
            label,
            "—",
            l.instructions,
            l.estimated_ms()
        );
    }
    if let Some(bytes) = parse_link_stack_high_water(&text) {
        let _ = writeln!(
            out,
            "Stack high-water of the link application serving both controllers (painted stack, \
             QEMU): {bytes} B"
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_lines_parse() {
        let l = parse_bench(
            "bench counts: instructions under QEMU\n\
             bench quadrotor_step_it30 reps=10 total=254000 per_call=25400.0 instructions est_at_80MHz_cpi1.5=476.2us\n\
               status=1 iterations=30\n\
             bench crc reps=1 total=5 per_call=5.0 cycles\n",
        );
        assert_eq!(
            l,
            vec![BenchLine {
                name: "quadrotor_step_it30".into(),
                instructions: 25400.0,
                cpi: 1.5
            }]
        );
        assert!((l[0].estimated_ms() - 0.47625).abs() < 1e-12);
    }

    #[test]
    fn stack_high_water_parses() {
        let text = "stack high-water of the link app with both controllers: 11808 bytes (20 \
                    commands, 0 faults, 21 replies)\nstack high-water: 11900 bytes (mode bench)\n";
        assert_eq!(parse_link_stack_high_water(text), Some(11808));
        assert_eq!(parse_link_stack_high_water("bench x\n"), None);
    }
}
