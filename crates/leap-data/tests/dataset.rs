//! Round trips and error reports of the dataset files, through the public API.

use std::path::Path;

use leap_data::*;
use proptest::prelude::*;

fn row(t: f64, specimen: &str, damage: &str, servo: Option<f64>) -> Row {
    let h = (0.3f64 * t).sin_cos();
    // A rotation about an oblique axis, normalised in f64.
    let (w, x, y, z) = (h.1, 0.6 * h.0, 0.0, 0.8 * h.0);
    let n = (w * w + x * x + y * y + z * z).sqrt();
    Row {
        t_s: t,
        p_m: [1e-3 * t, -0.0, 0.068 + 1e-9 * t],
        q_wxyz: [w / n, x / n, y / n, z / n],
        wrench: [0.1 * t, -2.5, 1e-12, 3.0e5, -t, 0.333],
        servo_rad: servo,
        specimen: specimen.to_string(),
        damage: damage.to_string(),
    }
}

fn sample_rows() -> Vec<Row> {
    // The servo segment comes first: a CSV header gets `servo_rad` from the first row.
    let mut rows = Vec::new();
    for i in 0..3 {
        rows.push(row(
            10.0 + i as f64,
            "wrist \"left\", 2",
            "B C0",
            Some(0.5 * i as f64 - 1.0),
        ));
    }
    for i in 0..5 {
        rows.push(row(i as f64 * 0.01, "hsa-1", "", None));
    }
    for i in 0..4 {
        rows.push(row(i as f64 * 0.01, "hsa-1", "VC A1, HC B3", None));
    }
    rows
}

fn write_rows(path: &Path, format: Format, rows: &[Row]) {
    let mut w = create_writer(path, format).unwrap();
    for r in rows {
        w.push(r).unwrap();
    }
    w.finish().unwrap();
}

fn all_rows(segs: &[Segment]) -> Vec<Row> {
    segs.iter()
        .flat_map(|s| s.rows().collect::<Vec<_>>())
        .collect()
}

/// Exact comparison, -0.0 and 0.0 distinguished.
fn assert_rows_bit_identical(a: &[Row], b: &[Row]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        let bits = |r: &Row| {
            let mut v: Vec<u64> = std::iter::once(r.t_s)
                .chain(r.p_m)
                .chain(r.q_wxyz)
                .chain(r.wrench)
                .map(f64::to_bits)
                .collect();
            v.push(r.servo_rad.map(f64::to_bits).unwrap_or(u64::MAX));
            v
        };
        assert_eq!(bits(x), bits(y), "{x:?} vs {y:?}");
        assert_eq!(x.specimen, y.specimen);
        assert_eq!(x.damage, y.damage);
    }
}

#[test]
fn csv_and_binary_read_back_identically() {
    let dir = tempfile::tempdir().unwrap();
    let rows = sample_rows();
    let csv = dir.path().join("a.csv");
    let bin = dir.path().join("a.leapbin");
    write_rows(&csv, Format::Csv, &rows);
    write_rows(&bin, Format::Binary, &rows);
    let from_csv = read_dataset(&csv).unwrap();
    let from_bin = read_dataset(&bin).unwrap();
    assert_eq!(from_csv, from_bin);
    assert_rows_bit_identical(&all_rows(&from_csv), &rows);
    assert_rows_bit_identical(&all_rows(&from_bin), &rows);
    // Three segments: key changes split, servo presence is part of the key.
    assert_eq!(from_csv.len(), 3);
    assert_eq!(
        from_csv.iter().map(Segment::len).collect::<Vec<_>>(),
        [3, 5, 4]
    );
    assert_eq!(from_csv[2].damage, "VC A1, HC B3");
    assert!(from_csv[2].servo_rad.is_none());
    assert_eq!(
        from_csv[0].servo_rad.as_deref(),
        Some(&[-1.0, -0.5, 0.0][..])
    );
    assert_eq!(from_csv[0].specimen, "wrist \"left\", 2");
    assert_eq!(segments_from_rows(&rows).unwrap(), from_csv);
    // The damage list with a comma is quoted in the file.
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with(
        "t_s,px_m,py_m,pz_m,qw,qx,qy,qz,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm,servo_rad,specimen,damage\n"
    ));
    assert!(text.contains(",,hsa-1,\"VC A1, HC B3\"\n"), "{text}");
    assert!(text.contains(",\"wrist \"\"left\"\", 2\",B C0\n"), "{text}");
}

