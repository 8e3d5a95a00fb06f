//! The step test of the online damage detector: a cut changes the lattice between two
//! samples, so the measured wrench jumps while the pose, and with it the prediction,
//! moves on smoothly. Normal motion does not do that: the model's misfit is a smooth
//! function of a smooth pose path, however large it is.
//!
//! Why a step test beside the CUSUM of [`crate::online`]: on the twin, the misfit of
//! intact motions (pauses against buckling, poses far from the adaptation window, the
//! pose held through a motion-capture occlusion) changes the residual variance as much
//! as most damages do, so a variance test that waits for a persistent rise either
//! alarms on normal motion or misses most cuts. The jump itself, seen through a local
//! line on each side of a boundary, is limited only by the sensor noise.
//!
//! Per component, with the last `2L` residuals `e` (reference minus prediction) and
//! predictions `p`: a least-squares line through the `L` samples before a boundary and
//! one through the `L` after it, both evaluated at the boundary; `J` is their
//! difference (for L = 2, `J = 1.5 (e2 - e1) - 0.5 (e3 - e0)`), `Jp` the same for the
//! prediction. White noise gives `J` a constant spread `sigma_J` (for L = 2,
//! `sqrt(5)` times the noise), estimated robustly: the median absolute `J` over the
//! first samples, then a slow average of `|J|` clipped at four spreads. The test
//! statistic
//!
//! `u_c^2 = J_c^2 / (sigma_J,c^2 + beta^2 Jp_c^2)`
//!
//! is chi-square with one degree of freedom under noise alone, and an alarm is
//! `max_c u_c^2 > threshold`. The `beta Jp` term caps the statistic at `1 / beta^2`
//! whenever the prediction jumps itself (the pose stream catching up after an
//! occlusion, a fast motion): a residual jump that the prediction's own jump explains
//! is not a damage. `kappa^2 mean(Jp^2)` over the last 20 samples joins the denominator
//! (`u_c^2 = J_c^2 / (sigma_J,c^2 + beta^2 Jp_c^2 + kappa^2 <Jp_c^2>)`): where the
//! lattice is stiff, the motion-capture noise moves the prediction from sample to sample
//! and the true wrench follows the hand's tremor, so the residual jitters by more than
//! the F/T noise; the prediction's own recent jitter measures how much (on the twin, a
//! 21 N axial load gave `u^2` = 62 without it, 27 with it). The threshold follows from
//! the noise: at 100 Hz and six components
//! an hour holds about 2.2 million tests, and `P(chi2_1 > 36) = 2e-9`, so the default
//! expects one false alarm in some 230 hours of Gaussian noise (a real sensor's heavier
//! tails give more; raise the threshold for such a sensor).
//!
//! A gap in the stream (a sensor fault, a missing reference, a time step longer than
//! `max_gap_s`, a time going backwards) restarts the `2L` samples: a jump across a gap
//! is the motion in between, not a damage.

use std::collections::VecDeque;

/// Robust spread of the jump statistic: the median |J| of this many first samples.
const SCALE_SAMPLES: usize = 200;
/// Samples over which the prediction's recent jitter `<Jp^2>` is averaged.
const JITTER_SAMPLES: usize = 20;
/// Median absolute value of a standard normal.
const MAD_NORMAL: f64 = 0.674_489_75;
/// Mean absolute value of a standard normal, `sqrt(2 / pi)`.
const MEAN_ABS_NORMAL: f64 = 0.797_884_56;

#[derive(Clone, Debug)]
pub(crate) struct StepTest {
    half: usize,
    share2: f64,
    jitter2: f64,
    /// The last `JITTER_SAMPLES` values of `Jp^2` and their sum.
    recent_jp2: VecDeque<[f64; 6]>,
    recent_sum: [f64; 6],
    max_gap_s: f64,
    alpha: f64,
    buf: VecDeque<([f64; 6], [f64; 6])>,
    last_t: Option<f64>,
    first: Vec<[f64; 6]>,
    /// Slow average of `|J|` (clipped); the spread is `mean_abs / sqrt(2 / pi)`.
    mean_abs: Option<[f64; 6]>,
}

