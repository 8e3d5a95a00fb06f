//! `leap wrist adapt|eval|predict` end to end on tiny files: a model trained on two short
//! single-HSA recordings, wrist recordings from `leap sim wrist-record`, F/T and payload
//! references, and the bad inputs (zero payload mass, no orientation change, a wrist
//! file that does not match the mechanism) as clear errors that write nothing.

mod common;

use common::{fails, json, ok};

#[test]
fn wrist_adapt_eval_predict_from_ft_and_payload_references() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    std::fs::create_dir(p.join("train")).unwrap();
    for (damage, seed, out) in [("", "1", "train/a.csv"), ("VC A1", "2", "train/b.csv")] {
        ok(
            &[
                "sim",
                "record",
                "--damage",
                damage,
                "--specimen-seed",
                seed,
                "--seconds",
                "4",
            ]
            .into_iter()
            .chain(["--seed", seed, "--out", out])
            .collect::<Vec<_>>(),
            p,
        );
    }
    ok(
        &[
            "train", "--data", "train", "--out", "model", "--epochs", "2",
        ]
        .into_iter()
        .chain(["--ensemble-samples", "300", "--seed", "1"])
        .collect::<Vec<_>>(),
        p,
    );
    for (secs, seed, out) in [("3", "5", "window.csv"), ("2", "6", "test.csv")] {
        ok(
            &[
                "sim",
                "wrist-record",
                "--damage",
                "1: VC A1",
                "--seconds",
                secs,
            ]
            .into_iter()
            .chain(["--seed", seed, "--out", out])
            .collect::<Vec<_>>(),
            p,
        );
    }
    // F/T reference.
    let s = ok(
        &[
            "wrist",
            "adapt",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--out",
            "w.json",
        ]
        .into_iter()
        .chain(["--report", "adapt.json"])
        .collect::<Vec<_>>(),
        p,
    );
    assert!(
        s.contains("adapted 6 HSAs x 30 members on 300 samples"),
        "{s}"
    );
    // 300 samples for 180 weights per component: the ridge fallback, stated.
    assert!(s.contains("ridge"), "{s}");
    let w = json(&p.join("w.json"));
    assert_eq!(w["actuators"].as_array().unwrap().len(), 6);
    let r = json(&p.join("adapt.json"));
    assert_eq!(r["samples"], 300);
    assert!(r["ridge_lambda"].is_array());

    ok(
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--weights",
            "w.json",
            "--data",
            "test.csv",
        ]
        .into_iter()
        .chain(["--json", "eval.json"])
        .collect::<Vec<_>>(),
        p,
    );
    let e = json(&p.join("eval.json"));
    assert_eq!(e["samples"], 200);
    let ef = e["mean_force_error_n"].as_f64().unwrap();
    assert!(ef.is_finite() && ef > 0.0, "{e}");
    // The unadapted weights of the other configuration differ: eval is not a constant.
    ok(
        &[
            "wrist",
            "predict",
            "--model",
            "model",
            "--weights",
            "w.json",
            "--input",
            "test.csv",
        ]
        .into_iter()
        .chain(["--out", "pred.csv"])
        .collect::<Vec<_>>(),
        p,
    );
    let pred = std::fs::read_to_string(p.join("pred.csv")).unwrap();
    let orig = std::fs::read_to_string(p.join("test.csv")).unwrap();
    assert_eq!(pred.lines().count(), orig.lines().count());
    assert_eq!(pred.lines().next(), orig.lines().next(), "same header");
    assert_ne!(pred.lines().nth(5), orig.lines().nth(5), "wrench replaced");

    // The ROS 2 node's wrist mode loads exactly the file `leap wrist adapt` wrote and, one
    // sample at a time, predicts what `leap wrist predict` wrote for the same rows.
    let model = std::sync::Arc::new(leap_method::LeapModel::load(&p.join("model")).unwrap());
    let weights = leap_method::multi::MultiEnsembleWeights::load(&p.join("w.json")).unwrap();
    let node = leap_ros2::wrist::WristPredictor::new(
        leap_mechanism::Mechanism::paper_wrist(),
        model,
        weights,
    )
    .unwrap();
    let input = leap_data::wrist::read_wrist_csv(&p.join("test.csv")).unwrap();
    let written = leap_data::wrist::read_wrist_csv(&p.join("pred.csv")).unwrap();
    for k in [0, 57, 199] {
        let (total, shares) = node
            .predict(&input[0].t_base_platform[k], &input[0].servo_rad[k])
            .unwrap();
        let cli = written[0].base_wrench[k];
        for c in 0..6 {
            assert!(
                (total[c] - cli[c]).abs() <= 1e-5 * (1.0 + cli[c].abs()),
                "row {k}, component {c}: node {total:?} vs leap wrist predict {cli:?}"
            );
            let sum: f64 = shares.iter().map(|s| s[c]).sum();
            assert!((sum - total[c]).abs() <= 1e-9 * (1.0 + total[c].abs()));
        }
    }

    // Payload reference: two orientations over the window's time span.
    let payload = |mass: &str, g2: &str| {
        format!(
            "[payload]\nmass_kg = {mass}\ncom_in_platform_m = [0.0, 0.0, 0.03]\n\n\
             [[orientation]]\nfrom_s = 0.0\nto_s = 1.5\ngravity_in_base_mps2 = [0.0, 0.0, -9.81]\n\n\
             [[orientation]]\nfrom_s = 1.5\nto_s = 10.0\ngravity_in_base_mps2 = {g2}\n"
        )
    };
    std::fs::write(p.join("payload.toml"), payload("0.2", "[0.0, 4.9, -8.5]")).unwrap();
    let s = ok(
        &[
            "wrist",
            "adapt",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--out",
            "wp.json",
        ]
        .into_iter()
        .chain(["--reference", "payload.toml"])
        .collect::<Vec<_>>(),
        p,
    );
    assert!(s.contains("against the payload of payload.toml"), "{s}");
    assert!(p.join("wp.json").exists());

    // Bad inputs: a clear error naming the field, and no output file.
    std::fs::write(p.join("zero.toml"), payload("0.0", "[0.0, 4.9, -8.5]")).unwrap();
    let e = fails(
        &[
            "wrist",
            "adapt",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--out",
            "x.json",
        ]
        .into_iter()
        .chain(["--reference", "zero.toml"])
        .collect::<Vec<_>>(),
        p,
    );
    assert!(e.contains("payload.mass_kg"), "{e}");
    std::fs::write(p.join("same.toml"), payload("0.2", "[0.0, 0.0, -9.81]")).unwrap();
    let e = fails(
        &[
            "wrist",
            "adapt",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--out",
            "x.json",
        ]
        .into_iter()
        .chain(["--reference", "same.toml"])
        .collect::<Vec<_>>(),
        p,
    );
    assert!(e.contains("orientations"), "{e}");
    // A single-HSA file is not a wrist recording.
    let e = fails(
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--weights",
            "w.json",
            "--data",
            "train/a.csv",
        ],
        p,
    );
    assert!(e.contains("train/a.csv"), "{e}");
    assert!(!p.join("x.json").exists());
}
