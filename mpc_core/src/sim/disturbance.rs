//! Disturbances for realistic runs: input and output steps and seeded Gaussian measurement noise.
//!
//! The noise generator is a SplitMix64 stream (Steele, Lea & Flood, "Fast splittable
//! pseudorandom number generators", OOPSLA 2014) turned Gaussian by the Box–Muller transform, so
//! a run is bit-for-bit reproducible from its seed on every platform.

/// SplitMix64 pseudorandom generator: 64-bit state, full period 2⁶⁴.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator whose stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in the open interval (0, 1): 53 random bits, offset by half an ulp so that 0 never
    /// occurs (Box–Muller takes its logarithm).
    pub fn next_open01(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
    }
}

/// Standard normal deviates from [`SplitMix64`] by the Box–Muller transform; the second deviate
/// of each pair is kept for the next call.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianRng {
    uniform: SplitMix64,
    spare: Option<f64>,
}

impl GaussianRng {
    /// A generator whose stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            uniform: SplitMix64::new(seed),
            spare: None,
        }
    }

    /// Next standard normal deviate (mean 0, variance 1).
    pub fn next_standard_normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let radius = (-2.0 * self.uniform.next_open01().ln()).sqrt();
        let angle = core::f64::consts::TAU * self.uniform.next_open01();
        self.spare = Some(radius * angle.sin());
        radius * angle.cos()
    }
}

/// A step added to a signal from `time_s` on (inclusive).
#[derive(Debug, Clone, PartialEq)]
pub struct StepDisturbance {
    /// Simulated time at which the step starts, s.
    pub time_s: f64,
    /// Step size per component, in the signal's units (its length is the signal's dimension).
    pub magnitude: Vec<f64>,
}

impl StepDisturbance {
    /// Adds the step to `signal` if `time_s` has been reached.
    pub fn apply(&self, time_s: f64, signal: &mut [f64]) {
        if time_s >= self.time_s {
            for (s, d) in signal.iter_mut().zip(&self.magnitude) {
                *s += d;
            }
        }
    }
}

/// Zero-mean Gaussian noise with a standard deviation per component.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseSpec {
    /// Standard deviation per component, in the signal's units.
    pub std_dev: Vec<f64>,
    /// Seed of the generator.
    pub seed: u64,
}

/// The disturbances of one run; every part is optional (all `None` by default).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Disturbances {
    /// Added to the commanded input before it reaches the plant (an actuator offset; the plant's
    /// own input saturation applies afterwards).
    pub input_step: Option<StepDisturbance>,
    /// Added to the measured output.
    pub output_step: Option<StepDisturbance>,
    /// Noise on the measured output.
    pub output_noise: Option<NoiseSpec>,
    /// Noise on the measured full state (for controllers that measure states).
    pub state_noise: Option<NoiseSpec>,
}

/// A noise source: a [`NoiseSpec`] with its running generator.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseSource {
    std_dev: Vec<f64>,
    rng: GaussianRng,
}

impl NoiseSource {
    /// The source of `spec`, starting its stream at the seed.
    pub fn new(spec: &NoiseSpec) -> Self {
        Self {
            std_dev: spec.std_dev.clone(),
            rng: GaussianRng::new(spec.seed),
        }
    }

    /// Adds one draw to every component of `signal` (components beyond the spec's length get
    /// none).
    pub fn apply(&mut self, signal: &mut [f64]) {
        for (s, sd) in signal.iter_mut().zip(&self.std_dev) {
            *s += sd * self.rng.next_standard_normal();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_is_deterministic_and_uniform_in_open_interval() {
        let (mut a, mut b) = (SplitMix64::new(42), SplitMix64::new(42));
        for _ in 0..1000 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
        let mut c = SplitMix64::new(0);
        let n = 100_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let u = c.next_open01();
            assert!(u > 0.0 && u < 1.0);
            sum += u;
        }
        // Mean of n uniforms: standard error 1/sqrt(12 n) ≈ 9e-4; 5 sigma.
        assert!((sum / n as f64 - 0.5).abs() < 5e-3);
    }

    #[test]
    fn gaussian_moments() {
        let mut g = GaussianRng::new(7);
        let n = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let z = g.next_standard_normal();
            s1 += z;
            s2 += z * z;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        // Standard errors: mean 1/sqrt(n) ≈ 2.2e-3, variance sqrt(2/n) ≈ 3.2e-3; 5 sigma.
        assert!(mean.abs() < 1.2e-2, "{mean}");
        assert!((var - 1.0).abs() < 1.6e-2, "{var}");
    }

    #[test]
    fn step_applies_from_its_time() {
        let step = StepDisturbance {
            time_s: 1.0,
            magnitude: vec![0.5, -1.0],
        };
        let mut y = [1.0, 1.0];
        step.apply(0.99, &mut y);
        assert_eq!(y, [1.0, 1.0]);
        step.apply(1.0, &mut y);
        assert_eq!(y, [1.5, 0.0]);
    }
}
