//! The structure of `report.json` written by `leap demo`.
//!
//! Field names follow the contract (`single_hsa.mean_mse_reduction`,
//! `per_damage[].mse_before`, ...). Arrays named `mse_*` are SI (N^2, (N m)^2);
//! their `*_paper` twins are in the paper's units (N^2, (N cm)^2). Wall-clock
//! figures live only under `adapt_compute_s`, `adapt_steps_s` and `timings`, so two
//! runs with one seed can be compared on everything else.

use std::collections::BTreeMap;

use serde::Serialize;

/// Median and maximum of a set of durations (s).
#[derive(Clone, Debug, Default, Serialize)]
pub struct MedianMax {
    pub median: f64,
    pub max: f64,
}

impl MedianMax {
    pub fn of(values: &[f64]) -> MedianMax {
        if values.is_empty() {
            return MedianMax {
                median: f64::NAN,
                max: f64::NAN,
            };
        }
        let mut v = values.to_vec();
        v.sort_by(|a, b| a.total_cmp(b));
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        MedianMax {
            median,
            max: v[n - 1],
        }
    }
}

/// One damage state of one specimen: errors on its held-out test recording.
#[derive(Clone, Debug, Serialize)]
pub struct DamageResult {
    /// Damages applied, paper notation (what was physically done).
    pub damage: String,
    /// Glued links (repaired HSAs only).
    #[serde(skip_serializing_if = "String::is_empty")]
    pub repairs: String,
    /// What the damage vector sees (damages minus repairs).
    pub damage_vector: String,
    pub specimen: String,
    /// Intact weights of this specimen (the paper's "unadapted") on the test recording.
    pub mse_before: [f64; 6],
    /// Weights adapted on this state's window.
    pub mse_after: [f64; 6],
    /// W at the encoder's latent mean of the true damage vector.
    pub mse_oracle: [f64; 6],
    /// Sequential damage only: weights adapted to the previous damage state.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mse_previous_state: Option<[f64; 6]>,
    pub mse_before_paper: [f64; 6],
    pub mse_after_paper: [f64; 6],
    pub mse_oracle_paper: [f64; 6],
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mse_previous_state_paper: Option<[f64; 6]>,
    pub mae_before: [f64; 6],
    pub mae_after: [f64; 6],
    /// leap_method::metrics::mse_reduction(before, after).
    pub mse_reduction: f64,
    /// leap_method::metrics::component_error_reduction(mae_before, mae_after).
    pub component_error_reduction: f64,
    /// Sequential only: reduction relative to the previous state's weights.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mse_reduction_vs_previous_state: Option<f64>,
    /// Per baseline: MSE (SI) on the test recording.
    pub baselines_mse: BTreeMap<String, [f64; 6]>,
    /// Per baseline: mse_reduction(before, baseline).
    pub baselines_mse_reduction: BTreeMap<String, f64>,
    pub condition_number: [f64; 6],
    pub ridge_lambda: Option<[f64; 6]>,
    pub window_samples: usize,
    pub test_samples: usize,
    pub adapt_notes: Vec<String>,
    /// leap_method::trust verdict on the window (`accepted`, `kept_previous`, ...).
    pub verdict: String,
    /// Per component: the new weights replaced the weights in use.
    pub components_accepted: [bool; 6],
    /// Independent samples in the window (autocorrelation-corrected).
    pub window_effective_samples: f64,
    /// Fraction of test errors inside 1 and 2 predictive standard deviations.
    pub coverage_1sigma: [f64; 6],
    pub coverage_2sigma: [f64; 6],
    /// `mean_c (1 - mse_after_c / mse_before_c)`: the "component error reduction" read on MSE.
    pub component_mse_reduction: f64,
    /// Vertical cuts: the cross-mix, no-re-tare test of the same adaptation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cross_mix: Option<CrossMix>,
}

/// Mean with a 95% confidence interval, median and worst case of per-specimen values.
#[derive(Clone, Debug, Serialize)]
pub struct Spread {
    pub n: usize,
    pub mean: f64,
    /// Student-t interval of the mean over specimens: `mean +- t(0.975, n - 1) s / sqrt(n)`.
    pub ci95: [f64; 2],
    pub median: f64,
    pub worst: f64,
}

