//! Calibration of the lattice model against the paper's measured Z spring
//! constants, and the constants it produced.
//!
//! # What is fitted, and to what
//! Everything in the frame model scales linearly with Young's modulus, so:
//! 1. [`WALL_RATIO`], the modulus of the unreinforced wall struts relative to
//!    the reinforced ones, is fitted first, to the cut/intact ratio: the mean
//!    over the 8 vertical-cut heights (Ideal specimen) of `kz(one VC cut) /
//!    kz(intact)` must equal the paper's 0.292 / 0.34 = 0.859. It decides how
//!    much load flows around a cut (the lattice's redundancy).
//! 2. [`MODULUS_PA`] then follows from the intact figure: `kz(Ideal) = 0.34 N/mm`.
//! 3. [`GLUE_LOG_MEAN`], [`GLUE_LOG_SD`]: the glue joint's stiffness factor is
//!    log-normal; its two parameters are fitted so that the repaired/intact
//!    relative change (over cut heights and the factor distribution) has the
//!    mean (+1.2%) and standard deviation (9.0%) of the paper's five repaired
//!    HSAs (+8.3, +9.1, -5.9, +6.1, -11.8 %), with the log-sd searched up to
//!    2.0. A repair glues the link (factor f) and its glue blob spreads
//!    [`GLUE_EXTENT_P`]-geometrically up to 2 levels each side: it bonds the
//!    hinges at the joints it reaches and fills the wall cells beside them
//!    (wall factor max(1, f)). The extent probability is fitted with the two
//!    glue parameters; among the choices that meet both targets the least
//!    extreme glue (smallest log-sd) is taken.
//!
//! The measurement, here as in [`crate::characterize`], is the twist-free Z
//! stiffness at the relaxed pose: small Z displacement of the top, tilt and
//! x, y held, the top free to turn about the axis (torque zero). That is what
//! a hand-held or indenter test does, and it is the condition under which one
//! cut lowers the frame's stiffness by the measured ~14%; with the twist
//! clamped the same frame is ~5x stiffer and one cut removes 40-55%.
//!
//! 4. [`SPREAD_SCALE`], the common scale of the specimen deviations
//!    ([`crate::lattice::Deviations`]), so that the relative standard
//!    deviation of the intact twist-free kz over [`SPREAD_SPECIMENS`] seeded
//!    specimens equals that of the paper's five intact HSAs (0.36, 0.33,
//!    0.34, 0.33, 0.34 N/mm: 3.6%). Five specimens make that target loose
//!    (its own 95% interval is roughly 2-10%).
//!
//! Nothing else is fitted: the twist trend of the stiffness, the rest length
//! along the twist, the holding torque, burns, the damage pattern in the
//! other wrench components are predictions. [`fit`] re-runs the procedure;
//! a test checks that it reproduces the constants below.

use serde::Serialize;

use crate::damage::DamageState;
use crate::lattice::{glue_extent_weights, Deviations, Glue, GlueExtent, Params, MAX_GLUE_EXTENT};
use crate::model::{condensed_at, kz_twist_free};
use crate::spec::{HsaSpec, Specimen};

/// Effective Young's modulus of the lattice [Pa] (fitted). Bulk PP is
/// ~1-1.5 GPa; the frame's 45 named links plus wall struts are much stiffer
/// than the printed lattice with its many small cells and hinges, and this
/// effective modulus absorbs that.
pub const MODULUS_PA: f64 = 3.0906e7;
/// Modulus of the unreinforced wall struts relative to the reinforced ones (fitted).
pub const WALL_RATIO: f64 = 0.16856;
/// Log-normal glue joint stiffness factor: mean and sd of its logarithm (fitted).
pub const GLUE_LOG_MEAN: f64 = -1.20;
/// Just inside the search bound (2.0): the joint's quality varies a great
/// deal from repair to repair (a failed joint is nearly a cut, a good one
/// stiffer than the printed link), which with the glue blob below is what
/// the paper's +-9% takes. Without the blob (one level of bonded hinges) the
/// fit stalled at ~5% on the bound.
pub const GLUE_LOG_SD: f64 = 1.95;

/// Common scale of the specimen deviations' standard deviations (fitted).
pub const SPREAD_SCALE: f64 = 1.0585;
/// Seeded specimens the spread fit averages over.
pub const SPREAD_SPECIMENS: usize = 40;
/// Relative sd of the paper's five intact spring constants.
pub const TARGET_INTACT_RELATIVE_SD: f64 = 0.0360;

/// Probability that a repair's glue spreads one level further, each side
/// (geometric, at most [`MAX_GLUE_EXTENT`] levels; fitted). On its bound:
/// every repair's blob reaches two levels each side of the link, bonding the
/// hinges and filling the wall cells there (the most the model allows).
pub const GLUE_EXTENT_P: f64 = 1.0;

