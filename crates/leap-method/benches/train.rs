//! Training throughput, beside the matmul floor measured in the same run.
//!
//! Prints, for a 12-256-256-6 predictor and the default 12-128x3-6 at batch 4096
//! with AdamW: samples/s of the real training step (`LeapModel::train`, encoder
//! included), the matmul rate of the `gemm` kernels and of candle's
//! `Tensor::matmul`, the floor `FLOPs per sample / best matmul rate of this run`,
//! and PyTorch's samples/s for the same predictor and batch timed in the same run
//! by `benches/pytorch/peer.py` (predictor only, so the comparison is
//! conservative for us). The floor's rate is the better of `gemm`'s and PyTorch's
//! 2048^3 product in this run. Ours is the mean over the steps of the better of two
//! short trainings, PyTorch's the mean over its steps and its best round, both
//! printed. Run: `cargo bench -p leap-method --bench train`.

use candle_core::{Device, Tensor};
use leap_method::synthetic::SyntheticProblem;
use leap_method::{LeapModel, ModelConfig, NoProgress, TrainConfig};
use std::time::Instant;

mod common;
use common::{gemm_rate, torch_peer_json, FloorRate};

fn candle_rate(m: usize, n: usize, k: usize) -> f64 {
    let a = Tensor::ones((m, k), candle_core::DType::F32, &Device::Cpu).unwrap();
    let b = Tensor::ones((k, n), candle_core::DType::F32, &Device::Cpu).unwrap();
    let _ = a.matmul(&b).unwrap();
    let t = Instant::now();
    let reps = 30;
    for _ in 0..reps {
        let _ = a.matmul(&b).unwrap();
    }
    2.0 * (m * n * k * reps) as f64 / t.elapsed().as_secs_f64() / 1e9
}

/// FLOPs of one training sample: forward 2*in*out per layer, backward weight
/// gradient 2*in*out per layer and input gradient 2*in*out per layer except the
/// first, where only the latent columns are needed.
fn step_flops(sizes: &[usize], latent: usize) -> f64 {
    let mut f = 0.0;
    for (l, w) in sizes.windows(2).enumerate() {
        let io = (w[0] * w[1]) as f64;
        f += 4.0 * io;
        f += if l == 0 {
            2.0 * (latent * w[1]) as f64
        } else {
            2.0 * io
        };
    }
    f
}

fn throughput(hidden: Vec<usize>, batch: usize, samples_per_rec: usize) -> f64 {
    let p = SyntheticProblem::new(54, 3, 1);
    let data = p.campaign(2, samples_per_rec, 3);
    let cfg = ModelConfig {
        predictor_hidden: hidden,
        ..ModelConfig::default()
    };
    let tc = TrainConfig {
        max_epochs: 3,
        batch_size: batch,
        val_fraction: 0.0,
        patience: 100,
        ..TrainConfig::default()
    };
    let (_, s) = LeapModel::train(&p.scheme, &data, &cfg, &tc, &NoProgress).unwrap();
    s.samples_per_s
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    println!("threads: {}", rayon::current_num_threads());
    let floor_rate = FloorRate::measure();
    println!("{}", floor_rate.describe());
    let best = floor_rate.gflops;
    let g = gemm_rate(4096, 256, 256, gemm::Parallelism::Rayon(0));
    let c = candle_rate(4096, 256, 256);
    println!("matmul 4096x256x256 f32: gemm (into preallocated buffer) {g:.1} GFLOP/s, candle Tensor::matmul {c:.1} GFLOP/s");
    for (name, hidden, batch) in [
        ("12-256-256-6 @4096", vec![256, 256], 4096),
        ("default 12-128-128-128-6 @2048", vec![128, 128, 128], 2048),
        ("default 12-128-128-128-6 @4096", vec![128, 128, 128], 4096),
    ] {
        let mut sizes = vec![12];
        sizes.extend(&hidden);
        sizes.push(6);
        let flops = step_flops(&sizes, 3);
        let rate = best;
        let (h, layers) = (hidden[0].to_string(), hidden.len().to_string());
        let sps = throughput(hidden.clone(), batch, 3400).max(throughput(hidden, batch, 3400));
        let floor = rate * 1e9 / flops;
        let b = batch.to_string();
        let peer = torch_peer_json(&["train", "--hidden", &h, "--layers", &layers, "--batch", &b]);
        let of = |key: &str| {
            peer.as_ref()
                .and_then(|v| v.get(key))
                .and_then(|x| x.as_f64())
        };
        let vs_torch = match (of("samples_per_s"), of("best_samples_per_s")) {
            (Some(t), Some(tb)) => format!(
                "PyTorch same run {t:.0} samples/s (best round {tb:.0}) -> {:.2}x (vs its best round {:.2}x)",
                sps / t,
                sps / tb
            ),
            (Some(t), None) => format!("PyTorch same run {t:.0} samples/s -> {:.2}x", sps / t),
            _ => "PyTorch not measured".to_string(),
        };
        println!(
            "train {name}: {:.0} samples/s; floor {:.0} samples/s ({:.0} kFLOP/sample at {rate:.1} GFLOP/s); {:.0}% of floor; {vs_torch}",
            sps,
            floor,
            flops / 1e3,
            100.0 * sps / floor
        );
    }
}