impl Spread {
    pub fn of(v: &[f64]) -> Spread {
        let n = v.len();
        if n == 0 {
            return Spread {
                n,
                mean: f64::NAN,
                ci95: [f64::NAN; 2],
                median: f64::NAN,
                worst: f64::NAN,
            };
        }
        let mean = v.iter().sum::<f64>() / n as f64;
        let half = if n > 1 {
            let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
            t975(n - 1) * (var / n as f64).sqrt()
        } else {
            f64::NAN
        };
        Spread {
            n,
            mean,
            ci95: [mean - half, mean + half],
            median: MedianMax::of(v).median,
            worst: v.iter().cloned().fold(f64::INFINITY, f64::min),
        }
    }
}

/// 0.975 quantile of Student's t with `df` degrees of freedom: exact for 1 and 2, the
/// Cornish-Fisher expansion in 1/df beyond (error < 1e-3 from df = 3).
pub fn t975(df: usize) -> f64 {
    // Tabulated up to 30 degrees of freedom, where the Cornish-Fisher series below is
    // still off in the second decimal; beyond, the series is good to 1e-4.
    const TABLE: [f64; 30] = [
        12.706_205, 4.302_653, 3.182_446, 2.776_445, 2.570_582, 2.446_912, 2.364_624, 2.306_004,
        2.262_157, 2.228_139, 2.200_985, 2.178_813, 2.160_369, 2.144_787, 2.131_450, 2.119_905,
        2.109_816, 2.100_922, 2.093_024, 2.085_963, 2.079_614, 2.073_873, 2.068_658, 2.063_899,
        2.059_539, 2.055_529, 2.051_831, 2.048_407, 2.045_230, 2.042_272,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => TABLE[df - 1],
        _ => {
            let z: f64 = 1.959_963_985;
            let d = df as f64;
            z + (z.powi(3) + z) / (4.0 * d)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * d * d)
                + (3.0 * z.powi(7) + 19.0 * z.powi(5) + 17.0 * z.powi(3) - 15.0 * z)
                    / (384.0 * d * d * d)
        }
    }
}

/// Calibration of the predictive standard deviations on held-out test recordings.
#[derive(Clone, Debug, Serialize)]
pub struct Uncertainty {
    /// Pooled over all test samples of the group; targets 0.683 and 0.954.
    pub coverage_1sigma: [f64; 6],
    pub coverage_2sigma: [f64; 6],
    pub samples: usize,
}

/// Aggregates of a group of damage results.
#[derive(Clone, Debug, Serialize)]
pub struct GroupSummary {
    pub cases: usize,
    /// Mean over cases of the per-case MSE reduction.
    pub mean_mse_reduction: f64,
    /// Median over cases of the per-case MSE reduction (robust to one bad case).
    pub median_mse_reduction: f64,
    /// Mean over cases of the per-case component error reduction.
    pub mean_component_error_reduction: f64,
    /// Mean over cases of the per-case oracle MSE reduction (oracle vs before).
    pub mean_oracle_mse_reduction: f64,
    /// Per component, mean over cases (SI).
    pub mean_mse_before: [f64; 6],
    pub mean_mse_after: [f64; 6],
    pub mean_mse_oracle: [f64; 6],
    pub mean_mse_before_paper: [f64; 6],
    pub mean_mse_after_paper: [f64; 6],
    pub mean_mse_oracle_paper: [f64; 6],
    /// Mean over cases of each baseline's MSE reduction.
    pub baselines: BTreeMap<String, f64>,
    /// Per-case MSE reduction: mean with 95% CI, median, worst.
    pub mse_reduction: Spread,
    /// The same for each baseline.
    pub baselines_spread: BTreeMap<String, Spread>,
    /// Mean over cases of `mean_c (1 - mse_after_c / mse_before_c)`.
    pub mean_component_mse_reduction: f64,
    /// Cases that end worse than before adaptation.
    pub cases_worse_than_before: usize,
    /// How many adaptations got each verdict.
    pub verdicts: BTreeMap<String, usize>,
    pub uncertainty: Uncertainty,
}

#[derive(Clone, Debug, Serialize)]
pub struct OodGroup {
    pub summary: Option<GroupSummary>,
    pub per_damage: Vec<DamageResult>,
}

/// One HSA damaged several times in sequence (the paper's appendix case study).
#[derive(Clone, Debug, Serialize)]
pub struct SequentialHsa {
    /// The paper's catalogue number.
    pub catalogue_hsa: u32,
    pub specimen: String,
    /// One entry per damage state, in order (after the 1st, 2nd, 3rd damage).
    /// `mse_before` uses the intact weights; `mse_previous_state` the weights
    /// adapted to the state before.
    pub states: Vec<DamageResult>,
}

