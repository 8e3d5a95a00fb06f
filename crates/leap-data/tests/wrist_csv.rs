//! The wrist dataset CSV: written and read back bit-identical, labels
//! segmenting rows, and bad files refused with file, line, column and value.

use leap_data::wrist::{read_wrist_csv, write_wrist_csv, HsaLabel, WristSegment};
use leap_data::DataError;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

fn segment(damage: &str, t0: f64, n: usize) -> WristSegment {
    let mut s = WristSegment {
        hsas: (0..6)
            .map(|i| HsaLabel {
                specimen: format!("wrist-hsa-{i}"),
                damage: if i == 2 {
                    damage.to_string()
                } else {
                    String::new()
                },
                repairs: if i == 2 && !damage.is_empty() {
                    "VC A1".into()
                } else {
                    String::new()
                },
            })
            .collect(),
        ..WristSegment::default()
    };
    for k in 0..n {
        let x = k as f64;
        s.t_s.push(t0 + 0.01 * x);
        s.t_base_platform.push(Isometry3::from_parts(
            Translation3::new(1e-4 * x, -2e-4 * x, 0.115 + 1e-5 * x),
            UnitQuaternion::from_euler_angles(0.01 * x, -0.003, 0.1 / (1.0 + x)),
        ));
        s.servo_rad
            .push((0..6).map(|i| 0.1 * i as f64 - 0.013 * x).collect());
        s.base_wrench
            .push([0.1 * x, -0.2, -0.588 - 1e-3 * x, 1e-3, -2e-3 * x, 3e-4]);
    }
    s
}

#[test]
fn round_trip_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wrist.csv");
    let segs = vec![segment("", 0.0, 20), segment("VC A1, HC B3", 0.2, 15)];
    write_wrist_csv(&path, &segs).unwrap();
    let back = read_wrist_csv(&path).unwrap();
    assert_eq!(back.len(), 2);
    for (a, b) in segs.iter().zip(&back) {
        assert_eq!(a.hsas, b.hsas);
        assert_eq!(a.t_s, b.t_s);
        assert_eq!(a.servo_rad, b.servo_rad);
        assert_eq!(a.base_wrench, b.base_wrench);
        for (p, q) in a.t_base_platform.iter().zip(&b.t_base_platform) {
            assert_eq!(p.translation.vector, q.translation.vector);
            assert_eq!(p.rotation.coords, q.rotation.coords);
        }
    }
    // no temporary file left behind
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
}

fn write_text(text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.csv");
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

#[test]
fn bad_files_name_the_place() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wrist.csv");
    write_wrist_csv(&path, &[segment("", 0.0, 3)]).unwrap();
    let good = std::fs::read_to_string(&path).unwrap();
    // a number that is not one, on data line 3 (file line 3)
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    let mut cells: Vec<String> = lines[2].split(',').map(str::to_string).collect();
    cells[9] = "abc".into(); // servo1_rad
    lines[2] = cells.join(",");
    let (_d, p) = write_text(&(lines.join("\n") + "\n"));
    match read_wrist_csv(&p) {
        Err(DataError::BadValue {
            location,
            column,
            value,
            ..
        }) => {
            assert_eq!(location.to_string(), "line 3");
            assert_eq!(column, "servo1_rad");
            assert_eq!(value, "abc");
        }
        other => panic!("{other:?}"),
    }
    // a missing column
    let no_wrench = good.replacen("fz_n", "fz_N", 1);
    let (_d, p) = write_text(&no_wrench);
    let e = read_wrist_csv(&p).unwrap_err().to_string();
    assert!(e.contains("fz_n"), "{e}");
    // time going backwards
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    let mut cells: Vec<String> = lines[3].split(',').map(str::to_string).collect();
    cells[0] = "0".into();
    lines[3] = cells.join(",");
    let (_d, p) = write_text(&(lines.join("\n") + "\n"));
    assert!(matches!(
        read_wrist_csv(&p),
        Err(DataError::NonMonotonicTime { .. })
    ));
    // not a unit quaternion
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    let mut cells: Vec<String> = lines[1].split(',').map(str::to_string).collect();
    cells[4] = "2".into();
    lines[1] = cells.join(",");
    let (_d, p) = write_text(&(lines.join("\n") + "\n"));
    let e = read_wrist_csv(&p).unwrap_err().to_string();
    assert!(e.contains("line 2") && e.contains("unit quaternion"), "{e}");
    // NaN refused on write, nothing written
    let mut s = segment("", 0.0, 3);
    s.base_wrench[1][0] = f64::NAN;
    let out = dir.path().join("nan.csv");
    assert!(write_wrist_csv(&out, &[s]).is_err());
    assert!(!out.exists());
}
