//! End-to-end tests of the `leap` binary on tiny inputs: the user-data pipeline on
//! files written by `leap sim record`, bad input (clear error, non-zero exit, no
//! output file), and `leap demo --quick` (report keys, plots, determinism).

mod common;

use std::path::PathBuf;

use common::{fails, json, leap_env, ok};
use serde_json::Value;

fn arr6(v: &Value) -> [f64; 6] {
    let a = v.as_array().expect("array");
    assert_eq!(a.len(), 6);
    std::array::from_fn(|i| a[i].as_f64().expect("number"))
}

#[test]
fn record_train_adapt_predict_eval_on_recorded_files() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    std::fs::create_dir(p.join("train")).unwrap();
    let recs = [
        ("", "1", "train/intact.csv"),
        ("VC A1", "2", "train/vca1.leapbin"),
        ("VC B4, HC B3", "3", "train/vcb4hcb3.csv"),
        ("B C0", "4", "train/bc0.leapbin"),
    ];
    for (damage, seed, out) in recs {
        ok(
            &[
                "sim",
                "record",
                "--damage",
                damage,
                "--specimen-seed",
                seed,
                "--seconds",
                "6",
                "--seed",
                seed,
                "--out",
                out,
            ],
            p,
        );
        assert!(p.join(out).exists());
    }
    let s = ok(
        &[
            "train",
            "--data",
            "train",
            "--out",
            "model",
            "--epochs",
            "3",
            "--ensemble-samples",
            "300",
            "--seed",
            "5",
        ],
        p,
    );
    assert!(s.contains("ensemble: K = 30"), "{s}");
    assert!(p.join("model").is_dir());

    // An unseen damage on another specimen: window and test recordings.
    for (secs, seed, out) in [("30", "11", "window.csv"), ("4", "12", "test.csv")] {
        ok(
            &[
                "sim",
                "record",
                "--damage",
                "VC C3",
                "--specimen-seed",
                "9",
                "--seconds",
                secs,
                "--seed",
                seed,
                "--out",
                out,
            ],
            p,
        );
    }
    let s = ok(
        &[
            "adapt",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--out",
            "w.json",
        ],
        p,
    );
    assert!(s.contains("condition number"), "{s}");
    assert!(s.contains("verdict: "), "{s}");
    let w = json(&p.join("w.json"));
    assert_eq!(w["weights"].as_array().unwrap().len(), 30);
    let verdict = w["verdict"].as_str().unwrap().to_string();
    assert!(
        ["accepted", "partially_accepted", "kept_previous"].contains(&verdict.as_str()),
        "{verdict}"
    );
    assert_eq!(w["posterior"]["components"].as_array().unwrap().len(), 6);
    assert!(
        w["judgement"]["window"]["effective_samples"]
            .as_f64()
            .unwrap()
            > 10.0
    );

    // The same window judged against these weights (--previous): a verdict again.
    let s = ok(
        &[
            "adapt",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--previous",
            "w.json",
            "--out",
            "w2.json",
        ],
        p,
    );
    assert!(s.contains("verdict: "), "{s}");
    // A window of two samples (0.02 s) cannot support 180 weights: refused, nothing written.
    let win = std::fs::read_to_string(p.join("window.csv")).unwrap();
    let two: String = win.lines().take(3).map(|l| format!("{l}\n")).collect();
    std::fs::write(p.join("two.csv"), two).unwrap();
    let e = fails(
        &[
            "adapt", "--model", "model", "--window", "two.csv", "--out", "two.json",
        ],
        p,
    );
    assert!(
        e.contains("insufficient_excitation") && e.contains("--force"),
        "{e}"
    );
    assert!(!p.join("two.json").exists());
    // --force writes the candidate and keeps the verdict in the file.
    let s = ok(
        &[
            "adapt", "--model", "model", "--window", "two.csv", "--out", "two.json", "--force",
        ],
        p,
    );
    assert!(s.contains("forced"), "{s}");
    let f = json(&p.join("two.json"));
    assert_eq!(f["verdict"], "insufficient_excitation");
    assert_eq!(f["judgement"]["forced"], true);

    ok(
        &[
            "predict",
            "--model",
            "model",
            "--weights",
            "w.json",
            "--input",
            "test.csv",
            "--out",
            "pred.csv",
        ],
        p,
    );
    let pred = std::fs::read_to_string(p.join("pred.csv")).unwrap();
    let test = std::fs::read_to_string(p.join("test.csv")).unwrap();
    assert_eq!(pred.lines().count(), test.lines().count());
    assert!(pred.starts_with("t_s,px_m"));
    let header = pred.lines().next().unwrap();
    assert!(
        header.ends_with("fx_std_n,fy_std_n,fz_std_n,tx_std_nm,ty_std_nm,tz_std_nm"),
        "{header}"
    );

    let s = ok(
        &[
            "eval",
            "--model",
            "model",
            "--weights",
            "w.json",
            "--data",
            "test.csv",
            "--json",
            "eval.json",
        ],
        p,
    );
    assert!(s.contains("Fz"), "{s}");
    let e = json(&p.join("eval.json"));
    let mse = arr6(&e["mse"]);
    let paper = arr6(&e["mse_paper"]);
    assert!(mse.iter().all(|v| v.is_finite() && *v >= 0.0));
    assert_eq!(paper[0], mse[0]);
    assert!((paper[4] / mse[4] - 1e4).abs() < 1e-6);
    assert_eq!(e["samples"].as_u64(), Some(400));
    let c1 = arr6(&e["coverage_1sigma"]);
    let c2 = arr6(&e["coverage_2sigma"]);
    assert!(
        (0..6).all(|c| (0.0..=1.0).contains(&c1[c]) && c2[c] >= c1[c]),
        "{e}"
    );

    // Predicting the test file's own poses and evaluating the prediction file
    // against itself must give zero error: checks that predict writes what eval reads.
    let s = ok(
        &[
            "eval",
            "--model",
            "model",
            "--weights",
            "w.json",
            "--data",
            "pred.csv",
            "--json",
            "self.json",
        ],
        p,
    );
    assert!(s.contains("Fx"));
    let e = json(&p.join("self.json"));
    assert!(arr6(&e["mse"]).iter().all(|v| *v < 1e-12), "{e}");

    // sim wrench on a poses-only CSV (no wrench columns), quasi-static.
    let poses: String = std::iter::once("t_s,px_m,py_m,pz_m,qw,qx,qy,qz".to_string())
        .chain(
            test.lines()
                .skip(1)
                .take(50)
                .map(|l| l.split(',').take(8).collect::<Vec<_>>().join(",")),
        )
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(p.join("poses.csv"), poses + "\n").unwrap();
    ok(
        &[
            "sim",
            "wrench",
            "--damage",
            "VC C3",
            "--specimen-seed",
            "9",
            "--input",
            "poses.csv",
            "--out",
            "wr.csv",
        ],
        p,
    );
    let wr = std::fs::read_to_string(p.join("wr.csv")).unwrap();
    assert_eq!(wr.lines().count(), 51);
    assert!(wr.lines().nth(1).unwrap().ends_with("VC C3"), "{wr}");

    // Damage events during a recording, then the online replay of it.
    let err = fails(
        &[
            "sim",
            "record",
            "--seconds",
            "8",
            "--events",
            "3s: cut B A1",
            "--out",
            "bad.csv",
        ],
        p,
    );
    assert!(
        err.contains("event 1") && err.contains("burn coordinate"),
        "{err}"
    );
    assert!(!p.join("bad.csv").exists() && !p.join("bad.csv.events.json").exists());
    ok(
        &[
            "sim",
            "record",
            "--specimen-seed",
            "9",
            "--seconds",
            "8",
            "--seed",
            "13",
            "--events",
            "4s: cut VC C3",
            "--out",
            "ev.csv",
        ],
        p,
    );
    let ev = json(&p.join("ev.csv.events.json"));
    assert_eq!(ev["events"][0]["coordinate"], "VC C3");
    let s = ok(
        &[
            "track",
            "--model",
            "model",
            "--weights",
            "w.json",
            "--data",
            "ev.csv",
            "--out",
            "track",
        ],
        p,
    );
    assert!(s.contains("tracked 800 samples"), "{s}");
    for f in [
        "predictions.csv",
        "weights.csv",
        "events.csv",
        "events.json",
        "track.json",
        "error_over_time.png",
    ] {
        assert!(p.join("track").join(f).exists(), "track/{f} missing");
    }
    let tr = json(&p.join("track/track.json"));
    assert_eq!(tr["samples"], 800);
    assert_eq!(tr["true_events"][0]["coordinate"], "VC C3");
    let pred = std::fs::read_to_string(p.join("track/predictions.csv")).unwrap();
    assert_eq!(pred.lines().count(), 801);
    assert!(
        pred.lines().nth(401).unwrap().contains("VC C3"),
        "the damage column switches at 4 s"
    );
}

