//! Do no harm: new ensemble weights are judged on the adaptation window itself
//! before they replace the weights in use, and every prediction gets a standard
//! deviation from the posterior over the weights.
//!
//! Why: a well-conditioned window can still be fitted with 30 weights that follow
//! its noise or only hold on the poses it happened to visit; on a fresh recording
//! they can be worse than the weights that were there (a vertical cut 4x worse after
//! adaptation). Nothing in the window's in-sample residual shows it. So, using only
//! the window:
//!
//! * **Excitation and coverage.** The pose features are standardised by the
//!   training campaign's statistics (stored in every model bundle); per feature, the
//!   window's spread relative to the campaign's says which motions it holds, and the
//!   fraction of samples beyond `outside_sigma` campaign standard deviations says
//!   whether it is far outside the training poses.
//! * **Effective number of independent samples.** 100 Hz samples of a hand-driven
//!   motion are nearly copies of their neighbours. The integrated autocorrelation
//!   time `tau = 1 + 2 sum_k rho_k` (Sokal's automatic window: stop at lag `5 tau`)
//!   of each excited pose feature counts how many samples one independent look at
//!   the motion is worth; `n_eff = n / median tau` over the excited features (the
//!   largest tau belongs to the slowest drift, which would count a 30 s window of
//!   varied hand motion as 6 samples).
//! * **Conditioning** of each component's member matrix `Y_c`.
//! * **A held-out check, blocked in time.** The window is cut into `folds`
//!   contiguous blocks. For each block, the candidate solve (ridge towards the
//!   previous weights, its penalty chosen by an inner blocked cross-validation over
//!   the other blocks alone) is fitted on the other blocks and scored on it, and the
//!   weights in use are scored on the same block. A component takes the new weights
//!   only when they beat the weights in use on held-out time by `accept_margin`;
//!   otherwise it keeps the weights in use. Components are judged apart because the
//!   weights are per component: a window can carry the axial force and not the
//!   bending torques.
//!
//! Two things keep the check honest on real windows (both found on a vertical cut
//! whose weights ended 2.5x worse on the test recording while the check accepted them):
//!
//! * **Robust weighting.** A window can hold an episode that no weighting of the
//!   members explains (there, 6 s of compression at a large twist where even the true
//!   damage's latent is off by ~9 N): least squares bends the weights to it (their L1
//!   norm went from 1 to 20-50) and they fail on other poses, and the same episode
//!   dominates the summed held-out error, so it decides the verdict. The fit and the
//!   check use Tukey-biweight sample weights from an iteratively reweighted solve
//!   started at the weights in use.
//! * **A gap around the held-out block** (hv-block cross-validation): the samples
//!   within one autocorrelation time of the held-out block are left out of its fit,
//!   since they are near copies of the held-out samples.
//!
//! Shrinking towards the previous weights (not towards the uniform ensemble) makes the
//! candidate a Bayesian update of what is known: a large penalty means "the window
//! says nothing new", which is exactly the weights in use.
//!
//! **Posterior and predictive standard deviation.** Per component, the ridge solve is
//! the posterior mean of Bayesian linear regression with a Gaussian prior centred on
//! the previous weights; its covariance is `tau_r sigma^2 (G + lambda I)^-1`, where
//! `sigma^2 = RSS / (n - df)` and `tau_r`, the residuals' integrated autocorrelation
//! time, corrects the Gram matrix for the samples not being independent. The noise
//! part of the predictive variance is fitted to the *held-out* residuals of the
//! blocked check (what an error on unseen time looks like), heteroscedastically with
//! the members' spread `s_c(x)^2` (their variance at the pose: large where the members
//! disagree, i.e. where damage matters and the window's information is thin):
//! `v_c ((1 - rho_c) + rho_c s_c(x)^2 / mean s_c^2)`, with `v_c` and `rho_c` in [0, 1]
//! chosen by Gaussian likelihood of the held-out residuals. The predictive variance is
//! that plus `y_c(x)^T Cov_c y_c(x)`.

use crate::adapt::{ensemble_forward, AdaptTimings, EnsembleWeights, WEIGHTS_FORMAT_VERSION};
use crate::bundle::write_atomic;
use crate::features::{build_inputs, check_wrenches, WRENCH_DIM};
use crate::{LeapError, LeapModel, Pose, Window, Wrench};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

const COMPONENT: [&str; 6] = ["fx", "fy", "fz", "tx", "ty", "tz"];

/// Thresholds of the judgement (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GuardConfig {
    /// Contiguous time blocks of the held-out check.
    pub folds: usize,
    /// Fewer independent samples than this: `insufficient_excitation`.
    pub min_effective_samples: f64,
    /// A pose feature counts as excited when its spread in the window is at least
    /// this fraction of its spread over the training campaign.
    pub min_feature_excitation: f64,
    /// Fewer excited pose features than this: `insufficient_excitation`.
    pub min_excited_features: usize,
    /// A sample is outside the training poses when a standardised feature exceeds this.
    pub outside_sigma: f64,
    /// More samples outside the training poses than this fraction: `outside_training_poses`.
    pub max_outside_fraction: f64,
    /// New weights replace a component's weights in use only when their held-out MSE is
    /// below `(1 - accept_margin)` times that of the weights in use.
    pub accept_margin: f64,
    /// Shrink towards the previous weights (default) or towards the uniform ensemble.
    pub shrink_to_previous: bool,
    /// The held-out check leaves out, next to the held-out block, one autocorrelation
    /// time of samples from the fit (hv-block cross-validation).
    #[serde(default = "yes")]
    pub heldout_gap: bool,
    /// Fit and judge with biweight sample weights (see `robust_sample_weights`).
    #[serde(default = "yes")]
    pub robust: bool,
    /// Write the candidate weights even when the window is refused (the CLI's `--force`).
    pub force: bool,
}

impl Default for GuardConfig {
    fn default() -> Self {
        GuardConfig {
            folds: 5,
            min_effective_samples: 3.0,
            min_feature_excitation: 0.1,
            min_excited_features: 6,
            outside_sigma: 4.0,
            max_outside_fraction: 0.2,
            accept_margin: 0.02,
            shrink_to_previous: true,
            heldout_gap: true,
            robust: true,
            force: false,
        }
    }
}

/// What happened to the weights in use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Every component took the new weights.
    Accepted,
    /// Some components took the new weights; the others kept the weights in use.
    PartiallyAccepted,
    /// The new weights were no better on held-out time: the weights in use stay.
    KeptPrevious,
    /// The window cannot support 6 x K weights (too short, constant, one motion).
    InsufficientExcitation,
    /// The window is far outside the poses the model was trained on.
    OutsideTrainingPoses,
}