#[test]
fn servo_column_follows_the_first_row() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.csv");
    let rows = [
        row(0.0, "w", "", Some(0.1)),
        row(1.0, "w", "", None),
        row(2.0, "w", "", Some(0.2)),
    ];
    write_rows(&p, Format::Csv, &rows);
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text
        .lines()
        .next()
        .unwrap()
        .contains(",tz_nm,servo_rad,specimen,damage"));
    let segs = read_dataset(&p).unwrap();
    assert_eq!(segs.len(), 3, "servo presence splits segments");
    assert_rows_bit_identical(&all_rows(&segs), &rows);

    let q = dir.path().join("t.csv");
    let mut w = create_writer(&q, Format::Csv).unwrap();
    w.push(&row(0.0, "w", "", None)).unwrap();
    let e = w.push(&row(1.0, "w", "", Some(0.3))).unwrap_err();
    assert!(matches!(e, DataError::ServoColumnMissing { .. }), "{e}");
    drop(w);
    assert!(!q.exists());
}

/// Found by the `dataset_csv` fuzz target: the reader accepts a CSV whose first rows
/// have an empty servo cell and a later row a servo angle (two segments), and
/// `write_segments` refused to write those segments back because the streaming
/// writer's header follows the first row. Whole segments now decide the header.
#[test]
fn segments_whose_first_has_no_servo_write_back() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.csv");
    let text = "t_s,px_m,py_m,pz_m,qw,qx,qy,qz,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm,servo_rad,specimen,damage\n\
                0.0,0,0,0.1,1,0,0,0,0.1,0,3.5,0,0,0,,s1,\n\
                0.03,0,0,0.1,1,0,0,0,0.2,0,3.0,0,0,0,0.8,s1,\n";
    std::fs::write(&p, text).unwrap();
    let segs = read_dataset(&p).unwrap();
    assert_eq!(segs.len(), 2);
    assert!(segs[0].servo_rad.is_none() && segs[1].servo_rad.is_some());
    for format in [Format::Csv, Format::Binary] {
        let q = dir.path().join(format!("back.{}", format.extension()));
        write_segments(&q, format, &segs).unwrap();
        assert_eq!(read_dataset(&q).unwrap(), segs, "{format:?}");
    }
}

#[test]
fn writers_leave_nothing_unless_finished() {
    let dir = tempfile::tempdir().unwrap();
    for format in [Format::Csv, Format::Binary] {
        let p = dir.path().join(format!("x.{}", format.extension()));
        let mut w = create_writer(&p, format).unwrap();
        for r in sample_rows() {
            w.push(&r).unwrap();
        }
        drop(w);
        assert!(!p.exists());
        // A bad row is refused, and the file never appears.
        let mut w = create_writer(&p, format).unwrap();
        w.push(&row(0.0, "a", "", None)).unwrap();
        let mut bad = row(1.0, "a", "", None);
        bad.wrench[2] = f64::NAN;
        let e = w.push(&bad).unwrap_err().to_string();
        assert!(
            e.contains("row 2") && e.contains("fz_n") && e.contains("NaN"),
            "{e}"
        );
        let e = w.push(&row(0.0, "a", "", None)).unwrap_err();
        assert!(matches!(e, DataError::NonMonotonicTime { .. }), "{e}");
        drop(w);
        assert!(!p.exists());
    }
    // No temporary files left behind either.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn finish_replaces_an_existing_file_and_creates_directories() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("deep/er/d.leapbin");
    write_rows(&p, Format::Binary, &sample_rows());
    write_rows(&p, Format::Binary, &sample_rows()[..2]);
    assert_eq!(read_dataset(&p).unwrap()[0].len(), 2);
    assert_eq!(read_dataset(&p).unwrap().len(), 1);
    assert_eq!(std::fs::read_dir(p.parent().unwrap()).unwrap().count(), 1);
}

#[test]
fn empty_datasets_are_valid() {
    let dir = tempfile::tempdir().unwrap();
    for format in [Format::Csv, Format::Binary] {
        let p = dir.path().join(format!("e.{}", format.extension()));
        create_writer(&p, format).unwrap().finish().unwrap();
        assert!(read_dataset(&p).unwrap().is_empty());
    }
}

#[test]
fn write_atomic_writes_and_replaces() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("r/report.json");
    write_atomic(&p, b"{\"a\": 1}").unwrap();
    write_atomic(&p, b"{}").unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), b"{}");
    assert_eq!(std::fs::read_dir(p.parent().unwrap()).unwrap().count(), 1);
}

