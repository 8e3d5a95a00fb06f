//! Online adaptation: the ensemble weights tracked sample by sample while the
//! actuator works, and damage events detected from the prediction residuals, so that
//! nobody has to notice a damage and start a batch adaptation by hand.
//!
//! LEAP's ensemble is a fixed basis: member i predicts `m_ic(x)` for component c, the
//! model predicts `y_c = sum_i a_ic m_ic(x)`. That is linear in the weights, so the
//! batch least squares of [`crate::adapt`] has an exact recursive form (the idea of
//! Neural-Fly, O'Connell et al. 2022, applied to LEAP's basis).
//!
//! **Recursive least squares with forgetting, square-root information form.** Per
//! component c, with M columns (K members for one actuator, A x K for a mechanism), the
//! weights minimise
//! `sum_t lambda^(T-t) (y_t - m_t^T a)^2 + delta ||a - a0||^2`,
//! where `lambda` < 1 forgets old samples (memory `1 / (1 - lambda)` samples) and the
//! prior `a0` is the weights in use, the same prior the guarded batch solve shrinks
//! towards ([`crate::trust`]). The information matrix `A = R^T R` is kept as its
//! upper-triangular square root R and the right-hand side as `d = R a`: a sample scales
//! `[R | d]` by `sqrt(lambda)` and appends the row `[m_t | y_t]`, which M Givens
//! rotations fold back into triangular form, O(M^2); the weights follow from `R a = d`
//! by back substitution, O(M^2). Why this form: the covariance form of RLS subtracts
//! nearly equal numbers every sample and loses symmetry and positive definiteness over
//! hours at 100 Hz (the "blow-up" of RLS with forgetting when the motion stops exciting
//! some direction); rotations are orthogonal and never do, and working on `R` halves
//! the condition number's exponent.
//!
//! Forgetting alone still lets the information in an unexcited direction decay to zero
//! (the estimate then wanders on noise). So each sample also folds in one row of the
//! prior, `sqrt(M (1 - lambda) delta) e_j` with right-hand side `sqrt(M (1 - lambda)
//! delta) a0_j`, j cycling through the columns: over any M samples this adds about
//! `(1 - lambda) delta I`, which the forgetting turns into a steady prior of `delta I`,
//! so `A >= ~delta lambda^M I` always (SPD, bounded condition number) while the data
//! dominate every excited direction. With `lambda = 1` no prior rows are added and the
//! recursion is exactly the batch ridge `(Y^T Y + delta0 I) a = Y^T y + delta0 a0`
//! (a test checks it against the batch solve). `delta_c = prior_strength x s_c /
//! (1 - lambda)`, with `s_c = std_c^2 + mean_c^2` of the model's wrench normalisation,
//! the size of a member's output squared: `prior_strength` is the prior's share of the
//! memory's energy per column.
//!
//! **Change detection, first: the step test** ([`crate::step_test`]). A cut changes the
//! lattice between two samples, so the measured wrench jumps while the prediction (a
//! smooth function of a smooth pose path) does not. Per component, a local line through
//! the last L = 2 a priori residuals before a boundary and one through the L after it
//! give the jump `J_c`; `u_c^2 = J_c^2 / (sigma_J,c^2 + beta^2 Jp_c^2)` (`Jp` the same for
//! the prediction, `sigma_J` the noise's spread of `J`, robust) is chi-square with one
//! degree of freedom under noise alone, and `max_c u_c^2 > step_threshold` (36) is an
//! alarm. On the twin this catches 16-17 of 24 vertical cuts within 30 ms and raised no
//! false alarm in 90 minutes of intact streams (docs/online.md); what it cannot see is a
//! cut at a moment when the cut part carries no load, and a burn's gradual softening.
//!
//! **Change detection, second: CUSUM on the normalised a priori residual**, a backstop
//! for large persistent changes. Before the update,
//! the residual `e_c = y_c - m^T a` is the error of the weights so far on a sample they
//! have not seen. Per component, `u_c^2 = e_c^2 / sigma_c^2`, where `sigma_c^2` is a
//! slow exponential average of `e_c^2` (time constant `noise_time_constant_samples`,
//! frozen while a change is building up). Page's one-sided CUSUM for a rise of the
//! residual variance, pooled over the six components,
//! `g = max(0, g + mean_c min(u_c^2, clip) - (1 + drift))`, raises an alarm when
//! `g > threshold`: an intact actuator gives `E[u^2] = 1` and `g` stays near 0; a damage
//! that multiplies the pooled residual variance by r adds about `r - 1 - drift` per
//! sample, so the alarm comes after `threshold / (r - 1 - drift)` samples. `clip` keeps
//! one outlier from raising an alarm alone. Its default threshold (5000) is high: on the
//! twin, ordinary motion changes the residual variance as much as most damages, and at
//! 400 it raised 16 false alarms per hour; at 5000 it only answers changes that
//! multiply the residual variance by tens. (Per-component statistics were tried first:
//! on the twin, one component's motion-dependent misfit alone raised alarms several
//! times a minute; see docs/online.md.) On an alarm of either test the event (time,
//! which test, the components whose variance ratio since `g` left zero exceeds
//! `1 + drift` or whose step statistic exceeds its threshold, both statistics) is
//! recorded, every component's weight covariance is multiplied by `alarm_inflation`
//! (R and d scaled by its inverse square root: the weights stay, their confidence
//! drops, so the new damage's samples move them at once), and the detector holds off for `holdoff_samples` while the weights
//! re-adapt; at the end of the hold-off `sigma_c^2` restarts from the second half of it,
//! the new normal.
//!
//! **Sensor faults are not damages.** A reference wrench with a non-finite value, or
//! exactly the same six numbers `frozen_samples` times in a row (a noisy F/T sensor never
//! repeats itself; a dead driver does), is a fault: the sample updates neither the
//! weights nor the detector, and the last good weights stay in use.
//!
//! **The batch solve from the cache.** The last `window_samples` good samples' member
//! outputs (M x 6 f32 each) and reference wrenches are kept in a ring buffer, so a batch
//! adaptation requested at the end of a window ([`OnlineAdapter::batch_solve`]) needs
//! only the small solve, no network evaluation: bounded memory, constant per sample.

