//! The simulated wrist: the servo-twist convention shared with LEAP, the
//! statics' balance (a physics bound that fails if a frame or sign is
//! wrong), non-convergence reported, recordings deterministic and balanced.

// Six actuators, six wrench components: index loops read clearest.
#![allow(clippy::needless_range_loop)]

use leap_hsa::{DamageState, HsaModel, HsaSpec, Specimen};
use leap_mechanism::{apply_increment, transport_wrench, Mechanism};
use leap_sim::wrist::{
    record_wrist, slot_handedness, Payload, WristModel, WristRecordSpec, WristSensorConfig,
    WristSpec,
};
use leap_sim::SimError;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

fn damaged_wrist() -> WristSpec {
    let m = Mechanism::paper_wrist();
    let mut spec = WristSpec::intact(m, &[11, 12, 13, 14, 15, 16]).unwrap();
    spec.hsas[1].damage = DamageState::parse("VC A1").unwrap();
    spec.hsas[3].damage = DamageState::parse("B C2").unwrap();
    spec.hsas[4].damage = DamageState::parse("VC B3").unwrap();
    spec.hsas[4].repairs = DamageState::parse("VC B3").unwrap().coordinates().to_vec();
    spec
}

fn close(a: &[f64; 6], b: &[f64; 6], force_tol: f64, torque_tol: f64) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= force_tol)
        && (3..6).all(|k| (a[k] - b[k]).abs() <= torque_tol)
}

#[test]
fn twin_servo_twist_is_the_lattice_twist() {
    // wrench(T, s) == Rz(s) . wrench(Rz(-s) T, 0): the LEAP input of a wrist
    // HSA is its top in the servo-turned base frame, with no servo input.
    let m = Mechanism::paper_wrist();
    let spec = HsaSpec {
        handedness: slot_handedness(&m, 0),
        ..HsaSpec::intact(Specimen::Seeded(5))
    };
    let hsa = HsaModel::build(&spec).unwrap();
    for (k, s) in [-1.2f64, -0.4, 0.0, 0.7, 1.5].into_iter().enumerate() {
        let t = Isometry3::from_parts(
            Translation3::new(0.001 * k as f64, -0.0015, 0.069 + 0.0005 * k as f64),
            UnitQuaternion::from_euler_angles(0.02, -0.03 * k as f64, 0.3 - 0.2 * k as f64),
        );
        let direct = hsa.wrench_quasi_static(&t, s);
        let turned = Isometry3::rotation(Vector3::z() * s);
        let lat = hsa.wrench_quasi_static(&(turned.inverse() * t), 0.0);
        let back = transport_wrench(&turned, &[lat[0], lat[1], lat[2], lat[3], lat[4], lat[5]]);
        let d: Vec<f64> = (0..6).map(|i| direct[i]).collect();
        for i in 0..6 {
            assert!(
                (d[i] - back[i]).abs() < 1e-9 * (1.0 + d[i].abs()),
                "servo {s}: {d:?} vs {back:?}"
            );
        }
    }
}