/// The paper's targets.
pub const TARGET_KZ_INTACT_N_PER_MM: f64 = 0.34;
pub const TARGET_KZ_ONE_CUT_N_PER_MM: f64 = 0.292;
pub const TARGET_REPAIRED_MEAN: f64 = 0.0117;
pub const TARGET_REPAIRED_SD: f64 = 0.090;

/// Result of re-running the calibration.
#[derive(Clone, Debug, Serialize)]
pub struct FitReport {
    pub modulus_pa: f64,
    pub wall_ratio: f64,
    pub glue_log_mean: f64,
    pub glue_log_sd: f64,
    pub glue_extent_p: f64,
    /// What the fitted values give.
    pub kz_intact_n_per_mm: f64,
    pub cut_ratio_mean: f64,
    pub repaired_change_mean: f64,
    pub repaired_change_sd: f64,
    /// Largest repaired change any glue factor can give (a rigid glued link).
    pub repaired_change_max: f64,
    pub spread_scale: f64,
    /// Relative sd of the intact kz over the specimens at the fitted scale.
    pub intact_relative_sd: f64,
}

/// Relative sd of the intact twist-free kz over the fit's seeded specimens,
/// deviations drawn with `scale`.
pub fn intact_relative_sd(scale: f64, params: &Params) -> f64 {
    let k: Vec<f64> = (0..SPREAD_SPECIMENS as u64)
        .map(|i| {
            let spec = HsaSpec::intact(Specimen::Seeded(0x5EED_0000 + i));
            let dev = Deviations::with_spread(spec.specimen, scale);
            condensed_at(&spec, &dev, 0.0, params)
                .map(|(k, _)| kz_twist_free(&k))
                .unwrap_or(f64::NAN)
        })
        .collect();
    let n = k.len() as f64;
    let m = k.iter().sum::<f64>() / n;
    let var = k.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    var.sqrt() / m
}

fn kz(spec: &HsaSpec, params: &Params) -> f64 {
    let dev = Deviations::of(spec.specimen);
    condensed_at(spec, &dev, 0.0, params)
        .map(|(k, _)| kz_twist_free(&k))
        .unwrap_or(f64::NAN)
}

fn vc_spec(level: u8, repaired: bool) -> HsaSpec {
    let mut s = HsaSpec::intact(Specimen::Ideal);
    s.damage = DamageState::parse(&format!("VC A{level}")).expect("valid coordinate");
    if repaired {
        s.repairs = s.damage.coordinates().to_vec();
    }
    s
}

/// Mean one-cut/intact ratio of the twist-free Z stiffness over the 8 heights.
pub fn cut_ratio_mean(params: &Params) -> f64 {
    let k0 = kz(&HsaSpec::intact(Specimen::Ideal), params);
    (0..8)
        .map(|l| kz(&vc_spec(l, false), params) / k0)
        .sum::<f64>()
        / 8.0
}

/// Gauss-Hermite-like quadrature nodes for a standard normal (equal-weight
/// midpoints of 41 quantile bins is plenty for a smooth integrand).
fn normal_nodes() -> Vec<f64> {
    // inverse normal CDF by bisection on erf-free approximation
    let n = 41;
    (0..n)
        .map(|i| {
            let p = (i as f64 + 0.5) / n as f64;
            inv_norm_cdf(p)
        })
        .collect()
}

fn norm_cdf(x: f64) -> f64 {
    // Abramowitz-Stegun 7.1.26 based erf
    let t = 1.0 / (1.0 + 0.3275911 * x.abs() / std::f64::consts::SQRT_2);
    let y = 1.0
        - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t
            + 0.254829592)
            * t
            * (-(x * x) / 2.0).exp();
    if x >= 0.0 {
        0.5 * (1.0 + y)
    } else {
        0.5 * (1.0 - y)
    }
}