use crate::adapt::{ensemble_forward, solve_with_prior, AdaptConfig, EnsembleBuffers, WeightSolve};
use crate::features::{build_inputs, WRENCH_DIM};
use crate::step_test::StepTest;
use crate::{EnsembleWeights, LeapError, LeapModel, Pose, Wrench};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

const COMPONENT: [&str; 6] = ["fx", "fy", "fz", "tx", "ty", "tz"];

/// Settings of the change detector (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectorConfig {
    /// CUSUM reference: the residual variance ratio above `1 + drift` counts as change.
    pub drift: f64,
    /// CUSUM alarm level (in units of normalised squared residual).
    pub threshold: f64,
    /// Largest contribution of one sample's `u^2`.
    pub clip: f64,
    /// Time constant of the residual variance estimate (samples).
    pub noise_time_constant_samples: f64,
    /// Samples that only estimate the residual variance before detection starts.
    pub warmup_samples: usize,
    /// Samples without detection after an alarm, while the weights re-adapt.
    pub holdoff_samples: usize,
    /// Alarm level of the step test on `max_c u_c^2` (chi-square, 1 degree of freedom
    /// under noise alone; see [`crate::step_test`]); 0 turns the step test off.
    #[serde(default = "default_step_threshold")]
    pub step_threshold: f64,
    /// Samples on each side of the step test's boundary (L >= 2).
    #[serde(default = "default_step_half_window")]
    pub step_half_window: usize,
    /// `beta`: share of the prediction's own jump that a residual jump may have without
    /// counting (caps the statistic at `1 / beta^2` when the prediction jumps).
    #[serde(default = "default_step_prediction_share")]
    pub step_prediction_share: f64,
    /// `kappa`: share of the prediction's recent jitter (its mean `Jp^2` over 20
    /// samples) counted as expected residual jitter.
    #[serde(default = "default_step_jitter_share")]
    pub step_jitter_share: f64,
    /// A longer time step between good samples restarts the step test (s).
    #[serde(default = "default_step_max_gap_s")]
    pub step_max_gap_s: f64,
}

fn default_step_threshold() -> f64 {
    36.0
}

fn default_step_half_window() -> usize {
    2
}

fn default_step_prediction_share() -> f64 {
    0.25
}

fn default_step_jitter_share() -> f64 {
    0.3
}

fn default_step_max_gap_s() -> f64 {
    0.1
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            drift: 2.0,
            threshold: 5000.0,
            clip: 25.0,
            noise_time_constant_samples: 6000.0,
            warmup_samples: 500,
            holdoff_samples: 1000,
            step_threshold: default_step_threshold(),
            step_half_window: default_step_half_window(),
            step_prediction_share: default_step_prediction_share(),
            step_jitter_share: default_step_jitter_share(),
            step_max_gap_s: default_step_max_gap_s(),
        }
    }
}

/// Settings of the online adapter (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlineConfig {
    /// Forgetting factor per sample, in (0, 1]; memory `1 / (1 - lambda)` samples.
    pub forgetting: f64,
    /// Prior's share of the memory's energy per column (`delta` in the module docs).
    pub prior_strength: f64,
    /// Good samples kept for a batch solve from the cache (30 s at 100 Hz).
    pub window_samples: usize,
    /// Factor on the weight covariance at an alarm.
    pub alarm_inflation: f64,
    /// Identical reference wrenches in a row that make a frozen sensor.
    pub frozen_samples: usize,
    pub detector: DetectorConfig,
}

impl Default for OnlineConfig {
    fn default() -> Self {
        OnlineConfig {
            forgetting: 0.998,
            prior_strength: 1e-3,
            window_samples: 3000,
            alarm_inflation: 100.0,
            frozen_samples: 3,
            detector: DetectorConfig::default(),
        }
    }
}

impl OnlineConfig {
    /// Errors name the setting and its value.
    pub fn validate(&self) -> Result<(), LeapError> {
        let bad = |m: String| Err(LeapError::invalid("online adaptation settings", m));
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return bad(format!(
                "forgetting must be in (0, 1], got {}",
                self.forgetting
            ));
        }
        if !(self.prior_strength.is_finite() && self.prior_strength > 0.0) {
            return bad(format!(
                "prior_strength must be > 0, got {}",
                self.prior_strength
            ));
        }
        if self.window_samples == 0 {
            return bad("window_samples must be at least 1".into());
        }
        if !(self.alarm_inflation.is_finite() && self.alarm_inflation >= 1.0) {
            return bad(format!(
                "alarm_inflation must be >= 1, got {}",
                self.alarm_inflation
            ));
        }
        if self.frozen_samples < 2 {
            return bad(format!(
                "frozen_samples must be at least 2, got {}",
                self.frozen_samples
            ));
        }
        let d = &self.detector;
        let ok = d.drift.is_finite()
            && d.drift >= 0.0
            && d.threshold.is_finite()
            && d.threshold > 0.0
            && d.clip.is_finite()
            && d.clip > 1.0 + d.drift
            && d.noise_time_constant_samples.is_finite()
            && d.noise_time_constant_samples >= 1.0;
        if !ok {
            return bad(format!(
                "detector: drift >= 0, threshold > 0, clip > 1 + drift and a noise time \
                 constant >= 1 sample are required, got {d:?}"
            ));
        }
        let step_ok = d.step_threshold.is_finite()
            && d.step_threshold >= 0.0
            && (2..=50).contains(&d.step_half_window)
            && d.step_prediction_share.is_finite()
            && d.step_prediction_share >= 0.0
            && d.step_jitter_share.is_finite()
            && d.step_jitter_share >= 0.0
            && d.step_max_gap_s.is_finite()
            && d.step_max_gap_s > 0.0;
        if !step_ok {
            return bad(format!(
                "detector: step_threshold >= 0 (0 = off), step_half_window in 2..=50, \
                 step_prediction_share >= 0, step_jitter_share >= 0 and step_max_gap_s > 0 \
                 are required, got {} / {} / {} / {} / {}",
                d.step_threshold,
                d.step_half_window,
                d.step_prediction_share,
                d.step_jitter_share,
                d.step_max_gap_s
            ));
        }
        Ok(())
    }
}

