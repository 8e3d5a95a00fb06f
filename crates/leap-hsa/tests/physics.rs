//! Tests that would catch a wrong HSA model: element and condensed matrices,
//! equilibrium, symmetry of the lattice, locality and superposition of
//! damage, handedness, calibration bands, viscoelasticity and bad input.

use leap_hsa::calibration;
use leap_hsa::characterize::measure_kz;
use leap_hsa::frame;
use leap_hsa::lattice::{Params, Section};
use leap_hsa::model::{kz_twist_free, lattice_at};
use leap_hsa::*;
use nalgebra::{
    Isometry3, Matrix3, Matrix6, SymmetricEigen, Translation3, UnitQuaternion, Vector3, Vector6,
};

fn spec(damage: &str) -> HsaSpec {
    let mut s = HsaSpec::intact(Specimen::Ideal);
    s.damage = DamageState::parse(damage).unwrap();
    s
}

fn model(damage: &str) -> HsaModel {
    HsaModel::build(&spec(damage)).unwrap()
}

fn pose(p: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

fn rel_norm(a: &Matrix6<f64>, b: &Matrix6<f64>) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

/// Scale rows/cols so forces (N/m) and torques (N m/rad) are comparable.
fn scaled(k: &Matrix6<f64>) -> Matrix6<f64> {
    let l = 0.068;
    let s = Vector6::new(1.0, 1.0, 1.0, 1.0 / l, 1.0 / l, 1.0 / l);
    Matrix6::from_fn(|r, c| k[(r, c)] * s[r] * s[c])
}

#[test]
fn beam_element_is_symmetric_with_six_rigid_modes() {
    let sec = Section {
        depth: 2.25e-3,
        width: 1.6e-3,
        modulus: 1e9,
    };
    let k = frame::beam_local(&sec, 8e-3);
    assert!((k - k.transpose()).norm() < 1e-9 * k.norm());
    let eig = SymmetricEigen::new(k).eigenvalues;
    let max = eig.max();
    let zero = eig.iter().filter(|e| e.abs() < 1e-9 * max).count();
    assert_eq!(
        zero, 6,
        "a free beam has exactly 6 rigid-body modes: {eig:?}"
    );
    assert!(eig.iter().all(|e| *e > -1e-9 * max), "not PSD: {eig:?}");
}

#[test]
fn condensed_stiffness_is_spd_intact_and_damaged() {
    for d in [
        "",
        "VC A0",
        "VC B7, HC C6",
        "HC A0, HC A1",
        "B C1",
        "VC A1, VC A2, HC A0",
    ] {
        let m = model(d);
        for th in [0.0f64, 1.0, 3.0, 6.0] {
            let k = scaled(&m.stiffness_at(th));
            assert!(
                (k - k.transpose()).norm() < 1e-9 * k.norm(),
                "{d}: asymmetric"
            );
            let eig = SymmetricEigen::new(k).eigenvalues;
            assert!(
                eig.min() > 0.0,
                "{d} at {th} rad: not positive definite {eig:?}"
            );
        }
    }
}

#[test]
fn zero_displacement_gives_zero_wrench() {
    let m = HsaModel::build(&HsaSpec::intact(Specimen::Seeded(3))).unwrap();
    let rest = m.rest_pose(0.0, 0.0);
    let w = m.wrench_quasi_static(&rest, 0.0);
    assert!(w.norm() < 1e-9, "{w:?}");
    let mut st = m.new_state();
    for _ in 0..100 {
        let w = m.step(&mut st, &rest, 0.0, 1.0 / 360.0);
        assert!(w.norm() < 1e-9, "{w:?}");
    }
    // the same with a servo-turned base (wrist): the relaxed pose turns along
    let rest = m.rest_pose(0.0, 0.7);
    assert!(m.wrench_quasi_static(&rest, 0.7).norm() < 1e-9);
}

#[test]
fn condensation_matches_full_solve_and_wrenches_balance() {
    // The full FE solve's base reactions (sum of member forces on the base
    // nodes) must equal the condensed top stiffness moved to the base origin.
    for d in ["", "VC B3", "HC A2, B C2"] {
        let s = spec(d);
        let lat = lattice_at(&s, 0.4);
        let asm = frame::assemble(&lat).unwrap();
        let k = frame::condense(&asm).unwrap();
        let delta = Vector6::new(1e-4, -2e-4, 3e-4, 0.01, -0.02, 0.015);
        let top = k * delta; // external load on the top about the master point
        let f = Vector3::new(top[0], top[1], top[2]);
        let t = Vector3::new(top[3], top[4], top[5]) + lat.top_master.cross(&f);
        let base = frame::base_reaction(&lat, &delta).unwrap();
        let mut sum = Vector6::zeros();
        // wrench of the lattice on the top is -top; moved to the base origin
        for c in 0..3 {
            sum[c] = base[c] - f[c];
            sum[3 + c] = base[3 + c] - t[c];
        }
        assert!(
            sum.norm() < 1e-6 * base.norm(),
            "{d}: base {base:?} vs top {f:?} {t:?}"
        );
    }
}

#[test]
fn model_wrench_balances_the_load_on_the_top() {
    // For a small deviation from rest the model's base wrench equals the
    // condensed stiffness load on the top, moved to the base origin. (Small
    // enough that the pull's stiffening of the bending rows, second order
    // and about 0.05% of the moment here for this cut lattice, stays within
    // the tolerance.)
    let m = model("VC C2");
    let rest = m.rest_pose(0.0, 0.0);
    let delta = Vector6::new(2e-7, -1e-7, 3e-7, 1e-5, 2e-5, -1e-5);
    let p = rest.translation.vector + Vector3::new(delta[0], delta[1], delta[2]);
    let r = UnitQuaternion::from_scaled_axis(Vector3::new(delta[3], delta[4], delta[5]))
        * rest.rotation;
    let w = m.wrench_quasi_static(&Isometry3::from_parts(Translation3::from(p), r), 0.0);
    let g = m.stiffness_at(0.0) * delta;
    let f = Vector3::new(g[0], g[1], g[2]);
    let t = Vector3::new(g[3], g[4], g[5]) + p.cross(&f);
    for c in 0..3 {
        assert!(
            (w[c] - f[c]).abs() < 1e-3 * f.norm() + 1e-9,
            "force {w:?} vs {f:?}"
        );
        assert!(
            (w[3 + c] - t[c]).abs() < 1e-3 * t.norm() + 1e-9,
            "torque {w:?} vs {t:?}"
        );
    }
}

fn rot6(angle: f64) -> Matrix6<f64> {
    let r: Matrix3<f64> = *UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
        .to_rotation_matrix()
        .matrix();
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    m
}

#[test]
fn moving_a_damage_from_a_to_b_to_c_rotates_its_effect_by_120_degrees() {
    let k0 = model("").stiffness_at(0.0);
    for kind in ["VC", "HC", "B"] {
        let lvl = if kind == "B" { 1 } else { 3 };
        let dk = |s: &str| model(&format!("{kind} {s}{lvl}")).stiffness_at(0.0) - k0;
        let (da, db, dc) = (dk("A"), dk("B"), dk("C"));
        let r = rot6(2.0 * std::f64::consts::PI / 3.0);
        let e_b = rel_norm(&scaled(&(r * da * r.transpose())), &scaled(&db));
        let e_c = rel_norm(&scaled(&(r * db * r.transpose())), &scaled(&dc));
        assert!(e_b < 1e-6 && e_c < 1e-6, "{kind}: {e_b} {e_c}");
        // and the rotation is not trivially satisfied: the bending parts of
        // the A and B effects differ
        let bend = |d: &Matrix6<f64>| pure_moment(&(k0 + d)) - pure_moment(&k0);
        let (ba, bb) = (bend(&da), bend(&db));
        assert!(
            (ba - bb).norm() > 0.1 * ba.norm(),
            "{kind}: effect has no direction {ba} {bb}"
        );
    }
}

/// Bending stiffness under a pure moment (all other DOF free): 2x2 over tilt.
fn pure_moment(k: &Matrix6<f64>) -> nalgebra::Matrix2<f64> {
    let c = k.try_inverse().unwrap();
    nalgebra::Matrix2::new(c[(3, 3)], c[(3, 4)], c[(4, 3)], c[(4, 4)])
        .try_inverse()
        .unwrap()
}

#[test]
fn a_cut_weakens_bending_toward_its_strut_more_than_toward_the_others() {
    // Pure-moment bending (uniform curvature along the HSA) toward the
    // azimuth of the cut link loses more than bending toward the other struts.
    let k0 = model("").stiffness_at(0.0);
    let lat = lattice_at(&spec(""), 0.0);
    for lvl in 0..8usize {
        let d = pure_moment(&model(&format!("VC A{lvl}")).stiffness_at(0.0)) - pure_moment(&k0);
        // azimuth of the cut link's middle (strut A, levels lvl, lvl+1)
        let mid = 0.5 * (lat.nodes[6 * lvl] + lat.nodes[6 * (lvl + 1)]);
        let psi = mid.y.atan2(mid.x);
        // tilting about the axis perpendicular to direction u bends toward u
        let drop = |az: f64| {
            let w = nalgebra::Vector2::new(-az.sin(), az.cos());
            -(w.transpose() * d * w)[0]
        };
        let toward_a = drop(psi);
        let toward_b = drop(psi + 2.0 * std::f64::consts::PI / 3.0);
        let toward_c = drop(psi - 2.0 * std::f64::consts::PI / 3.0);
        assert!(toward_a > 0.0);
        assert!(
            toward_a > 1.3 * toward_b && toward_a > 1.3 * toward_c,
            "VC A{lvl}: {toward_a} vs {toward_b}, {toward_c}"
        );
    }
}

#[test]
fn a_damage_acts_the_same_whatever_the_order_and_spelling() {
    let p = pose([0.002, -0.001, 0.0675], [0.05, -0.03, 0.4]);
    let a = model("VC A1, HC B3, B C0").wrench_quasi_static(&p, 0.0);
    let b = model("b c0, vc-a1, HC B3").wrench_quasi_static(&p, 0.0);
    assert_eq!(a, b);
    // and every specimen or spec that names the same link gets the same member removed
    let v = spec("VC A1, HC B3").damage_vector();
    let from_vec = HsaSpec {
        damage: DamageState::from_vector(&v).unwrap(),
        ..spec("")
    };
    assert_eq!(
        HsaModel::build(&from_vec)
            .unwrap()
            .wrench_quasi_static(&p, 0.0),
        model("HC B3, VC A1").wrench_quasi_static(&p, 0.0)
    );
}

/// Stiffness with the twist free (torque about the axis zero): 5x5 over
/// x, y, z, tilt x, tilt y, the soft response a hand feels.
fn twist_free(k: &Matrix6<f64>) -> nalgebra::Matrix5<f64> {
    nalgebra::Matrix5::from_fn(|r, c| k[(r, c)] - k[(r, 5)] * k[(5, c)] / k[(5, 5)])
}

#[test]
fn two_damages_combine_approximately_not_exactly() {
    // On the twist-free response. (The twist-clamped axial stiffness is far
    // from additive: one cut already removes half of it.)
    let k0 = twist_free(&scaled(&model("").stiffness_at(0.0)));
    for (a, b) in [
        ("VC A1", "VC B4"),
        ("VC A2", "HC A2"),
        ("VC C5", "B A0"),
        ("VC A1", "VC A5"),
    ] {
        let da = twist_free(&scaled(&model(a).stiffness_at(0.0))) - k0;
        let db = twist_free(&scaled(&model(b).stiffness_at(0.0))) - k0;
        let dab = twist_free(&scaled(&model(&format!("{a}, {b}")).stiffness_at(0.0))) - k0;
        let e = (dab - (da + db)).norm() / dab.norm();
        assert!(e > 1e-3, "{a} + {b}: exactly additive ({e})");
        assert!(e < 0.3, "{a} + {b}: far from additive ({e})");
    }
}

#[test]
fn clockwise_is_the_mirror_image_of_counter_clockwise() {
    let ccw = model("");
    let cw = HsaModel::build(&HsaSpec {
        handedness: Handedness::Clockwise,
        ..spec("")
    })
    .unwrap();
    // reflection y -> -y: forces diag(1,-1,1), torques (pseudo-vectors) diag(-1,1,-1)
    let m = Matrix6::from_diagonal(&Vector6::new(1.0, -1.0, 1.0, -1.0, 1.0, -1.0));
    for th in [0.3f64, 1.5, 4.0] {
        let lc = ccw.rest_length_m(th);
        assert!(
            lc > ccw.rest_length_m(0.0) + 1e-4,
            "CCW must extend under +twist"
        );
        assert!((cw.rest_length_m(-th) - lc).abs() < 1e-9);
        assert!(cw.rest_length_m(th) < cw.rest_length_m(0.0));
        let e = rel_norm(
            &scaled(&(m * ccw.stiffness_at(th) * m)),
            &scaled(&cw.stiffness_at(-th)),
        );
        assert!(e < 1e-6, "stiffness not mirrored at {th}: {e}");
    }
}

#[test]
fn rest_length_grows_with_twist_like_an_hsa() {
    let m = model("");
    let l0 = m.rest_length_m(0.0);
    assert!((l0 - 0.068).abs() < 1e-9);
    let slope_mm_per_deg = (m.rest_length_m(1f64.to_radians()) - l0) * 1e3;
    assert!(
        (0.03..0.07).contains(&slope_mm_per_deg),
        "{slope_mm_per_deg}"
    );
    let d180 = (m.rest_length_m(std::f64::consts::PI) - l0) * 1e3;
    assert!((5.0..8.0).contains(&d180), "{d180} mm over 180 deg");
    // holding torque rises with twist
    assert!(m.holding_torque_nm(1.0) > 0.0 && m.holding_torque_nm(2.0) > m.holding_torque_nm(1.0));
}

#[test]
fn the_top_free_measurement_matches_the_condensed_formula() {
    let m = model("VC B2");
    for th in [0.0, 1.0, 2.5] {
        let direct = kz_twist_free(&m.stiffness_at(th));
        let measured = measure_kz(&m, th, true);
        // With the top free it turns by dtheta as it is pushed by dz; its
        // deviation from the rest pose of the new twist is dz - z' dtheta
        // (z' the rate of the rest chord's length, which the axial deviation
        // is measured on: at 2.5 rad the rest top sits 3 mm off the axis,
        // and the rest length's rate alone misses the measurement by 5%),
        // the axial torque stays at the holding
        // torque: k_p dtheta + K_tz (dz - z' dtheta) = 0, with k_p the
        // holding torque's rate. The axial force then changes by
        // K_zz (dz - z' dtheta) + fz0' dtheta, fz0' the as-built lattice's
        // pre-stress rate along the twist (zero at zero twist). The
        // measurement also moves along the path, where K changes: 5%.
        let h = 1e-3;
        let d = |f: &dyn Fn(f64) -> f64| (f(th + h) - f(th - h)) / (2.0 * h);
        let kp = d(&|t| m.holding_torque_nm(t));
        let zp = d(&|t| m.rest_pose(t, 0.0).translation.vector.norm());
        let fz0p = d(&|t| m.axial_prestress_n(t));
        let k = m.stiffness_at(th);
        let turn = -k[(5, 2)] / (kp - k[(5, 2)] * zp);
        let want = k[(2, 2)] * (1.0 - zp * turn) + fz0p * turn;
        let without = k[(2, 2)] * (1.0 - zp * turn);
        assert!(
            (measured / want - 1.0).abs() < 0.05,
            "{th}: {measured} vs {want} (condensed {direct}, without the pre-stress {without})"
        );
        // the relation without the pre-stress is the condensed formula's
        assert!(
            (without / direct - 1.0).abs() < 0.05,
            "{th}: {without} vs {direct}"
        );
        if th > 0.5 {
            assert!(want / without > 1.05, "{th}: no pre-stress growth to test");
        }
    }
}

#[test]
fn twisted_rest_pose_is_found_on_the_right_turn() {
    // 300 deg of twist looks like -60 deg to a rotation; the length tells.
    let m = model("");
    let th = 300f64.to_radians();
    let rest = m.rest_pose(th, 0.0);
    let w = m.wrench_quasi_static(&rest, 0.0);
    assert!((w[5] - m.holding_torque_nm(th)).abs() < 1e-9, "{w:?}");
    // on the rest path only the as-built lattice's pre-stress, which tells
    // the turns apart as well (2.5 N at 300 deg, 0.06 N at -60 deg)
    let fz0 = m.axial_prestress_n(th);
    assert!(
        fz0 > 10.0 * m.axial_prestress_n(-60f64.to_radians()).abs(),
        "{fz0}"
    );
    assert!((w[2] - fz0).abs() < 1e-6, "{w:?} vs {fz0}");
    assert!(w.fixed_rows::<2>(0).norm() < 1e-6, "{w:?}");
    assert!(w.fixed_rows::<2>(3).norm() < 1e-6, "{w:?}");
}

#[test]
fn calibration_constants_reproduce_the_paper_figures() {
    let fit = calibration::fit();
    assert!(
        (fit.modulus_pa / calibration::MODULUS_PA - 1.0).abs() < 1e-3,
        "{fit:?}"
    );
    assert!(
        (fit.wall_ratio / calibration::WALL_RATIO - 1.0).abs() < 1e-3,
        "{fit:?}"
    );
    assert!(
        (fit.glue_log_mean - calibration::GLUE_LOG_MEAN).abs() < 0.051,
        "{fit:?}"
    );
    assert!(
        (fit.glue_log_sd - calibration::GLUE_LOG_SD).abs() < 0.051,
        "{fit:?}"
    );
    assert!(
        (fit.glue_extent_p - calibration::GLUE_EXTENT_P).abs() < 0.051,
        "{fit:?}"
    );
    // the repair mechanism reaches the paper's spread (9%) and mean (+1.2%)
    assert!(
        (fit.repaired_change_sd - 0.09).abs() < 0.005
            && (fit.repaired_change_mean - 0.0117).abs() < 0.005,
        "{fit:?}"
    );
    // the specimen spread is fitted to the paper's five intact HSAs
    assert!(
        (fit.spread_scale / calibration::SPREAD_SCALE - 1.0).abs() < 0.02,
        "{fit:?}"
    );
    assert!(
        (fit.intact_relative_sd - calibration::TARGET_INTACT_RELATIVE_SD).abs() < 0.002,
        "{fit:?}"
    );
    let k = kz_twist_free(&model("").stiffness_at(0.0)) / 1e3;
    assert!((k - 0.34).abs() < 0.002, "{k}");
    let ratio = calibration::cut_ratio_mean(&Params::default());
    assert!((ratio - 0.292 / 0.34).abs() < 0.005, "{ratio}");
}

#[test]
fn characterization_lands_in_the_measured_bands() {
    let c = characterize(6, 11);
    assert!(c.errors.is_empty(), "{:?}", c.errors);
    let k = &c.kz_n_per_mm;
    assert!((0.325..0.355).contains(&k.intact.mean), "{:?}", k.intact);
    assert!(k.intact.min > 0.30 && k.intact.max < 0.38, "{:?}", k.intact);
    assert!(
        (0.27..0.31).contains(&k.one_vertical_cut.mean),
        "{:?}",
        k.one_vertical_cut
    );
    assert!(
        c.repaired_relative_change.iter().all(|x| x.abs() < 0.13),
        "{:?}",
        c.repaired_relative_change
    );
    // twist-clamped is much stiffer than twist-free
    assert!(c.kz_twist_clamped_n_per_mm.intact.mean > 3.0 * k.intact.mean);
    // stiffness rises with twist (prediction)
    let kt = &c.kz_vs_twist;
    assert!(kt.windows(2).all(|w| w[1].kz_n_per_mm > w[0].kz_n_per_mm));
    let json = serde_json::to_value(&c).unwrap();
    for key in ["intact", "one_vertical_cut", "repaired"] {
        assert!(json["kz_n_per_mm"][key]["mean"].is_number());
    }
    assert!(json["rest_length_vs_twist"][0]["length_mm"].is_number());
    assert!(c.table().contains("one vertical cut"));
}

#[test]
fn repaired_specimens_land_on_both_sides_of_intact() {
    let c = characterize(24, 5);
    let above = c
        .repaired_relative_change
        .iter()
        .filter(|x| **x > 0.0)
        .count();
    let below = c.repaired_relative_change.len() - above;
    assert!(above >= 3 && below >= 3, "{:?}", c.repaired_relative_change);
}

#[test]
fn specimens_differ_and_are_deterministic() {
    let p = pose([0.001, 0.0, 0.0685], [0.02, 0.0, 0.1]);
    let w = |s: u64| {
        HsaModel::build(&HsaSpec::intact(Specimen::Seeded(s)))
            .unwrap()
            .wrench_quasi_static(&p, 0.0)
    };
    assert_eq!(w(4), w(4));
    assert!((w(4) - w(5)).norm() > 1e-4 * w(4).norm());
}

#[test]
fn intact_model_is_close_on_fx_fy_and_wrong_on_fz_tz_after_damage() {
    // The paper's observation (supplementary Fig. S1): an intact model stays
    // close on Fx, Fy but is badly wrong along Z after damage. Errors in N and
    // N cm, over hand-like poses near the relaxed state with the top free to
    // twist as it would in a hand.
    let intact = HsaModel::build(&HsaSpec::intact(Specimen::Seeded(9))).unwrap();
    let mut err = [0.0f64; 6];
    let mut n = 0.0;
    for d in ["VC A3", "VC B6", "VC C0", "VC A1, HC B3"] {
        let mut s = HsaSpec::intact(Specimen::Seeded(9));
        s.damage = DamageState::parse(d).unwrap();
        let dm = HsaModel::build(&s).unwrap();
        for i in 0..40 {
            let a = i as f64 * 0.7;
            let twist = 0.6 * (0.3 * a).sin();
            let rest = intact.rest_pose(twist, 0.0);
            let p = rest.translation.vector
                + Vector3::new(0.004 * a.cos(), 0.004 * a.sin(), 0.002 * (1.3 * a).sin());
            let r = UnitQuaternion::from_euler_angles(
                0.08 * (0.5 * a).sin(),
                0.08 * (0.9 * a).cos(),
                0.0,
            ) * rest.rotation;
            let ps = Isometry3::from_parts(Translation3::from(p), r);
            let (wi, wd) = (
                intact.wrench_quasi_static(&ps, 0.0),
                dm.wrench_quasi_static(&ps, 0.0),
            );
            for c in 0..6 {
                let scale = if c < 3 { 1.0 } else { 100.0 };
                err[c] += ((wi[c] - wd[c]) * scale).powi(2);
            }
            n += 1.0;
        }
    }
    let rms: Vec<f64> = err.iter().map(|e| (e / n).sqrt()).collect();
    assert!(rms[2] > 5.0 * rms[0].max(rms[1]), "Fz vs Fx, Fy: {rms:?}");
    assert!(rms[5] > 2.0 * rms[0].max(rms[1]), "Tz vs Fx, Fy: {rms:?}");
    // torques about x and y in N cm (the paper's unit) against forces in N:
    // the paper's "largest raw improvements in Tx, Ty, Fz, Tz". Since the
    // axial load acts along the chord (side forces of a taut string, which a
    // cut changes with the axial load) the margin is smaller: measured
    // 2026-12-17 Tx, Ty 0.098, 0.097 N cm against Fx, Fy 0.065, 0.072 N
    // (more than 2x before).
    assert!(
        rms[3].min(rms[4]) > 1.2 * rms[0].max(rms[1]),
        "Tx, Ty vs Fx, Fy: {rms:?}"
    );
}

#[test]
fn viscoelastic_memory_relaxes_and_loops() {
    let m = model("");
    let rest = m.rest_pose(0.0, 0.0);
    let mut st = m.new_state();
    let dt = 1.0 / 360.0;
    m.step(&mut st, &rest, 0.0, dt);
    // step of 0.3 mm along z with twist held: instantaneous > relaxed
    let mut p = rest;
    p.translation.vector.z += 3e-4;
    let w0 = m.step(&mut st, &p, 0.0, dt)[2];
    let eq = m.wrench_quasi_static(&p, 0.0)[2];
    assert!(w0 > 1.2 * eq && w0 < 1.6 * eq, "{w0} vs {eq}");
    let mut w = w0;
    for _ in 0..(360 * 200) {
        w = m.step(&mut st, &p, 0.0, dt)[2];
    }
    assert!((w / eq - 1.0).abs() < 0.01, "did not relax: {w} vs {eq}");
    // a cycle at 1 Hz dissipates energy: loop area > 0
    let mut st = m.new_state();
    let mut area = 0.0;
    let mut z_prev = rest.translation.vector.z;
    for i in 0..(360 * 3) {
        let t = i as f64 * dt;
        let mut q = rest;
        q.translation.vector.z += 3e-4 * (2.0 * std::f64::consts::PI * t).sin();
        let f = m.step(&mut st, &q, 0.0, dt)[2];
        if i >= 360 {
            area += f * (q.translation.vector.z - z_prev);
        }
        z_prev = q.translation.vector.z;
    }
    assert!(area > 0.0, "no hysteresis: {area}");
}

#[test]
fn compression_softens_and_saturates() {
    let m = model("");
    let rest = m.rest_pose(0.0, 0.0);
    let fz = |dz: f64| {
        let mut p = rest;
        p.translation.vector.z += dz;
        m.wrench_quasi_static(&p, 0.0)[2]
    };
    let p_cr = m.critical_load_n(0.0);
    let k_zz = m.stiffness_at(0.0)[(2, 2)];
    // Far below the buckling load the column is linear elastic ...
    let small = fz(-1e-5);
    assert!(
        (small / (-1e-5 * k_zz) - 1.0).abs() < 1e-3,
        "{small} vs {}",
        -1e-5 * k_zz
    );
    // ... then softens: the secant stiffness never rises as the shortening
    // grows, and by 5 mm it is a fraction of the elastic one ...
    let secant = |dz: f64| fz(dz) / dz;
    let first = secant(-1e-5);
    let mut last = first;
    for dz in [-3e-4, -6e-4, -1e-3, -2e-3, -5e-3] {
        let s = secant(dz);
        assert!(s <= last * (1.0 + 1e-9), "secant {s} at {dz} after {last}");
        last = s;
    }
    assert!(last < 0.5 * first, "secant {last} at 5 mm against {first}");
    // ... and the load saturates at the lattice's buckling load (within 2%
    // at 1.5 mm), then falls slowly along the reference's buckled branch (to
    // 91% of it at 8 mm and 86% at 16 mm, as the reference's untwisted
    // intact lattice: 1.344 and 1.262 against 1.470 N, docs/twin.md sections
    // 14 and 18); past the depth checked against the reference (20 mm into
    // the mode) it is held.
    let near = fz(-1.5e-3);
    assert!((-near / p_cr - 1.0).abs() < 0.02, "{near} vs {p_cr}");
    let at_8mm = fz(-8e-3);
    assert!((-at_8mm / p_cr - 0.914).abs() < 0.02, "{at_8mm} vs {p_cr}");
    let at_16mm = fz(-16e-3);
    assert!(
        (-at_16mm / p_cr - 0.858).abs() < 0.02,
        "{at_16mm} vs {p_cr}"
    );
    let (deep, deeper) = (fz(-0.022), fz(-0.03));
    assert!((deeper / deep - 1.0).abs() < 1e-3, "{deeper} vs {deep}");
    // tension keeps its linear stiffness to first order (an intact
    // lattice's axial stiffness changes by 0.2% per mm of pull untwisted:
    // docs/twin.md section 13)
    let t = fz(1e-4) / (1e-4 * m.stiffness_at(0.0)[(2, 2)]) - 1.0;
    assert!(
        t.abs() < 1e-4 && t != 0.0,
        "tension secant off linear by {t}"
    );
}

#[test]
fn bad_poses_are_named_errors_and_good_poses_give_finite_wrenches() {
    let m = model("VC A2");
    let bad = [
        (pose([0.0, 0.0, f64::NAN], [0.0; 3]), "z"),
        (pose([0.0, 0.0, 0.2], [0.0; 3]), "length"),
        (pose([0.0, 0.0, 0.02], [0.0; 3]), "length"),
        (pose([0.08, 0.0, 0.068], [0.0; 3]), "lateral"),
        (pose([0.0, 0.0, 0.068], [2.0, 0.0, 0.0]), "tilt"),
    ];
    for (p, what) in bad {
        let e = m.check_pose(&p, 0.0).unwrap_err().to_string();
        assert!(e.contains(what), "{e}");
    }
    assert!(m
        .check_pose(&pose([0.0, 0.0, 0.068], [0.0; 3]), f64::INFINITY)
        .unwrap_err()
        .to_string()
        .contains("servo"));
    let mut x = 0.123f64;
    let mut next = || {
        x = (x * 9301.0 + 0.4929).fract();
        x - 0.5
    };
    let mut accepted = 0;
    for _ in 0..2000 {
        let p = pose(
            [0.06 * next(), 0.06 * next(), 0.075 + 0.06 * next()],
            [2.0 * next(), 2.0 * next(), 12.0 * next()],
        );
        let servo = 6.0 * next();
        if m.check_pose(&p, servo).is_ok() {
            accepted += 1;
            let w = m.wrench_quasi_static(&p, servo);
            assert!(w.iter().all(|v| v.is_finite()), "{p:?} {servo}: {w:?}");
            // The servo turns the lattice's base: turning the top and the servo
            // together by a about the axis turns the wrench with them.
            let a = 0.7;
            let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a);
            let turned =
                Isometry3::from_parts(Translation3::from(r * p.translation.vector), r * p.rotation);
            let wt = m.wrench_quasi_static(&turned, servo + a);
            let f = r * Vector3::new(w[0], w[1], w[2]);
            let t = r * Vector3::new(w[3], w[4], w[5]);
            let want = Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z);
            let scale = Vector6::new(1.0, 1.0, 1.0, 1.0 / 0.068, 1.0 / 0.068, 1.0 / 0.068);
            let err = (wt - want).component_mul(&scale).norm();
            let size = want.component_mul(&scale).norm().max(1e-3);
            assert!(err < 1e-6 * size, "{p:?} {servo}: {wt:?} vs {want:?}");
        }
    }
    assert!(accepted > 100, "only {accepted} random poses were in range");
}