#[derive(Clone, Debug, Serialize)]
pub struct SequentialGroup {
    /// Over all states: reduction relative to the previous state's weights.
    pub mean_mse_reduction_vs_previous_state: Option<f64>,
    /// Over all states: reduction relative to the intact weights.
    pub mean_mse_reduction_vs_intact: Option<f64>,
    pub hsas: Vec<SequentialHsa>,
}

#[derive(Clone, Debug, Serialize)]
pub struct OutOfDistribution {
    pub repaired: OodGroup,
    pub sequential: SequentialGroup,
    pub horizontal_cut: OodGroup,
}

#[derive(Clone, Debug, Serialize)]
pub struct AdaptSteps {
    pub preprocessing: MedianMax,
    pub ensemble_forward: MedianMax,
    pub regression: MedianMax,
}

#[derive(Clone, Debug, Serialize)]
pub struct SingleHsa {
    /// Windows and tests from different motion mixes, no tare in between
    /// (vertical cuts), beside the same-mix figures below.
    pub cross_mix_protocol: Option<CrossMixSummary>,
    /// Vertical cuts on fresh specimens: mean over cuts of the per-cut MSE reduction.
    pub mean_mse_reduction: f64,
    /// 95% t-interval of that mean over the specimens.
    pub mean_mse_reduction_ci95: [f64; 2],
    pub median_mse_reduction: f64,
    pub worst_mse_reduction: f64,
    /// Fresh specimens (each with its own motion seeds) per vertical-cut coordinate.
    pub seeds_per_damage: usize,
    pub verdicts: BTreeMap<String, usize>,
    pub uncertainty: Uncertainty,
    /// The paper's "component error reduction" read on MSE (mean over components of the
    /// per-component MSE reduction); `mean_component_error_reduction` reads it on MAE.
    pub mean_component_mse_reduction: f64,
    pub mean_component_error_reduction: f64,
    /// The same over the pooled MSEs: mse_reduction(mean before, mean after).
    pub pooled_mse_reduction: f64,
    pub summary: GroupSummary,
    pub per_damage: Vec<DamageResult>,
    pub out_of_distribution: OutOfDistribution,
    /// Mean MSE reduction of each baseline over the vertical cuts.
    pub baselines: BTreeMap<String, f64>,
    /// Total adaptation compute (preprocessing + ensemble forward + regression), s.
    pub adapt_compute_s: MedianMax,
    pub adapt_steps_s: AdaptSteps,
    /// The paper's figures, for comparison.
    pub paper: serde_json::Value,
}

/// The same adaptation tested on a recording with another motion mix that
/// follows the window without a tare.
#[derive(Clone, Debug, Serialize)]
pub struct CrossMix {
    pub mse_before: [f64; 6],
    pub mse_after: [f64; 6],
    pub mse_reduction: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct CrossMixSummary {
    pub protocol: String,
    pub cases: usize,
    pub mse_reduction: Spread,
}

#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub single_hsa: SingleHsa,
    pub settings: serde_json::Value,
    pub training: serde_json::Value,
    pub units: serde_json::Value,
    /// Wall time of each phase (s).
    pub timings: BTreeMap<String, f64>,
    pub plots: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_sets() {
        let m = MedianMax::of(&[3.0, 1.0, 2.0]);
        assert_eq!((m.median, m.max), (2.0, 3.0));
        let m = MedianMax::of(&[4.0, 1.0, 2.0, 3.0]);
        assert_eq!((m.median, m.max), (2.5, 4.0));
        assert!(MedianMax::of(&[]).median.is_nan());
    }

    #[test]
    fn t_interval_matches_tables() {
        // Tabulated t(0.975): df 3 -> 3.182, 10 -> 2.228, 71 -> 1.994.
        assert!((t975(3) - 3.182).abs() < 2e-3, "{}", t975(3));
        assert!((t975(10) - 2.228).abs() < 1e-3);
        assert!((t975(71) - 1.994).abs() < 1e-3);
        let s = Spread::of(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!((s.mean, s.median, s.worst), (2.5, 2.5, 1.0));
        let half = 3.182 * (5.0f64 / 3.0 / 4.0).sqrt();
        assert!((s.ci95[1] - 2.5 - half).abs() < 1e-2);
    }
}
