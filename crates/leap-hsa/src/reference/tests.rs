use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use super::buckling::buckling_of_structure;
use super::corotational::{BeamProps, CoElement};
use super::newton::{self, NewtonOptions};
use super::structure::Structure;
use super::ReferenceSolver;
use crate::damage::{DamageCoordinate, DamageKind, DamageState, Strut};
use crate::lattice::{NodeRole, Section};
use crate::model::{condensed_at, kz_twist_free};
use crate::spec::{HsaError, HsaSpec, Specimen};
use crate::HsaModel;

fn with_damage(
    specimen: Specimen,
    kind: DamageKind,
    strut: Strut,
    level: u8,
    repair: bool,
) -> HsaSpec {
    let c = DamageCoordinate { kind, strut, level };
    let mut s = HsaSpec::intact(specimen);
    s.damage = DamageState::from_coordinates([c]).unwrap();
    if repair {
        s.repairs = vec![c];
    }
    s
}

fn specs() -> Vec<HsaSpec> {
    vec![
        HsaSpec::intact(Specimen::Ideal),
        with_damage(
            Specimen::Seeded(7),
            DamageKind::VerticalCut,
            Strut::B,
            3,
            false,
        ),
        with_damage(
            Specimen::Seeded(7),
            DamageKind::HorizontalCut,
            Strut::C,
            2,
            false,
        ),
        with_damage(Specimen::Seeded(7), DamageKind::Burn, Strut::A, 1, false),
        with_damage(
            Specimen::Seeded(7),
            DamageKind::VerticalCut,
            Strut::B,
            3,
            true,
        ),
    ]
}

#[test]
fn at_small_displacement_the_reference_condenses_to_frame_rs() {
    for spec in specs() {
        let dev = crate::lattice::Deviations::of(spec.specimen);
        let (kf, _) = condensed_at(&spec, &dev, 0.0, &crate::lattice::Params::default()).unwrap();
        for segs in [1, 2] {
            let r = ReferenceSolver::with(
                &spec,
                &crate::lattice::Params::default(),
                &super::structure::StructureOptions {
                    segments_per_link: segs,
                },
            )
            .unwrap();
            let kr = r.condensed_stiffness_at_rest().unwrap();
            for i in 0..6 {
                for j in 0..6 {
                    let scale = (kf[(i, i)] * kf[(j, j)]).sqrt();
                    let e = (kr[(i, j)] - kf[(i, j)]).abs() / scale;
                    assert!(
                        e < 1e-6,
                        "{} ({segs} segments): K[{i}][{j}] {} vs frame.rs {} (relative {e:e})",
                        spec.damage,
                        kr[(i, j)],
                        kf[(i, j)]
                    );
                }
            }
            // the near-mechanism's twist-free axial stiffness (a cancellation)
            let (a, b) = (kz_twist_free(&kr), kz_twist_free(&kf));
            assert!(
                (a - b).abs() < 1e-6 * b,
                "{}: twist-free kz {a} vs {b}",
                spec.damage
            );
        }
    }
}

/// Tip of an inextensible cantilever under a tip load perpendicular to it
/// (the elastica): shooting on the clamped end's curvature, RK4 in arc length.
fn elastica_tip(alpha: f64) -> (f64, f64) {
    // theta'' = -alpha cos(theta) (s in units of L), theta(0) = 0, theta'(1) = 0
    let shoot = |k0: f64| -> (f64, f64, f64) {
        let n = 4000;
        let h = 1.0 / n as f64;
        let (mut th, mut k, mut x, mut y) = (0.0f64, k0, 0.0f64, 0.0f64);
        let f = |th: f64, k: f64| (k, -alpha * th.cos(), th.cos(), th.sin());
        for _ in 0..n {
            let a = f(th, k);
            let b = f(th + 0.5 * h * a.0, k + 0.5 * h * a.1);
            let c = f(th + 0.5 * h * b.0, k + 0.5 * h * b.1);
            let d = f(th + h * c.0, k + h * c.1);
            th += h / 6.0 * (a.0 + 2.0 * b.0 + 2.0 * c.0 + d.0);
            k += h / 6.0 * (a.1 + 2.0 * b.1 + 2.0 * c.1 + d.1);
            x += h / 6.0 * (a.2 + 2.0 * b.2 + 2.0 * c.2 + d.2);
            y += h / 6.0 * (a.3 + 2.0 * b.3 + 2.0 * c.3 + d.3);
        }
        (k, x, y)
    };
    let (mut lo, mut hi) = (0.0, alpha);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if shoot(mid).0 > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let (_, x, y) = shoot(0.5 * (lo + hi));
    (x, y)
}