impl StepTest {
    /// `half` = L samples per side (>= 2), `share` = beta, `jitter` = kappa,
    /// `time_constant` (samples) of the spread's slow average.
    pub(crate) fn new(
        half: usize,
        share: f64,
        jitter: f64,
        max_gap_s: f64,
        time_constant: f64,
    ) -> StepTest {
        StepTest {
            half,
            share2: share * share,
            jitter2: jitter * jitter,
            recent_jp2: VecDeque::with_capacity(JITTER_SAMPLES + 1),
            recent_sum: [0.0; 6],
            max_gap_s,
            alpha: 1.0 / time_constant.max(1.0),
            buf: VecDeque::with_capacity(2 * half + 1),
            last_t: None,
            first: Vec::with_capacity(SCALE_SAMPLES),
            mean_abs: None,
        }
    }

    /// Forget the samples in hand (a gap in the stream); the noise spread stays.
    pub(crate) fn restart(&mut self) {
        self.buf.clear();
        self.last_t = None;
        self.recent_jp2.clear();
        self.recent_sum = [0.0; 6];
    }

    /// The spread of `J` per component, once estimated.
    #[cfg(test)]
    fn spread(&self) -> Option<[f64; 6]> {
        self.mean_abs
            .map(|m| std::array::from_fn(|c| m[c] / MEAN_ABS_NORMAL))
    }

    /// One good sample: its residual `e` and prediction `p` at time `t_s`. Returns
    /// `u_c^2` for the boundary `L` samples back once `2L` samples without a gap are in
    /// hand and the spread is known. `learn`: whether this sample may update the spread
    /// (not while the weights re-adapt after an alarm).
    pub(crate) fn push(
        &mut self,
        t_s: f64,
        e: &[f64; 6],
        p: &[f64; 6],
        learn: bool,
    ) -> Option<[f64; 6]> {
        if let Some(last) = self.last_t {
            let dt = t_s - last;
            if !(dt > 0.0 && dt <= self.max_gap_s) {
                self.restart();
            }
        }
        self.last_t = Some(t_s);
        self.buf.push_back((*e, *p));
        if self.buf.len() > 2 * self.half {
            self.buf.pop_front();
        }
        if self.buf.len() < 2 * self.half {
            return None;
        }
        let j: [f64; 6] = std::array::from_fn(|c| self.jump(|s| s.0[c]));
        let Some(mut mean_abs) = self.mean_abs else {
            self.first.push(j);
            if self.first.len() >= SCALE_SAMPLES {
                let m: [f64; 6] = std::array::from_fn(|c| {
                    let mut a: Vec<f64> = self.first.iter().map(|r| r[c].abs()).collect();
                    a.sort_by(f64::total_cmp);
                    let sigma = (a[a.len() / 2] / MAD_NORMAL).max(1e-12);
                    sigma * MEAN_ABS_NORMAL
                });
                self.mean_abs = Some(m);
                self.first = Vec::new();
            }
            return None;
        };
        let jp: [f64; 6] = std::array::from_fn(|c| self.jump(|s| s.1[c]));
        let n = self.recent_jp2.len().max(1) as f64;
        let u2: [f64; 6] = std::array::from_fn(|c| {
            let sigma = mean_abs[c] / MEAN_ABS_NORMAL;
            let jitter = self.recent_sum[c].max(0.0) / n;
            j[c] * j[c] / (sigma * sigma + self.share2 * jp[c] * jp[c] + self.jitter2 * jitter)
        });
        let jp2: [f64; 6] = std::array::from_fn(|c| jp[c] * jp[c]);
        self.recent_jp2.push_back(jp2);
        for c in 0..6 {
            self.recent_sum[c] += jp2[c];
        }
        if self.recent_jp2.len() > JITTER_SAMPLES {
            if let Some(old) = self.recent_jp2.pop_front() {
                for c in 0..6 {
                    self.recent_sum[c] -= old[c];
                }
            }
        }
        if learn {
            for c in 0..6 {
                let sigma = mean_abs[c] / MEAN_ABS_NORMAL;
                let clipped = j[c].abs().min(4.0 * sigma);
                mean_abs[c] += self.alpha * (clipped - mean_abs[c]);
                mean_abs[c] = mean_abs[c].max(1e-12);
            }
            self.mean_abs = Some(mean_abs);
        }
        Some(u2)
    }