/// Recursive least squares of one wrench component in square-root information form
/// with forgetting and a steady prior (see the module docs).
#[derive(Clone, Debug)]
pub struct RlsComponent {
    m: usize,
    /// Upper triangular, row-major `m x m`: `R^T R` is the information matrix.
    r: Vec<f64>,
    /// `R a`.
    d: Vec<f64>,
    a: Vec<f64>,
    prior: Vec<f64>,
    sqrt_lambda: f64,
    /// `sqrt(m (1 - lambda) delta)`: one prior row per sample, cycling over the columns.
    prior_row: f64,
    cursor: usize,
    row: Vec<f64>,
}

impl RlsComponent {
    /// Starts at the prior `a0` with information `delta I`.
    pub fn new(prior: &[f64], delta: f64, forgetting: f64) -> RlsComponent {
        let m = prior.len();
        let s = delta.sqrt();
        let mut r = vec![0.0; m * m];
        for i in 0..m {
            r[i * m + i] = s;
        }
        RlsComponent {
            m,
            r,
            d: prior.iter().map(|a| a * s).collect(),
            a: prior.to_vec(),
            prior: prior.to_vec(),
            sqrt_lambda: forgetting.sqrt(),
            prior_row: (m as f64 * (1.0 - forgetting) * delta).max(0.0).sqrt(),
            cursor: 0,
            row: vec![0.0; m],
        }
    }

    pub fn weights(&self) -> &[f64] {
        &self.a
    }

    /// The prior the weights are pulled towards where the data say nothing.
    pub fn set_prior(&mut self, prior: &[f64]) {
        self.prior.copy_from_slice(prior);
    }

    /// Folds in one sample (member outputs `y`, reference `t`) and refreshes the weights.
    pub fn update(&mut self, y: &[f64], t: f64) {
        let m = self.m;
        if self.sqrt_lambda < 1.0 {
            for v in self.r.iter_mut() {
                *v *= self.sqrt_lambda;
            }
            for v in self.d.iter_mut() {
                *v *= self.sqrt_lambda;
            }
        }
        self.row.copy_from_slice(y);
        fold_row(&mut self.r, &mut self.d, &mut self.row, t, 0, m);
        if self.prior_row > 0.0 {
            let j = self.cursor;
            self.cursor = (self.cursor + 1) % m;
            self.row.iter_mut().for_each(|v| *v = 0.0);
            self.row[j] = self.prior_row;
            let rhs = self.prior_row * self.prior[j];
            fold_row(&mut self.r, &mut self.d, &mut self.row, rhs, j, m);
        }
        self.solve();
    }

    /// Multiplies the weight covariance by `factor` (the weights stay).
    pub fn inflate(&mut self, factor: f64) {
        let s = 1.0 / factor.sqrt();
        self.r.iter_mut().for_each(|v| *v *= s);
        self.d.iter_mut().for_each(|v| *v *= s);
    }

    /// Back substitution `R a = d`.
    fn solve(&mut self) {
        let m = self.m;
        for i in (0..m).rev() {
            let row = &self.r[i * m..(i + 1) * m];
            let mut s = self.d[i];
            for j in i + 1..m {
                s -= row[j] * self.a[j];
            }
            self.a[i] = s / row[i];
        }
    }

    /// The information matrix `R^T R` (row-major), for checks.
    pub fn information(&self) -> Vec<f64> {
        let m = self.m;
        let mut out = vec![0.0; m * m];
        for i in 0..m {
            for j in 0..m {
                let mut s = 0.0;
                for k in 0..=i.min(j) {
                    s += self.r[k * m + i] * self.r[k * m + j];
                }
                out[i * m + j] = s;
            }
        }
        out
    }

    /// The diagonal of R (all positive: the information matrix is positive definite).
    pub fn sqrt_information_diagonal(&self) -> Vec<f64> {
        (0..self.m).map(|i| self.r[i * self.m + i]).collect()
    }
}

/// Appends the row `[x | rhs]` (zero before column `start`) to `[R | d]` by Givens
/// rotations, keeping R upper triangular with a non-negative diagonal.
fn fold_row(r: &mut [f64], d: &mut [f64], x: &mut [f64], mut rhs: f64, start: usize, m: usize) {
    for i in start..m {
        let xi = x[i];
        if xi == 0.0 {
            continue;
        }
        let rii = r[i * m + i];
        let rho = rii.hypot(xi);
        let (c, s) = (rii / rho, xi / rho);
        r[i * m + i] = rho;
        let ri = &mut r[i * m + i + 1..(i + 1) * m];
        for (rij, xj) in ri.iter_mut().zip(&mut x[i + 1..m]) {
            let (a, b) = (*rij, *xj);
            *rij = c * a + s * b;
            *xj = c * b - s * a;
        }
        let di = d[i];
        d[i] = c * di + s * rhs;
        rhs = c * rhs - s * di;
    }
}

/// Why a sample did not update the weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorFault {
    /// The reference wrench holds NaN or infinity.
    NonFinite,
    /// The reference wrench repeats exactly (a dead or frozen driver).
    Frozen,
}

/// What one sample did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleStatus {
    /// Weights and detector updated.
    Tracking,
    /// No reference wrench: prediction only.
    NoReference,
    /// The reference is faulty: prediction only, the last good weights stay.
    Fault(SensorFault),
}

/// A detected damage event.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectedEvent {
    /// Time of the alarm (the sample's own time stamp, s).
    pub t_s: f64,
    /// Components whose variance ratio since the statistic left zero exceeds `1 + drift`
    /// or whose step statistic exceeds the step threshold.
    pub components: Vec<String>,
    /// Per component: mean normalised squared residual since its CUSUM left zero (the
    /// residual variance ratio against the normal before; 0 for components not named).
    pub variance_ratio: [f64; 6],
    /// The pooled CUSUM statistic at the alarm (one value, repeated per component).
    pub statistic: [f64; 6],
    /// Which test raised the alarm: "step" (the wrench jumped while the prediction did
    /// not) or "cusum" (the residual variance rose).
    #[serde(default = "cusum")]
    pub test: String,
    /// The step test's `u_c^2` at the alarm (0 for a CUSUM alarm or with it off).
    #[serde(default)]
    pub step_statistic: [f64; 6],
}

fn cusum() -> String {
    "cusum".into()
}