fn column(n: usize, length: f64, sec: &Section, top_clamped: bool) -> Structure {
    let x0: Vec<Vector3<f64>> = (0..=n)
        .map(|i| Vector3::new(0.0, 0.0, length * i as f64 / n as f64))
        .collect();
    let mut roles = vec![NodeRole::Interior; n + 1];
    roles[0] = NodeRole::Base;
    if top_clamped {
        roles[n] = NodeRole::Top;
    }
    // local y along global x, z = x cross y = -global y ... any right-handed frame
    let e0 = Matrix3::from_columns(&[Vector3::z(), Vector3::x(), Vector3::y()]);
    let elements = (0..n)
        .map(|i| CoElement {
            a: i,
            b: i + 1,
            l0: length / n as f64,
            e0,
            props: BeamProps::of(sec),
        })
        .collect();
    let order: Vec<usize> = (0..=n).collect();
    Structure::new(x0, &roles, elements, Vector3::new(0.0, 0.0, length), &order)
}

#[test]
fn a_cantilever_under_a_large_tip_load_follows_the_elastica() {
    let sec = Section {
        depth: 1.0e-3,
        width: 2.0e-3,
        modulus: 3.0e7,
    };
    let length = 0.05;
    let n = 20;
    let mut st = column(n, length, &sec, false);
    let props = BeamProps::of(&sec);
    // load along x: bends about y, rigidity EI_y (local y = global x -> deflection along local y bends about z)
    let ei = props.ei_z;
    for alpha in [1.0, 3.0] {
        let p = alpha * ei / (length * length);
        st.loads = vec![(n, [p, 0.0, 0.0, 0.0, 0.0, 0.0])];
        let mut s = st.rest_state();
        let top = s.top;
        let opts = NewtonOptions {
            first_step: 0.1,
            ..NewtonOptions::default()
        };
        newton::solve_to(&st, &mut s, &top, 1.0, &opts).unwrap();
        let tip = s.x[n];
        let (x, y) = elastica_tip(alpha);
        // elastica: x along the original axis (z here), y the deflection
        let (ax, ay) = (tip.z / length, tip.x / length);
        assert!(
            (ax - x).abs() < 2e-3 && (ay - y).abs() < 2e-3,
            "alpha {alpha}: tip ({ax:.5}, {ay:.5}) L, elastica ({x:.5}, {y:.5}) L"
        );
    }
}

#[test]
fn a_clamped_column_buckles_at_the_euler_load() {
    let sec = Section {
        depth: 1.0e-3,
        width: 1.5e-3,
        modulus: 3.0e7,
    };
    let length = 0.04;
    let props = BeamProps::of(&sec);
    let euler = 4.0 * std::f64::consts::PI.powi(2) * props.ei_z.min(props.ei_y) / (length * length);
    let b = buckling_of_structure(&column(8, length, &sec, true)).unwrap();
    let e = b.critical_load_n / euler - 1.0;
    assert!(
        e.abs() < 5e-3,
        "P_cr {} vs Euler {euler} ({e:+e})",
        b.critical_load_n
    );
}

#[test]
fn the_lanczos_buckling_load_is_the_dense_eigenproblems() {
    // intact, cut, burned and repaired lattices, untwisted and twisted: the
    // sparse iteration must find the same weakest mode as the full spectrum
    for (spec, twist_deg) in specs().into_iter().zip([0.0, 150.0, -60.0, 300.0, 90.0]) {
        let dev = crate::lattice::Deviations::of(spec.specimen);
        let lat = crate::lattice::build_lattice(
            &spec,
            &dev,
            f64::to_radians(twist_deg) * spec.handedness.sign(),
            &crate::lattice::Params::default(),
        );
        let st = Structure::of_lattice(&lat, &Default::default());
        let sparse = buckling_of_structure(&st).unwrap();
        let dense = super::buckling::buckling_dense_of(&st).unwrap();
        let e = sparse.critical_load_n / dense.critical_load_n - 1.0;
        assert!(
            e.abs() < 1e-7,
            "{} at {twist_deg} deg: Lanczos {} N, dense {} N",
            spec.damage,
            sparse.critical_load_n,
            dense.critical_load_n
        );
    }
}