    /// Difference at the boundary between the line through the L samples after it and
    /// the line through the L before it.
    fn jump(&self, v: impl Fn(&([f64; 6], [f64; 6])) -> f64) -> f64 {
        let l = self.half;
        let centre = (l as f64 - 1.0) / 2.0;
        let sxx: f64 = (0..l).map(|i| (i as f64 - centre).powi(2)).sum();
        let line = |from: usize| {
            let (mut m, mut s) = (0.0, 0.0);
            for i in 0..l {
                let y = v(&self.buf[from + i]);
                m += y;
                s += (i as f64 - centre) * y;
            }
            (m / l as f64, s / sxx)
        };
        let h = centre + 0.5;
        let (bm, bs) = line(0);
        let (am, as_) = line(l);
        (am - as_ * h) - (bm + bs * h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        let u: f64 = rng.random_range(1e-12..1.0);
        let v: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// A smooth, fast misfit (sine of large amplitude) plus noise: the statistic is the
    /// noise's chi-square, so 200,000 samples stay below the default threshold; a step
    /// of 10 noise sigmas added to one component is flagged at once, and a step that
    /// the prediction makes itself is not.
    #[test]
    fn a_step_is_flagged_and_smooth_misfit_or_a_predicted_jump_is_not() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut st = StepTest::new(2, 0.25, 0.3, 0.1, 6000.0);
        let sigma = 0.03;
        let mut worst: f64 = 0.0;
        let n = 200_000;
        for s in 0..n {
            let t = s as f64 * 0.01;
            let smooth = 2.0 * (t * 1.3).sin() + 0.5 * (t * 4.1).cos();
            let e: [f64; 6] =
                std::array::from_fn(|c| smooth * (c as f64 + 1.0) / 3.0 + sigma * normal(&mut rng));
            let p = [smooth; 6];
            if let Some(u2) = st.push(t, &e, &p, true) {
                worst = worst.max(u2.iter().cloned().fold(0.0, f64::max));
            }
        }
        assert!(worst < 36.0, "noise alone reached u^2 = {worst}");
        assert!(
            worst > 10.0,
            "the statistic should reach the noise's extremes, got {worst}"
        );
        let spread = st.spread().unwrap();
        let expected = sigma * 5f64.sqrt();
        for s in spread {
            assert!(
                (s / expected - 1.0).abs() < 0.15,
                "spread {s} against {expected}"
            );
        }
        // a step in the measured wrench (component 2), the prediction smooth (a new
        // stretch: the jump from the sine to zero is the test's, not the stream's)
        st.restart();
        let mut flagged = None;
        for s in n..n + 10 {
            let t = s as f64 * 0.01;
            let mut e = [0.0; 6];
            if s >= n + 4 {
                e[2] = 10.0 * sigma * 5f64.sqrt() * 1.0;
            }
            if let Some(u2) = st.push(t, &e, &[0.0; 6], true) {
                if u2[2] > 36.0 && flagged.is_none() {
                    flagged = Some(s - n);
                }
            }
        }
        assert!(
            flagged.is_some_and(|k| k <= 6),
            "step flagged at {flagged:?}"
        );
        // the prediction jumps by 5 N and the residual by as much (the pose caught up)
        st.restart();
        let mut worst: f64 = 0.0;
        for s in n + 10..n + 20 {
            let t = s as f64 * 0.01;
            let (e, p) = if s >= n + 14 {
                ([-5.0; 6], [5.0; 6])
            } else {
                ([0.0; 6], [0.0; 6])
            };
            if let Some(u2) = st.push(t, &e, &p, false) {
                worst = worst.max(u2.iter().cloned().fold(0.0, f64::max));
            }
        }
        assert!(worst <= 16.0 + 1e-9, "a predicted jump reached {worst}");
    }

    #[test]
    fn a_gap_restarts_the_samples() {
        let mut st = StepTest::new(2, 0.25, 0.3, 0.1, 6000.0);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for s in 0..400 {
            let e: [f64; 6] = std::array::from_fn(|_| 0.01 * normal(&mut rng));
            st.push(s as f64 * 0.01, &e, &[0.0; 6], true);
        }
        assert!(st.spread().is_some());
        // 1 s without samples, then a level 100 sigma away: no statistic until 2L samples
        let mut out = Vec::new();
        for s in 0..4 {
            out.push(st.push(5.0 + s as f64 * 0.01, &[1.0; 6], &[0.0; 6], true));
        }
        assert_eq!(out[..3], [None, None, None]);
        assert!(out[3].unwrap().iter().all(|u| *u < 1.0), "{out:?}");
        // time going backwards is a gap too
        assert!(st.push(4.0, &[0.0; 6], &[0.0; 6], true).is_none());
    }
}
