//! Recordings and wrench evaluation on the real HSA model: determinism, the
//! dataset rows, the sensor noise as it reaches the 100 Hz output, and that the
//! hand never leaves the model's physical range.

use leap_hsa::{DamageState, Handedness, HsaModel, HsaSpec, Specimen};
use leap_sim::record::{hand_lattice_twist, hand_pose, trajectory_for};
use leap_sim::{
    evaluate_wrenches, record_segment, MotionConfig, RecordSpec, Resampler, SensorConfig, SimError,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn spec(damage: &str, seed: u64) -> HsaSpec {
    HsaSpec {
        specimen: Specimen::Seeded(seed),
        damage: DamageState::parse(damage).unwrap(),
        repairs: vec![],
        handedness: Handedness::CounterClockwise,
    }
}

#[test]
fn same_seed_same_rows_different_seed_different_rows() {
    let s = RecordSpec::new(spec("VC A1", 3), "hsa-test", 6.0, 42);
    let a = record_segment(&s).unwrap();
    let b = record_segment(&s).unwrap();
    assert_eq!(a.t_s, b.t_s);
    assert_eq!(a.wrenches, b.wrenches);
    assert_eq!(a.poses, b.poses);
    let c = record_segment(&RecordSpec {
        seed: 43,
        ..s.clone()
    })
    .unwrap();
    assert_eq!(c.len(), a.len());
    assert_ne!(a.wrenches, c.wrenches);
    assert_ne!(a.poses, c.poses);
}

#[test]
fn rows_follow_the_schema_and_the_hand_moves_the_hsa() {
    let s = RecordSpec::new(spec("VC B2, B C0", 5), "hsa-schema", 30.0, 1);
    let seg = record_segment(&s).unwrap();
    assert_eq!(seg.len(), 3000);
    assert_eq!(seg.specimen, "hsa-schema");
    assert_eq!(seg.damage, "VC B2, B C0");
    assert!(seg.servo_rad.is_none());
    for (k, t) in seg.t_s.iter().enumerate() {
        assert!((t - k as f64 / 100.0).abs() < 1e-12);
    }
    // The hand really loads the HSA: Fz spans newtons, z spans millimetres.
    let fz: Vec<f64> = seg.wrenches.iter().map(|w| w[2]).collect();
    let z: Vec<f64> = seg.poses.iter().map(|p| p.translation.vector.z).collect();
    let span = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(span(&fz) > 0.5, "Fz span only {} N", span(&fz));
    assert!(span(&z) > 0.003, "z span only {} m", span(&z));
    assert!(seg.wrenches.iter().flatten().all(|v| v.is_finite()));
    // and the load follows the motion: pulling the top up (z above its mean)
    // pulls the base up, pushing it down pushes the base down.
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mf, mz) = (mean(&fz), mean(&z));
    let cov: f64 = fz.iter().zip(&z).map(|(f, z)| (f - mf) * (z - mz)).sum();
    let var = |v: &[f64], m: f64| v.iter().map(|x| (x - m).powi(2)).sum::<f64>();
    let corr = cov / (var(&fz, mf) * var(&z, mz)).sqrt();
    assert!(corr > 0.7, "corr(Fz, z) = {corr}");
    // Starts at rest after the tare: near-zero load in the first 0.4 s
    // (sensor noise and drift only), against the newtons of the motion.
    let fz_max = fz.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for w in &seg.wrenches[..40] {
        assert!(
            w[2].abs() < 0.1 + 0.01 * fz_max,
            "not at rest at the start: {w:?}"
        );
    }
    // Intact label is empty; repaired links are invisible in the label.
    let mut r = s.clone();
    r.hsa = HsaSpec {
        repairs: vec!["VC B2".parse().unwrap()],
        ..r.hsa
    };
    assert_eq!(r.damage_label(), "B C0");
}