fn inv_norm_cdf(p: f64) -> f64 {
    let (mut lo, mut hi) = (-8.0, 8.0);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if norm_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Re-run the whole calibration (a few hundred lattice condensations).
pub fn fit() -> FitReport {
    // 1. wall ratio from the cut/intact ratio (independent of the modulus)
    let target_ratio = TARGET_KZ_ONE_CUT_N_PER_MM / TARGET_KZ_INTACT_N_PER_MM;
    let p = |rho: f64| Params {
        modulus_pa: 1.0e9,
        wall_ratio: rho,
        glue: Glue::Fixed(1.0),
        glue_extent: GlueExtent::Fixed(0),
    };
    // ratio rises with rho; bisect in log space
    let (mut lo, mut hi) = (0.01f64.ln(), 2.0f64.ln());
    for _ in 0..22 {
        let mid = 0.5 * (lo + hi);
        if cut_ratio_mean(&p(mid.exp())) < target_ratio {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let wall_ratio = (0.5 * (lo + hi)).exp();
    // 2. modulus from the intact figure
    let k_unit = kz(&HsaSpec::intact(Specimen::Ideal), &p(wall_ratio));
    let modulus_pa = 1.0e9 * TARGET_KZ_INTACT_N_PER_MM * 1e3 / k_unit;
    // 3. glue distribution: tabulate the relative change against ln(factor)
    let base = Params {
        modulus_pa,
        wall_ratio,
        glue: Glue::Fixed(1.0),
        glue_extent: GlueExtent::Fixed(0),
    };
    let k0 = kz(&HsaSpec::intact(Specimen::Ideal), &base);
    let lnf: Vec<f64> = (0..=24).map(|i| -6.0 + 0.5 * i as f64).collect();
    // table[extent][height][ln f]
    let table: Vec<Vec<Vec<f64>>> = (0..=MAX_GLUE_EXTENT)
        .map(|e| {
            (0..8)
                .map(|l| {
                    lnf.iter()
                        .map(|&x| {
                            let pr = Params {
                                glue: Glue::Fixed(x.exp()),
                                glue_extent: GlueExtent::Fixed(e),
                                ..base
                            };
                            kz(&vc_spec(l, true), &pr) / k0 - 1.0
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    let change = |e: usize, l: usize, x: f64| -> f64 {
        let u = ((x - lnf[0]) / 0.5).clamp(0.0, (lnf.len() - 1) as f64);
        let i = (u.floor() as usize).min(lnf.len() - 2);
        let t = u - i as f64;
        table[e][l][i] * (1.0 - t) + table[e][l][i + 1] * t
    };
    let nodes = normal_nodes();
    let moments = |mu: f64, sd: f64, p: f64| -> (f64, f64) {
        let w = glue_extent_weights(p);
        let mut s1 = 0.0;
        let mut s2 = 0.0;
        let mut n = 0.0;
        for (e, &we) in w.iter().enumerate() {
            if we == 0.0 {
                continue;
            }
            for l in 0..8 {
                for &z in &nodes {
                    let d = change(e, l, mu + sd * z);
                    s1 += we * d;
                    s2 += we * d * d;
                    n += we;
                }
            }
        }
        let m = s1 / n;
        (m, (s2 / n - m * m).max(0.0).sqrt())
    };
    let mut best = (f64::INFINITY, 0.0, 0.0, 0.0);
    for k in 0..=10 {
        let p = 0.1 * k as f64;
        for i in 0..=140 {
            let mu = -3.0 + 0.05 * i as f64;
            for j in 1..=40 {
                let sd = 0.05 * j as f64;
                let (m, s) = moments(mu, sd, p);
                let err = (m - TARGET_REPAIRED_MEAN).powi(2) + (s - TARGET_REPAIRED_SD).powi(2);
                // Several (mu, sd, p) reach both targets; among those within
                // 0.3 percentage points of both, take the least extreme glue
                // (smallest sd of ln f), then the least spread.
                let score = if err < 0.003f64.powi(2) {
                    sd + 0.01 * p
                } else {
                    1e3 + err
                };
                if score < best.0 {
                    best = (score, mu, sd, p);
                }
            }
        }
    }
    let (_, glue_log_mean, glue_log_sd, glue_extent_p) = best;
    let (rm, rs) = moments(glue_log_mean, glue_log_sd, glue_extent_p);
    let repaired_change_max = (0..8)
        .map(|l| change(MAX_GLUE_EXTENT, l, lnf[lnf.len() - 1]))
        .fold(f64::NEG_INFINITY, f64::max);
    // 4. spread: bisect the scale (the sd grows with it, nearly linearly)
    let (mut lo, mut hi) = (0.05f64, 4.0f64);
    for _ in 0..20 {
        let mid = 0.5 * (lo + hi);
        if intact_relative_sd(mid, &base) < TARGET_INTACT_RELATIVE_SD {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let spread_scale = 0.5 * (lo + hi);
    FitReport {
        spread_scale,
        intact_relative_sd: intact_relative_sd(spread_scale, &base),
        modulus_pa,
        wall_ratio,
        glue_log_mean,
        glue_log_sd,
        glue_extent_p,
        kz_intact_n_per_mm: k0 / 1e3,
        cut_ratio_mean: cut_ratio_mean(&base),
        repaired_change_mean: rm,
        repaired_change_sd: rs,
        repaired_change_max,
    }
}