#[test]
fn repairs_must_be_cuts_present_in_the_damage() {
    let mut s = spec("VC A1, B C0");
    s.repairs = vec!["VC A2".parse().unwrap()];
    assert!(HsaModel::build(&s)
        .unwrap_err()
        .to_string()
        .contains("VC A2"));
    s.repairs = vec!["B C0".parse().unwrap()];
    assert!(s.validate().is_err());
    s.repairs = vec!["VC A1".parse().unwrap()];
    assert!(s.validate().is_ok());
    assert_eq!(s.damage_vector(), spec("B C0").damage_vector());
    // a repair changes the mechanics even though the vector cannot see it
    let p = pose([0.0, 0.0, 0.069], [0.0, 0.0, 0.0]);
    let rep = HsaModel::build(&s).unwrap().wrench_quasi_static(&p, 0.0);
    let burn_only = model("B C0").wrench_quasi_static(&p, 0.0);
    assert!((rep - burn_only).norm() > 1e-6);
    // and a glued joint carries load again: the repaired lattice's axial
    // stiffness is nearer the uncut one than the cut one (the paper's repairs
    // differ from intact by about 9%, a cut takes about 14% off).
    let kz = |m: &HsaModel| kz_twist_free(&m.stiffness_at(0.0));
    let (k_rep, k_burn, k_cut) = (
        kz(&HsaModel::build(&s).unwrap()),
        kz(&model("B C0")),
        kz(&model("VC A1, B C0")),
    );
    assert!(
        (k_rep - k_burn).abs() < (k_cut - k_burn).abs(),
        "repaired {k_rep}, uncut {k_burn}, cut {k_cut}"
    );
}