#[test]
fn bad_input_names_the_problem_and_writes_nothing() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();

    let e = fails(
        &[
            "sim",
            "record",
            "--damage",
            "VC A1, VC A9",
            "--seconds",
            "1",
            "--out",
            "x.csv",
        ],
        p,
    );
    assert!(e.contains("VC A9"), "{e}");
    assert!(!p.join("x.csv").exists());

    let e = fails(
        &[
            "sim",
            "record",
            "--damage",
            "VC A1, XX B2",
            "--seconds",
            "1",
            "--out",
            "x.csv",
        ],
        p,
    );
    assert!(e.contains("XX B2"), "{e}");

    let e = fails(
        &[
            "sim",
            "record",
            "--damage",
            "VC A1, HC B3, VC B4, B C0",
            "--seconds",
            "1",
            "--out",
            "x.csv",
        ],
        p,
    );
    assert!(e.contains("at most 3"), "{e}");
    assert!(!p.join("x.csv").exists());

    // NaN in a CSV: the error names file and line.
    let csv = "t_s,px_m,py_m,pz_m,qw,qx,qy,qz\n0,0,0,0.068,1,0,0,0\n0.01,0,NaN,0.068,1,0,0,0\n";
    std::fs::write(p.join("nan.csv"), csv).unwrap();
    let e = fails(
        &["sim", "wrench", "--input", "nan.csv", "--out", "o.csv"],
        p,
    );
    assert!(e.contains("nan.csv") && e.contains("line 3"), "{e}");
    assert!(!p.join("o.csv").exists());

    // The same through leap-data's reader (a full dataset row with NaN).
    let full = "t_s,px_m,py_m,pz_m,qw,qx,qy,qz,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm,specimen,damage\n\
                0,0,0,0.068,1,0,0,0,0,0,0,0,0,0,s,\n\
                0.01,0,0,0.068,1,0,0,0,0,NaN,0,0,0,0,s,\n";
    std::fs::write(p.join("nan_full.csv"), full).unwrap();
    let e = fails(&["train", "--data", "nan_full.csv", "--out", "m"], p);
    assert!(e.contains("nan_full.csv") && e.contains('3'), "{e}");
    assert!(!p.join("m").exists());

    // Missing files name themselves.
    let e = fails(
        &[
            "adapt",
            "--model",
            "no_model",
            "--window",
            "nowhere.csv",
            "--out",
            "w.json",
        ],
        p,
    );
    assert!(e.contains("no_model"), "{e}");
    assert!(!p.join("w.json").exists());
    let e = fails(&["train", "--data", "missing.leapbin", "--out", "m"], p);
    assert!(e.contains("missing.leapbin"), "{e}");

    // A bad damage label inside a dataset names the file and the token.
    let bad = full.replace("NaN", "0").replace(",s,\n", ",s,VC Q1\n");
    std::fs::write(p.join("badlabel.csv"), bad).unwrap();
    let e = fails(&["train", "--data", "badlabel.csv", "--out", "m"], p);
    assert!(e.contains("badlabel.csv") && e.contains("VC Q1"), "{e}");

    let e = fails(&["demo", "--scale=-1", "--out", "r"], p);
    assert!(e.contains("--scale"), "{e}");
    assert!(!p.join("r").exists());
}