impl Verdict {
    pub fn as_str(&self) -> &'static str {
        match self {
            Verdict::Accepted => "accepted",
            Verdict::PartiallyAccepted => "partially_accepted",
            Verdict::KeptPrevious => "kept_previous",
            Verdict::InsufficientExcitation => "insufficient_excitation",
            Verdict::OutsideTrainingPoses => "outside_training_poses",
        }
    }

    /// The window itself was refused (the CLI exits non-zero unless `--force`).
    pub fn is_refusal(&self) -> bool {
        matches!(
            self,
            Verdict::InsufficientExcitation | Verdict::OutsideTrainingPoses
        )
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Figures of the window behind the verdict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowAssessment {
    pub samples: usize,
    /// Per input feature: window standard deviation / training campaign's.
    pub feature_excitation: Vec<f64>,
    pub excited_features: usize,
    /// Median integrated autocorrelation time (samples) over the excited features.
    pub autocorrelation_time_samples: f64,
    /// `samples / autocorrelation_time_samples`.
    pub effective_samples: f64,
    /// Fraction of samples with a standardised feature beyond `outside_sigma`.
    pub outside_fraction: f64,
    /// Condition number of `Y_c` per component (1e300 stands for singular).
    pub condition_number: [f64; 6],
}

/// The held-out check of one wrench component.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ComponentCheck {
    pub component: String,
    /// Held-out MSE (SI) over the blocks of the candidate solve (None: the window is too
    /// short to hold a block out).
    pub heldout_mse_new: Option<f64>,
    /// MSE (SI) of the weights in use on the same blocks.
    pub heldout_mse_previous: f64,
    /// Ridge penalty (towards the prior) of the candidate on the whole window; 0 = plain LS.
    pub lambda: f64,
    /// The component now uses the candidate weights.
    pub accepted: bool,
}

/// The verdict with its reasons and figures (stored in the weights file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Judgement {
    pub verdict: Verdict,
    /// The candidate was written although the window was refused.
    pub forced: bool,
    pub reasons: Vec<String>,
    pub window: WindowAssessment,
    /// Empty when the window was refused before any fit.
    pub components: Vec<ComponentCheck>,
}

/// Posterior of one component's weights and its noise model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ComponentPosterior {
    /// `K x K` row-major covariance of the weights (SI^2 per weight^2: unit-free).
    pub covariance: Vec<f64>,
    /// Noise variance scale `v_c` (SI^2).
    pub noise_var: f64,
    /// Share `rho_c` of the noise that scales with the members' spread.
    pub spread_share: f64,
    /// Mean over the window of the members' variance `s_c^2` (SI^2).
    pub mean_member_var: f64,
    /// Integrated autocorrelation time of the residuals (samples).
    pub residual_autocorrelation_time: f64,
    /// Quantile calibration of the bands: the 68.3% quantile of `|r| / sigma_model(x)`
    /// over the window's held-out residuals. The reported std is `band_scale *
    /// sigma_model(x)`, the half-width of the central 68.3% predictive interval. 1 in
    /// files written before the calibration.
    #[serde(default = "one")]
    pub band_scale: f64,
    /// Half-width of the central 95.4% interval over that of the 68.3% one, from the
    /// same residuals: 2 for a Gaussian, more for the heavy-tailed errors of a real
    /// window. The "2-sigma" band is `band_ratio_2 x std`.
    #[serde(default = "two")]
    pub band_ratio_2: f64,
}

fn yes() -> bool {
    true
}

fn one() -> f64 {
    1.0
}

fn two() -> f64 {
    2.0
}

impl Posterior {
    /// Per component, the 95.4% band's half-width over the std (see
    /// [`ComponentPosterior::band_ratio_2`]).
    pub fn band_ratio_2(&self) -> [f64; 6] {
        std::array::from_fn(|c| self.components.get(c).map_or(2.0, |p| p.band_ratio_2))
    }
}

/// Everything needed for a predictive standard deviation per component.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Posterior {
    pub components: Vec<ComponentPosterior>,
}

/// A weights file with its verdict and posterior. The weights' own fields are
/// flattened, so [`EnsembleWeights::load`] reads these files too, and this type reads
/// plain weights files (verdict and posterior then absent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrustedWeights {
    #[serde(flatten)]
    pub weights: EnsembleWeights,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verdict: Option<Verdict>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub judgement: Option<Judgement>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub posterior: Option<Posterior>,
}

impl TrustedWeights {
    /// Weights without a verdict or posterior.
    pub fn plain(weights: EnsembleWeights) -> TrustedWeights {
        TrustedWeights {
            weights,
            verdict: None,
            judgement: None,
            posterior: None,
        }
    }

    /// The uniform ensemble `1/K` (the ensemble mean): what is in use before any adaptation.
    pub fn uniform(model: &LeapModel) -> Result<TrustedWeights, LeapError> {
        let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
        Ok(TrustedWeights::plain(EnsembleWeights {
            format_version: WEIGHTS_FORMAT_VERSION,
            scheme_name: model.scheme.name.clone(),
            scheme_dim: model.scheme.dim,
            model_fingerprint: model.fingerprint(),
            members: ens.k,
            weights: vec![[1.0 / ens.k as f64; 6]; ens.k],
        }))
    }

    /// JSON, written to a temporary file in the same folder and renamed.
    pub fn save(&self, path: &Path) -> Result<(), LeapError> {
        let bytes = serde_json::to_vec_pretty(self)
            .map_err(|e| LeapError::file(path, format!("cannot serialise weights: {e}")))?;
        write_atomic(path, &bytes)
    }

    /// Reads a weights file (with or without verdict and posterior) and checks it as
    /// [`EnsembleWeights::load`] does.
    pub fn load(path: &Path) -> Result<TrustedWeights, LeapError> {
        let bytes = std::fs::read(path).map_err(|e| LeapError::io(path, e))?;
        TrustedWeights::from_json_slice(&bytes, path)
    }