/// What the detector reports on an alarm (the event without its time).
#[derive(Clone, Debug)]
struct Alarm {
    named: [bool; 6],
    ratio: [f64; 6],
    statistic: [f64; 6],
    test: &'static str,
    step: [f64; 6],
}

/// Result of one [`OnlineAdapter::push`].
#[derive(Clone, Debug, PartialEq)]
pub struct OnlineStep {
    /// The prediction with the weights before this sample (what a live estimate is).
    pub prediction: Wrench,
    pub status: SampleStatus,
    pub alarm: Option<DetectedEvent>,
    /// The pooled CUSUM statistic after the sample (one value, repeated per component).
    pub statistic: [f64; 6],
}

#[derive(Clone, Debug)]
struct ChangeDetector {
    cfg: DetectorConfig,
    var: [f64; 6],
    g: [f64; 6],
    run_sum: [f64; 6],
    run_len: [f64; 6],
    seen: usize,
    holdoff_left: usize,
    rebase_sum: [f64; 6],
    rebase_n: f64,
    step: StepTest,
}

impl ChangeDetector {
    fn new(cfg: DetectorConfig) -> ChangeDetector {
        ChangeDetector {
            step: StepTest::new(
                cfg.step_half_window,
                cfg.step_prediction_share,
                cfg.step_jitter_share,
                cfg.step_max_gap_s,
                cfg.noise_time_constant_samples,
            ),
            cfg,
            var: [0.0; 6],
            g: [0.0; 6],
            run_sum: [0.0; 6],
            run_len: [0.0; 6],
            seen: 0,
            holdoff_left: 0,
            rebase_sum: [0.0; 6],
            rebase_n: 0.0,
        }
    }

    /// A gap in the good samples (fault, missing reference): the step test restarts.
    fn gap(&mut self) {
        self.step.restart();
    }

    /// One residual `e` of the prediction `p` at `t_s`; Some on an alarm.
    fn update(&mut self, t_s: f64, e: &[f64; 6], p: &[f64; 6]) -> Option<Alarm> {
        let cfg = &self.cfg;
        let in_warmup = self.seen < cfg.warmup_samples.max(1);
        let step = self.step.push(t_s, e, p, self.holdoff_left == 0);
        if in_warmup {
            // The weights settle during the warm-up: the variance follows its recent
            // samples (the last quarter of the warm-up), not its start.
            self.seen += 1;
            let n = self.seen.min((cfg.warmup_samples / 4).max(1)) as f64;
            for c in 0..6 {
                self.var[c] += (e[c] * e[c] - self.var[c]) / n;
            }
            return None;
        }
        if self.holdoff_left > 0 {
            self.holdoff_left -= 1;
            if self.holdoff_left < cfg.holdoff_samples / 2 {
                for c in 0..6 {
                    self.rebase_sum[c] += e[c] * e[c];
                }
                self.rebase_n += 1.0;
            }
            if self.holdoff_left == 0 && self.rebase_n > 0.0 {
                for c in 0..6 {
                    self.var[c] = self.rebase_sum[c] / self.rebase_n;
                }
            }
            return None;
        }
        let alpha = 1.0 / cfg.noise_time_constant_samples;
        let h = cfg.threshold;
        let mut u2 = [0.0; 6];
        for c in 0..6 {
            let var = self.var[c].max(1e-300);
            u2[c] = (e[c] * e[c] / var).min(cfg.clip);
        }
        // One statistic over the six components: a damage moves several at once, and
        // pooling keeps one component's motion-dependent misfit from alarming alone.
        let pooled = u2.iter().sum::<f64>() / 6.0;
        let g = (self.g[0] + pooled - 1.0 - cfg.drift).max(0.0);
        for c in 0..6 {
            if g == 0.0 {
                self.run_sum[c] = 0.0;
                self.run_len[c] = 0.0;
            } else {
                self.run_sum[c] += u2[c];
                self.run_len[c] += 1.0;
            }
            if g < 0.25 * h {
                let var = self.var[c].max(1e-300);
                self.var[c] += alpha * (e[c] * e[c]).min(cfg.clip * var) - alpha * self.var[c];
            }
        }
        self.g = [g; 6];
        let step_alarm = cfg.step_threshold > 0.0
            && step.is_some_and(|u| u.iter().any(|v| *v > cfg.step_threshold));
        if g <= h && !step_alarm {
            return None;
        }
        let ratio: [f64; 6] = std::array::from_fn(|c| {
            if self.run_len[c] > 0.0 {
                self.run_sum[c] / self.run_len[c]
            } else {
                0.0
            }
        });
        let step = step.unwrap_or([0.0; 6]);
        let test = if g > h { "cusum" } else { "step" };
        let named: [bool; 6] = std::array::from_fn(|c| {
            ratio[c] > 1.0 + cfg.drift || (cfg.step_threshold > 0.0 && step[c] > cfg.step_threshold)
        });
        let stat = self.g;
        self.g = [0.0; 6];
        self.run_sum = [0.0; 6];
        self.run_len = [0.0; 6];
        self.holdoff_left = cfg.holdoff_samples;
        self.rebase_sum = [0.0; 6];
        self.rebase_n = 0.0;
        Some(Alarm {
            named,
            ratio,
            statistic: stat,
            test,
            step,
        })
    }
}

/// The last `capacity` good samples: member outputs (row-major `M x 6`) and references.
#[derive(Clone, Debug)]
struct WindowCache {
    capacity: usize,
    row: usize,
    members: Vec<f32>,
    targets: Vec<Wrench>,
    /// Next slot to write.
    head: usize,
    len: usize,
}

impl WindowCache {
    fn new(capacity: usize, row: usize) -> WindowCache {
        WindowCache {
            capacity,
            row,
            members: vec![0.0; capacity * row],
            targets: vec![[0.0; 6]; capacity],
            head: 0,
            len: 0,
        }
    }

