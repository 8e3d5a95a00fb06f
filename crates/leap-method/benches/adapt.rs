//! Adaptation and inference compute, each beside its floor measured in the same run.
//!
//! For 3,000 window samples and 30 ensemble members, predictors 12-128x3-6 and
//! 12-256x3-6: the time of `adapt` split into its
//! steps, the SVD solver for comparison, batched `predict_adapted`, and the
//! one-sample `AdaptedPredictor`. Floor = FLOPs / the best f32 matmul rate of
//! this run (a 2048^3 product on all threads, the better of `gemm` and PyTorch;
//! one thread on a k x h x h product for the single-sample path). The same step
//! in PyTorch is timed in the same run by `benches/pytorch/peer.py` (set
//! `LEAP_TORCH_PYTHON`), and only that ratio is printed. Each figure is given as
//! the median of its repetitions and as the best one (the least disturbed by other
//! work on a shared machine), for us and for PyTorch alike.
//! Run: `cargo bench -p leap-method --bench adapt`.

use leap_method::synthetic::SyntheticProblem;
use leap_method::*;
use std::time::Instant;

mod common;
use common::{gemm_rate, median, min, torch_peer_json, FloorRate};

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    println!("threads: {}", rayon::current_num_threads());
    let p = SyntheticProblem::new(54, 3, 1);
    let data = p.campaign(1, 300, 2);
    let win = p.recording(
        "win",
        {
            let mut d = vec![false; 54];
            d[3] = true;
            d[40] = true;
            d
        },
        3000,
        9,
    );
    let (n, k) = (3000usize, 30usize);
    let floor_rate = FloorRate::measure();
    println!("{}", floor_rate.describe());
    let best = floor_rate.gflops;
    for h in [128usize, 256] {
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
            n_samples: 4000,
            n_restarts: 2,
            ..EnsembleConfig::default()
        })
        .unwrap();
        let f = 9usize;
        let fwd_flops =
            (n * k) as f64 * (2.0 * (h * h * 2 + h * 6) as f64) + n as f64 * 2.0 * (f * h) as f64;
        let solve_flops = 6.0 * 2.0 * (n * k * k) as f64;
        let skinny = gemm_rate(4096, h, h, gemm::Parallelism::Rayon(0));
        let rate = best;
        let rate1 = gemm_rate(k, h, h, gemm::Parallelism::None);
        let floor = (fwd_flops + solve_flops) / (rate * 1e9);
        let w = Window {
            poses: &win.poses,
            extra: None,
            wrenches: &win.wrenches,
        };
        let _ = adapt(&m, &w, &AdaptConfig::default()).unwrap();
        let mut fw = Vec::new();
        let mut so = Vec::new();
        let mut tot = Vec::new();
        let mut pre = Vec::new();
        let mut last = None;
        // The gemm path of the ensemble forward pass, interleaved with the packed
        // kernel's repetitions so that both see the same load (see `crate::dense`).
        let mut fw_gemm = Vec::new();
        for _ in 0..9 {
            leap_method::set_packed_kernel(false);
            fw_gemm.push(
                adapt(&m, &w, &AdaptConfig::default())
                    .unwrap()
                    .timings
                    .ensemble_forward_s,
            );
            leap_method::set_packed_kernel(true);
            let a = adapt(&m, &w, &AdaptConfig::default()).unwrap();
            fw.push(a.timings.ensemble_forward_s);
            so.push(a.timings.solve_s);
            pre.push(a.timings.preprocessing_s);
            tot.push(a.timings.ensemble_forward_s + a.timings.solve_s);
            last = Some(a);
        }
        let a = last.unwrap();
        let svd: Vec<f64> = (0..3)
            .map(|_| {
                adapt(
                    &m,
                    &w,
                    &AdaptConfig {
                        solver: Solver::Svd,
                        ..AdaptConfig::default()
                    },
                )
                .unwrap()
                .timings
                .solve_s
            })
            .collect();
        let t = median(tot.clone()) * 1e3;
        let t_min = min(&tot) * 1e3;
        let hs = h.to_string();
        let peer = torch_peer_json(&["adapt", "--hidden", &hs, "--n", "3000", "--k", "30"]);
        let ms_of = |key: &str| {
            peer.as_ref()
                .and_then(|v| v.get(key))
                .and_then(|x| x.as_f64())
                .map(|s| s * 1e3)
        };
        let (torch, torch_min) = (ms_of("median_s"), ms_of("min_s"));
        let vs_torch = match (torch, torch_min) {
            (Some(ms), Some(ms_min)) => format!(
                "PyTorch same run {ms:.1} ms (best {ms_min:.1}) -> {:.2}x faster (best vs best {:.2}x)",
                ms / t,
                ms_min / t_min
            ),
            (Some(ms), None) => format!("PyTorch same run {ms:.1} ms -> {:.2}x faster", ms / t),
            _ => "PyTorch not measured".to_string(),
        };
        println!(
            "adapt 12-{h}x3-6, N={n}, K={k}: forward+solve {t:.1} ms (best {t_min:.1}; forward {:.1} ms (best {:.1}), normal-equation solve {:.2} ms (best {:.2}), SVD solve {:.1} ms, preprocessing {:.2} ms); floor {:.1} ms ({:.2} GFLOP at {rate:.1} GFLOP/s; the step's own 4096x{h}x{h} shape runs at {skinny:.1} with gemm) -> {:.2}x floor (best {:.2}x); {vs_torch}; cond {:.1e}, ridge {}",
            median(fw.clone()) * 1e3,
            min(&fw) * 1e3,
            median(so.clone()) * 1e3,
            min(&so) * 1e3,
            median(svd) * 1e3,
            median(pre) * 1e3,
            floor * 1e3,
            (fwd_flops + solve_flops) / 1e9,
            t / (floor * 1e3),
            t_min / (floor * 1e3),
            a.condition_number.iter().cloned().fold(0.0, f64::max),
            a.ridge_lambda.is_some()
        );
        println!(
            "  same run, forward on the gemm path instead of the packed kernel: {:.1} ms (best {:.1})",
            median(fw_gemm.clone()) * 1e3,
            min(&fw_gemm) * 1e3
        );
        // Batched inference over the same 3000 poses.
        let mut bt = Vec::new();
        let mut bt_gemm = Vec::new();
        for _ in 0..7 {
            leap_method::set_packed_kernel(false);
            let t0 = Instant::now();
            let _ = predict_adapted(&m, &a.weights, &win.poses, None).unwrap();
            bt_gemm.push(t0.elapsed().as_secs_f64());
            leap_method::set_packed_kernel(true);
            let t0 = Instant::now();
            let _ = predict_adapted(&m, &a.weights, &win.poses, None).unwrap();
            bt.push(t0.elapsed().as_secs_f64());
        }
        let bfloor = fwd_flops / (rate * 1e9);
        let b = median(bt.clone());
        let b_min = min(&bt);
        println!("predict_adapted batched {n} samples: {:.1} ms (best {:.1}; {:.2} us/sample); floor {:.1} ms -> {:.2}x floor (best {:.2}x); same run on the gemm path {:.1} ms (best {:.1})", b * 1e3, b_min * 1e3, b * 1e6 / n as f64, bfloor * 1e3, b / bfloor, b_min / bfloor, median(bt_gemm.clone()) * 1e3, min(&bt_gemm) * 1e3);
        let mut live = AdaptedPredictor::new(&m, &a.weights).unwrap();
        let reps = 2000;
        let t0 = Instant::now();
        let mut acc = 0.0;
        for i in 0..reps {
            acc += live.predict(&win.poses[i % n], None).unwrap()[2];
        }
        let per = t0.elapsed().as_secs_f64() / reps as f64;
        let one_floor =
            (k as f64 * 2.0 * (h * h * 2 + h * 6) as f64 + 2.0 * (f * h) as f64) / (rate1 * 1e9);
        println!(
            "AdaptedPredictor one sample: {:.1} us ({:.0} samples/s; 100 Hz x 6 HSAs needs 600/s); single-thread floor {:.1} us at {rate1:.1} GFLOP/s -> {:.2}x floor (checksum {acc:.3})",
            per * 1e6,
            1.0 / per,
            one_floor * 1e6,
            per / one_floor
        );
    }
}