/// The top at `twist` on the rest path, moved `dz` along the axis.
fn pulled(m: &HsaModel, twist: f64, dz: f64) -> Isometry3<f64> {
    let mut p = m.rest_pose(twist, 0.0);
    p.translation.vector.z += dz;
    p
}

#[test]
fn pulling_the_top_further_gives_more_tension_at_any_twist() {
    let m = model("");
    // With the twist known (as a recording knows it): tension grows with the
    // pull at every twist of the hand's range, up to 8 mm.
    for twist_deg in [-60.0f64, 0.0, 90.0, 180.0, 270.0, 350.0] {
        let th = twist_deg.to_radians();
        let mut last = 0.0;
        for i in 1..=16 {
            let dz = 0.5e-3 * i as f64;
            let p = pulled(&m, th, dz);
            m.check_pose_near(&p, 0.0, th).unwrap();
            let fz = m.wrench_quasi_static_near(&p, 0.0, th)[2];
            assert!(fz > last, "{twist_deg} deg, {dz} m: Fz {fz} after {last}");
            last = fz;
        }
    }
    // A pose alone: the untwisted top pulled 4 and 5 mm reads as the untwisted
    // lattice in tension (the old model gave +10.6 N, then -14.8 N).
    let f4 = m.wrench_quasi_static(&pulled(&m, 0.0, 4e-3), 0.0)[2];
    let f5 = m.wrench_quasi_static(&pulled(&m, 0.0, 5e-3), 0.0)[2];
    m.check_pose(&pulled(&m, 0.0, 5e-3), 0.0).unwrap();
    assert!(f4 > 5.0 && f5 > f4, "{f4} {f5}");
    // Pulled further, the pose approaches the rest pose a full turn on: every
    // pose the model answers still gives more tension than the last one on
    // its branch, and somewhere in between the pose is rejected as ambiguous.
    let mut rejected = 0;
    let mut last = f5;
    for i in 1..40 {
        let dz = 5e-3 + 0.1e-3 * i as f64;
        let p = pulled(&m, 0.0, dz);
        match m.check_pose(&p, 0.0) {
            Ok(()) => {
                let th = m.lattice_twist_of(&p, 0.0).unwrap();
                if th.abs() < 1.0 {
                    let fz = m.wrench_quasi_static(&p, 0.0)[2];
                    assert!(fz > last, "{dz}: {fz} after {last}");
                    last = fz;
                }
            }
            Err(e) => {
                assert!(matches!(e, HsaError::AmbiguousTwist { .. }), "{e}");
                assert!(e.to_string().contains("ambiguous twist branch"), "{e}");
                rejected += 1;
            }
        }
    }
    assert!(rejected > 0, "no pose was rejected as ambiguous");
}