/// Drops wall-clock fields and the thread count, the only ones allowed to differ between runs.
fn strip_timings(v: &mut Value) {
    match v {
        Value::Object(m) => {
            for k in [
                "timings",
                "timings_s",
                "adapt_s",
                "adapt_compute_s",
                "adapt_steps_s",
                "samples_per_s",
                "wall_s",
                "threads",
                "update_us",
                "batch_solve_from_cache_ms",
            ] {
                m.remove(k);
            }
            for (_, x) in m.iter_mut() {
                strip_timings(x);
            }
        }
        Value::Array(a) => a.iter_mut().for_each(strip_timings),
        _ => {}
    }
}

#[test]
fn demo_quick_writes_the_report_and_plots_and_is_deterministic() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let out = ok(&["demo", "--quick", "--seed", "3", "--out", "a"], p);
    assert!(out.contains("mean MSE reduction"), "{out}");
    assert!(out.contains("(N cm)^2"), "{out}");
    // The second run on one thread: the numbers must not depend on the thread count.
    let o = leap_env(
        &["demo", "--quick", "--seed", "3", "--out", "b"],
        p,
        &[("RAYON_NUM_THREADS", "1")],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let a = json(&p.join("a/report.json"));
    for k in [
        "detection_delay_s",
        "false_alarms_per_hour",
        "recovery_s",
        "update_us",
    ] {
        assert!(a["online"].get(k).is_some(), "online.{k} missing");
    }
    assert!(p.join("a/online_error_over_time.png").exists());
    // Each pre-event alarm names a detection stream and falls before that stream's event.
    let fa = &a["online"]["false_alarms"];
    let streams = a["online"]["detection_delay_s"]["per_event"]
        .as_object()
        .expect("online.detection_delay_s.per_event");
    for e in fa["pre_event_alarm_list"]
        .as_array()
        .expect("pre_event_alarm_list")
    {
        assert!(streams.contains_key(e["stream"].as_str().unwrap()), "{e}");
        assert!(
            e["t_s"].as_f64().unwrap() < e["event_t_s"].as_f64().unwrap(),
            "{e}"
        );
    }
    // Each event stream against itself recorded without the event: identical before it
    // (beyond the anti-alias filter's 0.1 s), or the figures compare different motions.
    let det = a["online"]["detectability"]["by_kind"]
        .as_object()
        .expect("online.detectability.by_kind");
    assert!(!det.is_empty());
    for (k, d) in det {
        assert_eq!(
            d["largest_change_before_event"].as_f64(),
            Some(0.0),
            "{k}: the streams with and without the event differ before it"
        );
        let of = d["of"].as_u64().unwrap();
        assert!(
            of > 0 && d["rms_2s_above_misfit"].as_u64().unwrap() <= of,
            "{k}"
        );
    }
    // The tracing task's target force is one of the candidates, the one whose
    // tuning trials on the undamaged wrist kept the most contact (ties to the
    // larger force), and the conditions ran with it.
    let tr = &a["tracing"];
    let tu = &tr["details"]["target_force_tuning"];
    let cand: Vec<f64> = tu["candidates_n"]
        .as_array()
        .expect("tracing.details.target_force_tuning.candidates_n")
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let contact: Vec<f64> = tu["contact_fraction"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(cand.len(), contact.len());
    let chosen = tu["chosen_target_force_n"].as_f64().unwrap();
    let i = cand
        .iter()
        .position(|c| *c == chosen)
        .expect("chosen is a candidate");
    for (j, c) in contact.iter().enumerate() {
        assert!((0.0..=1.0).contains(c), "{c}");
        assert!(
            *c < contact[i] || (*c == contact[i] && cand[j] <= chosen),
            "candidate {} N kept {c} of the path, the chosen {chosen} N {}",
            cand[j],
            contact[i]
        );
    }
    assert_eq!(
        tr["settings"]["task"]["controller"]["target_force_n"].as_f64(),
        Some(chosen)
    );
    let tuning_seeds = tu["seeds"].as_array().unwrap();
    assert!(!tuning_seeds.is_empty());
    let sh = &a["single_hsa"];
    for k in [
        "mean_mse_reduction",
        "mean_component_error_reduction",
        "per_damage",
        "out_of_distribution",
        "baselines",
        "adapt_compute_s",
        "mean_mse_reduction_ci95",
        "worst_mse_reduction",
        "seeds_per_damage",
        "verdicts",
        "uncertainty",
    ] {
        assert!(sh.get(k).is_some(), "single_hsa.{k} missing");
    }
    let ci = sh["mean_mse_reduction_ci95"].as_array().unwrap();
    let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
    let m = sh["mean_mse_reduction"].as_f64().unwrap();
    assert!(lo <= m && m <= hi, "{lo} {m} {hi}");
    assert!(sh["worst_mse_reduction"].as_f64().unwrap() <= m);
    let n_verdicts: u64 = sh["verdicts"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(
        n_verdicts as usize,
        sh["per_damage"].as_array().unwrap().len()
    );
    for k in ["coverage_1sigma", "coverage_2sigma"] {
        let c = arr6(&sh["uncertainty"][k]);
        assert!(c.iter().all(|v| (0.0..=1.0).contains(v)), "{k} {c:?}");
    }
    // The quick demo must exercise the acceptance path end to end: at least one
    // window's weights accepted (wholly or per component) and the prediction
    // changed by them, so that its mean reduction is not 0 by construction.
    // Whether a one-minute model gains on three specimens is chance (seed 3:
    // +17.7% on the twin of 2026-12-17, -0.9% on the pulled-lattice twin); the
    // gain is measured by the full demo over 216 specimens (README).
    assert!(m.is_finite() && m != 0.0, "mean MSE reduction {m}");
    let per = sh["per_damage"].as_array().unwrap();
    assert!(!per.is_empty());
    let adapted: Vec<&Value> = per
        .iter()
        .filter(|r| {
            matches!(
                r["verdict"].as_str(),
                Some("accepted") | Some("partially_accepted")
            )
        })
        .collect();
    assert!(!adapted.is_empty(), "no window's weights accepted");
    for r in &adapted {
        assert_ne!(
            arr6(&r["mse_after"]),
            arr6(&r["mse_before"]),
            "{}: accepted weights left the prediction unchanged",
            r["damage"]
        );
    }
    let mean_of_per = per
        .iter()
        .map(|r| r["mse_reduction"].as_f64().unwrap())
        .sum::<f64>()
        / per.len() as f64;
    assert!((mean_of_per - m).abs() < 1e-9, "{mean_of_per} vs {m}");
    for r in per {
        assert!(r["damage"].as_str().unwrap().starts_with("VC "));
        for k in ["mse_before", "mse_after", "mse_oracle"] {
            let si = arr6(&r[k]);
            let paper = arr6(&r[format!("{k}_paper").as_str()]);
            assert!(si.iter().all(|v| v.is_finite() && *v >= 0.0), "{k}");
            assert!((paper[3] - si[3] * 1e4).abs() <= 1e-9 * paper[3].abs().max(1.0));
        }
    }
    let ood = &sh["out_of_distribution"];
    for k in ["repaired", "sequential", "horizontal_cut"] {
        assert!(ood.get(k).is_some(), "out_of_distribution.{k} missing");
    }
    let seq = ood["sequential"]["hsas"].as_array().unwrap();
    assert_eq!(
        seq[0]["states"].as_array().unwrap().len(),
        3,
        "HSA 1 has three damages"
    );
    let baselines = sh["baselines"].as_object().unwrap();
    for k in [
        "fine_tune_last_layer",
        "linear_on_pose_features",
        "mlp_without_latent_intact_data",
    ] {
        assert!(baselines.contains_key(k), "baseline {k} missing");
    }
    let med = sh["adapt_compute_s"]["median"].as_f64().unwrap();
    assert!(med > 0.0 && med <= sh["adapt_compute_s"]["max"].as_f64().unwrap());
    assert!(a["settings"].is_object() && a["units"].is_object());
    // Damage diagnosis section: accuracies in [0, 1], one entry per coordinate evaluated.
    let dg = &a["diagnosis"];
    for k in [
        "top1_accuracy",
        "top3_accuracy",
        "kind_accuracy",
        "strut_accuracy",
        "height_accuracy",
    ] {
        let v = dg[k].as_f64().unwrap_or(f64::NAN);
        assert!((0.0..=1.0).contains(&v), "diagnosis.{k} = {v}");
    }
    assert_eq!(dg["per_coordinate"].as_array().unwrap().len(), 6);
    assert!(p.join("a/diagnosis_likelihood_grids.png").exists());
    for plot in a["plots"].as_array().unwrap() {
        let f: PathBuf = p.join("a").join(plot.as_str().unwrap());
        let bytes = std::fs::read(&f).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{}", f.display());
    }
    assert!(p.join("a/improvement_grid_vertical_cuts.png").exists());
    assert!(p.join("a/error_over_time_01.png").exists());

    assert!(
        a["wrist"]["diagnostics"].is_string(),
        "wrist diagnostics only with --wrist-diagnostics"
    );
    let mut a = a;
    let mut b = json(&p.join("b/report.json"));
    strip_timings(&mut a);
    strip_timings(&mut b);
    assert_eq!(a, b, "same seed, different numbers");

    // Another seed gives other numbers (the seed is really used).
    ok(&["demo", "--quick", "--seed", "4", "--out", "c"], p);
    let mut c = json(&p.join("c/report.json"));
    strip_timings(&mut c);
    assert_ne!(a["single_hsa"]["per_damage"], c["single_hsa"]["per_damage"]);
}

#[test]
fn characterize_writes_json_and_plot_and_campaign_writes_a_manifest() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let s = ok(
        &[
            "sim",
            "characterize",
            "--specimens",
            "2",
            "--reference-seconds",
            "2",
            "--json",
            "out/char.json",
        ],
        p,
    );
    assert!(s.contains("N/mm"), "{s}");
    let c = json(&p.join("out/char.json"));
    let kz = |k: &str| c["kz_n_per_mm"][k]["mean"].as_f64().unwrap();
    // The calibration's targets: intact HSAs 0.33-0.36 N/mm (measured spread of
    // five), a vertical cut softer than intact.
    assert!(
        (0.30..=0.39).contains(&kz("intact")),
        "intact {}",
        kz("intact")
    );
    assert!(
        kz("one_vertical_cut") < kz("intact"),
        "{}",
        c["kz_n_per_mm"]
    );
    assert!(kz("repaired") > 0.0);
    assert!(!c["kz_vs_twist"].as_array().unwrap().is_empty());
    for k in ["intact", "one_vertical_cut", "burned", "repaired"] {
        let row = c["reference_error"][k].as_array().unwrap();
        assert_eq!(row.len(), 6, "{k}");
        assert!(
            row.iter().all(|v| v.as_f64().unwrap() >= 0.0),
            "{k}: {row:?}"
        );
    }
    let cases = c["reference_check"]["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4);
    assert_eq!(cases[0]["poses"].as_u64().unwrap(), 6, "2 s at 2.5 Hz");
    assert!(cases[0]["restarts_from_rest"].is_u64());
    assert!(
        cases[0].get("per_pose").is_none(),
        "per-pose data only when asked"
    );
    assert_eq!(c["reference_check"]["trajectory_seed"].as_u64(), Some(1));
    // pose by pose, along another trajectory
    ok(
        &[
            "sim",
            "characterize",
            "--specimens",
            "2",
            "--reference-seconds",
            "1",
            "--reference-trajectory-seed",
            "3",
            "--reference-per-pose",
            "--json",
            "out/char3.json",
        ],
        p,
    );
    let c3 = json(&p.join("out/char3.json"));
    assert_eq!(c3["reference_check"]["trajectory_seed"].as_u64(), Some(3));
    for case in c3["reference_check"]["cases"].as_array().unwrap() {
        let per = case["per_pose"].as_array().unwrap();
        assert_eq!(per.len() as u64, case["poses"].as_u64().unwrap());
        for q in per {
            assert_eq!(q["reference"].as_array().unwrap().len(), 6);
            assert_eq!(q["production"].as_array().unwrap().len(), 6);
            assert!(q["shortening_m"].as_f64().unwrap().is_finite());
        }
    }
    assert_eq!(
        &std::fs::read(p.join("out/char.png")).unwrap()[1..4],
        b"PNG"
    );

    let e = fails(&["sim", "campaign", "--scale", "zero", "--out", "camp"], p);
    assert!(e.contains("--scale"), "{e}");
    assert!(!p.join("camp").exists());

    // The smallest campaign (every HSA at leap-sim's minimum length).
    let s = ok(
        &[
            "sim", "campaign", "--scale", "0.0001", "--seed", "2", "--out", "camp",
        ],
        p,
    );
    assert!(s.contains("camp"), "{s}");
    let m = json(&p.join("camp/manifest.json"));
    assert!(m["items"].as_array().unwrap().len() >= 89);
    let train: Vec<_> = std::fs::read_dir(p.join("camp/train")).unwrap().collect();
    assert!(train.len() >= 89, "{} training files", train.len());
}

/// `leap export` then `leap import` through a ROS 2 bag gives back the recording: the
/// same grid (100 Hz), poses and wrenches, and the labels from TOPICS.toml.
#[test]
fn export_then_import_round_trips_a_recording_through_a_bag() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    ok(
        &[
            "sim",
            "record",
            "--damage",
            "VC B4",
            "--specimen-seed",
            "3",
            "--seconds",
            "4",
            "--seed",
            "1",
            "--out",
            "rec.csv",
        ],
        p,
    );
    let out = ok(
        &[
            "export", "--format", "mcap", "--input", "rec.csv", "--out", "rec.mcap",
        ],
        p,
    );
    assert!(out.contains("rec.mcap"), "{out}");
    std::fs::write(
        p.join("topics.toml"),
        "[pose]\nparent = \"hsa_base\"\nchild = \"hsa_top\"\n\
         [wrench]\ntopic = \"/leap/wrench\"\n\
         [metadata]\nspecimen = \"bagged\"\ndamage = \"VC B4\"\n",
    )
    .unwrap();
    ok(
        &[
            "import",
            "rec.mcap",
            "--topics",
            "topics.toml",
            "--out",
            "back.csv",
            "--report",
            "import.json",
        ],
        p,
    );
    let orig = leap_data::read_dataset(&p.join("rec.csv")).unwrap();
    let back = leap_data::read_dataset(&p.join("back.csv")).unwrap();
    assert_eq!(back.len(), 1);
    assert_eq!(back[0].specimen, "bagged");
    assert_eq!(back[0].damage, "VC B4");
    let (o, b) = (&orig[0], &back[0]);
    // The bag starts at the first sample, so the grids coincide up to the last instant.
    assert!(
        b.len() + 1 >= o.len() && b.len() <= o.len(),
        "{} vs {}",
        b.len(),
        o.len()
    );
    for i in 0..b.len() {
        assert!(
            (b.t_s[i] - (o.t_s[i] - o.t_s[0])).abs() < 1e-6,
            "row {i} time"
        );
        let dp = (b.poses[i].translation.vector - o.poses[i].translation.vector).norm();
        assert!(dp < 1e-9, "row {i}: position differs by {dp} m");
        for c in 0..6 {
            assert!(
                (b.wrenches[i][c] - o.wrenches[i][c]).abs() < 1e-9,
                "row {i} comp {c}"
            );
        }
    }
    let report = json(&p.join("import.json"));
    assert!(report.is_object(), "{report}");
    // A bag that is not there is named, and no output appears.
    let err = fails(
        &[
            "import",
            "missing.mcap",
            "--topics",
            "topics.toml",
            "--out",
            "x.csv",
        ],
        p,
    );
    assert!(err.contains("missing.mcap"), "{err}");
    assert!(!p.join("x.csv").exists());
}

/// `leap demo wrist --quick --wrist-diagnostics`: the diagnostics section is written, its
/// invariants hold (a twin does not differ from itself; the camera noise only adds error).
/// Without the flag it is not computed (checked in the quick-demo test).
#[test]
fn demo_wrist_diagnostics_section() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    ok(
        &[
            "demo",
            "wrist",
            "--quick",
            "--wrist-diagnostics",
            "--out",
            "d",
        ],
        p,
    );
    let r = json(&p.join("d/report.json"));
    let g = &r["wrist"]["diagnostics"];
    let n = r["wrist"]["configurations"].as_array().unwrap().len();
    let sep = g["twin_separation"].as_array().unwrap();
    assert_eq!(sep.len(), n);
    for (i, row) in sep.iter().enumerate() {
        let row = row.as_array().unwrap();
        assert_eq!(row[i].as_f64(), Some(0.0), "a twin against itself");
        assert!(row.iter().all(|v| v.as_f64().is_some_and(|x| x >= 0.0)));
    }
    let at = |k: &str| -> Vec<f64> {
        g[k].as_array()
            .unwrap_or_else(|| panic!("{k} missing: {g}"))
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    for (t, m) in at("twin_at_true_pose")
        .iter()
        .zip(at("twin_at_measured_pose"))
    {
        assert!(
            t.is_finite() && *t < m,
            "true-pose {t} vs measured-pose {m}"
        );
    }
    for k in [
        "window_in_sample",
        "adapt_recording_held_out",
        "test_in_sample",
        "plain_least_squares_diagonal",
        "inputs_outside_training_3sigma",
        "hsa_force_mean_n",
        "total_force_std_n",
    ] {
        let v = at(k);
        assert_eq!(v.len(), n, "{k}");
        assert!(v.iter().all(|x| x.is_finite() && *x >= 0.0), "{k}: {v:?}");
    }
    let tp = &g["with_true_poses"];
    assert_eq!(tp["error_matrix"].as_array().unwrap().len(), n);
    assert!(tp["mean_error_reduction"].as_f64().unwrap().is_finite());
}

/// `leap sim characterize | head`: a reader that goes away ends `leap` by SIGPIPE,
/// quietly, not with a panic about a broken pipe.
#[cfg(unix)]
#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_leap"))
        .args(["sim", "characterize", "--reference-seconds", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before `leap` has printed anything (it computes first).
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(
        out.status.signal(),
        Some(libc_sigpipe()),
        "{:?}",
        out.status
    );
}

fn libc_sigpipe() -> i32 {
    13 // SIGPIPE on Linux and the BSDs
}

/// `leap sim wrist-rom` with the reference check: the six HSAs' rows and their
/// pooled row, the rest equilibria on both models, in the JSON as printed;
/// bad check flags are named errors.
#[test]
fn wrist_rom_checks_the_wrists_hsas_against_the_reference() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let s = ok(
        &[
            "sim",
            "wrist-rom",
            "--coverage-seconds",
            "0",
            "--reference-seconds",
            "1",
            "--json",
            "rom.json",
        ],
        p,
    );
    assert!(s.contains("pooled"), "{s}");
    assert!(s.contains("on the nonlinear references"), "{s}");
    let c = json(&p.join("rom.json"));
    let r = &c["reference_check"];
    let hsas = r["per_hsa"].as_array().unwrap();
    assert_eq!(hsas.len(), 6, "{r}");
    for h in hsas {
        // 1 s of 100 Hz samples, every 20th
        let n = h["poses"].as_u64().unwrap() + h["failed_poses"].as_array().unwrap().len() as u64;
        assert_eq!(n, 5, "{h}");
        assert!(h.get("per_pose").is_none(), "per-pose data only when asked");
    }
    let pooled: Vec<f64> = r["pooled_relative_rms_error"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        pooled.iter().all(|e| e.is_finite() && *e >= 0.0),
        "{pooled:?}"
    );
    // the unloaded wrist at rest stands on both models, close together
    let dp = r["rest"]["position_difference_m"].as_f64().unwrap();
    assert!(dp < 2e-4, "{}", r["rest"]);
    assert!(c["load_ramp"].is_null(), "the load ramp only when asked");
    for (flag, value, says) in [
        ("--reference-pose-hz", "0", "--reference-pose-hz"),
        ("--reference-pose-hz", "400", "(0, 100]"),
        ("--reference-seconds", "nan", "--reference-seconds"),
        ("--reference-load", "1,2,3,4,5,x", "six numbers"),
        ("--reference-load", "0,0,inf,0,0,0", "six finite"),
    ] {
        let e = fails(
            &["sim", "wrist-rom", "--coverage-seconds", "0", flag, value],
            p,
        );
        assert!(e.contains(says), "{flag} {value}: {e}");
    }
}

/// `--reference-load`: both wrists under the load in steps, in the JSON and
/// printed; the rest step is the rest check's.
#[test]
fn wrist_rom_ramps_a_load_onto_both_wrists() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let s = ok(
        &[
            "sim",
            "wrist-rom",
            "--coverage-seconds",
            "0",
            "--reference-seconds",
            "0",
            "--reference-load",
            "0,0,-0.5,0,0,0",
            "--reference-load-steps",
            "2",
            "--json",
            "rom.json",
        ],
        p,
    );
    assert!(
        s.contains("the production wrist stands to 100.0% of the load"),
        "{s}"
    );
    let c = json(&p.join("rom.json"));
    let r = &c["load_ramp"];
    let steps = r["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 3, "{r}");
    assert_eq!(r["reference_stands_to"].as_f64(), Some(1.0), "{r}");
    // half a newton more on a platform of about 0.75 N sinks it, on both
    let z = |k: usize, who: &str| steps[k][who]["translation"][2].as_f64().unwrap();
    for who in ["production", "reference"] {
        assert!(z(2, who) < z(1, who) && z(1, who) < z(0, who), "{who}: {r}");
    }
    let dp0 = steps[0]["position_difference_m"].as_f64().unwrap();
    assert!(dp0 < 2e-4, "{r}");
}