#[test]
fn equilibrium_balances_weight_payload_and_external_load() {
    let mut spec = damaged_wrist();
    spec.payload = Some(Payload {
        mass_kg: 0.05,
        com_in_platform_m: Vector3::new(0.01, -0.005, 0.02),
    });
    let wrist = WristModel::build(&spec).unwrap();
    let m = wrist.mechanism().clone();
    let servo = m
        .inverse_kinematics_rigid(&apply_increment(
            &m.rest_platform_pose(),
            &Vector6::new(0.002, -0.001, 0.001, 0.0, 0.02, 0.03),
        ))
        .unwrap();
    // (with 0.4 N sideways and 1 N down the wrist folds: its HSAs' top
    // offsets stretch their chords, the stretched ones pull the platform
    // down and the pushed ones reach their buckling load; docs/twin.md
    // section 19)
    let external = [0.2, -0.15, -0.5, 0.005, -0.0025, 0.01];
    let eq = wrist.equilibrium(&servo, &|_| external, None).unwrap();
    assert!(eq.iterations > 0);
    // Residual small.
    assert!(
        close(&eq.residual, &[0.0; 6], 1e-6, 5e-8),
        "{:?}",
        eq.residual
    );
    // Base F/T = weight of platform + payload + external, about the base origin.
    let g = wrist.gravity_wrench(&eq.t_base_platform, &spec.gravity_in_base_mps2);
    let p = eq.t_base_platform.translation.vector;
    let f = Vector3::new(external[0], external[1], external[2]);
    let tau = Vector3::new(external[3], external[4], external[5]) + p.cross(&f);
    let expect = [
        g[0] + f.x,
        g[1] + f.y,
        g[2] + f.z,
        g[3] + tau.x,
        g[4] + tau.y,
        g[5] + tau.z,
    ];
    assert!(
        close(&eq.base_wrench, &expect, 1e-5, 1e-6),
        "{:?} vs {expect:?}",
        eq.base_wrench
    );
    // Total weight is what the sensor sees along gravity.
    let weight = (0.06 + 0.05) * 9.80665;
    assert!((eq.base_wrench[2] - (f.z - weight)).abs() < 1e-5);
    // Per-actuator wrenches carried to the base frame sum to the base wrench.
    let mut sum = [0.0; 6];
    for i in 0..6 {
        let w = transport_wrench(&m.t_base_actuator(i, servo[i]), &eq.actuator_wrenches[i]);
        for k in 0..6 {
            sum[k] += w[k];
        }
    }
    assert!(close(&sum, &eq.base_wrench, 1e-9, 1e-10));
    // The load moved the platform away from the rigid pose, by a plausible
    // amount: less than the wrist's 17 mm range of motion in x (measured
    // 2026-12-25: 1.4 mm).
    let rigid = m.forward_kinematics_rigid(&servo).unwrap();
    let sag = (eq.t_base_platform.translation.vector - rigid.translation.vector).norm();
    assert!(sag > 1e-5 && sag < 0.015, "deflection {sag} m");
}

#[test]
fn pose_dependent_contact_reaches_balance() {
    // A stiff spring floor pushing up on the platform when it goes below a
    // height: the equilibrium must sit on the spring with matching force.
    let wrist = WristModel::build(&damaged_wrist()).unwrap();
    // The floor 0.2 mm above where the 2 N push alone would leave the platform,
    // so that it must carry part of the push.
    let free = wrist
        .equilibrium(&[0.0; 6], &|_| [0.0, 0.0, -2.0, 0.0, 0.0, 0.0], None)
        .unwrap();
    let floor = free.t_base_platform.translation.vector.z + 0.0002;
    let k = 2000.0;
    let contact = move |t: &Isometry3<f64>| {
        let pen = (floor - t.translation.vector.z).max(0.0);
        [0.0, 0.0, k * pen - 2.0, 0.0, 0.0, 0.0]
    };
    let eq = wrist.equilibrium(&[0.0; 6], &contact, None).unwrap();
    let pen = (floor - eq.t_base_platform.translation.vector.z).max(0.0);
    let applied_fz = k * pen - 2.0;
    let weight = 0.06 * 9.80665;
    assert!((eq.base_wrench[2] - (applied_fz - weight)).abs() < 1e-5);
    // the floor really carries part of the load (else the balance above is
    // the free wrist's and says nothing of the contact)
    assert!(
        pen > 1e-5 && k * pen < 2.0 + weight,
        "penetration {pen} m, floor force {} N",
        k * pen
    );
}

#[test]
fn overload_is_reported_not_solved() {
    let wrist = WristModel::build(&damaged_wrist()).unwrap();
    let crush = [0.0, 0.0, -500.0, 0.0, 0.0, 0.0];
    match wrist.equilibrium(&[0.0; 6], &|_| crush, None) {
        Err(SimError::Statics { message }) => assert!(!message.is_empty()),
        other => panic!("a 500 N push must not give an equilibrium: {other:?}"),
    }
    // Bad servo input.
    assert!(wrist.equilibrium(&[0.0; 5], &|_| [0.0; 6], None).is_err());
    assert!(wrist.equilibrium(&[9.0; 6], &|_| [0.0; 6], None).is_err());
}

#[test]
fn handedness_mismatch_is_refused() {
    let mut spec = damaged_wrist();
    spec.hsas[2].handedness = leap_hsa::Handedness::CounterClockwise;
    assert!(matches!(
        WristModel::build(&spec),
        Err(SimError::InvalidSpec { .. })
    ));
}

