//! Pure pulls along the production model's twisted rest path, answered by the
//! production model and by the nonlinear reference (docs/twin.md section 11):
//! where the two agree (an intact or burned lattice at zero twist, the
//! small-strain limit) and where they part (a vertical cut's tension
//! stiffening, the rest path's length at large twist).

use leap_hsa::reference::ReferenceSolver;
use leap_hsa::*;

/// Fz [N] of production and reference at each extension, for one lattice and twist.
fn pull(damage: &str, twist_deg: f64, ext_mm: &[f64]) -> Vec<(f64, f64)> {
    pull_component(damage, twist_deg, ext_mm, 2)
}

/// Wrench component `c` of production and reference at each extension.
fn pull_component(damage: &str, twist_deg: f64, ext_mm: &[f64], c: usize) -> Vec<(f64, f64)> {
    let mut s = HsaSpec::intact(Specimen::Ideal);
    s.damage = DamageState::parse(damage).unwrap();
    let m = HsaModel::build(&s).unwrap();
    let mut r = ReferenceSolver::new(&s).unwrap();
    let rest = m.rest_pose(twist_deg.to_radians(), 0.0);
    ext_mm
        .iter()
        .map(|e| {
            let mut p = rest;
            p.translation.vector.z += e * 1e-3;
            let prod = m.wrench_quasi_static(&p, 0.0)[c];
            let reference = r
                .solve(&p, 0.0)
                .unwrap_or_else(|err| panic!("{damage} at {twist_deg} deg, {e} mm: {err}"))[c];
            (prod, reference)
        })
        .collect()
}

#[test]
#[ignore = "slow: 54 reference solves (about 18 s in the test profile)"]
fn pulls_along_the_rest_path_production_against_reference() {
    let ext = [0.0, 0.5, 1.0, 2.0, 4.0, 6.0];
    for damage in ["", "VC B6", "B C0"] {
        for twist in [0.0, 90.0, 180.0] {
            let f = pull(damage, twist, &ext);
            let row: Vec<String> = ext
                .iter()
                .zip(&f)
                .map(|(e, (p, r))| format!("{e} mm {p:.3}/{r:.3}"))
                .collect();
            println!(
                "{damage:6} {twist:5.0} deg (production/reference N): {}",
                row.join(", ")
            );
            // The small-strain limit: untwisted and uncut, a pull is linear and
            // both models give the same force to 1%. Cut, the production
            // model's tension stiffening keeps it within 5% untwisted (it was
            // 19% short at 6 mm without it).
            if twist == 0.0 {
                let tol = if damage.starts_with("VC") { 0.05 } else { 0.01 };
                for (e, (p, r)) in ext.iter().zip(&f).skip(1) {
                    assert!((p / r - 1.0).abs() < tol, "{damage} {e} mm: {p} vs {r}");
                }
            }
        }
    }
}

/// A vertical cut leaves members free to turn into line with a pull, so the
/// cut lattice stiffens as it is pulled and the intact one does not: the
/// production model's secant stiffness rises by the reference's measure
/// (docs/twin.md sections 12 and 13) and its force at 4 mm stays within 5%
/// of the reference's (a linear model is 14% short there).
#[test]
fn a_pulled_cut_lattice_stiffens_as_the_reference_does() {
    let cut = pull("VC B6", 0.0, &[0.5, 4.0]);
    let (p05, r05) = cut[0];
    let (p4, r4) = cut[1];
    assert!(
        (p4 / r4 - 1.0).abs() < 0.05,
        "VC B6 at 4 mm: {p4} N vs reference {r4} N"
    );
    let prod_rise = (p4 / 4.0) / (p05 / 0.5);
    let ref_rise = (r4 / 4.0) / (r05 / 0.5);
    assert!(
        ref_rise > 1.1,
        "the reference's cut lattice stiffens: {ref_rise}"
    );
    assert!(
        prod_rise > 1.0 + 0.5 * (ref_rise - 1.0),
        "production secant rise {prod_rise} against the reference's {ref_rise}"
    );
    // an intact lattice stays linear in both
    let m = HsaModel::build(&HsaSpec::intact(Specimen::Ideal)).unwrap();
    let rest = m.rest_pose(0.0, 0.0);
    let f = |e: f64| {
        let mut p = rest;
        p.translation.vector.z += e * 1e-3;
        m.wrench_quasi_static(&p, 0.0)[2] / e
    };
    let intact_rise = f(4.0) / f(0.5);
    assert!(
        (intact_rise - 1.0).abs() < 0.01,
        "intact secant rise {intact_rise}"
    );
}

