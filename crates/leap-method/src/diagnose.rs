//! Damage diagnosis: which damage coordinates best explain an adaptation window.
//!
//! LEAP's wrench predictor already knows what every damage state does to the
//! pose-to-wrench map: `W(P, mu(x))` at the encoder's latent mean of a candidate
//! damage vector `x`. Diagnosis turns that around. For each candidate state the
//! predictor's wrenches over the window are compared with the measured ones, and
//! the candidates are ranked by a Gaussian likelihood; a prior over damage states
//! turns the ranking into posterior probabilities. Nothing here knows about HSAs:
//! candidates are index sets of the [`crate::DamageScheme`]'s coordinates, and
//! names come from `DamageScheme::coordinate_names`.
//!
//! **Search.** The intact state and every single coordinate are always scored. A
//! beam search then extends the `beam_width` best states with `m` damages by every
//! other coordinate, up to `max_damages` (the scheme's bound by default): with 54
//! coordinates, all pairs and triples would be 1,431 + 24,804 states, the beam
//! scores a few hundred. States the beam did not reach get no posterior mass; the
//! posterior is normalised over the scored states (stated in [`Diagnosis::note`]).
//!
//! **Likelihood.** Per wrench component c, residuals `y_c - p_kc` of candidate k
//! (after the nuisance, below) are modelled as Gaussian with an unknown variance
//! profiled out, `sigma^2 = RSS_kc / N` (the noise level is estimated from the window
//! under each hypothesis), giving `log L_k = -sum_c (N_eff,c / 2) log(RSS_kc / N)`.
//! 100 Hz samples are not independent: sensor drift and model error are smooth in
//! time. `N_eff,c = N / tau_c`, where `tau_c` is the integrated autocorrelation time
//! of the best candidate's residuals (Geyer's initial positive sequence), shared by
//! all candidates so that their likelihoods stay comparable. Without this correction
//! the likelihood of 3,000 samples would make every ranking look certain.
//!
//! **Nuisance.** [`Nuisance::Offset`] (the default) subtracts the mean residual per
//! component: force/torque sensors carry a bias that drifts and is re-zeroed by
//! hand, and a bias says nothing about the lattice. [`Nuisance::Affine`] also fits a
//! per-component gain; it absorbs a stiffness change of the whole actuator, which is
//! exactly what some damages look like, so it is not the default.
//!
//! **Cost.** Candidates enter W only through the first layer's latent shift, so all
//! of them run as one batched ensemble forward pass (the adaptation's, with the
//! candidates' latent means as members). The window is thinned to at most
//! `max_samples` evenly spaced samples first; with correlation times of many samples
//! this loses little information.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::adapt::{ensemble_forward, Window};
use crate::features::{build_inputs, check_wrenches, WRENCH_DIM};
use crate::{LeapError, LeapModel};

/// Per-component nuisance fitted for every candidate before its residuals are scored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Nuisance {
    /// Residuals as they are.
    None,
    /// A constant offset per component (sensor bias). Default.
    #[default]
    Offset,
    /// Offset and gain per component.
    Affine,
}

/// Prior over damage states.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DamagePrior {
    /// Every number of damages `m = 0..=max` equally likely, states with the same `m`
    /// equally likely (so one particular pair is far less likely a priori than one
    /// particular single damage). Default.
    #[default]
    UniformOverCount,
    /// Every state with at most `max` damages equally likely.
    UniformOverStates,
}

/// Diagnosis settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseConfig {
    /// States with `m` damages extended to `m + 1` damages by the beam search.
    pub beam_width: usize,
    /// Largest number of damages searched (default: the scheme's `max_damages`).
    pub max_damages: Option<usize>,
    /// The window is thinned to at most this many evenly spaced samples.
    pub max_samples: usize,
    pub nuisance: Nuisance,
    pub prior: DamagePrior,
    /// Score the intact state too (a repaired or undamaged actuator).
    pub include_intact: bool,
}

