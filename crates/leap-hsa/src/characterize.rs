//! The paper's spring-constant experiment on simulated HSAs, beside the
//! paper's figures: what `leap sim characterize` prints and writes.
//!
//! Each simulated specimen (its own seeded deviations) is measured as
//! printed, after one vertical cut at a seeded random coordinate, and after
//! gluing that cut, like the paper's five HSAs. The Z spring constant is
//! measured through the model's public wrench: the top is moved +-0.5 mm
//! along Z about its relaxed pose with tilt and x, y held and the top free
//! to turn about the axis (the twist that zeroes the axial torque is solved
//! for); that is the condition the calibration uses (see
//! [`crate::calibration`]). The twist-clamped figure (twist held too) is
//! reported beside it. The twist trend of the stiffness and the rest length
//! along the twist are predictions, shown next to Good et al.'s trend.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::calibration;
use crate::damage::{DamageCoordinate, DamageKind, DamageState, Strut};
use crate::model::HsaModel;
use crate::spec::{HsaSpec, Specimen};

/// Half-stroke of the Z spring measurement [m].
pub const MEASURE_STROKE_M: f64 = 0.5e-3;

/// Torsional stiffness of a hand holding the HSA's handle about its axis
/// [N m/rad], the boundary condition of the recordings (leap-sim's
/// `MotionConfig::holder_torsion_nm_per_rad`). A pinch of three fingertips on
/// a handle of about 8 mm radius, each fingertip pad about 1 N/mm in
/// tangential stiffness (the order reported for fingertip pads under small
/// tangential loads): `3 x 1000 N/m x (0.008 m)^2 = 0.19 N m/rad`. The
/// forearm's rotational stiffness (of order 1 N m/rad and more) is in series
/// and stiffer, so the grip decides. An estimate, not a measurement. It is
/// about 8x the lattice's own twist stiffness with everything else held
/// (~0.025 N m/rad), so a hand nearly clamps the twist: recordings see an
/// axial stiffness close to the twist-clamped one, not the twist-free
/// figure the spring-constant test measures.
pub const HAND_HOLDER_TORSION_NM_PER_RAD: f64 = 0.2;

#[derive(Clone, Debug, Serialize)]
pub struct Stats {
    pub mean: f64,
    pub min: f64,
    pub max: f64,
}