    fn push(&mut self, members: &[f32], target: &Wrench) {
        let h = self.head;
        self.members[h * self.row..(h + 1) * self.row].copy_from_slice(members);
        self.targets[h] = *target;
        self.head = (h + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Oldest-first slot indices of the last `n` samples.
    fn slots(&self, n: usize) -> impl Iterator<Item = usize> + '_ {
        let n = n.min(self.len);
        let start = (self.head + self.capacity - n) % self.capacity;
        (0..n).map(move |j| (start + j) % self.capacity)
    }
}

/// Largest number of detected events kept (the oldest go first); the count is kept.
pub const MAX_KEPT_EVENTS: usize = 1000;

/// Tracks the ensemble weights of one actuator (M = K columns) or of a mechanism
/// (M = A x K carried columns) from a stream of member outputs and reference wrenches,
/// and detects damage events (see the module docs).
#[derive(Clone, Debug)]
pub struct OnlineAdapter {
    cfg: OnlineConfig,
    columns: usize,
    rls: Vec<RlsComponent>,
    /// The weights in use before tracking (the prior), `[column][component]`.
    prior: Vec<[f64; 6]>,
    detector: ChangeDetector,
    cache: WindowCache,
    last_reference: Option<Wrench>,
    repeats: usize,
    events: VecDeque<DetectedEvent>,
    events_total: u64,
    updates: u64,
    faults: u64,
    scratch: Vec<f64>,
}

impl OnlineAdapter {
    /// Starts at `prior` (`[column][component]`); `member_scale[c]` is the typical size
    /// of a member's output squared for component c (sets the prior's strength).
    pub fn new(
        prior: &[[f64; 6]],
        member_scale: [f64; 6],
        cfg: OnlineConfig,
    ) -> Result<OnlineAdapter, LeapError> {
        cfg.validate()?;
        let m = prior.len();
        if m == 0 {
            return Err(LeapError::invalid(
                "online adaptation",
                "no ensemble columns",
            ));
        }
        if let Some(i) = prior.iter().position(|r| r.iter().any(|v| !v.is_finite())) {
            return Err(LeapError::invalid(
                "online adaptation prior",
                format!("non-finite weight in column {i}"),
            ));
        }
        if member_scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(LeapError::invalid(
                "online adaptation",
                format!("member scale must be finite and > 0, got {member_scale:?}"),
            ));
        }
        let memory = if cfg.forgetting < 1.0 {
            1.0 / (1.0 - cfg.forgetting)
        } else {
            cfg.window_samples as f64
        };
        let rls = (0..6)
            .map(|c| {
                let p: Vec<f64> = prior.iter().map(|r| r[c]).collect();
                RlsComponent::new(
                    &p,
                    cfg.prior_strength * member_scale[c] * memory,
                    cfg.forgetting,
                )
            })
            .collect();
        Ok(OnlineAdapter {
            detector: ChangeDetector::new(cfg.detector.clone()),
            cache: WindowCache::new(cfg.window_samples, m * WRENCH_DIM),
            cfg,
            columns: m,
            rls,
            prior: prior.to_vec(),
            last_reference: None,
            repeats: 0,
            events: VecDeque::new(),
            events_total: 0,
            updates: 0,
            faults: 0,
            scratch: vec![0.0; m],
        })
    }

    /// One actuator: the prior is `weights` (fitted on `model`); the prior's strength
    /// comes from the model's wrench normalisation.
    pub fn for_model(
        model: &LeapModel,
        weights: &EnsembleWeights,
        cfg: OnlineConfig,
    ) -> Result<OnlineAdapter, LeapError> {
        weights.check_model(model)?;
        OnlineAdapter::new(&weights.weights, member_scale(model), cfg)
    }

    pub fn config(&self) -> &OnlineConfig {
        &self.cfg
    }

    /// Columns M (members, or actuators x members).
    pub fn columns(&self) -> usize {
        self.columns
    }

    /// The prediction of the current weights for one sample's member outputs
    /// (`M x 6`, row-major: `members[i * 6 + c]`).
    pub fn predict(&self, members: &[f32]) -> Wrench {
        std::array::from_fn(|c| {
            self.rls[c]
                .weights()
                .iter()
                .enumerate()
                .map(|(i, a)| a * members[i * 6 + c] as f64)
                .sum()
        })
    }

    /// One sample: predicts with the current weights, then (with a good reference)
    /// updates the weights and the detector.
    pub fn push(
        &mut self,
        t_s: f64,
        members: &[f32],
        reference: Option<&Wrench>,
    ) -> Result<OnlineStep, LeapError> {
        if members.len() != self.columns * WRENCH_DIM {
            return Err(LeapError::dim(
                "member outputs of one sample (columns x 6)",
                self.columns * WRENCH_DIM,
                members.len(),
            ));
        }
        if let Some(v) = members.iter().find(|v| !v.is_finite()) {
            return Err(LeapError::NonFinite {
                what: "member outputs of the online sample".into(),
                index: 0,
                value: *v as f64,
            });
        }
        let prediction = self.predict(members);
        let Some(reference) = reference else {
            self.detector.gap();
            return Ok(self.step(prediction, SampleStatus::NoReference, None));
        };
        if reference.iter().any(|v| !v.is_finite()) {
            self.detector.gap();
            self.faults += 1;
            self.last_reference = None;
            self.repeats = 0;
            return Ok(self.step(
                prediction,
                SampleStatus::Fault(SensorFault::NonFinite),
                None,
            ));
        }
        if self.last_reference.as_ref() == Some(reference) {
            self.repeats += 1;
        } else {
            self.repeats = 0;
        }
        self.last_reference = Some(*reference);
        if self.repeats + 1 >= self.cfg.frozen_samples {
            self.detector.gap();
            self.faults += 1;
            return Ok(self.step(prediction, SampleStatus::Fault(SensorFault::Frozen), None));
        }
        let residual: [f64; 6] = std::array::from_fn(|c| reference[c] - prediction[c]);
        let alarm = self.detector.update(t_s, &residual, &prediction).map(|a| {
            for r in &mut self.rls {
                r.inflate(self.cfg.alarm_inflation);
            }
            DetectedEvent {
                t_s,
                components: (0..6)
                    .filter(|&c| a.named[c])
                    .map(|c| COMPONENT[c].to_string())
                    .collect(),
                variance_ratio: a.ratio,
                statistic: a.statistic,
                test: a.test.to_string(),
                step_statistic: a.step,
            }
        });
        for c in 0..6 {
            for i in 0..self.columns {
                self.scratch[i] = members[i * 6 + c] as f64;
            }
            self.rls[c].update(&self.scratch, reference[c]);
        }
        if self
            .rls
            .iter()
            .any(|r| r.weights().iter().any(|v| !v.is_finite()))
        {
            return Err(LeapError::invalid(
                "online adaptation",
                "the weights became non-finite (member outputs out of range?)",
            ));
        }
        self.cache.push(members, reference);
        self.updates += 1;
        if let Some(ev) = &alarm {
            self.events_total += 1;
            if self.events.len() == MAX_KEPT_EVENTS {
                self.events.pop_front();
            }
            self.events.push_back(ev.clone());
        }
        Ok(self.step(prediction, SampleStatus::Tracking, alarm))
    }

