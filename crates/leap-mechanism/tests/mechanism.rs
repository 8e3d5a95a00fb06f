//! The mechanism file and the rigid kinematics: the paper's geometry as the
//! brief reads it, the example file equal to the built-in wrist, impossible
//! files refused with the field named, IK and FK inverse to each other, and
//! the per-HSA transforms consistent with the servo twist.

use std::path::Path;

use leap_mechanism::{
    apply_increment, transport_wrench, Mechanism, MechanismError, MechanismFile, RangeOfMotion,
};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3, Vector6};

fn example_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/paper_wrist.toml")
}

#[test]
fn paper_geometry_spans_and_inclination() {
    let m = Mechanism::paper_wrist();
    assert_eq!(m.actuator_count(), 6);
    let rest = m.rest_platform_pose();
    for i in 0..6 {
        let l = m.lower_anchor_in_base_m(i);
        let u = (rest * Point3::from(m.upper_anchor_in_platform_m(i))).coords;
        let d = u - l;
        let horizontal = d.xy().norm();
        assert!(
            (horizontal - 0.0175).abs() < 0.2e-3,
            "HSA {i} spans {horizontal} m"
        );
        assert!((d.z - 0.0657).abs() < 0.2e-3, "HSA {i} rises {} m", d.z);
        assert!((d.norm() - 0.068).abs() < 1e-9);
        let incl = (horizontal / d.z).atan();
        assert!((incl - 0.26).abs() < 0.01, "inclination {incl}");
        // The mount's axis is the rest HSA's axis.
        let axis = m.t_base_mount(i).rotation * Vector3::z();
        assert!((axis - d.normalize()).norm() < 1e-9);
    }
    // Overall height and base as the paper states.
    assert!((rest.translation.vector.z - 0.115).abs() < 1e-3);
    assert!(rest.rotation.angle() < 1e-9);
}

#[test]
fn example_file_is_the_builtin_wrist() {
    let from_file = Mechanism::load(&example_path()).unwrap();
    assert_eq!(from_file.file(), Mechanism::paper_wrist().file());
    // and the TOML round trip keeps it
    let again = Mechanism::from_toml_str(&from_file.to_toml_string(), "round trip").unwrap();
    assert_eq!(again.file(), from_file.file());
}

fn edited(edit: impl Fn(&mut MechanismFile)) -> Result<Mechanism, MechanismError> {
    let mut f = MechanismFile::paper_wrist();
    edit(&mut f);
    Mechanism::from_file(f, "test.toml")
}

fn field_of(r: Result<Mechanism, MechanismError>) -> String {
    match r {
        Err(MechanismError::Field { field, .. }) => field,
        other => panic!("expected a field error, got {other:?}"),
    }
}

#[test]
fn impossible_geometry_names_the_field() {
    // anchors of one corner coincide
    assert_eq!(
        field_of(edited(|f| f.geometry.a_lower_rad = 0.0)),
        "geometry.a_lower_rad"
    );
    // anchors of neighbouring corners coincide
    assert_eq!(
        field_of(edited(
            |f| f.geometry.a_upper_rad = std::f64::consts::FRAC_PI_3
        )),
        "geometry.a_upper_rad"
    );
    // HSAs too short to reach
    assert_eq!(
        field_of(edited(|f| f.slots[2].rest_length_m = 0.018)),
        "slots[2].rest_length_m"
    );
    // mounts not square to the HSA
    assert_eq!(
        field_of(edited(|f| f.geometry.tilt_lower_rad = 0.6)),
        "geometry.tilt_lower_rad"
    );
    // pre-twisted HSAs
    assert_eq!(
        field_of(edited(|f| f.geometry.camber_upper_rad = -0.26)),
        "geometry.camber_upper_rad"
    );
    // inconsistent height
    assert_eq!(
        field_of(edited(|f| f.geometry.height_m = 0.2)),
        "geometry.height_m"
    );
    // wrong number of slots
    assert_eq!(
        field_of(edited(|f| {
            f.slots.pop();
        })),
        "slots"
    );
    // non-finite
    assert_eq!(
        field_of(edited(|f| f.geometry.r_upper_m = f64::NAN)),
        "geometry.r_upper_m"
    );
    // servo range
    assert_eq!(
        field_of(edited(|f| f.servo.max_rad = -2.0)),
        "servo.max_rad"
    );
    assert_eq!(
        field_of(edited(|f| f.platform.mass_kg = -1.0)),
        "platform.mass_kg"
    );
    // lower anchors outside the base
    assert_eq!(
        field_of(edited(|f| f.geometry.base_diameter_m = 0.08)),
        "geometry.r_lower_m"
    );
}

#[test]
fn singular_arrangement_is_refused() {
    // Upper anchors collapsed onto the axis: every HSA's line passes near the
    // axis and nothing resists a twist of the platform.
    let r = edited(|f| {
        f.geometry.r_upper_m = 1e-5;
        f.geometry.a_upper_rad = 0.5;
    });
    match r {
        Err(MechanismError::Field { field, message, .. }) => {
            assert!(field.starts_with("geometry"), "{field}: {message}");
        }
        other => panic!("expected an error, got {other:?}"),
    }
}