#[test]
fn a_leaning_top_goes_from_push_to_pull_smoothly() {
    // A bent lattice passes through zero axial load whenever its top rises
    // past the bowed rest; a wrist's HSAs sit there all the time. Stepped
    // 0.1 um at a time through that point the tension must grow each step,
    // by no more than a stiff lattice's 10 N/mm explains (a cancellation in
    // the bowing's closed form once made it jump 0.3 N within 10 nm there,
    // which stalled the wrist's statics).
    for damage in ["", "VC B4", "B A1"] {
        let m = model(damage);
        for (side_m, tilt_rad, twist) in [(4e-3, 0.1, 0.0), (-6e-3, -0.05, 0.8), (2e-3, 0.2, 2.0)] {
            let at = |dz: f64| {
                let mut p = m.rest_pose(twist, 0.0);
                p.translation.vector += Vector3::new(side_m, 0.5 * side_m, dz);
                p.rotation =
                    UnitQuaternion::from_scaled_axis(Vector3::new(0.0, tilt_rad, 0.0)) * p.rotation;
                p
            };
            let fz = |dz: f64| m.wrench_quasi_static_near(&at(dz), 0.0, twist)[2];
            // the zero-load height by bisection on [-2, 2] mm
            let (mut lo, mut hi) = (-2e-3, 2e-3);
            assert!(
                fz(lo) < 0.0 && fz(hi) > 0.0,
                "{damage:?}: {} {}",
                fz(lo),
                fz(hi)
            );
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if fz(mid) < 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let step = 1e-7;
            let mut last = fz(lo - 200.0 * step);
            for i in -199..=200 {
                let f = fz(lo + i as f64 * step);
                assert!(
                    f > last && f - last < 1e4 * step,
                    "{damage:?} side {side_m} tilt {tilt_rad} twist {twist}: {last} then {f} N"
                );
                last = f;
            }
        }
    }
}