    /// [`TrustedWeights::load`] of JSON already in memory: the same checks; `path`
    /// only names the source in errors.
    pub fn from_json_slice(bytes: &[u8], path: &Path) -> Result<TrustedWeights, LeapError> {
        // The plain loader checks version, shape and finiteness.
        EnsembleWeights::from_json_slice(bytes, path)?;
        let w: TrustedWeights = serde_json::from_slice(bytes)
            .map_err(|e| LeapError::file(path, format!("not an ensemble weights file: {e}")))?;
        if let Some(p) = &w.posterior {
            let k = w.weights.members;
            let bad = p.components.len() != WRENCH_DIM
                || p.components.iter().any(|c| {
                    c.covariance.len() != k * k
                        || c.covariance.iter().any(|v| !v.is_finite())
                        || !(c.noise_var.is_finite() && c.noise_var >= 0.0)
                        || !(0.0..=1.0).contains(&c.spread_share)
                        || !(c.mean_member_var.is_finite() && c.mean_member_var >= 0.0)
                        || !(c.band_scale.is_finite() && c.band_scale > 0.0)
                        || !(c.band_ratio_2.is_finite() && c.band_ratio_2 >= 1.0)
                });
            if bad {
                return Err(LeapError::file(
                    path,
                    format!(
                        "posterior must hold 6 components, each a finite {k} x {k} covariance, \
                         a noise variance >= 0, a spread share in [0, 1], a band scale > 0 \
                         and a band ratio >= 1"
                    ),
                ));
            }
        }
        Ok(w)
    }
}

/// Result of [`adapt_guarded`].
#[derive(Clone, Debug, PartialEq)]
pub struct GuardedAdaptation {
    /// The weights to use from now on (new, previous, or a mix per component), with
    /// verdict and posterior.
    pub weights: TrustedWeights,
    /// The candidate solve on the whole window, whatever the verdict.
    pub candidate: Vec<[f64; 6]>,
    pub judgement: Judgement,
    pub timings: AdaptTimings,
}

/// Fits candidate weights on the window, judges them against `previous` (default: the
/// uniform ensemble) on the window alone, and returns the weights to use.
pub fn adapt_guarded(
    model: &LeapModel,
    window: &Window,
    guard: &GuardConfig,
    previous: Option<&TrustedWeights>,
) -> Result<GuardedAdaptation, LeapError> {
    let t0 = Instant::now();
    let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
    let n = window.poses.len();
    if n == 0 {
        return Err(LeapError::invalid("adaptation window", "no samples"));
    }
    check_wrenches(window.wrenches, n, "adaptation window")?;
    let uniform;
    let previous = match previous {
        Some(p) => {
            p.weights.check_model(model)?;
            p
        }
        None => {
            uniform = TrustedWeights::uniform(model)?;
            &uniform
        }
    };
    let x = build_inputs(
        window.poses,
        window.extra,
        model.extra_dim,
        &model.input_norm,
        "adaptation window",
    )?;
    let t1 = Instant::now();
    let members = ensemble_forward(model, &x, n, &ens.centroids, ens.k);
    let t2 = Instant::now();
    let f = model.feature_dim();
    let j = judge_weights(
        &members,
        ens.k,
        window.wrenches,
        &x,
        f,
        &previous.weights.weights,
        previous.posterior.as_ref(),
        guard,
    )?;
    let t3 = Instant::now();
    let mut w = previous.weights.clone();
    w.weights = j.weights;
    Ok(GuardedAdaptation {
        weights: TrustedWeights {
            weights: w,
            verdict: Some(j.judgement.verdict),
            judgement: Some(j.judgement.clone()),
            posterior: Some(j.posterior),
        },
        candidate: j.candidate,
        judgement: j.judgement,
        timings: AdaptTimings {
            preprocessing_s: (t1 - t0).as_secs_f64(),
            ensemble_forward_s: (t2 - t1).as_secs_f64(),
            solve_s: (t3 - t2).as_secs_f64(),
            total_s: (t3 - t0).as_secs_f64(),
        },
    })
}

/// Output of [`judge_weights`].
#[derive(Clone, Debug, PartialEq)]
pub struct JudgedWeights {
    /// The weights to use.
    pub weights: Vec<[f64; 6]>,
    pub candidate: Vec<[f64; 6]>,
    pub judgement: Judgement,
    pub posterior: Posterior,
}