impl Stats {
    fn of(v: &[f64]) -> Stats {
        let n = v.len().max(1) as f64;
        Stats {
            mean: v.iter().sum::<f64>() / n,
            min: v.iter().cloned().fold(f64::INFINITY, f64::min),
            max: v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct KzTriple {
    pub intact: Stats,
    pub one_vertical_cut: Stats,
    pub repaired: Stats,
}

#[derive(Clone, Debug, Serialize)]
pub struct SpecimenRow {
    pub specimen_seed: u64,
    pub cut: String,
    pub intact_n_per_mm: f64,
    pub one_cut_n_per_mm: f64,
    pub repaired_n_per_mm: f64,
    pub intact_twist_clamped_n_per_mm: f64,
    pub one_cut_twist_clamped_n_per_mm: f64,
    pub repaired_twist_clamped_n_per_mm: f64,
    /// In the hand holder of the recordings ([`HAND_HOLDER_TORSION_NM_PER_RAD`]).
    pub intact_in_hand_n_per_mm: f64,
    pub one_cut_in_hand_n_per_mm: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct KzAtTwist {
    pub twist_deg: f64,
    pub kz_n_per_mm: f64,
    pub kz_twist_clamped_n_per_mm: f64,
    pub kz_in_hand_n_per_mm: f64,
    /// kz / kz(0 deg) - 1 (twist-free)
    pub relative_change: f64,
    /// The same with the twist held (as a servo holds it in Good et al.'s test).
    pub relative_change_twist_clamped: f64,
    /// The same in the recordings' hand holder.
    pub relative_change_in_hand: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct LengthAtTwist {
    pub twist_deg: f64,
    /// Length along the model's auxetic path, the rebuilt lattices' zero-load
    /// length (the lattice as built still pulls there, by
    /// [`crate::HsaModel::axial_prestress_n`]; its own free length is shorter
    /// by that force over its axial stiffness, about 0.24 mm at 180 deg).
    pub length_mm: f64,
    /// Length of the rebuilt lattice (fixed-length links on the unwinding helix).
    pub geometric_length_mm: f64,
    /// Holding torque at that twist [N mm].
    pub holding_torque_nmm: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Fitted {
    pub modulus_pa: f64,
    pub wall_ratio: f64,
    pub glue_log_mean: f64,
    pub glue_log_sd: f64,
    /// Probability that a repair's glue blob spreads one more level each side.
    pub glue_extent_p: f64,
    /// Common scale of the specimen deviations.
    pub spread_scale: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct PaperReference {
    pub intact_n_per_mm: Vec<f64>,
    pub one_cut_n_per_mm: Vec<f64>,
    pub repaired_n_per_mm: Vec<f64>,
    pub repaired_relative_change: Vec<f64>,
    pub good_et_al_8_rows_kz_change_0_to_150_deg: f64,
    pub good_et_al_8_rows_length_change_mm_per_deg: f64,
    pub wrist_travel_mm_per_180_deg: f64,
}

/// Everything `leap sim characterize` reports.
#[derive(Clone, Debug, Serialize)]
pub struct Characterization {
    pub specimens: usize,
    pub seed: u64,
    pub boundary_condition: String,
    pub kz_n_per_mm: KzTriple,
    pub kz_twist_clamped_n_per_mm: KzTriple,
    /// The recordings' condition: the top in a hand of
    /// [`HAND_HOLDER_TORSION_NM_PER_RAD`] (intact and one cut).
    pub hand_holder_torsion_nm_per_rad: f64,
    pub kz_in_hand_intact_n_per_mm: Stats,
    pub kz_in_hand_one_cut_n_per_mm: Stats,
    pub repaired_relative_change: Vec<f64>,
    pub per_specimen: Vec<SpecimenRow>,
    /// Ideal specimen along the twist path (the handed, extending direction).
    pub kz_vs_twist: Vec<KzAtTwist>,
    pub rest_length_vs_twist: Vec<LengthAtTwist>,
    pub fitted: Fitted,
    pub paper: PaperReference,
    /// Buckling from the eigenproblem (reference and production) beside the Euler formula used before.
    pub buckling: Vec<BucklingRow>,
    /// Production model against the nonlinear reference (filled by the caller
    /// that has the recordings' motions: `leap sim characterize`).
    pub reference_error: Option<ReferenceError>,
    pub reference_check: Option<ReferenceCheck>,
    /// Failures (a model that could not be built), if any.
    pub errors: Vec<String>,
}

/// The seed of specimen `i` of a characterisation run.
pub fn specimen_seed(seed: u64, i: usize) -> u64 {
    // splitmix64 of (seed, i)
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(i as u64 + 1));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Z spring constant [N/m] at the rest pose of lattice twist `twist`,
/// twist-free (torque about the axis held at its rest value, the holding
/// torque, while the top turns) or twist-clamped.
pub fn measure_kz(model: &HsaModel, twist: f64, twist_free: bool) -> f64 {
    let rest = model.rest_pose(twist, 0.0);
    let fz_at = |dz: f64| -> f64 {
        let pose_at = |dth: f64| {
            Isometry3::from_parts(
                Translation3::from(rest.translation.vector + Vector3::new(0.0, 0.0, dz)),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), dth) * rest.rotation,
            )
        };
        if !twist_free {
            return model.wrench_quasi_static_near(&pose_at(0.0), 0.0, twist)[2];
        }
        // Newton on the axial torque, held at its value in the rest pose
        // (the holding torque of the twisted HSA), finite-difference slope
        let hold = model.wrench_quasi_static_near(&rest, 0.0, twist)[5];
        let tz = |dth: f64| model.wrench_quasi_static_near(&pose_at(dth), 0.0, twist)[5] - hold;
        let mut th = 0.0;
        for _ in 0..12 {
            let h = 1e-4;
            let t0 = tz(th);
            let slope = (tz(th + h) - tz(th - h)) / (2.0 * h);
            if slope.abs() < 1e-15 {
                break;
            }
            let step = t0 / slope;
            th -= step;
            if step.abs() < 1e-12 {
                break;
            }
        }
        model.wrench_quasi_static_near(&pose_at(th), 0.0, twist)[2]
    };
    (fz_at(MEASURE_STROKE_M) - fz_at(-MEASURE_STROKE_M)) / (2.0 * MEASURE_STROKE_M)
}

/// Z spring constant [N/m] at the rest pose of lattice twist `twist` with the
/// top held in a compliant holder of `k_holder` [N m/rad] (tilt and x, y
/// held; the top turns until the axial torque balances the holder).
pub fn measure_kz_in_holder(model: &HsaModel, twist: f64, k_holder: f64) -> f64 {
    let rest = model.rest_pose(twist, 0.0);
    let hold = model.wrench_quasi_static_near(&rest, 0.0, twist)[5];
    // the holder is wound up so that it holds the twisted rest pose
    let fz_at = |dz: f64| -> f64 {
        let p = Isometry3::from_parts(
            Translation3::from(rest.translation.vector + Vector3::new(0.0, 0.0, dz)),
            rest.rotation,
        );
        // the holder's preload: rotate its zero so that phi = 0 at rest
        let (mut phi, mut pose) = (0.0, p);
        for _ in 0..30 {
            let turned = p * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), phi);
            let tz = model.wrench_quasi_static_near(&turned, 0.0, twist + phi)[5] - hold;
            let h = 1e-5;
            let t2 = p * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), phi + h);
            let slope = (model.wrench_quasi_static_near(&t2, 0.0, twist + phi + h)[5] - hold - tz)
                / h
                + k_holder;
            let step = (tz + k_holder * phi) / slope;
            phi -= step;
            pose = p * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), phi);
            if step.abs() < 1e-12 {
                break;
            }
        }
        model.wrench_quasi_static_near(&pose, 0.0, twist + phi)[2]
    };
    (fz_at(MEASURE_STROKE_M) - fz_at(-MEASURE_STROKE_M)) / (2.0 * MEASURE_STROKE_M)
}

