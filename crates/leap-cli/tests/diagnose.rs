//! `leap diagnose` end to end on files written by `leap sim record`: the ranking is
//! printed and written as JSON; bad windows fail with a message naming the problem,
//! a non-zero exit and no JSON file.

mod common;

use std::path::Path;

use common::{fails, ok};

fn record(damage: &str, specimen: &str, secs: &str, seed: &str, out: &str, cwd: &Path) {
    ok(
        &[
            "sim",
            "record",
            "--damage",
            damage,
            "--specimen-seed",
            specimen,
            "--seconds",
            secs,
            "--seed",
            seed,
            "--out",
            out,
        ],
        cwd,
    );
}

#[test]
fn diagnose_ranks_states_of_a_recorded_window_and_refuses_bad_windows() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    std::fs::create_dir(p.join("train")).unwrap();
    record("", "1", "5", "1", "train/intact.csv", p);
    record("VC A1", "2", "5", "2", "train/vca1.leapbin", p);
    record("B C0", "3", "5", "3", "train/bc0.csv", p);
    ok(
        &[
            "train",
            "--data",
            "train",
            "--out",
            "model",
            "--epochs",
            "2",
            "--ensemble-samples",
            "300",
            "--seed",
            "1",
        ],
        p,
    );
    record("VC C3", "9", "4", "11", "window.csv", p);

    let s = ok(
        &[
            "diagnose",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--top",
            "5",
            "--json",
            "diag.json",
        ],
        p,
    );
    assert!(s.contains("posterior"), "{s}");
    assert!(s.contains("independent samples"), "{s}");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(p.join("diag.json")).unwrap()).unwrap();
    let ranking = v["diagnosis"]["ranking"].as_array().unwrap();
    assert_eq!(ranking.len(), 5, "--top 5");
    // Intact + 54 singles + the beam's pairs and triples.
    assert!(v["scored_states"].as_u64().unwrap() > 55, "{v}");
    let p0 = ranking[0]["posterior"].as_f64().unwrap();
    assert!(p0 > 0.0 && p0 <= 1.0);
    for w in ranking.windows(2) {
        assert!(w[0]["posterior"].as_f64() >= w[1]["posterior"].as_f64());
    }
    assert_eq!(v["diagnosis"]["marginals"].as_array().unwrap().len(), 54);
    // Printed names are the scheme's coordinate names.
    let label = ranking[0]["label"].as_str().unwrap();
    assert!(
        label.is_empty()
            || label.starts_with("VC ")
            || label.starts_with("HC ")
            || label.starts_with("B "),
        "{label}"
    );

    // A window too short to tell states apart.
    std::fs::write(
        p.join("short.csv"),
        "t_s,px_m,py_m,pz_m,qw,qx,qy,qz,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm,specimen,damage\n\
         0.00,0,0,0.1,1,0,0,0,0,0,1,0,0,0,s,\n\
         0.01,0,0,0.1,1,0,0,0,0,0,1,0,0,0,s,\n",
    )
    .unwrap();
    let e = fails(
        &[
            "diagnose",
            "--model",
            "model",
            "--window",
            "short.csv",
            "--json",
            "bad.json",
        ],
        p,
    );
    assert!(e.contains("short.csv") && e.contains("at least 20"), "{e}");
    // A broken row names its line.
    let text = std::fs::read_to_string(p.join("window.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[5] = lines[5].replacen(',', ",nan-ish,", 1);
    std::fs::write(p.join("broken.csv"), lines.join("\n")).unwrap();
    let e = fails(
        &[
            "diagnose",
            "--model",
            "model",
            "--window",
            "broken.csv",
            "--json",
            "bad.json",
        ],
        p,
    );
    assert!(e.contains("broken.csv"), "{e}");
    let e = fails(
        &[
            "diagnose",
            "--model",
            "nomodel",
            "--window",
            "window.csv",
            "--json",
            "bad.json",
        ],
        p,
    );
    assert!(e.contains("nomodel"), "{e}");
    let e = fails(
        &[
            "diagnose",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--top",
            "0",
        ],
        p,
    );
    assert!(e.contains("--top"), "{e}");
    assert!(!p.join("bad.json").exists());
}
