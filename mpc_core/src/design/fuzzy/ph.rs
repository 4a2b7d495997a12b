//! The pH plant's fuzzy design (method §3.2–3.3, see the module docs of
//! [`crate::design::fuzzy`]): operating data, centres, local models, the reference envelope, the
//! six-model design and the single-model baseline.

use super::{
    fuzzy_c_means, local_gain, FuzzyConfig, FuzzyDesign, FuzzyDesignError, LocalModels, Memberships,
};
use crate::design::condense::{Design, Preconditioner, Problem};
use crate::design::model::{discretise_zoh, DiscreteModel};
use crate::plant::ph::{self, PhParams};
use nalgebra::{DMatrix, DVector};

/// The pH plant's steady-state operating data over the input range: `samples` points of the
/// titration curve in the unit square (qB/range, (pH − pH_min)/(pH_max − pH_min)), equally
/// spaced in arc length (see the module docs).
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] if the titration curve cannot be evaluated or `samples < 2`.
pub fn ph_operating_data(
    params: &PhParams,
    samples: usize,
) -> Result<Vec<Vec<f64>>, FuzzyDesignError> {
    if samples < 2 {
        return Err(FuzzyDesignError::Invalid("samples: need ≥ 2".into()));
    }
    let (lo, hi) = (params.base_flow_min, params.base_flow_max);
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(FuzzyDesignError::Invalid(format!(
            "base flow range [{lo}, {hi}] is empty or not finite"
        )));
    }
    let titration = |q: f64| {
        params
            .titration(q)
            .ok_or_else(|| FuzzyDesignError::Invalid(format!("titration at qB = {q} failed")))
    };
    // A fine polyline (≈ 1e-4 L/min steps) resolves the steep part's arc length to < 0.1 %.
    let fine = 4000;
    let mut curve = Vec::with_capacity(fine + 1);
    for i in 0..=fine {
        let q = lo + (hi - lo) * i as f64 / fine as f64;
        curve.push((q, titration(q)?));
    }
    let (p_lo, p_hi) = (curve[0].1, curve[fine].1);
    let normal = |(q, p): (f64, f64)| [(q - lo) / (hi - lo), (p - p_lo) / (p_hi - p_lo)];
    let mut arc = vec![0.0];
    for w in curve.windows(2) {
        let (a, b) = (normal(w[0]), normal(w[1]));
        arc.push(arc.last().copied().unwrap_or(0.0) + (b[0] - a[0]).hypot(b[1] - a[1]));
    }
    let total = arc[fine];
    let mut out = Vec::with_capacity(samples);
    let mut seg = 0;
    for k in 0..samples {
        let s = total * k as f64 / (samples - 1) as f64;
        while seg + 1 < fine && arc[seg + 1] < s {
            seg += 1;
        }
        let t = ((s - arc[seg]) / (arc[seg + 1] - arc[seg])).clamp(0.0, 1.0);
        let (a, b) = (normal(curve[seg]), normal(curve[seg + 1]));
        out.push(vec![a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
    }
    Ok(out)
}

/// Points of [`ph_operating_data`] that [`ph_centres`] clusters.
pub const PH_CLUSTER_POINTS: usize = 201;

/// Most iterations of fuzzy c-means in [`ph_centres`]. Each costs about
/// `PH_CLUSTER_POINTS · models²` distance ratios, so the configuration budget bounds the models
/// by it ([`crate::design::config::budget::MAX_CLUSTERED_MODELS`]).
pub const PH_CLUSTER_MAX_ITERATIONS: usize = 10_000;

/// Operating points of the pH plant (qB, L/min, increasing): fuzzy c-means of
/// [`ph_operating_data`] ([`PH_CLUSTER_POINTS`] points, fuzzifier 2), the centres' qB
/// coordinates.
///
/// # Errors
/// As [`ph_operating_data`] and [`fuzzy_c_means`].
pub fn ph_centres(params: &PhParams, models: usize) -> Result<Vec<f64>, FuzzyDesignError> {
    let data = ph_operating_data(params, PH_CLUSTER_POINTS)?;
    let result = fuzzy_c_means(&data, models, 2.0, PH_CLUSTER_MAX_ITERATIONS, 1e-12)?;
    let (lo, hi) = (params.base_flow_min, params.base_flow_max);
    let mut centres: Vec<f64> = result
        .centres
        .iter()
        .map(|c| lo + c[0] * (hi - lo))
        .collect();
    centres.sort_by(f64::total_cmp);
    Ok(centres)
}

/// The pH plant linearised at the steady state of base flow `qb` and discretised by ZOH at
/// Ts (in minutes): `A = e^{−(qA+qB)Ts/V} I`, `B` from `∂f/∂qB`, `C = ∂pH/∂x`.
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] if the steady state or pH cannot be computed at `qb`.
pub fn ph_local_model(params: &PhParams, qb: f64) -> Result<DiscreteModel, FuzzyDesignError> {
    let fail = || FuzzyDesignError::Invalid(format!("pH plant: no steady state at qB = {qb}"));
    let x = params.steady_state(qb).ok_or_else(fail)?;
    let (_, grad) = params.ph_and_gradient(&x).ok_or_else(fail)?;
    let ja = params.jacobian_state(qb);
    let jb = params.jacobian_input(&x);
    let a = DMatrix::from_fn(ph::NX, ph::NX, |i, j| ja[i][j]);
    let b = DMatrix::from_fn(ph::NX, 1, |i, _| jb[i]);
    let c = DMatrix::from_fn(1, ph::NX, |_, j| grad[j]);
    Ok(discretise_zoh(&a, &b, &c, params.sample_time_min()))
}