/// A writer killed inside a write leaves its temporary behind (nothing runs
/// its destructor); the next write in that folder removes it, and leaves
/// alone the temporaries of a writer that still runs.
#[cfg(target_os = "linux")]
#[test]
fn a_killed_writers_temporaries_are_removed_by_the_next_write() {
    use leap_data::atomic::TEMP_PREFIX;
    let dir = tempfile::tempdir().unwrap();
    let mut dead = std::process::Command::new("true").spawn().unwrap();
    let dead_pid = dead.id();
    dead.wait().unwrap();
    let mut live = std::process::Command::new("sleep")
        .arg("30")
        .spawn()
        .unwrap();
    let stale = dir.path().join(format!("{TEMP_PREFIX}{dead_pid}-a1b2c3"));
    let running = dir
        .path()
        .join(format!("{TEMP_PREFIX}{}-d4e5f6", live.id()));
    let foreign = dir.path().join(".leap-tmp-notapid-x");
    for f in [&stale, &running, &foreign] {
        std::fs::write(f, b"half a file").unwrap();
    }
    write_atomic(&dir.path().join("report.json"), b"{}").unwrap();
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    live.kill().unwrap();
    live.wait().unwrap();
    assert!(
        !stale.exists(),
        "a dead writer's temporary is still there: {left:?}"
    );
    assert!(
        running.exists(),
        "a live writer's temporary was removed: {left:?}"
    );
    assert!(
        foreign.exists(),
        "a file that only looks like one was removed: {left:?}"
    );
    assert_eq!(left.len(), 3, "{left:?}");
}