#[test]
fn viscoelasticity_relaxes_the_load_on_the_top_not_the_base_wrench() {
    // Relaxed at P1 (top 3 mm to +x), then moved to P2 (3 mm to +y, 1 mm up) and held:
    // what relaxes is the change of the internal force on the top; moved to
    // the base with P2's moment arm it is a multiple of
    // w_qs(P2) - [g1 moved to the base at P2].
    let m = model("");
    let rest = m.rest_pose(0.0, 0.0);
    let at = |d: Vector3<f64>| {
        let mut p = rest;
        p.translation.vector += d;
        p
    };
    let (p1, p2) = (
        at(Vector3::new(3e-3, 0.0, 0.0)),
        at(Vector3::new(0.0, 3e-3, 1e-3)),
    );
    let w1 = m.wrench_quasi_static(&p1, 0.0);
    let w2 = m.wrench_quasi_static(&p2, 0.0);
    let arm = |p: &Isometry3<f64>, w: &Vector6<f64>, sign: f64| {
        let f = Vector3::new(w[0], w[1], w[2]);
        let t = Vector3::new(w[3], w[4], w[5]) + sign * p.translation.vector.cross(&f);
        Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
    };
    let g1 = arm(&p1, &w1, -1.0); // top load at P1
    let g1_at_p2 = arm(&p2, &g1, 1.0);
    // torques over the length, so that they weigh like the forces
    let sc = |w: Vector6<f64>| {
        let l = 0.068;
        Vector6::new(w[0], w[1], w[2], w[3] / l, w[4] / l, w[5] / l)
    };
    let dir = sc(w2 - g1_at_p2);
    // the part of `v` not along `dir`, relative to the part along it
    let off = |v: &Vector6<f64>| {
        let c = v.dot(&dir) / dir.dot(&dir);
        ((v - dir * c).norm() / (dir * c).norm(), c)
    };
    let mut st = m.new_state();
    let dt = 1.0 / 360.0;
    m.step(&mut st, &p1, 0.0, dt);
    for _ in 0..(360 * 400) {
        m.step(&mut st, &p1, 0.0, 0.05);
    }
    m.step(&mut st, &p2, 0.0, dt);
    for _ in 0..360 {
        let w = m.step(&mut st, &p2, 0.0, dt);
        let (o, c) = off(&sc(w - w2));
        assert!(c > 0.05, "no memory: {c}");
        assert!(o < 1e-7, "relaxing the wrong quantity: {o}");
    }
    // The wrong quantity (the base wrench) would relax along w2 - w1, which
    // this test tells apart.
    let (o, _) = off(&sc(w2 - w1));
    assert!(o > 1e-4, "test cannot tell the two apart: {o}");
}