impl Default for DiagnoseConfig {
    fn default() -> Self {
        DiagnoseConfig {
            beam_width: 4,
            max_damages: None,
            max_samples: 600,
            nuisance: Nuisance::Offset,
            prior: DamagePrior::UniformOverCount,
            include_intact: true,
        }
    }
}

/// One scored damage state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Coordinate indices, ascending; empty for the intact state.
    pub coordinates: Vec<usize>,
    /// Coordinate names from the scheme, comma separated ("" for intact).
    pub label: String,
    /// Autocorrelation-corrected Gaussian log-likelihood (see the module docs).
    pub log_likelihood: f64,
    pub log_prior: f64,
    /// Posterior probability among the scored states.
    pub posterior: f64,
    /// RMS of the residuals after the nuisance, per component (N, N m).
    pub residual_rms: [f64; 6],
}

/// Wall time of the diagnosis steps (s).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseTimings {
    /// Encoding the candidates and running W over the window for all of them.
    pub forward_s: f64,
    /// Residuals, nuisance fits and likelihoods.
    pub scoring_s: f64,
    pub total_s: f64,
}

/// Result of [`diagnose`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    /// Every scored state, most probable first.
    pub ranking: Vec<Candidate>,
    /// Posterior probability that coordinate i is damaged (sum over scored states holding it).
    pub marginals: Vec<f64>,
    /// Log-likelihood of each single-coordinate state minus the best single's (<= 0),
    /// in coordinate order: the picture of which single damage fits.
    pub single_log_likelihood: Vec<f64>,
    /// Residual RMS of the best state per component (the window's noise level).
    pub noise_std: [f64; 6],
    /// Integrated autocorrelation time of the best state's residuals, in window samples.
    pub correlation_time_samples: [f64; 6],
    /// Independent samples per component, `N / tau`.
    pub effective_samples: [f64; 6],
    pub window_samples: usize,
    /// Samples actually scored after thinning.
    pub samples_used: usize,
    pub config: DiagnoseConfig,
    pub note: String,
    pub timings: DiagnoseTimings,
}

impl Diagnosis {
    /// 0-based rank of a state (coordinate set in any order) in the ranking, if scored.
    pub fn rank_of(&self, coordinates: &[usize]) -> Option<usize> {
        let mut c = coordinates.to_vec();
        c.sort_unstable();
        self.ranking.iter().position(|k| k.coordinates == c)
    }

    /// The coordinate with the highest marginal posterior probability.
    pub fn most_likely_coordinate(&self) -> Option<usize> {
        (0..self.marginals.len()).max_by(|&a, &b| self.marginals[a].total_cmp(&self.marginals[b]))
    }
}

/// Residual sums of squares (after the nuisance) of one candidate's predictions.
fn residual_ss(pred: &[f32], y: &[[f64; 6]], nuisance: Nuisance) -> ([f64; 6], Vec<[f64; 6]>) {
    let n = y.len();
    let nf = n as f64;
    let mut rss = [0.0; 6];
    let mut resid = vec![[0.0f64; 6]; n];
    for c in 0..WRENCH_DIM {
        let p = |s: usize| pred[s * 6 + c] as f64;
        let (gain, offset) = match nuisance {
            Nuisance::None => (1.0, 0.0),
            Nuisance::Offset => (1.0, (0..n).map(|s| y[s][c] - p(s)).sum::<f64>() / nf),
            Nuisance::Affine => {
                let pm = (0..n).map(p).sum::<f64>() / nf;
                let ym = y.iter().map(|w| w[c]).sum::<f64>() / nf;
                let (mut spp, mut spy) = (0.0, 0.0);
                for s in 0..n {
                    spp += (p(s) - pm) * (p(s) - pm);
                    spy += (p(s) - pm) * (y[s][c] - ym);
                }
                let g = if spp > 0.0 { spy / spp } else { 0.0 };
                (g, ym - g * pm)
            }
        };
        for s in 0..n {
            let r = y[s][c] - gain * p(s) - offset;
            resid[s][c] = r;
            rss[c] += r * r;
        }
    }
    (rss, resid)
}