#[test]
fn sensor_noise_reaches_the_output_as_configured() {
    let base = RecordSpec {
        sensors: SensorConfig::none(),
        ..RecordSpec::new(spec("", 8), "hsa-noise", 40.0, 9)
    };
    let clean = record_segment(&base).unwrap();
    // Mocap only: the pose difference is white noise through the filter.
    let mocap = SensorConfig {
        mocap_position_sigma_m: 1e-4,
        mocap_rotation_sigma_rad: 0.1f64.to_radians(),
        ..SensorConfig::none()
    };
    let noisy = record_segment(&RecordSpec {
        sensors: mocap,
        ..base.clone()
    })
    .unwrap();
    // The physics sees the true pose: wrenches are identical.
    assert_eq!(clean.wrenches, noisy.wrenches);
    let gain = Resampler::new(1, 360.0, 100.0).white_noise_gain();
    let dx: Vec<f64> = clean
        .poses
        .iter()
        .zip(&noisy.poses)
        .map(|(a, b)| b.translation.vector.x - a.translation.vector.x)
        .collect();
    let sd = (dx.iter().map(|v| v * v).sum::<f64>() / dx.len() as f64).sqrt();
    let want = 1e-4 * gain;
    assert!((sd / want - 1.0).abs() < 0.1, "x noise {sd} vs {want}");
    // F/T white noise only: Fz difference has the filtered spread.
    let ft = SensorConfig {
        force_sigma_n: 0.04,
        ..SensorConfig::none()
    };
    let noisy = record_segment(&RecordSpec {
        sensors: ft,
        ..base.clone()
    })
    .unwrap();
    assert_eq!(clean.poses, noisy.poses);
    let d: Vec<f64> = clean
        .wrenches
        .iter()
        .zip(&noisy.wrenches)
        .map(|(a, b)| b[2] - a[2])
        .collect();
    let sd = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
    let want = 0.04 * gain;
    assert!((sd / want - 1.0).abs() < 0.1, "fz noise {sd} vs {want}");
    // Torque untouched by force noise.
    assert!(clean
        .wrenches
        .iter()
        .zip(&noisy.wrenches)
        .all(|(a, b)| a[5] == b[5]));
}

#[test]
fn every_sample_of_the_hand_motion_passes_check_pose() {
    let cfg = MotionConfig::default();
    for (damage, hand) in [
        ("", Handedness::CounterClockwise),
        ("VC C5", Handedness::CounterClockwise),
        ("B A1, VC B3, VC A7", Handedness::CounterClockwise),
        ("HC A0, HC A1", Handedness::Clockwise),
    ] {
        let hsa = HsaSpec {
            handedness: hand,
            ..spec(damage, 11)
        };
        let model = HsaModel::build(&hsa).unwrap();
        let s = RecordSpec::new(hsa, "hsa-range", 240.0, 77);
        let mut traj = trajectory_for(&s, &model, 1.0).unwrap();
        let mut max_twist = 0.0f64;
        let mut min_axial = 0.0f64;
        let mut ws: Vec<[f64; 6]> = Vec::new();
        for i in 0..(240 * 360) {
            let t = i as f64 / 360.0;
            let q = traj.coords_at(t);
            let pose = hand_pose(&model, &q, 0.0, cfg.bend_tilt_gain);
            let th = hand_lattice_twist(&model, &q);
            if let Err(e) = model.check_pose_near(&pose, 0.0, th) {
                panic!("{damage} {hand:?}: t = {t}: {e} for {q:?}");
            }
            max_twist = max_twist.max(q.twist_rad);
            min_axial = min_axial.min(q.axial_m);
            // No jumps: the recorder reads every pose on the hand's twist
            // branch, so the relaxed wrench changes smoothly between samples.
            let w = model.wrench_quasi_static_near(&pose, 0.0, th);
            ws.push([w[0], w[1], w[2], w[3], w[4], w[5]]);
        }
        // A jump to another branch would move Fz and Tz by a large share of
        // their whole range between two 360 Hz samples; the hand's speed caps
        // allow well under 1 % of it.
        for c in [2usize, 5] {
            let hi = ws.iter().map(|w| w[c]).fold(f64::MIN, f64::max);
            let lo = ws.iter().map(|w| w[c]).fold(f64::MAX, f64::min);
            for (i, pair) in ws.windows(2).enumerate() {
                let d = (pair[1][c] - pair[0][c]).abs();
                assert!(
                    d < 0.03 * (hi - lo),
                    "{damage}: component {c} jumps by {d} (range {lo}..{hi}) at t = {}",
                    i as f64 / 360.0
                );
            }
        }
        // The range test did not shrink the motion to nothing.
        assert!(max_twist > 2.0, "{damage}: twist only reached {max_twist}");
        assert!(
            min_axial < -0.008,
            "{damage}: compression only reached {min_axial}"
        );
    }
}