/// The damage of the reference checks' burned specimen: a burn at a seeded
/// random strut and zone.
pub fn random_burn(seed: u64) -> DamageCoordinate {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB0B_0B0B);
    let strut = [Strut::A, Strut::B, Strut::C][rng.random_range(0..3usize)];
    DamageCoordinate {
        kind: DamageKind::Burn,
        strut,
        level: rng.random_range(0..3u8),
    }
}

/// The four HSAs the production model is checked against the reference on:
/// specimen 0 of a characterisation run (seed `seed`) intact, with its one
/// vertical cut, burned, and with the cut glued.
pub fn reference_cases(seed: u64) -> [(&'static str, HsaSpec); 4] {
    let s_seed = specimen_seed(seed, 0);
    let cut = random_vertical_cut(s_seed);
    let intact = HsaSpec::intact(Specimen::Seeded(s_seed));
    let mut cut_spec = intact.clone();
    cut_spec.damage = DamageState::from_coordinates([cut]).expect("one coordinate");
    let mut rep_spec = cut_spec.clone();
    rep_spec.repairs = vec![cut];
    let mut burn_spec = intact.clone();
    burn_spec.damage =
        DamageState::from_coordinates([random_burn(s_seed)]).expect("one coordinate");
    [
        ("intact", intact),
        ("one_vertical_cut", cut_spec),
        ("burned", burn_spec),
        ("repaired", rep_spec),
    ]
}

/// The buckling load of the eigenproblem (reference and production model)
/// beside the Euler formula the production model used before, for one HSA.
#[derive(Clone, Debug, Serialize)]
pub struct BucklingRow {
    pub case: String,
    pub damage: String,
    /// Weakest mode of `(K0 + lambda K_sigma) phi = 0`, top clamped [N].
    pub reference_n: f64,
    /// The production model's buckling load at twist 0 [N]: the same
    /// eigenproblem at its grid point, so equal to `reference_n`.
    pub production_n: f64,
    /// The Euler formula `4 pi^2 EI / L^2` from the condensed stiffness that
    /// the production model used before [N].
    pub euler_formula_n: f64,
    /// Height of the mode's largest translation (0 base, 1 top).
    pub mode_peak_height: f64,
}

/// Relative RMS error per wrench component `[fx, fy, fz, tx, ty, tz]` of the
/// production model against the nonlinear reference, over recorded poses.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceError {
    pub intact: [f64; 6],
    pub one_vertical_cut: [f64; 6],
    pub burned: [f64; 6],
    pub repaired: [f64; 6],
}