/// Integrated autocorrelation time (in samples) by Geyer's initial positive
/// sequence: `1 + 2 sum rho(l)` over pairs of lags while their sum stays positive.
pub fn integrated_autocorrelation_time(x: &[f64]) -> f64 {
    let n = x.len();
    if n < 4 {
        return 1.0;
    }
    let m = x.iter().sum::<f64>() / n as f64;
    let d: Vec<f64> = x.iter().map(|v| v - m).collect();
    let c0: f64 = d.iter().map(|v| v * v).sum::<f64>();
    if c0 <= 0.0 {
        return 1.0;
    }
    let rho = |l: usize| {
        d[..n - l]
            .iter()
            .zip(&d[l..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / c0
    };
    let mut tau = 1.0;
    let mut l = 1;
    while l + 1 < n / 2 {
        let pair = rho(l) + rho(l + 1);
        if pair <= 0.0 {
            break;
        }
        tau += 2.0 * pair;
        l += 2;
    }
    tau.clamp(1.0, n as f64)
}

fn ln_choose(n: usize, k: usize) -> f64 {
    (0..k)
        .map(|i| ((n - i) as f64).ln() - ((i + 1) as f64).ln())
        .sum()
}

/// Ranks candidate damage states by how well W at their latent means explains the window.
pub fn diagnose(
    model: &LeapModel,
    window: &Window,
    cfg: &DiagnoseConfig,
) -> Result<Diagnosis, LeapError> {
    let t0 = Instant::now();
    let scheme = model.scheme();
    let dim = scheme.dim;
    if model.latent_dim() == 0 {
        return Err(LeapError::invalid(
            "diagnosis",
            "the model has no latent space (latent_dim = 0)",
        ));
    }
    if cfg.max_samples < 2 || cfg.beam_width == 0 {
        return Err(LeapError::invalid(
            "diagnosis configuration",
            "max_samples must be at least 2 and beam_width at least 1",
        ));
    }
    let n_all = window.poses.len();
    check_wrenches(window.wrenches, n_all, "diagnosis window")?;
    const MIN_SAMPLES: usize = 20;
    if n_all < MIN_SAMPLES {
        return Err(LeapError::invalid(
            "diagnosis window",
            format!(
                "{n_all} samples: at least {MIN_SAMPLES} are needed to tell damage states apart"
            ),
        ));
    }
    let x_all = build_inputs(
        window.poses,
        window.extra,
        model.extra_dim(),
        model.input_normalisation(),
        "diagnosis window",
    )?;
    // Thin evenly over the whole window.
    let stride = n_all.div_ceil(cfg.max_samples).max(1);
    let idx: Vec<usize> = (0..n_all).step_by(stride).collect();
    let n = idx.len();
    let f = model.feature_dim();
    let x: Vec<f32> = idx
        .iter()
        .flat_map(|&s| x_all[s * f..(s + 1) * f].iter().copied())
        .collect();
    let y: Vec<[f64; 6]> = idx.iter().map(|&s| window.wrenches[s]).collect();
    // Floor of the RSS so that a perfect fit (or a constant window) gives a finite score.
    let energy: [f64; 6] = std::array::from_fn(|c| y.iter().map(|w| w[c] * w[c]).sum::<f64>());
    let floor: [f64; 6] = std::array::from_fn(|c| 1e-12 * energy[c] + 1e-300);

    let max_m = cfg.max_damages.unwrap_or(scheme.max_damages).min(dim);
    let mut forward_s = 0.0;
    let mut scoring_s = 0.0;

    // Scores a batch of states: (state, rss) pairs.
    let score = |states: &[Vec<usize>], forward_s: &mut f64, scoring_s: &mut f64| {
        let t = Instant::now();
        let mut rows = vec![0.0f32; states.len() * dim];
        for (r, st) in states.iter().enumerate() {
            for &i in st {
                rows[r * dim + i] = 1.0;
            }
        }
        let (mu, _) = model.encode_batch(&rows, states.len());
        let preds = ensemble_forward(model, &x, n, &mu, states.len());
        let t1 = Instant::now();
        let rss: Vec<[f64; 6]> = (0..states.len())
            .map(|k| {
                let (r, _) = residual_ss(&preds[k * n * 6..(k + 1) * n * 6], &y, cfg.nuisance);
                std::array::from_fn(|c| r[c].max(floor[c]))
            })
            .collect();
        *forward_s += (t1 - t).as_secs_f64();
        *scoring_s += t1.elapsed().as_secs_f64();
        rss
    };
    // Provisional score (equal weights per component) that orders the beam before
    // the correlation times are known; the final likelihood reweights by N_eff.
    let provisional = |r: &[f64; 6]| -> f64 { -r.iter().map(|v| v.ln()).sum::<f64>() };

    let mut states: Vec<Vec<usize>> = Vec::new();
    let mut rss: Vec<[f64; 6]> = Vec::new();
    let mut level: Vec<Vec<usize>> = (0..dim).map(|i| vec![i]).collect();
    if cfg.include_intact {
        level.insert(0, Vec::new());
    }
    let mut m = 1;
    loop {
        let r = score(&level, &mut forward_s, &mut scoring_s);
        let mut scored: Vec<(Vec<usize>, [f64; 6])> = level.into_iter().zip(r).collect();
        // Beam: the best states with exactly m damages.
        let mut of_m: Vec<&(Vec<usize>, [f64; 6])> =
            scored.iter().filter(|(s, _)| s.len() == m).collect();
        of_m.sort_by(|a, b| provisional(&b.1).total_cmp(&provisional(&a.1)));
        let mut next: Vec<Vec<usize>> = Vec::new();
        if m < max_m {
            for (s, _) in of_m.iter().take(cfg.beam_width) {
                for j in 0..dim {
                    if s.contains(&j) {
                        continue;
                    }
                    let mut t = s.clone();
                    t.push(j);
                    t.sort_unstable();
                    if !next.contains(&t) {
                        next.push(t);
                    }
                }
            }
        }
        for (s, r) in scored.drain(..) {
            states.push(s);
            rss.push(r);
        }
        if next.is_empty() {
            break;
        }
        level = next;
        m += 1;
    }

    // Correlation times from the best state's residuals (recomputed once).
    let t = Instant::now();
    let best = (0..states.len())
        .max_by(|&a, &b| provisional(&rss[a]).total_cmp(&provisional(&rss[b])))
        .expect("at least the singles are scored");
    let mut best_rows = vec![0.0f32; dim];
    for &i in &states[best] {
        best_rows[i] = 1.0;
    }
    let (mu_best, _) = model.encode_batch(&best_rows, 1);
    let pred_best = ensemble_forward(model, &x, n, &mu_best, 1);
    let (rss_best, resid) = residual_ss(&pred_best, &y, cfg.nuisance);
    let mut tau = [1.0f64; 6];
    let mut n_eff = [0.0f64; 6];
    for c in 0..6 {
        let r: Vec<f64> = resid.iter().map(|w| w[c]).collect();
        tau[c] = integrated_autocorrelation_time(&r);
        n_eff[c] = n as f64 / tau[c];
    }
    let noise_std: [f64; 6] = std::array::from_fn(|c| (rss_best[c] / n as f64).sqrt());

    let log_prior = |k: usize| -> f64 {
        match cfg.prior {
            DamagePrior::UniformOverCount => {
                -((max_m + 1) as f64).ln() - ln_choose(dim, k.min(dim))
            }
            DamagePrior::UniformOverStates => {
                let total: f64 = (0..=max_m).map(|j| ln_choose(dim, j).exp()).sum();
                -total.ln()
            }
        }
    };
    let nf = n as f64;
    let mut ranking: Vec<Candidate> = states
        .iter()
        .zip(&rss)
        .map(|(s, r)| {
            let ll: f64 = (0..6).map(|c| -0.5 * n_eff[c] * (r[c] / nf).ln()).sum();
            Candidate {
                coordinates: s.clone(),
                label: s
                    .iter()
                    .map(|&i| scheme.coordinate_names[i].as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                log_likelihood: ll,
                log_prior: log_prior(s.len()),
                posterior: 0.0,
                residual_rms: std::array::from_fn(|c| (r[c] / nf).sqrt()),
            }
        })
        .collect();
    let lp: Vec<f64> = ranking
        .iter()
        .map(|c| c.log_likelihood + c.log_prior)
        .collect();
    let top = lp.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let z: f64 = lp.iter().map(|v| (v - top).exp()).sum();
    for (c, v) in ranking.iter_mut().zip(&lp) {
        c.posterior = (v - top).exp() / z;
    }
    ranking.sort_by(|a, b| {
        (b.log_likelihood + b.log_prior)
            .total_cmp(&(a.log_likelihood + a.log_prior))
            .then_with(|| a.coordinates.cmp(&b.coordinates))
    });
    let mut marginals = vec![0.0; dim];
    for c in &ranking {
        for &i in &c.coordinates {
            marginals[i] += c.posterior;
        }
    }
    let mut single = vec![f64::NEG_INFINITY; dim];
    for c in &ranking {
        if c.coordinates.len() == 1 {
            single[c.coordinates[0]] = c.log_likelihood;
        }
    }
    let best_single = single.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    for v in &mut single {
        *v -= best_single;
    }
    if let Some(i) = ranking.iter().position(|c| !c.log_likelihood.is_finite()) {
        return Err(LeapError::invalid(
            "diagnosis",
            format!(
                "non-finite likelihood for state '{}': are the window's wrenches finite?",
                ranking[i].label
            ),
        ));
    }
    scoring_s += t.elapsed().as_secs_f64();
    let scored = ranking.len();
    let note =
        format!(
        "{scored} states scored (intact {}, all {dim} singles, beam of {} up to {max_m} damages); \
         posterior normalised over the scored states under the prior {:?}",
        if cfg.include_intact { "included" } else { "excluded" },
        cfg.beam_width,
        cfg.prior
    );
    Ok(Diagnosis {
        ranking,
        marginals,
        single_log_likelihood: single,
        noise_std,
        correlation_time_samples: std::array::from_fn(|c| tau[c] * stride as f64),
        effective_samples: n_eff,
        window_samples: n_all,
        samples_used: n,
        config: cfg.clone(),
        note,
        timings: DiagnoseTimings {
            forward_s,
            scoring_s,
            total_s: t0.elapsed().as_secs_f64(),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn autocorrelation_time_of_white_and_smooth_noise() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let white: Vec<f64> = (0..4000).map(|_| StandardNormal.sample(&mut rng)).collect();
        let t = integrated_autocorrelation_time(&white);
        assert!((0.7..1.4).contains(&t), "white noise tau {t}");
        // AR(1) with phi = 0.9: tau = (1 + phi) / (1 - phi) = 19.
        let mut ar = vec![0.0f64; 20000];
        for i in 1..ar.len() {
            let e: f64 = StandardNormal.sample(&mut rng);
            ar[i] = 0.9 * ar[i - 1] + e;
        }
        let t = integrated_autocorrelation_time(&ar);
        assert!((12.0..28.0).contains(&t), "AR(1) tau {t}");
    }

    #[test]
    fn offset_nuisance_removes_a_bias_and_affine_a_gain() {
        let y: Vec<[f64; 6]> = (0..50)
            .map(|s| {
                let v = (s as f64 * 0.3).sin();
                [2.0 * v + 1.0, v + 0.5, v, v, v, v]
            })
            .collect();
        let pred: Vec<f32> = (0..50)
            .flat_map(|s| {
                let v = (s as f64 * 0.3).sin() as f32;
                [v; 6]
            })
            .collect();
        let (none, _) = residual_ss(&pred, &y, Nuisance::None);
        let (off, _) = residual_ss(&pred, &y, Nuisance::Offset);
        let (aff, _) = residual_ss(&pred, &y, Nuisance::Affine);
        assert!(none[1] > 10.0 && off[1] < 1e-9, "{none:?} {off:?}");
        assert!(off[0] > 1.0 && aff[0] < 1e-9, "{off:?} {aff:?}");
    }
}