    fn step(
        &self,
        prediction: Wrench,
        status: SampleStatus,
        alarm: Option<DetectedEvent>,
    ) -> OnlineStep {
        OnlineStep {
            prediction,
            status,
            alarm,
            statistic: self.detector.g,
        }
    }

    /// Current weights `[column][component]`.
    pub fn weights(&self) -> Vec<[f64; 6]> {
        (0..self.columns)
            .map(|i| std::array::from_fn(|c| self.rls[c].weights()[i]))
            .collect()
    }

    /// The weights in use before tracking (the prior).
    pub fn prior(&self) -> &[[f64; 6]] {
        &self.prior
    }

    /// New weights in use (e.g. an accepted batch adaptation): they become the prior
    /// the tracking shrinks towards; the tracked weights themselves are left alone.
    pub fn set_prior(&mut self, prior: &[[f64; 6]]) -> Result<(), LeapError> {
        if prior.len() != self.columns {
            return Err(LeapError::dim("prior weights", self.columns, prior.len()));
        }
        for (c, r) in self.rls.iter_mut().enumerate() {
            let p: Vec<f64> = prior.iter().map(|w| w[c]).collect();
            r.set_prior(&p);
        }
        self.prior = prior.to_vec();
        Ok(())
    }

    /// Detected events, oldest first (at most [`MAX_KEPT_EVENTS`]).
    pub fn events(&self) -> impl Iterator<Item = &DetectedEvent> {
        self.events.iter()
    }

    /// Events detected since the start, including any no longer kept.
    pub fn events_total(&self) -> u64 {
        self.events_total
    }

    /// Samples that updated the weights.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Samples refused as sensor faults.
    pub fn faults(&self) -> u64 {
        self.faults
    }

    /// Good samples in the cache.
    pub fn cached_samples(&self) -> usize {
        self.cache.len
    }

    /// Batch least squares over the last `samples` cached good samples (all when more are
    /// asked than cached), ridge towards the weights in use on the batch solver's
    /// fallback and blocked cross-validation: only the small solve, no network pass.
    pub fn batch_solve(&self, samples: usize, cfg: &AdaptConfig) -> Result<WeightSolve, LeapError> {
        let slots: Vec<usize> = self.cache.slots(samples).collect();
        let n = slots.len();
        if n == 0 {
            return Err(LeapError::invalid(
                "batch solve from the online cache",
                "no good samples cached yet",
            ));
        }
        let m = self.columns;
        let targets: Vec<Wrench> = slots.iter().map(|&s| self.cache.targets[s]).collect();
        let results: Vec<_> = (0..6)
            .into_par_iter()
            .map(|c| {
                let mut y = vec![0.0f64; n * m];
                for (j, &s) in slots.iter().enumerate() {
                    let row = &self.cache.members[s * m * 6..(s + 1) * m * 6];
                    for i in 0..m {
                        y[i * n + j] = row[i * 6 + c] as f64;
                    }
                }
                let t: Vec<f64> = targets.iter().map(|w| w[c]).collect();
                let prior: Vec<f64> = self.prior.iter().map(|w| w[c]).collect();
                solve_with_prior(&y, &t, n, m, cfg, COMPONENT[c], &prior)
            })
            .collect();
        let mut weights = vec![[0.0f64; 6]; m];
        let mut condition_number = [0.0; 6];
        let mut residual_rms = [0.0; 6];
        let mut lams = [0.0; 6];
        let mut any = false;
        let mut notes = Vec::new();
        for (c, (a, cond, rms, lam, note)) in results.into_iter().enumerate() {
            for i in 0..m {
                weights[i][c] = a[i];
            }
            condition_number[c] = cond;
            residual_rms[c] = rms;
            if let Some(l) = lam {
                any = true;
                lams[c] = l;
            }
            notes.extend(note);
        }
        if weights.iter().flatten().any(|v| !v.is_finite()) {
            return Err(LeapError::invalid(
                "batch solve from the online cache",
                "non-finite weights",
            ));
        }
        Ok(WeightSolve {
            weights,
            condition_number,
            residual_rms,
            ridge_lambda: any.then_some(lams),
            notes,
        })
    }
}

/// `std_c^2 + mean_c^2` of the model's wrench normalisation: the size of a member's
/// output squared per component.
pub fn member_scale(model: &LeapModel) -> [f64; 6] {
    let n = model.wrench_normalisation();
    std::array::from_fn(|c| {
        let (s, m) = (n.std[c] as f64, n.mean[c] as f64);
        (s * s + m * m).max(1e-12)
    })
}

/// Every member's output for a stretch of samples, sample-major, the layout
/// [`OnlineAdapter::push`] takes: `out[(s * K + i) * 6 + c]`. One batched network pass
/// (replaying a recording); a live stream uses [`MemberEvaluator`].
pub fn member_rows(
    model: &LeapModel,
    poses: &[Pose],
    extra: Option<&[f64]>,
) -> Result<Vec<f32>, LeapError> {
    let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
    let n = poses.len();
    let x = build_inputs(
        poses,
        extra,
        model.extra_dim,
        &model.input_norm,
        "online samples",
    )?;
    let k = ens.k;
    let mm = ensemble_forward(model, &x, n, &ens.centroids, k);
    Ok(sample_major(&mm, k, n))
}