/// How [`ReferenceError`] was measured, and the details per HSA.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceCheck {
    pub seconds: f64,
    pub pose_hz: f64,
    pub trajectory_seed: u64,
    pub cases: Vec<crate::reference::CheckResult>,
}

/// Buckling of the reference cases (see [`reference_cases`]).
pub fn buckling_table(seed: u64) -> Result<Vec<BucklingRow>, crate::HsaError> {
    reference_cases(seed)
        .iter()
        .map(|(name, spec)| {
            let r = crate::reference::ReferenceSolver::new(spec)?;
            let b = r.buckling()?;
            let m = HsaModel::build(spec)?;
            Ok(BucklingRow {
                case: name.to_string(),
                damage: spec.damage.to_string(),
                reference_n: b.critical_load_n,
                production_n: m.critical_load_n(0.0),
                euler_formula_n: {
                    let g = m
                        .grid()
                        .iter()
                        .find(|g| g.twist_rad.abs() < 1e-9)
                        .expect("the grid has twist 0");
                    crate::model::euler_formula_load_n(&g.k, g.geometric_length_m)
                },
                mode_peak_height: b.mode_peak_height,
            })
        })
        .collect()
}

fn random_vertical_cut(seed: u64) -> DamageCoordinate {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xC07_C07);
    let strut = [Strut::A, Strut::B, Strut::C][rng.random_range(0..3usize)];
    let level = rng.random_range(0..8u8);
    DamageCoordinate {
        kind: DamageKind::VerticalCut,
        strut,
        level,
    }
}

const PAPER_INTACT: [f64; 5] = [0.36, 0.33, 0.34, 0.33, 0.34];
const PAPER_CUT: [f64; 5] = [0.30, 0.30, 0.30, 0.27, 0.29];
const PAPER_REPAIRED: [f64; 5] = [0.39, 0.36, 0.32, 0.35, 0.30];