#[test]
fn toml_errors_name_the_place() {
    let text = std::fs::read_to_string(example_path()).unwrap();
    let bad = text.replace("r_upper_m = 0.029", "r_upper_m = \"wide\"");
    let e = Mechanism::from_toml_str(&bad, "mine.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("mine.toml") && e.contains("r_upper_m"), "{e}");
    let missing = text.replace("hsa_travel_m = 0.0072", "");
    let e = Mechanism::from_toml_str(&missing, "mine.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("hsa_travel_m"), "{e}");
    let e = Mechanism::load(Path::new("/nonexistent/wrist.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/wrist.toml"), "{e}");
}

#[test]
fn ik_fk_round_trip() {
    let m = Mechanism::paper_wrist();
    let rest = m.rest_platform_pose();
    let targets = [
        Vector6::new(0.002, -0.003, 0.001, 0.01, -0.02, 0.05),
        Vector6::new(-0.004, 0.001, -0.002, -0.02, 0.01, -0.08),
        Vector6::new(0.0, 0.0, 0.003, 0.0, 0.0, 0.0),
    ];
    for d in targets {
        let t = apply_increment(&rest, &d);
        let servo = m.inverse_kinematics_rigid(&t).unwrap();
        let back = m.forward_kinematics_rigid(&servo).unwrap();
        let dp = (back.translation.vector - t.translation.vector).norm();
        let dr = (back.rotation * t.rotation.inverse()).angle();
        assert!(dp < 1e-8 && dr < 1e-7, "round trip off by {dp} m, {dr} rad");
    }
    // All servos at their top: the platform rises by the full travel.
    let (_, hi) = m.servo_range_rad();
    let up = m.forward_kinematics_rigid(&[hi; 6]).unwrap();
    let dz = up.translation.vector.z - rest.translation.vector.z;
    assert!(dz > 0.0036 && dz < 0.0045, "half stroke {dz}");
}

#[test]
fn unreachable_poses_and_bad_servos_are_errors() {
    let m = Mechanism::paper_wrist();
    let far = Isometry3::translation(0.0, 0.0, 0.2);
    assert!(matches!(
        m.inverse_kinematics_rigid(&far),
        Err(MechanismError::Unreachable { .. })
    ));
    assert!(matches!(
        m.forward_kinematics_rigid(&[0.0; 5]),
        Err(MechanismError::Input { .. })
    ));
    assert!(matches!(
        m.forward_kinematics_rigid(&[0.0, 0.0, 9.0, 0.0, 0.0, 0.0]),
        Err(MechanismError::Unreachable { .. })
    ));
    assert!(m
        .forward_kinematics_rigid(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0])
        .is_err());
}

#[test]
fn actuator_inputs_carry_the_servo_twist() {
    let m = Mechanism::paper_wrist();
    let rest = m.rest_platform_pose();
    // At rest with servos at zero every HSA sits straight at its rest length.
    for x in m.actuator_inputs(&rest, &[0.0; 6]) {
        assert!((x.translation.vector - Vector3::new(0.0, 0.0, 0.068)).norm() < 1e-9);
        assert!(x.rotation.angle() < 1e-9);
    }
    // Turning servo 3 by s turns only HSA 3's input by -s about its axis.
    let s = 0.4;
    let servo = [0.0, 0.0, 0.0, s, 0.0, 0.0];
    let inputs = m.actuator_inputs(&rest, &servo);
    let expect = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -s);
    assert!((inputs[3].rotation * expect.inverse()).angle() < 1e-9);
    assert!(inputs[2].rotation.angle() < 1e-9);
    // The input is the top mount seen from the servo-turned base.
    let top = m.t_base_top_mount(3, &rest);
    let again = m.t_base_actuator(3, s) * inputs[3];
    assert!((again.translation.vector - top.translation.vector).norm() < 1e-12);
}

#[test]
fn wrench_transport_balances_moments() {
    // A pure force at B's origin becomes the same force plus r x f at A.
    let t = Isometry3::translation(0.1, 0.0, 0.0);
    let w = transport_wrench(&t, &[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    assert!((w[5] - 0.1).abs() < 1e-12 && w[1] == 1.0);
    // Transport there and back is the identity.
    let t = Isometry3::from_parts(
        nalgebra::Translation3::new(0.01, -0.02, 0.05),
        UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
    );
    let w0 = [0.3, -1.0, 2.0, 0.01, 0.02, -0.03];
    let back = transport_wrench(&t.inverse(), &transport_wrench(&t, &w0));
    for k in 0..6 {
        assert!((back[k] - w0[k]).abs() < 1e-12);
    }
}

#[test]
fn rigid_range_of_motion_is_symmetric_in_x_y() {
    let rom = Mechanism::paper_wrist().range_of_motion_rigid();
    let z = rom.z_m;
    assert!((z - 0.0072).abs() < 0.5e-3, "z stroke {z}");
    assert!(rom.x_m > 0.0 && rom.y_m > 0.0 && rom.yaw_rad > 0.0);
    // The six legs sit in 120-degree symmetric pairs, so the strokes along x and
    // y are close (the paper measured 15.5 and 15 mm on the real wrist).
    let paper = RangeOfMotion::paper();
    let ratio = rom.x_m / rom.y_m;
    assert!(
        (ratio - 1.0).abs() < 0.2,
        "x {} y {} (paper's ratio {})",
        rom.x_m,
        rom.y_m,
        paper.x_m / paper.y_m
    );
}