#[test]
fn small_motions_give_the_production_models_wrench() {
    for spec in specs().into_iter().take(2) {
        let model = HsaModel::build(&spec).unwrap();
        let mut r = ReferenceSolver::new(&spec).unwrap();
        let rest = model.rest_pose(0.0, 0.0);
        let moved = Isometry3::from_parts(
            Translation3::from(rest.translation.vector + Vector3::new(2e-6, -1e-6, 3e-6)),
            UnitQuaternion::from_scaled_axis(Vector3::new(1e-5, 2e-5, -3e-5)) * rest.rotation,
        );
        let wp = model.wrench_quasi_static_near(&moved, 0.0, 0.0);
        let wr = r.solve(&moved, 0.0).unwrap();
        for c in 0..6 {
            let scale = wp.iter().take(3).map(|v| v.abs()).fold(0.0, f64::max)
                * if c < 3 { 1.0 } else { 0.01 };
            assert!(
                (wp[c] - wr[c]).abs() < 1e-3 * scale,
                "{}: component {c}: production {} reference {}",
                spec.damage,
                wp[c],
                wr[c]
            );
        }
    }
}

#[test]
fn warm_starts_along_a_path_reach_the_same_equilibrium_as_one_solve() {
    let spec = HsaSpec::intact(Specimen::Ideal);
    let mut a = ReferenceSolver::new(&spec).unwrap();
    let mut b = ReferenceSolver::new(&spec).unwrap();
    let rest = a.rest_pose();
    let target = |f: f64| {
        Isometry3::from_parts(
            Translation3::from(rest.translation.vector + Vector3::new(1.5e-3, 0.0, -2e-3) * f),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4 * f) * rest.rotation,
        )
    };
    for i in 1..=5 {
        a.solve(&target(i as f64 / 5.0), 0.0).unwrap();
    }
    let wa = a.solve(&target(1.0), 0.0).unwrap();
    let wb = b.solve(&target(1.0), 0.0).unwrap();
    assert!((wa - wb).norm() < 1e-6 * wb.norm(), "{wa} vs {wb}");
    assert!(wb[2].abs() > 0.1, "the pose loads the lattice: {wb}");
}

#[test]
fn a_solve_that_cannot_converge_is_an_error_and_keeps_the_last_equilibrium() {
    let spec = HsaSpec::intact(Specimen::Ideal);
    let mut r = ReferenceSolver::new(&spec).unwrap();
    r.options.max_iterations = 0;
    let rest = r.rest_pose();
    let pushed = Isometry3::from_parts(
        Translation3::from(rest.translation.vector + Vector3::new(0.0, 0.0, -1e-3)),
        rest.rotation,
    );
    let e = r.solve(&pushed, 0.0).unwrap_err();
    assert!(matches!(e, HsaError::NoEquilibrium { .. }), "{e}");
    r.options.max_iterations = 16;
    let w = r.solve(&rest, 0.0).unwrap();
    assert!(w.norm() < 1e-6, "back at rest: {w}");
    let bad = Isometry3::translation(f64::NAN, 0.0, 0.07);
    assert!(matches!(
        r.solve(&bad, 0.0),
        Err(HsaError::NonFinite { .. })
    ));
}

#[test]
fn a_perfect_column_compressed_past_its_euler_load_leaves_the_straight_path() {
    // Newton alone would follow the straight, unstable path of a perfect
    // column (force growing with the shortening, negative pivots); the
    // branch switch must find the buckled one, whose force stays at the
    // Euler load (a clamped elastica rises by well under 1% this far past it).
    let sec = Section {
        depth: 1.0e-3,
        width: 1.5e-3,
        modulus: 3.0e7,
    };
    let length = 0.04;
    let st = column(8, length, &sec, true);
    let b = buckling_of_structure(&st).unwrap();
    let mut s = st.rest_state();
    let opts = NewtonOptions {
        first_step: 0.25,
        ..NewtonOptions::default()
    };
    for f in [0.5, 0.9, 1.1, 1.5, 2.0, 3.0] {
        let top = Isometry3::translation(0.0, 0.0, length - f * b.critical_shortening_m);
        let stats = newton::solve_to(&st, &mut s, &top, 1.0, &opts).unwrap();
        assert_eq!(newton::negative_pivots(&st, &s), Ok(0), "f = {f}");
        assert_eq!(stats.negative_pivots, 0);
        let fz = -newton::assemble(&st, &s, false, false).base_wrench[2];
        let expected = f.min(1.0) * b.critical_load_n;
        assert!(
            (fz - expected).abs() < 0.01 * b.critical_load_n,
            "shortening {f} x critical: axial force {fz} N, expected {expected} N"
        );
        let lateral = s.x[4].xy().norm();
        if f > 1.0 {
            assert!(
                lateral > 1e-2 * length * (f - 1.0).sqrt(),
                "f = {f}: mid-height moved {lateral} m"
            );
        } else {
            assert!(
                lateral < 1e-9,
                "f = {f}: mid-height moved {lateral} m before buckling"
            );
        }
    }
}