#[test]
fn memory_sink_matches_file_reading() {
    let mut m = MemorySink::new();
    for r in sample_rows() {
        m.push(&r).unwrap();
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.csv");
    write_rows(&p, Format::Csv, &sample_rows());
    assert_eq!(m.segments(), read_dataset(&p).unwrap().as_slice());
    assert_eq!(m.take_segments().len(), 3);
    assert!(m.segments().is_empty());
}

fn csv_file(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const HEADER: &str =
    "t_s,px_m,py_m,pz_m,qw,qx,qy,qz,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm,specimen,damage";

#[test]
fn csv_reader_takes_columns_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let p = csv_file(
        dir.path(),
        "o.csv",
        "\u{feff}damage,note,specimen,tz_nm,ty_nm,tx_nm,fz_n,fy_n,fx_n,qz,qy,qx,qw,pz_m,py_m,px_m,t_s\n\
         VC A1,hello,s1,6,5,4,3,2,1,0,0,0,1,0.07,0.02,0.01, 0.5 \n",
    );
    let segs = read_dataset(&p).unwrap();
    assert_eq!(segs.len(), 1);
    let r = segs[0].row(0).unwrap();
    assert_eq!(r.t_s, 0.5);
    assert_eq!(r.p_m, [0.01, 0.02, 0.07]);
    assert_eq!(r.q_wxyz, [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(r.wrench, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!((r.specimen.as_str(), r.damage.as_str()), ("s1", "VC A1"));
}

#[test]
fn csv_errors_name_file_line_column_value() {
    let dir = tempfile::tempdir().unwrap();
    let good = "0,0,0,0.068,1,0,0,0,0,0,0,0,0,0,s,";
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            format!("{HEADER}\n{good}\n0.1,0,0,0.068,1,0,0,0,abc,0,0,0,0,0,s,\n"),
            vec!["line 3", "`fx_n`", "`abc`", "not a number"],
        ),
        (
            format!("{HEADER}\n0,0,0,0.068,1,0,0,0,0,0,NaN,0,0,0,s,\n"),
            vec!["line 2", "`fz_n`", "`NaN`", "not finite"],
        ),
        (
            format!("{HEADER}\n0,0,0,0.068,1,0,0,0,0,0,inf,0,0,0,s,\n"),
            vec!["line 2", "`fz_n`", "not finite"],
        ),
        (
            format!("{HEADER}\n0,0,0,,1,0,0,0,0,0,0,0,0,0,s,\n"),
            vec!["line 2", "`pz_m`", "empty"],
        ),
        (
            format!("{HEADER}\n0,0,0,0.068,1.01,0,0,0,0,0,0,0,0,0,s,\n"),
            vec!["line 2", "qw,qx,qy,qz", "1.01,0,0,0", "not a unit quaternion"],
        ),
        (
            format!("{HEADER}\n{good}\n0.2,0,0,0.068,1,0,0,0,0,0,0,0,0,0,s,\n0.1,0,0,0.068,1,0,0,0,0,0,0,0,0,0,s,\n"),
            vec!["line 4", "t_s 0.1", "previous t_s 0.2", "specimen `s`"],
        ),
        (
            HEADER.replace(",qy", ",qy_typo") + "\n" + good + "\n",
            vec!["missing required column `qy`"],
        ),
        (
            HEADER.replace(",damage", "") + "\n",
            vec!["missing required column `damage`"],
        ),
        (
            format!("{HEADER},t_s\n"),
            vec!["`t_s` appears more than once"],
        ),
        (
            format!("{HEADER}\n{good}\n0.1,0,0\n"),
            vec!["malformed CSV", "line 3"],
        ),
    ];
    for (i, (text, wants)) in cases.iter().enumerate() {
        let p = csv_file(dir.path(), &format!("bad{i}.csv"), text);
        let e = read_dataset(&p).unwrap_err().to_string();
        assert!(e.contains(&*p.to_string_lossy()), "case {i}: {e}");
        for w in wants {
            assert!(e.contains(w), "case {i}: `{w}` not in: {e}");
        }
    }
}

#[test]
fn near_unit_quaternions_are_renormalised() {
    let dir = tempfile::tempdir().unwrap();
    let p = csv_file(
        dir.path(),
        "q.csv",
        &format!("{HEADER}\n0,0,0,0.068,0.6,0.8004,0,0,0,0,0,0,0,0,s,\n"),
    );
    let segs = read_dataset(&p).unwrap();
    let q = segs[0].poses[0].rotation.quaternion();
    assert!((q.norm() - 1.0).abs() < 1e-15);
    assert!((q.i - 0.8004 / (0.36f64 + 0.8004 * 0.8004).sqrt()).abs() < 1e-15);
}

#[test]
fn read_dir_reads_dataset_files_in_name_order() {
    let dir = tempfile::tempdir().unwrap();
    let rows = sample_rows();
    write_rows(&dir.path().join("b.csv"), Format::Csv, &rows[8..]);
    write_rows(&dir.path().join("a.leapbin"), Format::Binary, &rows[3..8]);
    std::fs::write(dir.path().join("manifest.json"), "{}").unwrap();
    std::fs::create_dir(dir.path().join("sub.csv")).unwrap();
    let segs = read_dir(dir.path()).unwrap();
    assert_eq!(segs.len(), 2);
    assert_eq!(segs[0].damage, "");
    assert_eq!(segs[1].damage, "VC A1, HC B3");
    let empty = tempfile::tempdir().unwrap();
    let e = read_dir(empty.path()).unwrap_err().to_string();
    assert!(e.contains("no dataset files"), "{e}");
}

#[test]
fn format_by_magic_when_extension_is_unknown() {
    let dir = tempfile::tempdir().unwrap();
    let rows = sample_rows();
    let b = dir.path().join("b.leapbin");
    write_rows(&b, Format::Binary, &rows);
    let odd = dir.path().join("data.dat");
    std::fs::copy(&b, &odd).unwrap();
    assert_eq!(read_dataset(&odd).unwrap(), read_dataset(&b).unwrap());
    let c = dir.path().join("c.csv");
    write_rows(&c, Format::Csv, &rows);
    let odd_csv = dir.path().join("data.txt");
    std::fs::copy(&c, &odd_csv).unwrap();
    assert_eq!(read_dataset(&odd_csv).unwrap(), read_dataset(&c).unwrap());
}

#[test]
fn binary_version_and_magic_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.leapbin");
    write_rows(&p, Format::Binary, &sample_rows());
    let mut bytes = std::fs::read(&p).unwrap();
    bytes[8] = 9;
    std::fs::write(&p, &bytes).unwrap();
    let e = read_dataset(&p).unwrap_err().to_string();
    assert!(e.contains("version 9"), "{e}");
    std::fs::write(&p, b"t_s,px_m\n").unwrap();
    let e = read_dataset(&p).unwrap_err().to_string();
    assert!(e.contains("bad magic"), "{e}");
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e3f64..1e3,
        any::<f64>().prop_filter("finite", |v| v.is_finite()),
        Just(0.0),
        Just(-0.0),
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
    ]
}