/// Member-major `[(i * n + s) * 6 + c]` (the batch solver's layout, also that of
/// [`crate::carried_member_outputs`] with `columns = A x K`) to sample-major
/// `[(s * columns + i) * 6 + c]`.
pub fn sample_major(members: &[f32], columns: usize, n: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; members.len()];
    out.par_chunks_mut(columns * 6)
        .enumerate()
        .for_each(|(s, dst)| {
            for i in 0..columns {
                let src = &members[(i * n + s) * 6..(i * n + s) * 6 + 6];
                dst[i * 6..i * 6 + 6].copy_from_slice(src);
            }
        });
    out
}

/// Member outputs for one sample at a time, with its buffers held (a live stream).
pub struct MemberEvaluator {
    model: LeapModel,
    centroids: Vec<f32>,
    k: usize,
    buffers: EnsembleBuffers,
    members: Vec<f32>,
}

impl MemberEvaluator {
    pub fn new(model: &LeapModel) -> Result<MemberEvaluator, LeapError> {
        let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
        let mut m = model.clone();
        m.summary = None;
        Ok(MemberEvaluator {
            buffers: EnsembleBuffers::new(model, 1, ens.k),
            centroids: ens.centroids.clone(),
            k: ens.k,
            members: vec![0.0; ens.k * 6],
            model: m,
        })
    }