#[test]
fn recordings_are_deterministic_and_balanced() {
    let mut spec = WristRecordSpec::new(damaged_wrist(), 3.0, 7);
    spec.arm_tilt_max_rad = 0.3;
    let a = record_wrist(&spec).unwrap();
    let b = record_wrist(&spec).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.len(), 300);
    let m = Mechanism::paper_wrist();
    let wrist = WristModel::build(&spec.wrist).unwrap();
    let mut loaded = 0;
    for k in 0..a.len() {
        // truth: base wrench = gravity + applied hand load
        let t = &a.t_base_platform_true[k];
        let g = Vector3::from(a.gravity_in_base_mps2[k]);
        let gw = wrist.gravity_wrench(t, &g);
        let e = a.external_wrench_true[k];
        let f = Vector3::new(e[0], e[1], e[2]);
        let tau = Vector3::new(e[3], e[4], e[5]) + t.translation.vector.cross(&f);
        let expect = [
            gw[0] + f.x,
            gw[1] + f.y,
            gw[2] + f.z,
            gw[3] + tau.x,
            gw[4] + tau.y,
            gw[5] + tau.z,
        ];
        assert!(
            close(&a.base_wrench_true[k], &expect, 1e-5, 1e-6),
            "sample {k}"
        );
        if f.norm() > 0.2 {
            loaded += 1;
        }
    }
    assert!(loaded > 30, "hand loads present in {loaded} samples");
    // measured differs from truth by sensor noise of the stated size
    let dz: Vec<f64> = (0..a.len())
        .map(|k| {
            a.t_base_platform_measured[k].translation.vector.z
                - a.t_base_platform_true[k].translation.vector.z
        })
        .collect();
    let rms = (dz.iter().map(|d| d * d).sum::<f64>() / dz.len() as f64).sqrt();
    assert!(rms > 1e-4 && rms < 1e-3, "camera z noise rms {rms}");
    // servos never exceed the speed limit
    let step = m.servo_speed_rad_s() / 100.0 + 1e-12;
    for k in 1..a.len() {
        for i in 0..6 {
            assert!((a.servo_true_rad[k][i] - a.servo_true_rad[k - 1][i]).abs() <= step);
        }
    }
    // per-HSA inputs are derived from the measured channels
    let inputs = a.actuator_inputs_measured(&m);
    assert_eq!(inputs.len(), 6);
    assert_eq!(inputs[0].len(), a.len());
    // a different seed gives a different recording
    let mut other = spec.clone();
    other.seed = 8;
    other.sensors = WristSensorConfig::none();
    let c = record_wrist(&other).unwrap();
    assert_ne!(c.t_base_platform_true, a.t_base_platform_true);
}

#[test]
fn the_range_of_motion_stops_where_the_wrist_can_no_longer_stand() {
    // Unloaded, the wrist stands at every end of the rigid IK's range (since
    // the HSAs' axial strain is their chord's stretch, docs/twin.md section
    // 19; on earlier twins one or two ends folded). Where an end folds the range of motion must report how far
    // the wrist does get, not fail: a 0.3 kg payload makes ends fold.
    let spec = WristSpec::intact(Mechanism::paper_wrist(), &[1, 2, 3, 4, 5, 6]).unwrap();
    let r = leap_sim::wrist::range_of_motion(&spec).unwrap();
    let (sim, rigid) = (r.simulated.as_array(), r.rigid.as_array());
    for k in 0..6 {
        assert!(
            sim[k].is_finite() && sim[k] > 0.0,
            "axis {k}: simulated stroke {} (rigid {})",
            sim[k],
            rigid[k]
        );
    }
    // The HSAs resist the servos, so the compliant wrist mostly gets less far
    // than the rigid kinematics (the platform's weight adds a little along z).
    // Measured 2026-12-25: 0.72, 0.79, 1.07, 0.89, 0.90, 0.62 of rigid.
    for k in 0..6 {
        let ratio = sim[k] / rigid[k];
        assert!((0.3..1.2).contains(&ratio), "axis {k}: {ratio} of rigid");
    }
    // The translations are the paper's measured strokes (15.5, 15, 7.5 mm)
    // within 20% (simulated 17.2, 17.3, 8.0 mm); the rotations are not (see
    // docs/wrist-mechanics.md).
    let paper = leap_mechanism::RangeOfMotion::paper().as_array();
    for k in 0..3 {
        assert!(
            (sim[k] / paper[k] - 1.0).abs() < 0.2,
            "axis {k}: {} m against the paper's {}",
            sim[k],
            paper[k]
        );
    }
    let mut heavy = spec.clone();
    heavy.payload = Some(Payload {
        mass_kg: 0.3,
        com_in_platform_m: Vector3::new(0.0, 0.0, 0.03),
    });
    let h = leap_sim::wrist::range_of_motion(&heavy).unwrap();
    // measured 2026-12-25: X, Y, roll and pitch fold at both ends
    assert!(
        h.statics_limited.iter().flatten().any(|&b| b),
        "no end folds with 0.3 kg: {:?}",
        h.statics_limited
    );
    // (a loaded wrist near its limit also tips: the strokes are where the
    // platform went, not how far it can reach, so only their being numbers
    // is checked)
    for (k, v) in h.simulated.as_array().iter().enumerate() {
        assert!(v.is_finite(), "axis {k} with 0.3 kg: {v}");
    }
}