fn any_row() -> impl Strategy<Value = (f64, [f64; 3], [f64; 4], [f64; 6], Option<f64>, usize)> {
    (
        0.0f64..1e-2,
        proptest::array::uniform3(finite()),
        proptest::array::uniform4(-1.0f64..1.0),
        proptest::array::uniform6(finite()),
        proptest::option::of(finite()),
        0usize..3,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn any_rows_round_trip_exactly(raw in proptest::collection::vec(any_row(), 1..40)) {
        let labels = [("a", ""), ("a", "VC A1, HC B3"), ("b,\"c\"", "B C0")];
        let mut t = 0.0;
        let mut rows = Vec::new();
        for (dt, p, q, w, servo, label) in raw {
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            prop_assume!(n > 0.1);
            t += dt + 1e-6;
            rows.push(Row {
                t_s: t,
                p_m: p,
                q_wxyz: q.map(|v| v / n),
                wrench: w,
                servo_rad: servo,
                specimen: labels[label].0.to_string(),
                damage: labels[label].1.to_string(),
            });
        }
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("p.csv");
        let bin = dir.path().join("p.leapbin");
        // A CSV header needs the servo column if any row has a servo angle.
        let mut csv_rows = rows.clone();
        if rows.iter().any(|r| r.servo_rad.is_some()) && rows[0].servo_rad.is_none() {
            csv_rows.retain(|r| r.servo_rad.is_some());
            rows.retain(|r| r.servo_rad.is_some());
        }
        write_rows(&csv, Format::Csv, &csv_rows);
        write_rows(&bin, Format::Binary, &rows);
        let a = read_dataset(&csv).unwrap();
        let b = read_dataset(&bin).unwrap();
        let (ra, rb) = (all_rows(&a), all_rows(&b));
        assert_rows_bit_identical(&ra, &rows);
        assert_rows_bit_identical(&rb, &rows);
        prop_assert_eq!(a, b);
    }
}

#[test]
fn writers_store_the_normalised_quaternion() {
    let dir = tempfile::tempdir().unwrap();
    let mut r = row(0.0, "s", "", None);
    r.q_wxyz = [0.6, 0.8004, 0.0, 0.0];
    let mut far = row(1.0, "s", "", None);
    far.q_wxyz = [0.6, 0.9, 0.0, 0.0];
    let mut out = Vec::new();
    for format in [Format::Csv, Format::Binary] {
        let p = dir.path().join(format!("n.{}", format.extension()));
        let mut w = create_writer(&p, format).unwrap();
        w.push(&r).unwrap();
        let e = w.push(&far).unwrap_err().to_string();
        assert!(
            e.contains("not a unit quaternion") && e.contains("row 2"),
            "{e}"
        );
        w.finish().unwrap();
        out.push(read_dataset(&p).unwrap());
    }
    assert_eq!(out[0], out[1]);
    let q = out[0][0].poses[0].rotation.quaternion();
    assert!((q.norm() - 1.0).abs() < 1e-15 && q.i > 0.8);
}

#[test]
fn a_time_gap_splits_a_segment_in_both_formats() {
    // 100 Hz with one 0.2 s dropout (20 periods, above the 5-period rule) and
    // one 0.04 s hiccup (4 periods, below it), then a second damage state.
    let mut rows = Vec::new();
    let mut t = 0.0;
    for i in 0..30 {
        rows.push(row(t, "hsa-1", "VC A1", None));
        t += match i {
            9 => 0.2,
            19 => 0.04,
            _ => 0.01,
        };
    }
    for i in 0..4 {
        rows.push(row(5.0 + 0.01 * i as f64, "hsa-1", "", None));
    }
    let dir = tempfile::tempdir().unwrap();
    for (name, format) in [("g.csv", Format::Csv), ("g.leapbin", Format::Binary)] {
        let p = dir.path().join(name);
        write_rows(&p, format, &rows);
        let segs = read_dataset(&p).unwrap();
        let lens: Vec<usize> = segs.iter().map(Segment::len).collect();
        assert_eq!(lens, vec![10, 20, 4], "{name}");
        assert_eq!(segs[1].damage, "VC A1");
        assert!((segs[1].t_s[0] - 0.29).abs() < 1e-9, "{}", segs[1].t_s[0]);
        assert_rows_bit_identical(&all_rows(&segs), &rows);
    }
    assert_eq!(segments_from_rows(&rows).unwrap().len(), 3);
}

#[test]
fn gap_rule_needs_three_samples_and_keeps_labels() {
    let mut seg = Segment::new("s", "B C0", true);
    for (k, t) in [0.0, 1.0].into_iter().enumerate() {
        seg.push_unchecked(&row(t, "s", "B C0", Some(k as f64)));
    }
    assert_eq!(split_at_time_gaps(seg.clone()).len(), 1);
    seg.push_unchecked(&row(1.01, "s", "B C0", Some(2.0)));
    // Steps 1.0 and 0.01: the lower median is 0.01, so the 1 s step is a gap.
    let parts = split_at_time_gaps(seg);
    assert_eq!(parts.len(), 2);
    assert_eq!(parts[1].servo_rad.as_deref(), Some(&[1.0, 2.0][..]));
    assert!(parts
        .iter()
        .all(|p| p.specimen == "s" && p.damage == "B C0"));
}