#[test]
fn twist_past_the_grid_counts_once() {
    let m = model("");
    let hi = leap_hsa::model::GRID_MAX_DEG.to_radians();
    let k_end = m.holding_torque_nm(hi) - m.holding_torque_nm(hi - 1f64.to_radians());
    for extra_deg in [5.0f64, 20.0] {
        let th = hi + extra_deg.to_radians();
        let w = m.wrench_quasi_static_near(&m.rest_pose(th, 0.0), 0.0, th);
        // on the rest path: the pre-stress of the grid's end (held beyond
        // it), holding torque grows by the end slope
        let fz0 = m.axial_prestress_n(hi);
        assert!(
            (w[2] - fz0).abs() < 1e-6,
            "{extra_deg}: Fz {} vs {fz0}",
            w[2]
        );
        let want = m.holding_torque_nm(hi) + k_end * extra_deg;
        assert!(
            (w[5] / want - 1.0).abs() < 0.02,
            "{extra_deg}: {} vs {want}",
            w[5]
        );
    }
}

#[test]
fn a_hinge_that_cannot_be_condensed_is_an_error_not_a_missing_member() {
    let mut lat = lattice_at(&spec(""), 0.0);
    let i = lat
        .members
        .iter()
        .position(|m| m.hinge.is_some())
        .expect("a hinged member");
    // a negative modulus (a sign error in a section): the hinge chain's
    // inner node cannot be condensed
    lat.members[i].section.modulus = -1e9;
    if let Some((_, h)) = lat.members[i].hinge.as_mut() {
        h.section.modulus = -1e9;
    }
    let m = lat.members[i];
    let e = frame::member_stiffness(&m, &lat.nodes[m.a], &lat.nodes[m.b]);
    assert!(e.is_err(), "a negative hinge gave a matrix");
    let bad = lat;
    assert!(frame::assemble(&bad).is_err());
}