/// The reference envelope of the pH controllers: the titration values at the input bounds.
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] if the titration curve cannot be evaluated.
pub fn ph_reference_envelope(params: &PhParams) -> Result<(f64, f64), FuzzyDesignError> {
    let t = |q| {
        params
            .titration(q)
            .ok_or_else(|| FuzzyDesignError::Invalid(format!("titration at qB = {q} failed")))
    };
    Ok((t(params.base_flow_min)?, t(params.base_flow_max)?))
}

/// The fuzzy pH controller of method §3.3: centres (given or from fuzzy c-means), local models,
/// memberships on the measured pH, local QPs.
///
/// # Errors
/// [`FuzzyDesignError::CentreCount`] / [`FuzzyDesignError::CentreOutOfRange`] for given centres
/// that do not fit, [`FuzzyDesignError::Membership`] if two centres give the same pH (not
/// increasing), and the errors of [`FuzzyDesign::new`].
pub fn ph_fuzzy_design(
    params: &PhParams,
    config: FuzzyConfig,
    preconditioner: Preconditioner,
) -> Result<FuzzyDesign, FuzzyDesignError> {
    let centres = match &config.centres {
        Some(c) => c.clone(),
        None => ph_centres(params, config.models)?,
    };
    if centres.len() != config.models {
        return Err(FuzzyDesignError::CentreCount {
            expected: config.models,
            got: centres.len(),
        });
    }
    let (lo, hi) = (params.base_flow_min, params.base_flow_max);
    for (index, &value) in centres.iter().enumerate() {
        if !(value >= lo && value <= hi) {
            return Err(FuzzyDesignError::CentreOutOfRange {
                index,
                value,
                min: lo,
                max: hi,
            });
        }
    }
    let mut peaks = Vec::with_capacity(centres.len());
    let mut models = Vec::with_capacity(centres.len());
    for &q in &centres {
        peaks.push(params.titration(q).ok_or_else(|| {
            FuzzyDesignError::Invalid(format!("titration at centre qB = {q} failed"))
        })?);
        models.push((ph_local_model(params, q)?, q));
    }
    let memberships = Memberships::partition(&peaks)?;
    let (r_lo, r_hi) = ph_reference_envelope(params)?;
    FuzzyDesign::new(
        LocalModels {
            models,
            memberships,
            schedule_output: 0,
            u_min: DVector::from_element(1, lo),
            u_max: DVector::from_element(1, hi),
            reference_min: DVector::from_element(1, r_lo),
            reference_max: DVector::from_element(1, r_hi),
        },
        config,
        preconditioner,
    )
}

/// The baseline: one linear MPC for the pH plant designed at the steady state of `target_ph`
/// with the same horizons, output weight and `λ = ρ gain²` (validity 1) as the fuzzy design.
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] for a pH outside the titration range, and the errors of
/// [`local_gain`] and [`Design::new`] (reported as model 0).
pub fn ph_linear_design(
    params: &PhParams,
    config: &FuzzyConfig,
    preconditioner: Preconditioner,
    target_ph: f64,
) -> Result<Design, FuzzyDesignError> {
    let qb = params.base_flow_for_ph(target_ph).ok_or_else(|| {
        FuzzyDesignError::Invalid(format!(
            "operating pH {target_ph} outside the titration range"
        ))
    })?;
    let model = ph_local_model(params, qb)?;
    let gain = local_gain(&model, 0)?[(0, 0)];
    let (r_lo, r_hi) = ph_reference_envelope(params)?;
    let problem = Problem {
        model,
        prediction_horizon: config.prediction_horizon,
        control_horizon: config.control_horizon,
        output_weight: DMatrix::from_diagonal(&DVector::from_row_slice(&config.output_weights)),
        input_rate_weight: DMatrix::from_element(1, 1, config.rate_weight_scale * gain * gain),
        u_min: DVector::from_element(1, params.base_flow_min),
        u_max: DVector::from_element(1, params.base_flow_max),
        reference_min: DVector::from_element(1, r_lo),
        reference_max: DVector::from_element(1, r_hi),
    };
    Design::new(problem, preconditioner)
        .map_err(|error| FuzzyDesignError::Design { model: 0, error })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ph_centres_cover_the_steep_part() {
        let p = PhParams::default();
        let c = ph_centres(&p, 6).unwrap();
        let peaks: Vec<f64> = c.iter().map(|&q| p.titration(q).unwrap()).collect();
        assert!(c.iter().all(|&q| (0.0..=0.5).contains(&q)));
        // At least one model inside pH 4…6 (the steep part, gain > 30 pH per L/min).
        assert!(
            peaks.iter().any(|&ph| (4.0..6.0).contains(&ph)),
            "{peaks:?}"
        );
    }

    #[test]
    fn local_gain_matches_the_titration_slope() {
        let p = PhParams::default();
        for q in [0.1, 0.27, 0.37, 0.45] {
            let g = local_gain(&ph_local_model(&p, q).unwrap(), 0).unwrap()[(0, 0)];
            let slope = p.steady_state_gain(q).unwrap();
            // The linearisation's DC gain is the titration curve's derivative exactly.
            assert!(
                (g - slope).abs() <= 1e-8 * slope.abs(),
                "qB={q}: {g} vs {slope}"
            );
        }
    }
}