#[test]
fn an_intact_hsa_compressed_past_its_buckling_load_carries_about_that_load() {
    // The ideal specimen is symmetric, so only the branch switch takes it
    // off its straight path; then its axial force must sit near the
    // eigenproblem's buckling load, not grow with the shortening.
    let spec = HsaSpec::intact(Specimen::Ideal);
    let mut r = ReferenceSolver::new(&spec).unwrap();
    let p_cr = r.buckling().unwrap().critical_load_n;
    let rest = r.rest_pose();
    for dz in [0.25e-3, 1e-3, 2e-3, 4e-3] {
        let pose = Isometry3::from_parts(
            Translation3::from(rest.translation.vector - Vector3::new(0.0, 0.0, dz)),
            rest.rotation,
        );
        let fz = -r.solve(&pose, 0.0).unwrap()[2];
        assert_eq!(
            newton::negative_pivots(&r.structure, &r.state),
            Ok(0),
            "dz {dz}: unstable"
        );
        if dz < 0.5e-3 {
            assert!(
                fz < 0.9 * p_cr,
                "dz {dz}: {fz} N before buckling (P_cr {p_cr} N)"
            );
        } else {
            assert!(
                fz > 0.85 * p_cr && fz < 1.05 * p_cr,
                "dz {dz}: axial force {fz} N against a buckling load of {p_cr} N"
            );
        }
    }
}

#[test]
fn the_axial_load_moves_the_top_sideways_as_in_the_reference() {
    // The production model's chord law (beam-column increments) against the
    // reference: top moved 1 mm sideways, its tilt held, while pulled 1 mm
    // (about 2.7 N: a taut string pulls the top back) and pushed 0.35 mm
    // (about 1 N, two thirds of the buckling load: the column pushes the top
    // further out, P-delta). Measured 2026-12-17: pulled, production
    // 0.0572 N, reference 0.0545 N; pushed, -0.0062 N and -0.0119 N (before
    // the chord law: 0.011 N pulled, about +0.006 N pushed). Pulled, the
    // bending is now the reference's own tangent at the pull (docs/twin.md
    // section 17), whose side stiffness is the same string's.
    let spec = HsaSpec::intact(Specimen::Seeded(3));
    let model = HsaModel::build(&spec).unwrap();
    let rest = model.rest_pose(0.0, 0.0);
    let at = |dx: f64, dz: f64| {
        Isometry3::from_parts(
            Translation3::from(rest.translation.vector + Vector3::new(dx, 0.0, dz)),
            rest.rotation,
        )
    };
    for (dz, rel_tol) in [(1e-3, 0.15), (-0.35e-3, f64::NAN)] {
        let mut r = ReferenceSolver::new(&spec).unwrap();
        r.solve(&at(0.0, dz), 0.0).unwrap();
        let fr = r.solve(&at(1e-3, dz), 0.0).unwrap()[0];
        let fp = model.wrench_quasi_static_near(&at(1e-3, dz), 0.0, 0.0)[0];
        if dz > 0.0 {
            assert!(
                (fp / fr - 1.0).abs() < rel_tol,
                "pulled {dz} m: production fx {fp} N, reference {fr} N"
            );
        } else {
            assert!(
                fr < 0.0 && fp < 0.0 && fp.abs() > 0.3 * fr.abs() && fp.abs() < 3.0 * fr.abs(),
                "pushed {dz} m: production fx {fp} N, reference {fr} N"
            );
        }
    }
}