/// Measure `specimens` seeded HSAs (intact, one cut, repaired) and the Ideal
/// HSA along the twist path.
pub fn characterize(specimens: usize, seed: u64) -> Characterization {
    let mut rows = Vec::new();
    let mut errors = Vec::new();
    for i in 0..specimens {
        let s_seed = specimen_seed(seed, i);
        let cut = random_vertical_cut(s_seed);
        let intact = HsaSpec::intact(Specimen::Seeded(s_seed));
        let mut cut_spec = intact.clone();
        cut_spec.damage = DamageState::from_coordinates([cut]).expect("one coordinate");
        let mut rep_spec = cut_spec.clone();
        rep_spec.repairs = vec![cut];
        let built: Result<Vec<HsaModel>, _> = [&intact, &cut_spec, &rep_spec]
            .iter()
            .map(|s| HsaModel::build(s))
            .collect();
        match built {
            Ok(m) => rows.push(SpecimenRow {
                specimen_seed: s_seed,
                cut: cut.to_string(),
                intact_n_per_mm: measure_kz(&m[0], 0.0, true) / 1e3,
                one_cut_n_per_mm: measure_kz(&m[1], 0.0, true) / 1e3,
                repaired_n_per_mm: measure_kz(&m[2], 0.0, true) / 1e3,
                intact_twist_clamped_n_per_mm: measure_kz(&m[0], 0.0, false) / 1e3,
                one_cut_twist_clamped_n_per_mm: measure_kz(&m[1], 0.0, false) / 1e3,
                repaired_twist_clamped_n_per_mm: measure_kz(&m[2], 0.0, false) / 1e3,
                intact_in_hand_n_per_mm: measure_kz_in_holder(
                    &m[0],
                    0.0,
                    HAND_HOLDER_TORSION_NM_PER_RAD,
                ) / 1e3,
                one_cut_in_hand_n_per_mm: measure_kz_in_holder(
                    &m[1],
                    0.0,
                    HAND_HOLDER_TORSION_NM_PER_RAD,
                ) / 1e3,
            }),
            Err(e) => errors.push(format!("specimen {s_seed}: {e}")),
        }
    }
    let col = |f: &dyn Fn(&SpecimenRow) -> f64| -> Vec<f64> { rows.iter().map(f).collect() };
    let repaired_relative_change =
        col(&|r: &SpecimenRow| r.repaired_n_per_mm / r.intact_n_per_mm - 1.0);

    // Twist path of the Ideal HSA.
    let mut kz_vs_twist = Vec::new();
    let mut rest_length_vs_twist = Vec::new();
    match HsaModel::build(&HsaSpec::intact(Specimen::Ideal)) {
        Ok(ideal) => {
            let k0 = measure_kz(&ideal, 0.0, true);
            let k0_clamped = measure_kz(&ideal, 0.0, false);
            let k0_hand = measure_kz_in_holder(&ideal, 0.0, HAND_HOLDER_TORSION_NM_PER_RAD);
            for i in 0..=12 {
                let d = 30.0 * i as f64;
                let th = d.to_radians();
                let k = measure_kz(&ideal, th, true);
                let kc = measure_kz(&ideal, th, false);
                let kh = measure_kz_in_holder(&ideal, th, HAND_HOLDER_TORSION_NM_PER_RAD);
                kz_vs_twist.push(KzAtTwist {
                    twist_deg: d,
                    kz_n_per_mm: k / 1e3,
                    kz_twist_clamped_n_per_mm: kc / 1e3,
                    kz_in_hand_n_per_mm: kh / 1e3,
                    relative_change: k / k0 - 1.0,
                    relative_change_twist_clamped: kc / k0_clamped - 1.0,
                    relative_change_in_hand: kh / k0_hand - 1.0,
                });
            }
            for i in 0..=15 {
                let d = -90.0 + 30.0 * i as f64;
                let th = d.to_radians();
                let geo = ideal
                    .grid()
                    .iter()
                    .find(|g| (g.twist_rad - th).abs() < 1e-9)
                    .map(|g| g.geometric_length_m)
                    .unwrap_or(f64::NAN);
                rest_length_vs_twist.push(LengthAtTwist {
                    twist_deg: d,
                    length_mm: ideal.rest_length_m(th) * 1e3,
                    geometric_length_mm: geo * 1e3,
                    holding_torque_nmm: ideal.holding_torque_nm(th) * 1e3,
                });
            }
        }
        Err(e) => errors.push(format!("ideal specimen: {e}")),
    }
    let buckling = buckling_table(seed).unwrap_or_else(|e| {
        errors.push(format!("buckling: {e}"));
        Vec::new()
    });

    Characterization {
        specimens,
        seed,
        boundary_condition: "twist-free: small Z displacement (+-0.5 mm) of the top about its relaxed pose, \
            tilt and x, y held, the top free to turn about the axis (axial torque zero), as an indenter or \
            a tensile tester's free-turning grip does; the calibration uses it because only this condition \
            gives the measured ~14% drop per vertical cut (twist-clamped: 40-55%). kz_twist_clamped_n_per_mm \
            holds the twist as well; kz_in_hand_* is the recordings' condition, the top in a hand's compliant \
            grip (hand_holder_torsion_nm_per_rad)."
            .into(),
        kz_n_per_mm: KzTriple {
            intact: Stats::of(&col(&|r: &SpecimenRow| r.intact_n_per_mm)),
            one_vertical_cut: Stats::of(&col(&|r: &SpecimenRow| r.one_cut_n_per_mm)),
            repaired: Stats::of(&col(&|r: &SpecimenRow| r.repaired_n_per_mm)),
        },
        kz_twist_clamped_n_per_mm: KzTriple {
            intact: Stats::of(&col(&|r: &SpecimenRow| r.intact_twist_clamped_n_per_mm)),
            one_vertical_cut: Stats::of(&col(&|r: &SpecimenRow| r.one_cut_twist_clamped_n_per_mm)),
            repaired: Stats::of(&col(&|r: &SpecimenRow| r.repaired_twist_clamped_n_per_mm)),
        },
        hand_holder_torsion_nm_per_rad: HAND_HOLDER_TORSION_NM_PER_RAD,
        kz_in_hand_intact_n_per_mm: Stats::of(&col(&|r: &SpecimenRow| r.intact_in_hand_n_per_mm)),
        kz_in_hand_one_cut_n_per_mm: Stats::of(&col(&|r: &SpecimenRow| r.one_cut_in_hand_n_per_mm)),
        repaired_relative_change,
        per_specimen: rows,
        kz_vs_twist,
        rest_length_vs_twist,
        fitted: Fitted {
            modulus_pa: calibration::MODULUS_PA,
            wall_ratio: calibration::WALL_RATIO,
            glue_log_mean: calibration::GLUE_LOG_MEAN,
            glue_log_sd: calibration::GLUE_LOG_SD,
            glue_extent_p: calibration::GLUE_EXTENT_P,
            spread_scale: calibration::SPREAD_SCALE,
        },
        paper: PaperReference {
            intact_n_per_mm: PAPER_INTACT.to_vec(),
            one_cut_n_per_mm: PAPER_CUT.to_vec(),
            repaired_n_per_mm: PAPER_REPAIRED.to_vec(),
            repaired_relative_change: PAPER_REPAIRED
                .iter()
                .zip(PAPER_INTACT)
                .map(|(r, i)| r / i - 1.0)
                .collect(),
            good_et_al_8_rows_kz_change_0_to_150_deg: 0.725 / 0.45 - 1.0,
            good_et_al_8_rows_length_change_mm_per_deg: (109.85 - 100.0) / 150.0,
            wrist_travel_mm_per_180_deg: 7.2,
        },
        buckling,
        reference_error: None,
        reference_check: None,
        errors,
    }
}

