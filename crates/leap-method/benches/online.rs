//! Per-sample cost of online adaptation (`leap_method::online`), beside the 10 ms period
//! of a 100 Hz stream and beside two floors measured in the same run.
//!
//! Timed with criterion: one `OnlineAdapter::push` (a priori prediction, sensor-fault
//! checks, CUSUM, and six square-root RLS updates with forgetting and the steady prior)
//! for one HSA (M = 30 columns: K = 30 members) and for the six-HSA wrist (M = 180: 6 x
//! 30 carried members). The member outputs are given (a live node computes them once per
//! sample for the estimate anyway; `benches/adapt.rs` times that forward pass).
//!
//! Floors: (1) *touch*: scaling the six M x M triangular factors once, which any dense
//! square-root RLS with forgetting must do every sample (measured here); (2) *flops*:
//! about 36 M^2 floating-point operations per sample (six components x (the forgetting
//! scale, M Givens rotations of the data row, the prior row, the back substitution)) at
//! half the run's single-thread f32 matmul rate (f64 vectors are half as wide).
//! Also the batch solve from the online cache at the end of a 30 s window (target 10 ms).
//! Run: `cargo bench -p leap-method --bench online`.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use leap_method::{OnlineAdapter, OnlineConfig};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Instant;

mod common;
use common::gemm_rate;

/// A stream of member outputs and references from fixed true weights.
fn stream(m: usize, n: usize) -> Vec<(Vec<f32>, [f64; 6])> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    (0..n)
        .map(|_| {
            let mm: Vec<f32> = (0..m * 6).map(|_| rng.random_range(-1.0f32..1.0)).collect();
            let t: [f64; 6] = std::array::from_fn(|c| {
                (0..m).map(|i| mm[i * 6 + c] as f64 / m as f64).sum::<f64>()
                    + 0.01 * rng.random_range(-1.0..1.0)
            });
            (mm, t)
        })
        .collect()
}

fn touch_floor_us(m: usize) -> f64 {
    let mut r = vec![1.0f64; 6 * m * m];
    let reps = 2000;
    let t = Instant::now();
    for _ in 0..reps {
        for v in r.iter_mut() {
            *v *= 0.999_f64;
        }
        black_box(&mut r);
    }
    t.elapsed().as_secs_f64() / reps as f64 * 1e6
}

fn bench_online(c: &mut Criterion) {
    let serial_f32 = gemm_rate(256, 256, 256, gemm::Parallelism::None);
    println!("single-thread f32 matmul rate (256^3): {serial_f32:.1} GFLOP/s");
    for (name, m) in [
        ("one HSA, 30 x 6 weights", 30usize),
        ("wrist, 180 x 6 weights", 180),
    ] {
        let data = stream(m, 4096);
        let prior = vec![[1.0 / m as f64; 6]; m];
        let mut ad = OnlineAdapter::new(&prior, [1.0; 6], OnlineConfig::default()).unwrap();
        // Past the warm-up, with a full cache: the steady state.
        for (j, (mm, t)) in data.iter().enumerate().take(3000) {
            ad.push(j as f64 * 0.01, mm, Some(t)).unwrap();
        }
        let touch = touch_floor_us(m);
        let flops = 36.0 * (m * m) as f64;
        let flop_floor = flops / (0.5 * serial_f32 * 1e9) * 1e6;
        println!(
            "{name}: floors: touch {touch:.2} us, flops {flop_floor:.2} us ({:.0} kflop); \
             period of a 100 Hz stream: 10000 us",
            flops / 1e3
        );
        let mut j = 0usize;
        c.bench_function(&format!("online push, {name}"), |b| {
            b.iter_batched_ref(
                || {
                    j = (j + 1) % data.len();
                    j
                },
                |&mut j| {
                    let (mm, t) = &data[j];
                    black_box(ad.push(j as f64 * 0.01, mm, Some(t)).unwrap());
                },
                BatchSize::SmallInput,
            )
        });
    }
}

/// The batch solve at the end of a 30 s window (3000 samples, K = 30) from the online
/// cache, with the member outputs already cached: issue 9's target is 10 ms from the
/// window closing. Timed for the default solve (blocked cross-validation of the ridge
/// penalty towards the weights in use) and for the paper's plain least squares.
fn bench_batch_solve(c: &mut Criterion) {
    use leap_method::AdaptConfig;
    let m = 30;
    let data = stream(m, 3000);
    let prior = vec![[1.0 / m as f64; 6]; m];
    let mut ad = OnlineAdapter::new(&prior, [1.0; 6], OnlineConfig::default()).unwrap();
    for (j, (mm, t)) in data.iter().enumerate() {
        ad.push(j as f64 * 0.01, mm, Some(t)).unwrap();
    }
    let plain = AdaptConfig {
        blocked_cv_folds: 0,
        ..AdaptConfig::default()
    };
    for (name, cfg) in [
        ("default", AdaptConfig::default()),
        ("plain least squares", plain),
    ] {
        c.bench_function(
            &format!("batch solve from the cache, 3000 x 30, {name}"),
            |b| b.iter(|| black_box(ad.batch_solve(3000, &cfg).unwrap())),
        );
    }
}

criterion_group!(benches, bench_online, bench_batch_solve);
criterion_main!(benches);