/// The wrist's HSAs against their nonlinear references (`leap sim wrist-rom
/// --reference-seconds`): the pooled error is the six HSAs' poses together,
/// the platform's imbalance is the six references' sum against the load the
/// production HSAs carry there, and where the platform rests upright at the
/// start (servos at 0, each HSA carrying a sixth of the weight and the hand
/// load, leaning under 2 mm) the two models agree axially; the wrist's
/// leaning, compressed HSAs are where they part (docs/twin.md section 22).
#[test]
fn the_wrist_reference_check_pools_six_hsas_and_agrees_at_the_upright_start() {
    let m = Mechanism::paper_wrist();
    let spec = WristSpec::intact(m.clone(), &[11, 12, 13, 14, 15, 16]).unwrap();
    let cfg = leap_sim::wrist::WristCheckConfig {
        seconds: 3.0,
        pose_hz: 5.0,
        seed: 0,
        per_pose: true,
    };
    let c = leap_sim::wrist::check_wrist(&spec, &cfg, &leap_sim::NoProgress).unwrap();
    assert_eq!(c.per_hsa.len(), 6);
    let (mut se, mut sr) = ([0.0; 6], [0.0; 6]);
    for h in &c.per_hsa {
        // 300 samples at 100 Hz, every 20th
        assert_eq!(h.poses + h.failed_poses.len(), 15, "{}", h.case);
        assert_eq!(h.per_pose.len(), h.poses);
        for q in &h.per_pose {
            for k in 0..6 {
                se[k] += (q.production[k] - q.reference[k]).powi(2);
                sr[k] += q.reference[k].powi(2);
            }
        }
        // the first pose: upright, unbuckled, the two agree on the axial force
        let q0 = &h.per_pose[0];
        assert_eq!(q0.index, 0);
        assert!(q0.position_m[0].hypot(q0.position_m[1]) < 2e-3, "{q0:?}");
        assert!(q0.shortening_m < h.critical_shortening_m, "{q0:?}");
        // (measured 2026-12-25: within 0.018 N, 2-16%, of loads of 0.05-0.35 N)
        let d = (q0.production[2] - q0.reference[2]).abs();
        assert!(
            d <= 0.08 * q0.reference[2].abs() + 0.01,
            "{}: fz {} vs {} at the start",
            h.case,
            q0.production[2],
            q0.reference[2]
        );
    }
    for k in 0..6 {
        let pooled = (se[k] / sr[k]).sqrt();
        assert!(
            (pooled - c.pooled_relative_rms_error[k]).abs() <= 1e-12 * pooled.max(1.0),
            "component {k}: {pooled} from the poses, {} pooled",
            c.pooled_relative_rms_error[k]
        );
    }
    // The platform's load is its weight plus the hand's: the six production
    // HSAs carry it at the recorded equilibrium, so its fz is at least the
    // platform's weight on average.
    let weight = m.platform_mass_kg() * leap_sim::wrist::STANDARD_GRAVITY_MPS2;
    assert!(c.platform_poses > 0);
    assert!(c.platform_load_rms[2] >= 0.5 * weight, "{c:?}");
    assert!(
        c.platform_imbalance_rms.iter().all(|v| v.is_finite()),
        "{c:?}"
    );
}