#[test]
fn quasi_static_evaluation_checks_every_pose() {
    let hsa = spec("VC A1", 2);
    let model = HsaModel::build(&hsa).unwrap();
    let rest = model.rest_pose(0.0, 0.0);
    let pressed = Isometry3::from_parts(
        Translation3::from(rest.translation.vector - Vector3::new(0.0, 0.0, 0.002)),
        rest.rotation,
    );
    let w = evaluate_wrenches(&hsa, &[rest, pressed], None).unwrap();
    assert!(
        w[0].iter().all(|v| v.abs() < 1e-6),
        "rest wrench {:?}",
        w[0]
    );
    // Pressing the top down 2 mm: the compressed HSA pushes its base down, by
    // no more than the lattice's buckling load nor its linear stiffness allows.
    let (p_cr, k_zz) = (model.critical_load_n(0.0), model.stiffness_at(0.0)[(2, 2)]);
    assert!(
        w[1][2] < -0.1 && -w[1][2] <= p_cr * (1.0 + 1e-9) && -w[1][2] <= 0.002 * k_zz,
        "Fz {} (buckling load {p_cr} N, linear {} N)",
        w[1][2],
        0.002 * k_zz
    );
    // Quasi-static means relaxed and memoryless: the same pose, the same wrench.
    let again = evaluate_wrenches(&hsa, &[pressed], None).unwrap();
    assert_eq!(again[0], w[1]);
    let far = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.5), UnitQuaternion::identity());
    match evaluate_wrenches(&hsa, &[rest, pressed, far], None) {
        Err(SimError::Pose { index, pose, .. }) => {
            assert_eq!(index, 2);
            assert!(pose.contains("0.5"), "{pose}");
        }
        other => panic!("expected a pose error, got {other:?}"),
    }
    assert!(matches!(
        evaluate_wrenches(&hsa, &[rest], Some(&[0.0, 0.0])),
        Err(SimError::Mismatch { .. })
    ));
    // The untwisted top pulled 5-9 mm comes as near the rest pose a full turn
    // on: the evaluation behind `leap sim wrench` refuses to guess the branch.
    let amb = (0..40)
        .map(|i| {
            let mut p = rest;
            p.translation.vector.z += 0.005 + 1e-4 * i as f64;
            p
        })
        .find(|p| model.check_pose(p, 0.0).is_err())
        .expect("some pull is ambiguous");
    let e = evaluate_wrenches(&hsa, &[rest, amb], None).unwrap_err();
    assert!(
        matches!(&e, SimError::Pose { index: 1, .. }) && e.to_string().contains("ambiguous"),
        "{e}"
    );
}

#[test]
fn bad_settings_are_rejected_with_the_field_named() {
    let s = RecordSpec::new(spec("", 1), "hsa-bad", 1.0, 1);
    for (bad, field) in [
        (
            RecordSpec {
                seconds: f64::NAN,
                ..s.clone()
            },
            "seconds",
        ),
        (
            RecordSpec {
                seconds: -1.0,
                ..s.clone()
            },
            "seconds",
        ),
        (
            RecordSpec {
                output_hz: 500.0,
                ..s.clone()
            },
            "output_hz",
        ),
        (
            RecordSpec {
                sample_hz: 0.0,
                ..s.clone()
            },
            "sample_hz",
        ),
        (
            RecordSpec {
                seconds: 0.001,
                ..s.clone()
            },
            "shorter than one output sample",
        ),
        (
            RecordSpec {
                sensors: SensorConfig {
                    force_sigma_n: -1.0,
                    ..SensorConfig::none()
                },
                ..s.clone()
            },
            "force_sigma_n",
        ),
    ] {
        let e = record_segment(&bad).unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
    }
}
