//! Six-actuator adaptation compute beside its floor and beside PyTorch, in one run.
//!
//! The paper's wrist step: a window of 60 s at 100 Hz (N = 6000), A = 6 actuators x K = 30
//! members of one shared 12-128x3-6 wrench predictor (A K = 180 member evaluations per
//! sample), every member's wrench carried into the F/T frame, then one least squares per
//! wrench component over 180 weights (the paper: 4.5 s on an RTX 3080 laptop GPU).
//! Timed: `adapt_multi` with the paper's plain least squares (`blocked_cv_folds = 0`,
//! what the PyTorch peer does) and with the default blocked cross-validation. Floor =
//! FLOPs (forward rows x the predictor's matmuls after the shared first layer, plus the
//! six 6000 x 180 Gram matrices) / the best f32 matmul rate of the same run (a 2048^3
//! product; the rate of the step's own 4096 x 128 x 128 shape is printed beside it). The PyTorch peer (benches/pytorch/wrist_adapt_peer.py) runs
//! the same step on the same machine when `$LEAP_TORCH_PYTHON` (else `$LEAP_PYTHON`, else `python3`) imports
//! torch; otherwise the bench says that torch is missing.
//! Run: `cargo bench -p leap-method --bench wrist_adapt` (`-- --quick`: N = 1500).

use leap_method::synthetic::SyntheticProblem;
use leap_method::*;
use nalgebra::{Isometry3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::process::Command;

mod common;
use common::{gemm_rate, median, FloorRate};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--list") {
        return;
    }
    let quick = args.iter().any(|a| a == "--quick");
    let (na, k, h) = (6usize, 30usize, 128usize);
    let n = if quick { 1500 } else { 6000 };
    let reps = if quick { 2 } else { 5 };
    let threads = rayon::current_num_threads();
    println!("threads: {threads}; A = {na} actuators, K = {k}, N = {n}, predictor 12-{h}x3-6");
    let p = SyntheticProblem::new(54, 3, 1);
    let data = p.campaign(1, 200, 2);
    let cfg = ModelConfig {
        predictor_hidden: vec![h, h, h],
        ..ModelConfig::default()
    };
    let tc = TrainConfig {
        max_epochs: 1,
        val_fraction: 0.0,
        batch_size: 1024,
        ..TrainConfig::default()
    };
    let (mut m, _) = LeapModel::train(&p.scheme, &data, &cfg, &tc, &NoProgress).unwrap();
    m.build_ensemble(&EnsembleConfig {
        n_samples: 2000,
        k,
        n_restarts: 1,
        ..EnsembleConfig::default()
    })
    .unwrap();
    // Six actuators on a ring, bases turned by random servo angles per sample.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let poses: Vec<Vec<Pose>> = (0..na)
        .map(|_| SyntheticProblem::poses(n, &mut rng))
        .collect();
    let bases: Vec<Vec<Pose>> = (0..na)
        .map(|a| {
            let ang = a as f64 * std::f64::consts::TAU / na as f64;
            (0..n)
                .map(|_| {
                    Isometry3::new(
                        Vector3::new(0.045 * ang.cos(), 0.045 * ang.sin(), 0.0),
                        Vector3::new(0.0, 0.26, ang + rng.random_range(-1.5..1.5)),
                    )
                })
                .collect()
        })
        .collect();
    let acts: Vec<ActuatorInputs> = (0..na)
        .map(|a| ActuatorInputs {
            poses: &poses[a],
            extra: None,
            t_common_base: &bases[a],
        })
        .collect();
    let truth = predict_multi(&m, &MultiEnsembleWeights::uniform(&m, na).unwrap(), &acts).unwrap();
    let targets: Vec<Wrench> = truth
        .iter()
        .map(|w| std::array::from_fn(|c| w[c] * 1.1 + rng.random_range(-0.05..0.05)))
        .collect();
    let window = MultiWindow {
        actuators: &acts,
        wrenches: &targets,
    };
    let f = 9usize;
    let rows = (na * n * k) as f64;
    let fwd_flops =
        rows * 2.0 * (h * h * 2 + h * 6) as f64 + (na * n) as f64 * 2.0 * (f * h) as f64;
    let solve_flops = 6.0 * 2.0 * n as f64 * ((na * k) * (na * k)) as f64;
    let skinny = gemm_rate(4096, h, h, gemm::Parallelism::Rayon(0));
    let floor_rate = FloorRate::measure();
    let rate = floor_rate.gflops;
    println!(
        "{}; the step's 4096x{h}x{h} shape {skinny:.1} GFLOP/s with gemm",
        floor_rate.describe()
    );
    let floor_s = (fwd_flops + solve_flops) / (rate * 1e9);
    for (label, folds) in [
        ("plain least squares (the paper's)", 0usize),
        ("default (5-block cross-validation)", 5),
    ] {
        let ac = AdaptConfig {
            blocked_cv_folds: folds,
            ..AdaptConfig::default()
        };
        let _ = adapt_multi(&m, &window, &ac).unwrap();
        let mut fw = Vec::new();
        let mut so = Vec::new();
        let mut tot = Vec::new();
        let mut last = None;
        for _ in 0..reps {
            let a = adapt_multi(&m, &window, &ac).unwrap();
            fw.push(a.timings.ensemble_forward_s + a.timings.preprocessing_s);
            so.push(a.timings.solve_s);
            tot.push(a.timings.total_s);
            last = Some(a);
        }
        let a = last.unwrap();
        let t = median(tot);
        println!(
            "adapt_multi, {label}: {:.3} s (forward {na}x{k} members + carry {:.3} s, solve {:.3} s); floor {:.3} s ({:.1} GFLOP at {rate:.1} GFLOP/s) -> {:.2}x floor; max cond {:.1e}, ridge {}",
            t,
            median(fw),
            median(so),
            floor_s,
            (fwd_flops + solve_flops) / 1e9,
            t / floor_s,
            a.condition_number.iter().cloned().fold(0.0, f64::max),
            a.ridge_lambda.is_some()
        );
        if folds == 0 {
            peer(n, k, na, h, threads, t);
        }
    }
    println!("paper: 4.5 s on an RTX 3080 laptop GPU (PyTorch)");
}