#[test]
fn a_hand_holder_settles_the_twist_and_sits_between_free_and_clamped() {
    let m = model("");
    let k_h = leap_hsa::characterize::HAND_HOLDER_TORSION_NM_PER_RAD;
    // pulled 2 mm with a compliant hold: the top turns until the lattice's
    // axial torque balances the holder's spring
    let p = pulled(&m, 0.0, 2e-3);
    let (settled, phi) = m.settle_in_holder(&p, 0.0, 0.0, k_h, 0.0);
    let tz_top = {
        let w = m.wrench_quasi_static_near(&settled, 0.0, phi);
        // torque about the top point = base torque minus p x f (z part)
        let f = Vector3::new(w[0], w[1], w[2]);
        w[5] - settled.translation.vector.cross(&f).z
    };
    assert!(phi.abs() > 1e-4, "the top did not turn: {phi}");
    assert!(
        (tz_top + k_h * phi).abs() < 1e-6,
        "{tz_top} vs {}",
        -k_h * phi
    );
    // the spring constant in the hand lies strictly between the two limits
    let free = measure_kz(&m, 0.0, true);
    let clamped = measure_kz(&m, 0.0, false);
    let hand = leap_hsa::characterize::measure_kz_in_holder(&m, 0.0, k_h);
    assert!(hand > free && hand < clamped, "{free} < {hand} < {clamped}");
    // a softer hold moves it towards twist-free
    let soft = leap_hsa::characterize::measure_kz_in_holder(&m, 0.0, 1e-3);
    assert!(soft < hand && soft > free, "{free} < {soft} < {hand}");
}