    /// The K members' outputs at one pose (`K x 6`, row-major).
    pub fn members(&mut self, pose: &Pose, extra: Option<f64>) -> Result<&[f32], LeapError> {
        let e = extra.map(|v| [v]);
        let x = build_inputs(
            std::slice::from_ref(pose),
            e.as_ref().map(|v| &v[..]),
            self.model.extra_dim,
            &self.model.input_norm,
            "online sample",
        )?;
        self.buffers.run(
            &self.model,
            &x,
            1,
            &self.centroids,
            self.k,
            &mut self.members,
        );
        Ok(&self.members)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        // Box-Muller: enough for test data.
        let u: f64 = rng.random_range(1e-12..1.0);
        let v: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    #[test]
    fn without_forgetting_rls_is_the_batch_ridge_solve() {
        let (n, m) = (400, 12);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let y: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..m).map(|_| normal(&mut rng)).collect())
            .collect();
        let truth: Vec<f64> = (0..m).map(|i| 0.1 * i as f64 - 0.3).collect();
        let t: Vec<f64> = y
            .iter()
            .map(|r| r.iter().zip(&truth).map(|(a, b)| a * b).sum::<f64>() + 0.1 * normal(&mut rng))
            .collect();
        let prior = vec![1.0 / m as f64; m];
        let delta = 1e-3;
        let mut rls = RlsComponent::new(&prior, delta, 1.0);
        for (r, v) in y.iter().zip(&t) {
            rls.update(r, *v);
        }
        let ym = DMatrix::from_fn(n, m, |s, i| y[s][i]);
        let g = ym.transpose() * &ym + DMatrix::identity(m, m) * delta;
        let b = ym.transpose() * DVector::from_column_slice(&t)
            + DVector::from_column_slice(&prior) * delta;
        let batch = g.cholesky().unwrap().solve(&b);
        for i in 0..m {
            assert!(
                (rls.weights()[i] - batch[i]).abs() < 1e-9,
                "weight {i}: rls {} batch {}",
                rls.weights()[i],
                batch[i]
            );
        }
        // And the batch solve is the least squares answer (tiny prior): near the truth.
        assert!((batch[3] - truth[3]).abs() < 0.05);
    }

    #[test]
    fn forgetting_tracks_a_step_change_of_the_true_weights() {
        let m = 8;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let w1: Vec<f64> = (0..m).map(|i| (i as f64).sin()).collect();
        let w2: Vec<f64> = (0..m).map(|i| (i as f64).cos()).collect();
        let mut rls = RlsComponent::new(&vec![0.0; m], 1e-2, 0.99);
        let err = |rls: &RlsComponent, w: &[f64]| {
            rls.weights()
                .iter()
                .zip(w)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        for step in 0..3000 {
            let w = if step < 1500 { &w1 } else { &w2 };
            let y: Vec<f64> = (0..m).map(|_| normal(&mut rng)).collect();
            let t = y.iter().zip(w).map(|(a, b)| a * b).sum::<f64>() + 0.05 * normal(&mut rng);
            rls.update(&y, t);
            if step == 1499 {
                assert!(err(&rls, &w1) < 0.05, "before the step: {}", err(&rls, &w1));
                assert!(err(&rls, &w2) > 1.0);
            }
        }
        assert!(err(&rls, &w2) < 0.05, "after the step: {}", err(&rls, &w2));
    }

    #[test]
    fn information_stays_positive_definite_over_a_million_updates() {
        let m = 6;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let delta = 1e-2;
        let lambda = 0.995;
        let mut rls = RlsComponent::new(&vec![0.2; m], delta, lambda);
        for step in 0..1_000_000u32 {
            // Long stretches excite only one direction (a motion that stops), others are
            // huge or collinear: the regimes that break covariance-form RLS.
            let phase = (step / 50_000) % 4;
            let base = normal(&mut rng);
            let y: Vec<f64> = (0..m)
                .map(|i| match phase {
                    0 => normal(&mut rng),
                    1 => base,
                    2 => {
                        if i == 0 {
                            1e3 * base
                        } else {
                            0.0
                        }
                    }
                    _ => base * (1.0 + 1e-9 * i as f64),
                })
                .collect();
            rls.update(&y, base);
        }
        let diag = rls.sqrt_information_diagonal();
        assert!(diag.iter().all(|d| d.is_finite() && *d > 0.0), "{diag:?}");
        let info = DMatrix::from_row_slice(m, m, &rls.information());
        let eig = info.symmetric_eigen().eigenvalues;
        let lo = eig.iter().cloned().fold(f64::INFINITY, f64::min);
        // The steady prior keeps the information at about delta in every direction.
        assert!(lo > 0.3 * delta, "smallest eigenvalue {lo} (delta {delta})");
        assert!(rls.weights().iter().all(|v| v.is_finite()));
    }

    fn synthetic_stream(
        rng: &mut ChaCha8Rng,
        m: usize,
        w: &[[f64; 6]],
        noise: f64,
    ) -> (Vec<f32>, Wrench) {
        let members: Vec<f32> = (0..m * 6).map(|_| normal(rng) as f32).collect();
        let t: Wrench = std::array::from_fn(|c| {
            (0..m)
                .map(|i| w[i][c] * members[i * 6 + c] as f64)
                .sum::<f64>()
                + noise * normal(rng)
        });
        (members, t)
    }

    #[test]
    fn memory_is_bounded_and_the_cache_feeds_the_batch_solve() {
        let m = 5;
        let w = vec![[0.3; 6]; m];
        let cfg = OnlineConfig {
            window_samples: 200,
            ..OnlineConfig::default()
        };
        let mut ad = OnlineAdapter::new(&vec![[0.2; 6]; m], [1.0; 6], cfg).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let cap = ad.cache.members.capacity();
        for s in 0..5000 {
            let (mm, t) = synthetic_stream(&mut rng, m, &w, 0.01);
            ad.push(s as f64 * 0.01, &mm, Some(&t)).unwrap();
        }
        assert_eq!(ad.cached_samples(), 200);
        assert_eq!(ad.cache.members.capacity(), cap, "the cache must not grow");
        assert!(ad.events().count() <= MAX_KEPT_EVENTS);
        let s = ad.batch_solve(200, &AdaptConfig::default()).unwrap();
        for r in &s.weights {
            for v in r {
                assert!((v - 0.3).abs() < 0.01, "batch weight {v}");
            }
        }
    }

    #[test]
    fn a_change_is_detected_and_a_frozen_or_dead_sensor_is_not() {
        let m = 4;
        let w1 = vec![[0.25; 6]; m];
        let mut w2 = w1.clone();
        w2[0][2] = 1.5;
        w2[1][5] = -1.0;
        let mut ad = OnlineAdapter::new(&w1, [1.0; 6], OnlineConfig::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut alarms = Vec::new();
        let mut frozen = None;
        for s in 0..12_000 {
            let t_s = s as f64 * 0.01;
            let w = if t_s < 80.0 { &w1 } else { &w2 };
            let (mm, mut t) = synthetic_stream(&mut rng, m, w, 0.05);
            // 40-50 s: the F/T driver freezes; 60-65 s: it sends NaN.
            if (40.0..50.0).contains(&t_s) {
                t = *frozen.get_or_insert(t);
            }
            if (60.0..65.0).contains(&t_s) {
                t[1] = f64::NAN;
            }
            let before = ad.weights();
            let step = ad.push(t_s, &mm, Some(&t)).unwrap();
            if matches!(step.status, SampleStatus::Fault(_)) {
                assert_eq!(ad.weights(), before, "a fault must not move the weights");
            }
            if let Some(a) = step.alarm {
                alarms.push(a);
            }
        }
        assert!(ad.faults() > 1400, "faults counted: {}", ad.faults());
        assert_eq!(alarms.len(), 1, "{alarms:?}");
        let a = &alarms[0];
        assert!(a.t_s >= 80.0 && a.t_s < 82.0, "alarm at {}", a.t_s);
        assert!(a.components.contains(&"fz".to_string()), "{a:?}");
        // The weights follow the change afterwards.
        assert!((ad.weights()[0][2] - 1.5).abs() < 0.05);
    }

    /// Smooth member outputs (a hand moving the actuator), a misfit of 10% that the
    /// weights cannot fit and that changes as fast as the prediction, and at 60 s a cut:
    /// Fz drops by 0.4 N (20 noise sigmas, a tenth of the signal's range) between two
    /// samples. The step test flags it within 50 ms and never fires before it; the
    /// variance test alone (step test off) takes longer than half a second or misses it.
    #[test]
    fn a_cut_is_flagged_by_the_step_test_at_once_and_smooth_misfit_is_not() {
        let m = 3;
        let w = vec![[1.0 / 3.0; 6]; m];
        let run = |step_threshold: f64| {
            let cfg = OnlineConfig {
                detector: DetectorConfig {
                    step_threshold,
                    ..DetectorConfig::default()
                },
                ..OnlineConfig::default()
            };
            let mut ad = OnlineAdapter::new(&w, [1.0; 6], cfg).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let mut alarms = Vec::new();
            for s in 0..7_000 {
                let t = s as f64 * 0.01;
                let members: Vec<f32> = (0..m * 6)
                    .map(|j| (3.0 * (t * (0.7 + 0.13 * j as f64)).sin()) as f32)
                    .collect();
                let reference: Wrench = std::array::from_fn(|c| {
                    let fit: f64 = (0..m).map(|i| w[i][c] * members[i * 6 + c] as f64).sum();
                    let misfit = 0.1 * (t * 2.9 + c as f64).sin() * fit;
                    let cut = if t >= 60.0 && c == 2 { -0.4 } else { 0.0 };
                    fit + misfit + cut + 0.02 * normal(&mut rng)
                });
                let step = ad.push(t, &members, Some(&reference)).unwrap();
                if let Some(a) = step.alarm {
                    alarms.push(a);
                }
            }
            alarms
        };
        let with_step = run(DetectorConfig::default().step_threshold);
        let steps: Vec<_> = with_step.iter().filter(|a| a.test == "step").collect();
        assert_eq!(steps.len(), 1, "{with_step:#?}");
        assert!(
            steps[0].t_s >= 60.0 && steps[0].t_s <= 60.05,
            "step alarm at {:?}",
            steps[0]
        );
        assert!(steps[0].components.contains(&"fz".to_string()));
        let without = run(0.0);
        assert!(
            without.iter().all(|a| !(60.0..=60.5).contains(&a.t_s)),
            "the variance test alone should not be this fast: {without:?}"
        );
    }

    #[test]
    fn bad_settings_and_inputs_are_errors() {
        let bad = OnlineConfig {
            forgetting: 1.5,
            ..OnlineConfig::default()
        };
        assert!(OnlineAdapter::new(&[[0.1; 6]], [1.0; 6], bad)
            .unwrap_err()
            .to_string()
            .contains("forgetting"));
        let mut ad = OnlineAdapter::new(&[[0.1; 6]; 2], [1.0; 6], OnlineConfig::default()).unwrap();
        assert!(ad.push(0.0, &[0.0; 6], None).is_err());
        assert!(ad.push(0.0, &[f32::NAN; 12], None).is_err());
        assert!(ad.batch_solve(10, &AdaptConfig::default()).is_err());
    }
}