/// Runs the PyTorch peer on the same machine, same sizes and thread count.
fn peer(n: usize, k: usize, na: usize, h: usize, threads: usize, ours_s: f64) {
    // The same variable as the other leap-method benches, then this bench's older one.
    let python = std::env::var("LEAP_TORCH_PYTHON")
        .or_else(|_| std::env::var("LEAP_PYTHON"))
        .unwrap_or_else(|_| "python3".into());
    let has_torch = Command::new(&python)
        .args(["-c", "import torch"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !has_torch {
        println!("PyTorch peer: skipped, `{python} -c \"import torch\"` fails (torch is missing; set LEAP_TORCH_PYTHON to a python with torch)");
        return;
    }
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/benches/pytorch/wrist_adapt_peer.py"
    );
    let out = Command::new(&python)
        .arg(script)
        .args([
            "--n",
            &n.to_string(),
            "--k",
            &k.to_string(),
            "--actuators",
            &na.to_string(),
        ])
        .args([
            "--hidden",
            &h.to_string(),
            "--threads",
            &threads.to_string(),
            "--reps",
            "3",
        ])
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let line = text.lines().last().unwrap_or("");
            let total = serde_json::from_str::<serde_json::Value>(line)
                .ok()
                .and_then(|v| v["total_s"].as_f64());
            match total {
                Some(t) => println!(
                    "PyTorch peer (same machine, same step, plain least squares): {line}\n  -> ours {:.2}x faster",
                    t / ours_s
                ),
                None => println!("PyTorch peer: unreadable output {line:?}"),
            }
        }
        Ok(o) => println!(
            "PyTorch peer failed: {}",
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ),
        Err(e) => println!("PyTorch peer could not start: {e}"),
    }
}