/// The judgement on member outputs (`[(i * n + s) * 6 + c]`, physical units) and
/// standardised input features (`n x feature_dim`, row-major); public so that it can
/// be checked on synthetic member outputs.
#[allow(clippy::too_many_arguments)]
pub fn judge_weights(
    members: &[f32],
    k: usize,
    targets: &[Wrench],
    features: &[f32],
    feature_dim: usize,
    previous: &[[f64; 6]],
    previous_posterior: Option<&Posterior>,
    guard: &GuardConfig,
) -> Result<JudgedWeights, LeapError> {
    let n = targets.len();
    if k == 0 || members.len() != k * n * 6 {
        return Err(LeapError::dim(
            "member outputs (members x samples x 6)",
            k * n * 6,
            members.len(),
        ));
    }
    if features.len() != n * feature_dim {
        return Err(LeapError::dim(
            "window features (samples x features)",
            n * feature_dim,
            features.len(),
        ));
    }
    if previous.len() != k {
        return Err(LeapError::dim(
            "previous weights (members)",
            k,
            previous.len(),
        ));
    }
    if n == 0 {
        return Err(LeapError::invalid("adaptation window", "no samples"));
    }
    let folds = guard.folds.max(2);
    let mut window = assess_features(features, feature_dim, n, guard);
    let gap = if guard.heldout_gap {
        (window.autocorrelation_time_samples.ceil() as usize).min(n / folds / 2)
    } else {
        0
    };
    let comps: Vec<ComponentFit> = (0..6)
        .into_par_iter()
        .map(|c| {
            let mut y = vec![0.0f64; n * k];
            for i in 0..k {
                for s in 0..n {
                    y[i * n + s] = members[(i * n + s) * 6 + c] as f64;
                }
            }
            let t: Vec<f64> = targets.iter().map(|w| w[c]).collect();
            let prev: Vec<f64> = previous.iter().map(|r| r[c]).collect();
            let prior = if guard.shrink_to_previous {
                prev.clone()
            } else {
                vec![1.0 / k as f64; k]
            };
            let prev_cov = previous_posterior
                .and_then(|p| p.components.get(c))
                .map(|p| p.covariance.clone());
            fit_component(
                &y,
                &t,
                n,
                k,
                &prior,
                &prev,
                prev_cov,
                folds,
                gap,
                guard.robust,
            )
        })
        .collect();
    for (c, cf) in comps.iter().enumerate() {
        window.condition_number[c] = if cf.condition_number.is_finite() {
            cf.condition_number.min(1e300)
        } else {
            1e300
        };
    }
    let mut reasons = Vec::new();
    let mut refusal = None;
    if n < 2 * folds * 2 {
        reasons.push(format!(
            "the window holds {n} samples; the held-out check needs at least {} ({folds} blocks of 4)",
            4 * folds
        ));
        refusal = Some(Verdict::InsufficientExcitation);
    }
    if window.effective_samples < guard.min_effective_samples {
        reasons.push(format!(
            "about {:.1} independent samples (n = {n}, autocorrelation time {:.0} samples) < {}",
            window.effective_samples,
            window.autocorrelation_time_samples,
            guard.min_effective_samples
        ));
        refusal = Some(Verdict::InsufficientExcitation);
    }
    if window.excited_features < guard.min_excited_features {
        reasons.push(format!(
            "only {} of {} pose features move by at least {:.0}% of their training spread \
             (the window holds too few kinds of motion)",
            window.excited_features,
            feature_dim,
            100.0 * guard.min_feature_excitation
        ));
        refusal = Some(Verdict::InsufficientExcitation);
    }
    if refusal.is_none() && window.outside_fraction > guard.max_outside_fraction {
        reasons.push(format!(
            "{:.0}% of the samples lie beyond {} training standard deviations of a pose feature",
            100.0 * window.outside_fraction,
            guard.outside_sigma
        ));
        refusal = Some(Verdict::OutsideTrainingPoses);
    }
    let mut weights = vec![[0.0f64; 6]; k];
    let mut candidate = vec![[0.0f64; 6]; k];
    let mut checks = Vec::new();
    let mut posterior = Vec::new();
    let mut n_acc = 0;
    for (c, cf) in comps.into_iter().enumerate() {
        let accept = match refusal {
            Some(_) => guard.force,
            None => {
                cf.heldout_mse_new.is_finite()
                    && cf.heldout_mse_new < (1.0 - guard.accept_margin) * cf.heldout_mse_previous
            }
        };
        if refusal.is_none() {
            reasons.push(format!(
                "{}: held-out MSE {:.3e} new vs {:.3e} in use, better on {} of {folds} blocks: {}",
                COMPONENT[c],
                cf.heldout_mse_new,
                cf.heldout_mse_previous,
                cf.blocks_won,
                if accept { "new weights" } else { "kept" }
            ));
        }
        n_acc += accept as usize;
        for i in 0..k {
            weights[i][c] = if accept { cf.new[i] } else { previous[i][c] };
            candidate[i][c] = cf.new[i];
        }
        posterior.push(if accept {
            cf.posterior_new
        } else {
            cf.posterior_previous
        });
        checks.push(ComponentCheck {
            component: COMPONENT[c].to_string(),
            heldout_mse_new: cf.heldout_mse_new.is_finite().then_some(cf.heldout_mse_new),
            heldout_mse_previous: cf.heldout_mse_previous,
            lambda: cf.lambda,
            accepted: accept,
        });
    }
    let verdict = match refusal {
        Some(v) => v,
        None if n_acc == 6 => Verdict::Accepted,
        None if n_acc == 0 => Verdict::KeptPrevious,
        None => Verdict::PartiallyAccepted,
    };
    if let Some(i) = weights
        .iter()
        .position(|r| r.iter().any(|v| !v.is_finite()))
    {
        return Err(LeapError::invalid(
            "adaptation",
            format!("non-finite weight for member {i}: are the member outputs finite?"),
        ));
    }
    Ok(JudgedWeights {
        weights,
        candidate,
        judgement: Judgement {
            verdict,
            forced: refusal.is_some() && guard.force,
            reasons,
            window,
            components: checks,
        },
        posterior: Posterior {
            components: posterior,
        },
    })
}