fn stats_of_paper(v: &[f64]) -> Stats {
    Stats::of(v)
}

impl Characterization {
    /// A text table beside the paper's figures.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let p_int = stats_of_paper(&self.paper.intact_n_per_mm);
        let p_cut = stats_of_paper(&self.paper.one_cut_n_per_mm);
        let p_rep = stats_of_paper(&self.paper.repaired_n_per_mm);
        let _ = writeln!(
            s,
            "Z spring constant [N/mm], {} simulated specimens (seed {}), twist-free; paper: 5 HSAs",
            self.specimens, self.seed
        );
        let _ = writeln!(
            s,
            "{:<18} {:>7} {:>7} {:>7}   {:>7} {:>7} {:>7}   {:>14}",
            "condition", "mean", "min", "max", "paper", "min", "max", "twist-clamped"
        );
        let k = &self.kz_n_per_mm;
        let c = &self.kz_twist_clamped_n_per_mm;
        for (name, sim, pap, cl) in [
            ("intact", &k.intact, &p_int, Some(&c.intact)),
            (
                "one vertical cut",
                &k.one_vertical_cut,
                &p_cut,
                Some(&c.one_vertical_cut),
            ),
            ("repaired", &k.repaired, &p_rep, Some(&c.repaired)),
        ] {
            let _ = writeln!(
                s,
                "{:<18} {:>7.3} {:>7.3} {:>7.3}   {:>7.3} {:>7.3} {:>7.3}   {:>14}",
                name,
                sim.mean,
                sim.min,
                sim.max,
                pap.mean,
                pap.min,
                pap.max,
                cl.map(|c| format!("{:.2}", c.mean))
                    .unwrap_or_else(|| "-".into())
            );
        }
        let pct = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{:+.1}%", 100.0 * x))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let below = self
            .repaired_relative_change
            .iter()
            .filter(|x| **x < 0.0)
            .count();
        let _ = writeln!(
            s,
            "in the recordings' hand holder ({} N m/rad about the axis): intact {:.3}, one cut {:.3} N/mm (mean)",
            self.hand_holder_torsion_nm_per_rad,
            self.kz_in_hand_intact_n_per_mm.mean,
            self.kz_in_hand_one_cut_n_per_mm.mean
        );
        let _ = writeln!(
            s,
            "repaired vs intact: {} below, {} above (paper: {})",
            below,
            self.repaired_relative_change.len() - below,
            pct(&self.paper.repaired_relative_change)
        );
        if self.repaired_relative_change.len() <= 12 {
            let _ = writeln!(s, "  simulated: {}", pct(&self.repaired_relative_change));
        }
        let _ = writeln!(
            s,
            "\nIdeal HSA along the twist path (predictions, not fitted)"
        );
        let _ = writeln!(
            s,
            "{:>8} {:>10} {:>8} {:>12} {:>8} {:>10} {:>8}",
            "twist", "kz N/mm", "change", "clamped N/mm", "change", "hand N/mm", "change"
        );
        for r in &self.kz_vs_twist {
            let _ = writeln!(
                s,
                "{:>6.0}deg {:>10.3} {:>+7.1}% {:>12.2} {:>+7.1}% {:>10.2} {:>+7.1}%",
                r.twist_deg,
                r.kz_n_per_mm,
                100.0 * r.relative_change,
                r.kz_twist_clamped_n_per_mm,
                100.0 * r.relative_change_twist_clamped,
                r.kz_in_hand_n_per_mm,
                100.0 * r.relative_change_in_hand
            );
        }
        let _ = writeln!(
            s,
            "Good et al. (8 rows, a larger FPU50 HSA, twist held by a servo): kz {:+.0}% from 0 to 150 deg",
            100.0 * self.paper.good_et_al_8_rows_kz_change_0_to_150_deg
        );
        let _ = writeln!(
            s,
            "\n{:>8} {:>10} {:>12} {:>12}",
            "twist", "length mm", "geometric", "torque N mm"
        );
        for r in &self.rest_length_vs_twist {
            let _ = writeln!(
                s,
                "{:>6.0}deg {:>10.2} {:>12.2} {:>12.2}",
                r.twist_deg, r.length_mm, r.geometric_length_mm, r.holding_torque_nmm
            );
        }
        let _ = writeln!(
            s,
            "Good et al. (8 rows): +{:.3} mm/deg; paper's wrist: {} mm over 180 deg",
            self.paper.good_et_al_8_rows_length_change_mm_per_deg,
            self.paper.wrist_travel_mm_per_180_deg
        );
        let f = &self.fitted;
        let _ = writeln!(
            s,
            "\nfitted: modulus {:.4e} Pa, wall/strut modulus ratio {:.4}, glue ln-factor N({:.2}, {:.2}), glue spread p {:.2}, specimen spread scale {:.4}",
            f.modulus_pa, f.wall_ratio, f.glue_log_mean, f.glue_log_sd, f.glue_extent_p, f.spread_scale
        );
        if !self.buckling.is_empty() {
            let _ = writeln!(
                s,
                "\nbuckling under axial compression, top clamped (eigenproblem, used by reference and production; the Euler formula used before)"
            );
            for b in &self.buckling {
                let _ = writeln!(
                    s,
                    "  {:<17} {:<8} reference {:>6.2} N  production {:>6.2} N  Euler formula {:>6.2} N ({:+.0}%), mode peaks at {:.0}% of the height",
                    b.case,
                    b.damage,
                    b.reference_n,
                    b.production_n,
                    b.euler_formula_n,
                    100.0 * (b.euler_formula_n / b.reference_n - 1.0),
                    100.0 * b.mode_peak_height
                );
            }
        }
        if let (Some(e), Some(c)) = (&self.reference_error, &self.reference_check) {
            let poses = c.cases.first().map(|c| c.poses).unwrap_or(0);
            let _ = writeln!(
                s,
                "\nproduction vs nonlinear reference, relative RMS error [fx fy fz tx ty tz], {poses} recorded poses each ({} s at {} Hz):",
                c.seconds, c.pose_hz
            );
            for (name, v) in [
                ("intact", &e.intact),
                ("one vertical cut", &e.one_vertical_cut),
                ("burned", &e.burned),
                ("repaired", &e.repaired),
            ] {
                let row: Vec<String> = v.iter().map(|x| format!("{:>6.1}%", 100.0 * x)).collect();
                let _ = writeln!(s, "  {:<17} {}", name, row.join(" "));
            }
            for case in &c.cases {
                let _ = write!(
                    s,
                    "  {}: {} restart(s) from rest, {} of {} poses compressed past the buckling shortening ({:.2} mm); ",
                    case.case,
                    case.restarts_from_rest,
                    case.poses_past_buckling,
                    case.poses,
                    1e3 * case.critical_shortening_m
                );
                match &case.relative_rms_error_before_buckling {
                    Some(v) => {
                        let row: Vec<String> =
                            v.iter().map(|x| format!("{:.1}%", 100.0 * x)).collect();
                        let _ = writeln!(s, "the others: {}", row.join(" "));
                    }
                    None => {
                        let _ = writeln!(s, "no others");
                    }
                }
            }
            for case in c.cases.iter().filter(|c| !c.failed_poses.is_empty()) {
                let _ = writeln!(
                    s,
                    "  {}: no reference equilibrium at {} pose(s), left out; first: {}",
                    case.case,
                    case.failed_poses.len(),
                    case.failed_poses[0]
                );
            }
        }
        for e in &self.errors {
            let _ = writeln!(s, "error: {e}");
        }
        s
    }
}
