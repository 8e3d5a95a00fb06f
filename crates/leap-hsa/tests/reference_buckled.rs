//! Compressions past buckling along the production model's rest path,
//! answered by the production model and by the nonlinear reference
//! (docs/twin.md sections 14 and 15): deep on the buckled branch the
//! reference's load and twist torque fall with the shortening, and the
//! production model's cap follows them through the reference's two buckled
//! points (6 and 16 mm).

use leap_hsa::reference::ReferenceSolver;
use leap_hsa::*;

/// (production, reference) base wrench at each shortening, for one lattice,
/// untwisted; the reference warm-started from one shortening to the next.
fn compress(
    damage: &str,
    shortening_mm: &[f64],
) -> Vec<(nalgebra::Vector6<f64>, nalgebra::Vector6<f64>)> {
    let mut s = HsaSpec::intact(Specimen::Ideal);
    s.damage = DamageState::parse(damage).unwrap();
    let m = HsaModel::build(&s).unwrap();
    let mut r = ReferenceSolver::new(&s).unwrap();
    let rest = m.rest_pose(0.0, 0.0);
    shortening_mm
        .iter()
        .map(|e| {
            let mut p = rest;
            p.translation.vector.z -= e * 1e-3;
            let reference = r
                .solve(&p, 0.0)
                .unwrap_or_else(|err| panic!("{damage} at {e} mm: {err}"));
            (m.wrench_quasi_static(&p, 0.0), reference)
        })
        .collect()
}

/// From 3 to 8 mm of shortening the reference's intact torque falls by 21%
/// (3.51 to 2.79 mN m) and its load by 5%; a cap that holds them (the
/// previous production model) is 34% over in torque at 8 mm. The production
/// model follows within 4% in torque and 3% in load at both depths, intact
/// and burned. Neither depth is the buckled point the model is built from
/// (6 mm), and the reference here reaches its branch by its own stepped
/// solve from rest, not from the mode.
#[test]
fn a_buckled_lattice_sheds_load_and_torque_as_the_reference_does() {
    for damage in ["", "B C0"] {
        for (e, (p, r)) in [3.0, 8.0].iter().zip(compress(damage, &[3.0, 8.0])) {
            assert_follows(damage, *e, &p, &r, 0.04 * r[5].abs());
        }
    }
}

/// Deeper, where the default motion's buckling moves go (14-20 mm), the
/// reference's intact torque goes on falling, from 2.79 mN m at 8 mm to 2.17
/// at 12 mm and 1.19 at 18 mm, while its load falls by under 1% per mm; a
/// law held beyond 8.5 mm (the previous production model) is 0.60 and 1.58
/// mN m over there. The production model, through the reference's second
/// buckled point at 16 mm (followed on from the first, not from rest), keeps
/// within 0.1 mN m of the reference's torque (3% of the cap's) and 3% of its
/// load, intact and burned; 12 and 18 mm are neither of its points.
#[test]
fn deep_in_the_buckled_range_load_and_torque_go_on_falling_as_the_reference_does() {
    let depths = [8.0, 12.0, 18.0];
    for damage in ["", "B C0"] {
        for (e, (p, r)) in depths.iter().zip(compress(damage, &depths)).skip(1) {
            assert_follows(damage, *e, &p, &r, 1e-4);
        }
    }
}

/// The production wrench `p` follows the reference's `r` at `e_mm` of
/// shortening: the twist torque within `tz_tol_nm`, the load within 3%.
fn assert_follows(
    damage: &str,
    e_mm: f64,
    p: &nalgebra::Vector6<f64>,
    r: &nalgebra::Vector6<f64>,
    tz_tol_nm: f64,
) {
    assert!(
        (p[5] - r[5]).abs() < tz_tol_nm,
        "{damage:?} at {e_mm} mm: tz {} N m vs reference {} N m",
        p[5],
        r[5]
    );
    assert!(
        (p[2] / r[2] - 1.0).abs() < 0.03,
        "{damage:?} at {e_mm} mm: fz {} N vs reference {} N",
        p[2],
        r[2]
    );
}