/// Integrated autocorrelation time (samples) with Sokal's automatic window (`c = 5`).
/// A constant series counts as one sample: `n`.
pub fn integrated_autocorrelation_time(x: &[f64]) -> f64 {
    let n = x.len();
    if n < 2 {
        return 1.0;
    }
    let m = x.iter().sum::<f64>() / n as f64;
    let d: Vec<f64> = x.iter().map(|v| v - m).collect();
    let var = d.iter().map(|v| v * v).sum::<f64>() / n as f64;
    if var <= 1e-300 * (1.0 + m * m) || !var.is_finite() {
        return n as f64;
    }
    let mut tau = 1.0;
    for lag in 1..n / 2 {
        let c: f64 = d[..n - lag]
            .iter()
            .zip(&d[lag..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / (n as f64 * var);
        tau += 2.0 * c;
        if lag as f64 >= 5.0 * tau {
            break;
        }
    }
    tau.clamp(1.0, n as f64)
}

fn assess_features(x: &[f32], f: usize, n: usize, guard: &GuardConfig) -> WindowAssessment {
    let mut excitation = vec![0.0f64; f];
    let mut taus = Vec::new();
    let mut excited = 0;
    for j in 0..f {
        let col: Vec<f64> = (0..n).map(|s| x[s * f + j] as f64).collect();
        let m = col.iter().sum::<f64>() / n as f64;
        let sd = (col.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64).sqrt();
        excitation[j] = sd;
        if sd >= guard.min_feature_excitation {
            excited += 1;
            taus.push(integrated_autocorrelation_time(&col));
        }
    }
    taus.sort_by(|a, b| a.total_cmp(b));
    let tau_max = if taus.is_empty() {
        n as f64
    } else {
        taus[taus.len() / 2]
    };
    let outside = (0..n)
        .filter(|&s| {
            x[s * f..(s + 1) * f]
                .iter()
                .any(|v| (*v as f64).abs() > guard.outside_sigma)
        })
        .count();
    WindowAssessment {
        samples: n,
        feature_excitation: excitation,
        excited_features: excited,
        autocorrelation_time_samples: tau_max,
        effective_samples: n as f64 / tau_max,
        outside_fraction: outside as f64 / n as f64,
        condition_number: [0.0; 6],
    }
}

struct ComponentFit {
    new: Vec<f64>,
    blocks_won: usize,
    lambda: f64,
    condition_number: f64,
    heldout_mse_new: f64,
    heldout_mse_previous: f64,
    posterior_new: ComponentPosterior,
    posterior_previous: ComponentPosterior,
}

/// Gram matrix, `Y^T t` and `t^T t` of a set of rows.
#[derive(Clone)]
struct Stats {
    g: DMatrix<f64>,
    b: DVector<f64>,
    tt: f64,
}

impl Stats {
    fn zeros(k: usize) -> Stats {
        Stats {
            g: DMatrix::zeros(k, k),
            b: DVector::zeros(k),
            tt: 0.0,
        }
    }
    fn add(&mut self, o: &Stats) {
        self.g += &o.g;
        self.b += &o.b;
        self.tt += o.tt;
    }
    fn sub(&self, o: &Stats) -> Stats {
        Stats {
            g: &self.g - &o.g,
            b: &self.b - &o.b,
            tt: self.tt - o.tt,
        }
    }
    /// `||Y a - t||^2` over these rows.
    fn sse(&self, a: &DVector<f64>) -> f64 {
        (self.tt - 2.0 * a.dot(&self.b) + a.dot(&(&self.g * a))).max(0.0)
    }
}

fn block_stats(y: &[f64], t: &[f64], n: usize, k: usize, s0: usize, s1: usize) -> Stats {
    let mut st = Stats::zeros(k);
    for i in 0..k {
        let ci = &y[i * n + s0..i * n + s1];
        st.b[i] = ci.iter().zip(&t[s0..s1]).map(|(a, c)| a * c).sum();
        for j in 0..=i {
            let cj = &y[j * n + s0..j * n + s1];
            let v: f64 = ci.iter().zip(cj).map(|(a, c)| a * c).sum();
            st.g[(i, j)] = v;
            st.g[(j, i)] = v;
        }
    }
    st.tt = t[s0..s1].iter().map(|v| v * v).sum();
    st
}

/// Ridge towards `prior` through an eigendecomposition of the Gram matrix.
fn ridge(
    e: &SymmetricEigen<f64, nalgebra::Dyn>,
    st: &Stats,
    prior: &DVector<f64>,
    lam: f64,
) -> DVector<f64> {
    let lmax = e.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let c = e.eigenvectors.tr_mul(&(&st.b - &st.g * prior));
    let mut a = prior.clone();
    for i in 0..prior.len() {
        let li = e.eigenvalues[i].max(0.0);
        let d = li + lam;
        // Plain least squares: leave directions the data does not see at the prior.
        if d > 1e-12 * lmax && d > 0.0 {
            a += e.eigenvectors.column(i) * (c[i] / d);
        }
    }
    a
}

fn lambda_grid(lmax: f64) -> Vec<f64> {
    let mut v = vec![0.0];
    v.extend((0..=32).map(|s| lmax * 10f64.powf(2.0 - s as f64 / 2.0)));
    v
}

/// The penalty with the lowest leave-one-block-out error over `blocks`.
fn inner_cv_lambda(blocks: &[&Stats], prior: &DVector<f64>, k: usize) -> f64 {
    let mut all = Stats::zeros(k);
    for b in blocks {
        all.add(b);
    }
    let lmax = SymmetricEigen::new(all.g.clone())
        .eigenvalues
        .iter()
        .cloned()
        .fold(0.0, f64::max);
    if lmax <= 0.0 {
        return 0.0;
    }
    let grid = lambda_grid(lmax);
    let mut sse = vec![0.0f64; grid.len()];
    for b in blocks {
        let tr = all.sub(b);
        let e = SymmetricEigen::new(tr.g.clone());
        for (li, &lam) in grid.iter().enumerate() {
            sse[li] += b.sse(&ridge(&e, &tr, prior, lam));
        }
    }
    let best = sse
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
        .unwrap_or(0);
    grid[best]
}

/// Noise variance scale and spread share by Gaussian likelihood of residuals `r`
/// against the members' variance `s2` at the same samples.
fn fit_noise(r: &[f64], s2: &[f64]) -> (f64, f64, f64) {
    let n = r.len().max(1) as f64;
    let mean_s2 = s2.iter().sum::<f64>() / n;
    let mse = r.iter().map(|v| v * v).sum::<f64>() / n;
    if !(mean_s2.is_finite() && mean_s2 > 0.0 && mse.is_finite() && mse > 0.0) {
        return (mse.max(0.0), 0.0, mean_s2.max(0.0));
    }
    let mut best = (f64::INFINITY, mse, 0.0);
    for step in 0..=20 {
        let rho = step as f64 / 20.0;
        let h: Vec<f64> = s2
            .iter()
            .map(|s| ((1.0 - rho) + rho * s / mean_s2).max(1e-12))
            .collect();
        let v = r.iter().zip(&h).map(|(e, h)| e * e / h).sum::<f64>() / n;
        if v.is_nan() || v <= 0.0 {
            continue;
        }
        let nll: f64 = h.iter().map(|h| (v * h).ln()).sum::<f64>() + n;
        if nll < best.0 {
            best = (nll, v, rho);
        }
    }
    (best.1, best.2, mean_s2)
}

/// Rows of `y` (column-major `n x k`) and `t` scaled by `sqrt(w)`: weighted least squares
/// through the unweighted statistics.
fn weighted_rows(y: &[f64], t: &[f64], n: usize, k: usize, w: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let r: Vec<f64> = w.iter().map(|v| v.sqrt()).collect();
    let yw = (0..k * n).map(|j| y[j] * r[j % n]).collect();
    let tw = t.iter().zip(&r).map(|(a, b)| a * b).collect();
    (yw, tw)
}

/// Tukey's biweight constant (95% efficiency under Gaussian errors).
const BIWEIGHT_C: f64 = 4.685;

/// Sample weights of a biweight M-estimate (iteratively reweighted ridge towards the
/// prior, started at the weights in use; scale = 1.4826 x median |residual|). Why: a
/// window can hold an episode that no weighting of the members explains (a motion the
/// predictor never saw, where even the true damage's latent is off by ~9 N); least
/// squares bends all 30 weights to it, and the contorted weights fail elsewhere.
fn robust_sample_weights(
    y: &[f64],
    t: &[f64],
    n: usize,
    k: usize,
    prior: &DVector<f64>,
    prev: &DVector<f64>,
    bounds: &[(usize, usize)],
) -> Vec<f64> {
    let mut a = prev.clone();
    let mut w = vec![1.0f64; n];
    for _ in 0..4 {
        let r: Vec<f64> = (0..n)
            .map(|s| (0..k).map(|i| y[i * n + s] * a[i]).sum::<f64>() - t[s])
            .collect();
        let mut abs: Vec<f64> = r.iter().map(|v| v.abs()).collect();
        abs.sort_by(|x, z| x.total_cmp(z));
        let scale = 1.4826 * abs[n / 2];
        if !(scale.is_finite() && scale > 0.0) {
            break;
        }
        for (ws, rs) in w.iter_mut().zip(&r) {
            let u = rs / (BIWEIGHT_C * scale);
            *ws = if u.abs() < 1.0 {
                (1.0 - u * u).powi(2)
            } else {
                0.0
            };
        }
        let (yw, tw) = weighted_rows(y, t, n, k, &w);
        let blocks: Vec<Stats> = bounds
            .iter()
            .map(|&(s0, s1)| block_stats(&yw, &tw, n, k, s0, s1))
            .collect();
        let refs: Vec<&Stats> = blocks.iter().collect();
        let mut all = Stats::zeros(k);
        for b in &blocks {
            all.add(b);
        }
        let lam = inner_cv_lambda(&refs, prior, k);
        a = ridge(&SymmetricEigen::new(all.g.clone()), &all, prior, lam);
    }
    w
}

#[allow(clippy::too_many_arguments)]
fn fit_component(
    y: &[f64],
    t: &[f64],
    n: usize,
    k: usize,
    prior: &[f64],
    previous: &[f64],
    previous_cov: Option<Vec<f64>>,
    folds: usize,
    gap: usize,
    robust: bool,
) -> ComponentFit {
    let prior = DVector::from_column_slice(prior);
    let prev = DVector::from_column_slice(previous);
    let folds = folds.clamp(1, n.max(1));
    let bounds: Vec<(usize, usize)> = (0..folds)
        .map(|f| (f * n / folds, (f + 1) * n / folds))
        .collect();
    // The fit and the held-out check weigh samples by how far they lie from what the
    // ensemble can explain (the residuals and the bands below stay unweighted).
    let sw = if robust && folds >= 2 {
        robust_sample_weights(y, t, n, k, &prior, &prev, &bounds)
    } else {
        vec![1.0; n]
    };
    let (yw, tw) = weighted_rows(y, t, n, k, &sw);
    let (ys, ts) = (&yw[..], &tw[..]);
    let blocks: Vec<Stats> = bounds
        .iter()
        .map(|&(s0, s1)| block_stats(ys, ts, n, k, s0, s1))
        .collect();
    let mut all = Stats::zeros(k);
    for b in &blocks {
        all.add(b);
    }
    let e_all = SymmetricEigen::new(all.g.clone());
    let lmax = e_all.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let lmin = e_all
        .eigenvalues
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let condition_number = if lmin > 0.0 {
        (lmax / lmin).sqrt()
    } else {
        f64::INFINITY
    };
    let refs: Vec<&Stats> = blocks.iter().collect();
    let lambda = if folds >= 2 && lmax > 0.0 {
        inner_cv_lambda(&refs, &prior, k)
    } else {
        lmax.max(0.0)
    };
    let new = ridge(&e_all, &all, &prior, lambda);
    // Outer blocked check: candidate fitted without block f vs the weights in use.
    let mut heldout_pred = vec![0.0f64; n];
    let (mut sse_new, mut sse_prev) = (0.0, 0.0);
    let mut blocks_won = 0;
    if folds >= 3 {
        for (f, &(s0, s1)) in bounds.iter().enumerate() {
            // The blocks next to the held-out one lose `gap` samples at the shared edge:
            // samples that close in time are near copies of the held-out ones.
            let trimmed: Vec<Stats> = (0..folds)
                .filter(|&g| g != f)
                .map(|g| {
                    let (mut a, mut b) = bounds[g];
                    if g + 1 == f {
                        b = b.saturating_sub(gap).max(a);
                    }
                    if g == f + 1 {
                        a = (a + gap).min(b);
                    }
                    if (a, b) == bounds[g] {
                        blocks[g].clone()
                    } else {
                        block_stats(ys, ts, n, k, a, b)
                    }
                })
                .collect();
            let others: Vec<&Stats> = trimmed.iter().collect();
            let mut tr = Stats::zeros(k);
            for o in &others {
                tr.add(o);
            }
            let lam_f = inner_cv_lambda(&others, &prior, k);
            let a_f = ridge(&SymmetricEigen::new(tr.g.clone()), &tr, &prior, lam_f);
            sse_new += blocks[f].sse(&a_f);
            sse_prev += blocks[f].sse(&prev);
            blocks_won += usize::from(blocks[f].sse(&a_f) < blocks[f].sse(&prev));
            for s in s0..s1 {
                heldout_pred[s] = (0..k).map(|i| y[i * n + s] * a_f[i]).sum();
            }
        }
    } else {
        sse_new = f64::INFINITY;
        sse_prev = all.sse(&prev);
    }
    // Residuals and the members' variance per sample.
    let mut member_var = vec![0.0f64; n];
    let mut res_new = vec![0.0f64; n];
    let mut res_prev = vec![0.0f64; n];
    for s in 0..n {
        let (mut m1, mut m2, mut pn, mut pp) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..k {
            let v = y[i * n + s];
            m1 += v;
            m2 += v * v;
            pn += v * new[i];
            pp += v * prev[i];
        }
        m1 /= k as f64;
        member_var[s] = (m2 / k as f64 - m1 * m1).max(0.0);
        res_new[s] = pn - t[s];
        res_prev[s] = pp - t[s];
    }
    let heldout_res: Vec<f64> = if folds >= 3 {
        heldout_pred.iter().zip(t).map(|(p, v)| p - v).collect()
    } else {
        res_new.clone()
    };
    // Posterior covariance of the new weights: tau sigma^2 (G + lambda I)^-1.
    let tau_new = integrated_autocorrelation_time(&res_new);
    let df: f64 = e_all
        .eigenvalues
        .iter()
        .map(|&l| {
            let l = l.max(0.0);
            if l + lambda > 1e-12 * lmax && l + lambda > 0.0 {
                l / (l + lambda)
            } else {
                0.0
            }
        })
        .sum();
    let rss: f64 = res_new.iter().map(|v| v * v).sum();
    let sigma2 = rss / (n as f64 - df).max(1.0);
    let mut cov = DMatrix::<f64>::zeros(k, k);
    for i in 0..k {
        let d = e_all.eigenvalues[i].max(0.0) + lambda;
        if d > 1e-12 * lmax && d > 0.0 {
            let v = e_all.eigenvectors.column(i);
            cov += (v * v.transpose()) * (tau_new * sigma2 / d);
        }
    }
    let (v_new, rho_new, ms_new) = fit_noise(&heldout_res, &member_var);
    let (v_prev, rho_prev, ms_prev) = fit_noise(&res_prev, &member_var);
    let row_major = |m: &DMatrix<f64>| -> Vec<f64> {
        (0..k)
            .flat_map(|i| (0..k).map(move |j| (i, j)))
            .map(|(i, j)| m[(i, j)])
            .collect()
    };
    let mut posterior_new = ComponentPosterior {
        covariance: row_major(&cov),
        noise_var: v_new,
        spread_share: rho_new,
        mean_member_var: ms_new,
        residual_autocorrelation_time: tau_new,
        band_scale: 1.0,
        band_ratio_2: 2.0,
    };
    let mut posterior_previous = ComponentPosterior {
        covariance: previous_cov
            .filter(|c| c.len() == k * k)
            .unwrap_or_else(|| vec![0.0; k * k]),
        noise_var: v_prev,
        spread_share: rho_prev,
        mean_member_var: ms_prev,
        residual_autocorrelation_time: integrated_autocorrelation_time(&res_prev),
        band_scale: 1.0,
        band_ratio_2: 2.0,
    };
    // The bands as probability intervals: quantiles of the held-out residuals (the
    // previous weights were not fitted on this window, so all of it is held out for them).
    let tau_heldout = integrated_autocorrelation_time(&heldout_res);
    (posterior_new.band_scale, posterior_new.band_ratio_2) = band_calibration(
        &mut standardised(&heldout_res, y, n, k, &posterior_new),
        tau_heldout,
    );
    let tau_prev = posterior_previous.residual_autocorrelation_time;
    (
        posterior_previous.band_scale,
        posterior_previous.band_ratio_2,
    ) = band_calibration(
        &mut standardised(&res_prev, y, n, k, &posterior_previous),
        tau_prev,
    );
    ComponentFit {
        new: new.iter().copied().collect(),
        blocks_won,
        lambda,
        condition_number,
        heldout_mse_new: sse_new / n as f64,
        heldout_mse_previous: sse_prev / n as f64,
        posterior_new,
        posterior_previous,
    }
}

/// Batched prediction with a predictive standard deviation per component and sample
/// (physical units): `(mean, std)`. Needs weights with a posterior (from
/// [`adapt_guarded`] or `leap adapt`).
pub fn predict_adapted_with_std(
    model: &LeapModel,
    w: &TrustedWeights,
    poses: &[Pose],
    extra: Option<&[f64]>,
) -> Result<(Vec<Wrench>, Vec<Wrench>), LeapError> {
    w.weights.check_model(model)?;
    let post = w.posterior.as_ref().ok_or_else(|| {
        LeapError::invalid(
            "ensemble weights",
            "no posterior stored (weights fitted by an older leap): adapt again for uncertainty",
        )
    })?;
    let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
    let (n, k) = (poses.len(), ens.k);
    let x = build_inputs(
        poses,
        extra,
        model.extra_dim,
        &model.input_norm,
        "predict_adapted_with_std input",
    )?;
    let members = ensemble_forward(model, &x, n, &ens.centroids, k);
    Ok(std_from_members(&members, n, k, &w.weights.weights, post))
}

/// Mean and predictive std from member outputs (`[(i * n + s) * 6 + c]`).
pub fn std_from_members(
    members: &[f32],
    n: usize,
    k: usize,
    weights: &[[f64; 6]],
    post: &Posterior,
) -> (Vec<Wrench>, Vec<Wrench>) {
    let mut mean = vec![[0.0f64; 6]; n];
    let mut std = vec![[0.0f64; 6]; n];
    let mut yv = vec![0.0f64; k];
    for s in 0..n {
        for c in 0..6 {
            for (i, y) in yv.iter_mut().enumerate() {
                *y = members[(i * n + s) * 6 + c] as f64;
            }
            (mean[s][c], std[s][c]) = component_mean_std(&yv, weights, c, &post.components[c]);
        }
    }
    (mean, std)
}

/// Mean and predictive std of component `c` from the K member outputs `yv` at one
/// sample: `sigma^2 = v_c ((1 - rho_c) + rho_c s^2 / mean s^2) + y^T Sigma_c y`.
pub(crate) fn component_mean_std(
    yv: &[f64],
    weights: &[[f64; 6]],
    c: usize,
    p: &ComponentPosterior,
) -> (f64, f64) {
    let k = yv.len() as f64;
    let (mut m1, mut m2, mut mu) = (0.0, 0.0, 0.0);
    for (v, w) in yv.iter().zip(weights) {
        m1 += v;
        m2 += v * v;
        mu += w[c] * v;
    }
    m1 /= k;
    let s2 = (m2 / k - m1 * m1).max(0.0);
    let h = if p.mean_member_var > 0.0 {
        (1.0 - p.spread_share) + p.spread_share * s2 / p.mean_member_var
    } else {
        1.0
    };
    let kk = yv.len();
    let mut quad = 0.0;
    for (i, yi) in yv.iter().enumerate() {
        let row = &p.covariance[i * kk..(i + 1) * kk];
        quad += yi * row.iter().zip(yv).map(|(a, b)| a * b).sum::<f64>();
    }
    (mu, p.band_scale * (p.noise_var * h + quad.max(0.0)).sqrt())
}

/// `(band_scale, band_ratio_2)` from standardised held-out residuals `z = r / sigma_model`:
/// the 68.3% and 95.4% quantiles of `|z|` with split conformal prediction's finite-sample
/// correction, counted in independent samples rather than rows. Of `m` exchangeable
/// calibration residuals, the `ceil(p (m + 1))`-th smallest covers a new one with
/// probability at least `p`; its expected level is `ceil(p (m + 1)) / (m + 1)`, which is
/// the level read off the rows' empirical distribution here. With strongly
/// autocorrelated 100 Hz rows the exchangeable units are stretches of about `tau`
/// samples, so `m = n_rows / tau`: a window with a few dozen independent residuals gets a
/// visibly wider 95.4% band than the plain quantile. Few residuals (under 50 rows) cannot
/// place a quantile: the Gaussian `(1, 2)`.
fn band_calibration(z: &mut [f64], tau: f64) -> (f64, f64) {
    z.iter_mut().for_each(|v| *v = v.abs());
    z.sort_by(|a, b| a.total_cmp(b));
    let n = z.len();
    if n < 50 || !z.iter().all(|v| v.is_finite()) {
        return (1.0, 2.0);
    }
    let n_eff = (n as f64 / tau.max(1.0)).max(1.0);
    let q = |p: f64| {
        let p = ((p * (n_eff + 1.0)).ceil() / (n_eff + 1.0)).min(1.0);
        let x = p * (n - 1) as f64;
        let (i, f) = (x.floor() as usize, x - x.floor());
        z[i] + f * (z[(i + 1).min(n - 1)] - z[i])
    };
    let (q1, q2) = (q(0.6827), q(0.9545));
    if !(q1 > 0.0 && q2.is_finite()) {
        return (1.0, 2.0);
    }
    (q1, (q2 / q1).max(1.0))
}

/// Standardised residuals `r / sigma_model(x)` for a posterior whose band scale is 1.
fn standardised(r: &[f64], y: &[f64], n: usize, k: usize, p: &ComponentPosterior) -> Vec<f64> {
    let mut yv = vec![0.0f64; k];
    let dummy = vec![[0.0f64; 6]; k];
    (0..n)
        .map(|s| {
            for (i, v) in yv.iter_mut().enumerate() {
                *v = y[i * n + s];
            }
            let (_, sd) = component_mean_std(&yv, &dummy, 0, p);
            r[s] / sd.max(1e-300)
        })
        .collect()
}

/// Fractions of errors inside the 1-sigma (68.3%) and 2-sigma (95.4%) bands, per
/// component; the 2-sigma band is `ratio2[c] x std` ([`Posterior::band_ratio_2`]; 2 for
/// a Gaussian).
pub fn coverage(
    pred: &[Wrench],
    std: &[Wrench],
    ratio2: &[f64; 6],
    truth: &[Wrench],
) -> ([f64; 6], [f64; 6]) {
    let (c1, c2, n) = coverage_counts(pred, std, ratio2, truth);
    let f = |c: [usize; 6]| c.map(|v| if n > 0 { v as f64 / n as f64 } else { f64::NAN });
    (f(c1), f(c2))
}

/// Counts inside the 1-sigma and 2-sigma bands (as [`coverage`]), and the number of samples.
pub fn coverage_counts(
    pred: &[Wrench],
    std: &[Wrench],
    ratio2: &[f64; 6],
    truth: &[Wrench],
) -> ([usize; 6], [usize; 6], usize) {
    let mut c1 = [0usize; 6];
    let mut c2 = [0usize; 6];
    let n = pred.len().min(std.len()).min(truth.len());
    for s in 0..n {
        for c in 0..6 {
            let e = (pred[s][c] - truth[s][c]).abs();
            c1[c] += (e <= std[s][c]) as usize;
            c2[c] += (e <= ratio2[c] * std[s][c]) as usize;
        }
    }
    (c1, c2, n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn autocorrelation_time_of_white_noise_is_one_and_of_a_smooth_series_large() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let white: Vec<f64> = (0..4000).map(|_| rng.random::<f64>() - 0.5).collect();
        let tw = integrated_autocorrelation_time(&white);
        assert!((0.7..1.4).contains(&tw), "white noise tau {tw}");
        // AR(1) with phi = 0.9: tau = (1 + phi) / (1 - phi) = 19.
        let mut v = 0.0;
        let ar: Vec<f64> = (0..20000)
            .map(|_| {
                v = 0.9 * v + rng.random::<f64>() - 0.5;
                v
            })
            .collect();
        let ta = integrated_autocorrelation_time(&ar);
        assert!((14.0..25.0).contains(&ta), "AR(1) tau {ta}");
        assert_eq!(integrated_autocorrelation_time(&[2.0; 50]), 50.0);
    }

    #[test]
    fn noise_fit_finds_spread_dependent_noise() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let s2: Vec<f64> = (0..5000).map(|i| 0.1 + (i % 10) as f64).collect();
        let r: Vec<f64> = s2
            .iter()
            .map(|s| {
                let z: f64 = StandardNormal.sample(&mut rng);
                z * s.sqrt()
            })
            .collect();
        let (_, rho, _) = fit_noise(&r, &s2);
        assert!(rho > 0.9, "rho {rho}");
        let flat: Vec<f64> = (0..5000).map(|_| StandardNormal.sample(&mut rng)).collect();
        let (v, rho, _) = fit_noise(&flat, &s2);
        assert!(rho < 0.15 && (v - 1.0).abs() < 0.1, "rho {rho} v {v}");
    }

    /// AR(1) residuals (tau ~ 39) calibrated on 1000 rows (about 25 independent samples)
    /// and checked on fresh series from the same process: averaged over many windows the
    /// corrected 95.4% band covers at least 95.4%, and its level is above the plain
    /// empirical quantile's (the rank correction of 1 in 26 independent samples), while
    /// a white window (tau 1) of the same length is barely changed.
    #[test]
    fn band_calibration_counts_independent_samples() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let phi: f64 = 0.95;
        let ar = |n: usize, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<f64> {
            let mut v: f64 = StandardNormal.sample(rng);
            (0..n)
                .map(|_| {
                    let e: f64 = StandardNormal.sample(rng);
                    v = phi * v + (1.0 - phi * phi).sqrt() * e;
                    v
                })
                .collect()
        };
        let (mut inside_corrected, mut inside_plain, mut total) = (0usize, 0usize, 0usize);
        for _ in 0..300 {
            let cal = ar(1000, &mut rng);
            let tau = integrated_autocorrelation_time(&cal);
            let (s1, r2) = band_calibration(&mut cal.clone(), tau);
            // The plain empirical 95.45% quantile of |z|, no correction.
            let mut abs: Vec<f64> = cal.iter().map(|v| v.abs()).collect();
            abs.sort_by(|a, b| a.total_cmp(b));
            let x = 0.9545 * (abs.len() - 1) as f64;
            let i = x.floor() as usize;
            let plain = abs[i] + (x - x.floor()) * (abs[i + 1] - abs[i]);
            assert!(
                s1 * r2 >= plain,
                "narrower than the plain quantile: tau {tau}"
            );
            for z in ar(2000, &mut rng) {
                inside_corrected += usize::from(z.abs() <= s1 * r2);
                inside_plain += usize::from(z.abs() <= plain);
                total += 1;
            }
        }
        let (c, p) = (
            inside_corrected as f64 / total as f64,
            inside_plain as f64 / total as f64,
        );
        assert!(
            (0.954..0.985).contains(&c),
            "corrected 2-sigma coverage {c}"
        );
        assert!(c > p + 0.005, "corrected {c} vs plain {p}");
        let mut white: Vec<f64> = (0..1000).map(|_| StandardNormal.sample(&mut rng)).collect();
        let (w1, w2) = band_calibration(&mut white.clone(), 1.0);
        let (x1, x2) = band_calibration(&mut white, 1.2);
        assert!(
            (w1 * w2 - x1 * x2).abs() < 0.05 * w1 * w2,
            "white: {w1} {w2} vs {x1} {x2}"
        );
    }
}