/// A pull straightens the helices, so the torque a pulled lattice exerts
/// about its axis grows more slowly than the pull (the reference's intact
/// lattice gives 21.4 mN m at 4 mm untwisted where a linear coupling gives
/// 27.1): the production model's torque follows the reference within 4% at
/// 4 and 6 mm, intact and cut, untwisted and at 90 deg (docs/twin.md
/// section 13; the linear coupling is 9-46% over).
#[test]
fn a_pulled_lattice_twists_its_top_as_the_reference_does() {
    for (damage, twist) in [("", 0.0), ("", 90.0), ("VC B6", 0.0)] {
        for (e, (p, r)) in [4.0, 6.0]
            .iter()
            .zip(pull_component(damage, twist, &[4.0, 6.0], 5))
        {
            assert!(
                (p / r - 1.0).abs() < 0.04,
                "{damage:?} at {twist} deg, {e} mm: tz {p} N m vs reference {r} N m"
            );
        }
    }
}

/// The as-built lattice twisted along the rest path pulls (docs/twin.md
/// section 16): the reference, twisted there in 30 deg steps from rest,
/// carries 1.05 N at 180 deg (intact); the production model takes that
/// pre-stress from the reference, so on the rest path and 4 mm beyond it
/// (the recordings' pulled poses) the two agree on the axial force, where
/// the stress-free rebuilt lattice read 0 N on the rest path and about 1 N
/// short at the pull.
#[test]
fn a_twisted_lattice_pulls_on_its_rest_path_as_the_reference_does() {
    for damage in ["", "VC B6"] {
        let mut s = HsaSpec::intact(Specimen::Ideal);
        s.damage = DamageState::parse(damage).unwrap();
        let m = HsaModel::build(&s).unwrap();
        let mut r = ReferenceSolver::new(&s).unwrap();
        let mut reference_rest = 0.0;
        for step in 1..=6 {
            let th = (30.0 * step as f64).to_radians();
            reference_rest = r.solve(&m.rest_pose(th, 0.0), 0.0).unwrap()[2];
        }
        let th = std::f64::consts::PI;
        let rest = m.rest_pose(th, 0.0);
        let mut pulled = rest;
        pulled.translation.vector.z += 4e-3;
        let prod_rest = m.wrench_quasi_static_near(&rest, 0.0, th)[2];
        let prod_pulled = m.wrench_quasi_static_near(&pulled, 0.0, th)[2];
        let reference_pulled = r.solve(&pulled, 0.0).unwrap()[2];
        println!(
            "{damage:6} 180 deg: rest {prod_rest:.3} / {reference_rest:.3} N, 4 mm {prod_pulled:.3} / {reference_pulled:.3} N"
        );
        assert!(
            reference_rest > 0.3,
            "{damage}: the reference's pre-stress {reference_rest}"
        );
        assert!(
            (prod_rest - reference_rest).abs() < 0.02,
            "{damage}: rest {prod_rest} vs {reference_rest}"
        );
        // a cut's tension stiffening is the secant to 3 mm (section 13)
        let tol = if damage.is_empty() { 0.01 } else { 0.04 };
        assert!(
            (prod_pulled / reference_pulled - 1.0).abs() < tol,
            "{damage}: 4 mm {prod_pulled} vs {reference_pulled}"
        );
        // without the pre-stress the pull would miss by more than that
        let stress_free = prod_pulled - prod_rest;
        assert!(
            (stress_free / reference_pulled - 1.0).abs() > tol,
            "{damage}: the test cannot tell: {stress_free} vs {reference_pulled}"
        );
    }
}