#[test]
fn kz_rises_with_twist_like_good_et_al_with_the_twist_held() {
    // Good et al. (8 rows): 0.45 N/mm at 0 deg, 0.725 N/mm at 150 deg, the
    // twist held by the servo that applies it. Their relative trend, within 25%.
    let want = 0.725 / 0.45 - 1.0;
    let m = model("");
    let th = 150f64.to_radians();
    let clamped = measure_kz(&m, th, false) / measure_kz(&m, 0.0, false) - 1.0;
    assert!(
        (clamped / want - 1.0).abs() < 0.25,
        "twist held: {clamped} vs {want}"
    );
    let k_h = leap_hsa::characterize::HAND_HOLDER_TORSION_NM_PER_RAD;
    let k0 = leap_hsa::characterize::measure_kz_in_holder(&m, 0.0, k_h);
    let hand = leap_hsa::characterize::measure_kz_in_holder(&m, th, k_h) / k0 - 1.0;
    assert!(
        (hand / want - 1.0).abs() < 0.25,
        "in hand: {hand} vs {want}"
    );
    // no blow-up over the whole turn a hand or the wrist's servo gives: the
    // in-hand stiffness rises to 180 deg and stays below 2.5x its untwisted
    // value. Past 240 deg the lattice's buckling load falls again (the
    // struts' own modes come first), and the +-0.5 mm stroke reaches its
    // softening: the secant stiffness may dip, by a few percent at most.
    let mut top = k0;
    for d in (30..=360).step_by(30) {
        let k = leap_hsa::characterize::measure_kz_in_holder(&m, (d as f64).to_radians(), k_h);
        let floor = if d <= 180 { 0.999 } else { 0.95 };
        assert!(
            k >= top * floor && k < 2.5 * k0,
            "{d} deg: {k} after a highest {top} (k0 {k0})"
        );
        top = top.max(k);
    }
}