/// The unloaded wrist at rest balanced on six nonlinear reference HSAs (the
/// reference wrist) stands where the production statics put it: measured
/// 2026-12-25 on these specimens 0.005 mm and 0.28 mrad apart from the rest
/// pose, 0.026 mm and 0.58 mrad on the default ones. The references' own
/// wrenches, carried to the base, balance the platform's weight (an
/// independent check of the Newton solve).
#[test]
fn the_reference_wrist_stands_where_the_production_wrist_does_at_rest() {
    let m = Mechanism::paper_wrist();
    let spec = WristSpec::intact(m.clone(), &[11, 12, 13, 14, 15, 16]).unwrap();
    let model = WristModel::build(&spec).unwrap();
    let rest = leap_sim::wrist::rest_equilibria(&model).unwrap();
    let p = rest.production.as_ref().unwrap();
    let r = rest.reference.as_ref().unwrap();
    let dp = rest.position_difference_m.unwrap();
    let dr = rest.rotation_difference_rad.unwrap();
    assert!(dp < 2e-4 && dr < 3e-3, "{dp} m, {dr} rad apart");
    assert!(
        (r.t_base_platform.translation.vector - p.translation.vector).norm() == dp,
        "{rest:?}"
    );
    let g = model.gravity_wrench(&r.t_base_platform, &spec.gravity_in_base_mps2);
    let mut sum = [0.0; 6];
    for (i, w) in r.hsa_wrenches.iter().enumerate() {
        let wb = transport_wrench(&m.t_base_mount(i), w);
        for k in 0..6 {
            sum[k] += wb[k];
        }
    }
    assert!(close(&sum, &g, 2e-5, 1e-6), "{sum:?} vs the weight {g:?}");
    // the platform hangs on them: the weight pulls down by about 0.75 N
    assert!(g[2] < -0.5, "{g:?}");
}

/// The wrist under a growing load on both models: the rest step is the rest
/// check's, both platforms sink as the load grows, and each stops where its
/// statics no longer stand. A 0.3 kg payload on the intact wrist folds the
/// reference wrist (measured 2026-12-25: it stands to 82-85% of it in 40 steps, the
/// production wrist to all of it; docs/twin.md section 23).
#[test]
fn the_load_ramp_starts_at_rest_and_stops_each_wrist_where_it_folds() {
    let spec = WristSpec::intact(Mechanism::paper_wrist(), &[1, 2, 3, 4, 5, 6]).unwrap();
    let model = WristModel::build(&spec).unwrap();
    let cfg = leap_sim::wrist::LoadRampConfig {
        external: [0.0, 0.0, -9.80665 * 0.3, 0.0, 0.0, 0.0],
        steps: 4,
    };
    let r = leap_sim::wrist::load_ramp(&model, &cfg, &leap_sim::NoProgress).unwrap();
    let rest = leap_sim::wrist::rest_equilibria(&model).unwrap();
    let p0 = r.steps[0].production.unwrap();
    assert_eq!(p0, rest.production.unwrap());
    let r0 = r.steps[0].reference.unwrap();
    let rr = rest.reference.unwrap().t_base_platform;
    assert!((r0.translation.vector - rr.translation.vector).norm() < 1e-9);
    // while each stands, its platform sinks under the growing load
    for who in [0, 1] {
        let z: Vec<f64> = r
            .steps
            .iter()
            .filter_map(|s| if who == 0 { s.production } else { s.reference })
            .map(|t| t.translation.vector.z)
            .collect();
        assert!(z.len() >= 2, "{who}: {r:?}");
        assert!(z.windows(2).all(|w| w[1] < w[0]), "{who}: {z:?}");
    }
    // a quarter of the load keeps both within a few hundredths of a mm
    let dp = r.steps[1].position_difference_m.unwrap();
    assert!(dp < 5e-5, "{dp} m apart at 25%");
    // where each stands to lies past its last standing step and short of
    // the next; a failure says why
    for (stands_to, failure, pose) in [
        (r.production_stands_to, &r.production_failure, 0),
        (r.reference_stands_to, &r.reference_failure, 1),
    ] {
        let last = r
            .steps
            .iter()
            .filter(|s| {
                if pose == 0 {
                    s.production.is_some()
                } else {
                    s.reference.is_some()
                }
            })
            .map(|s| s.fraction)
            .fold(0.0, f64::max);
        // (refined by bisection towards the first failing step)
        assert!(
            stands_to >= last && stands_to < last + 1.0 / cfg.steps as f64,
            "{stands_to} after {last}"
        );
        assert_eq!(failure.is_some(), stands_to < 1.0, "{failure:?}");
    }
    // the reference wrist does not carry 0.3 kg
    assert!(r.reference_stands_to < 1.0, "{r:?}");
    let bad = leap_sim::wrist::LoadRampConfig {
        external: [0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0],
        steps: 4,
    };
    assert!(matches!(
        leap_sim::wrist::load_ramp(&model, &bad, &leap_sim::NoProgress),
        Err(SimError::InvalidSpec { .. })
    ));
}