/// A pulled HSA whose top the hand also moves sideways and tilts (the
/// recordings' pulled poses: 4.3 mm up, about 2 mm over, 2 deg of tilt) bends
/// as the reference's pulled lattice does (docs/twin.md section 17): the
/// bending rows take the reference's own tangent at the pull (moment error
/// 40% intact, 13% cut; side force 3% and 9%). The beam-column of a uniform
/// column that they replace missed the base moment by 157% of it (intact)
/// and, for the cut lattice, by 52%, its side force by 41%.
#[test]
fn a_pulled_lattice_bends_as_the_reference_does() {
    for (damage, tol) in [("", 0.5), ("VC B6", 0.15)] {
        let mut s = HsaSpec::intact(Specimen::Ideal);
        s.damage = DamageState::parse(damage).unwrap();
        let m = HsaModel::build(&s).unwrap();
        let mut r = ReferenceSolver::new(&s).unwrap();
        // along the twist from rest, as the reference reaches the twisted
        // lattice (section 16), then the pulled, offset, tilted pose
        for step in 1..=6 {
            r.solve(&m.rest_pose((30.0 * step as f64).to_radians(), 0.0), 0.0)
                .unwrap();
        }
        let th = std::f64::consts::PI;
        let mut pose = m.rest_pose(th, 0.0);
        pose.translation.vector += nalgebra::Vector3::new(1.8e-3, 0.1e-3, 4.3e-3);
        pose.rotation =
            nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.01, 0.032, 0.0))
                * pose.rotation;
        let prod = m.wrench_quasi_static_near(&pose, 0.0, th);
        let reference = r.solve(&pose, 0.0).unwrap();
        println!(
            "{damage:6} production {:?}\n       reference  {:?}",
            prod.as_slice(),
            reference.as_slice()
        );
        // the pull itself, and the side force of the string the pulled lattice is
        assert!((prod[2] / reference[2] - 1.0).abs() < 0.03, "{damage}: fz");
        let (fp, fr) = (prod.fixed_rows::<2>(0), reference.fixed_rows::<2>(0));
        assert!(
            (fp - fr).norm() < 0.1 * fr.norm(),
            "{damage}: side force {fp:?} vs {fr:?}"
        );
        let (mp, mr) = (prod.fixed_rows::<2>(3), reference.fixed_rows::<2>(3));
        assert!(
            (mp - mr).norm() < tol * mr.norm(),
            "{damage}: base moment {mp:?} N m vs the reference's {mr:?}"
        );
    }
}

/// A top moved sideways stretches the lattice, its top's turn held. At its
/// rest height the chord from base to top grows by about `r^2 / 2L` (20 mm
/// over 68 mm: 2.9 mm), which the reference's lattice answers with a pull of
/// 7 N and, along the leaning chord, a side force of 2.4 N; swung on the
/// circle of its chord (the chord's length held) the bent lattice is still
/// longer than its chord and pulls with 0.38 N at 10 mm (docs/twin.md
/// section 19). The production model reads the axial strain as the chord's
/// stretch plus the bent column's bowing: within 20% in the pull and in
/// the side force, intact and cut, untwisted. Read as the top's height
/// alone, the stretch was none: fz 0 N intact (0.47 N cut) at 20 mm over, a
/// 10 mm swing read as 0.7 mm of compression, fx 40% short of the swing's.
#[test]
fn a_top_moved_sideways_stretches_the_lattice_as_in_the_reference() {
    for damage in ["", "VC B6"] {
        let mut s = HsaSpec::intact(Specimen::Ideal);
        s.damage = DamageState::parse(damage).unwrap();
        let m = HsaModel::build(&s).unwrap();
        let rest = m.rest_pose(0.0, 0.0);
        let l = rest.translation.vector.z;
        for (offset_mm, swing) in [(10.0, false), (20.0, false), (10.0, true)] {
            let mut r = ReferenceSolver::new(&s).unwrap();
            let d = offset_mm * 1e-3;
            let mut pose = rest;
            pose.translation.vector.x += d;
            if swing {
                pose.translation.vector.z = (l * l - d * d).sqrt();
            }
            let p = m.wrench_quasi_static(&pose, 0.0);
            let w = r.solve(&pose, 0.0).unwrap();
            let what = if swing { "swung" } else { "over" };
            println!(
                "{damage:6} {offset_mm} mm {what}: fz {:.3} / {:.3} N, fx {:.3} / {:.3} N",
                p[2], w[2], p[0], w[0]
            );
            assert!(
                w[2] > 0.2,
                "{damage} {offset_mm} mm {what}: the reference pulls: {}",
                w[2]
            );
            for (c, name) in [(2, "fz"), (0, "fx")] {
                assert!(
                    (p[c] / w[c] - 1.0).abs() < 0.20,
                    "{damage} {offset_mm} mm {what}: {name} {} N vs reference {} N",
                    p[c],
                    w[c]
                );
            }
        }
    }
}
