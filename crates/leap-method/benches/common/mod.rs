//! What the leap-method benches share: the matmul rate that defines each floor,
//! and the PyTorch peer that times the same step in the same run.
//!
//! Floors are computed at the best f32 matmul rate measured in the same run (a
//! large square product), not at the rate of the step's own skinny shapes, so a
//! "1.2x floor" means 1.2x the machine's real limit.

#![allow(dead_code)]

use std::process::Command;
use std::time::Instant;

/// GFLOP/s of `gemm` on an m x k by k x n f32 product into a preallocated buffer.
pub fn gemm_rate(m: usize, n: usize, k: usize, par: gemm::Parallelism) -> f64 {
    let a = vec![0.5f32; m * k];
    let b = vec![0.25f32; k * n];
    let mut c = vec![0.0f32; m * n];
    let mut run = || unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.as_ptr(),
            1,
            k as isize,
            b.as_ptr(),
            1,
            n as isize,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            par,
        );
    };
    run();
    let flops_per = 2.0 * (m * n * k) as f64;
    // At least 0.3 s of work, so that short products are timed as well as long ones.
    let reps = ((0.3e9 * 100.0) / flops_per).clamp(3.0, 400.0) as usize;
    let t = Instant::now();
    for _ in 0..reps {
        run();
    }
    flops_per * reps as f64 / t.elapsed().as_secs_f64() / 1e9
}

/// The machine's f32 matmul limit in this run: a 2048^3 product on all threads.
pub fn best_gemm_rate() -> f64 {
    gemm_rate(2048, 2048, 2048, gemm::Parallelism::Rayon(0))
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Runs `benches/pytorch/peer.py` with `args` and returns the number under `key`
/// of the JSON line it prints. The Python is `LEAP_TORCH_PYTHON`, else `python3`;
/// `None` (with the reason printed) when torch is not there, so the Rust figures
/// still print on machines without it.
pub fn torch_peer(args: &[&str], key: &str) -> Option<f64> {
    let python = std::env::var("LEAP_TORCH_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/pytorch/peer.py");
    let threads = rayon::current_num_threads().to_string();
    let out = Command::new(&python)
        .arg(script)
        .args(args)
        .args(["--threads", &threads])
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let line = text.lines().last().unwrap_or("");
            match serde_json::from_str::<serde_json::Value>(line) {
                Ok(v) => {
                    let x = v.get(key).and_then(|x| x.as_f64());
                    if x.is_some() {
                        println!("  pytorch peer: {line}");
                    }
                    x
                }
                Err(e) => {
                    println!("  pytorch peer: unreadable output ({e}): {line}");
                    None
                }
            }
        }
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            println!(
                "  pytorch peer not run ({python} {script}: {}); set LEAP_TORCH_PYTHON to a Python with torch",
                err.lines().last().unwrap_or("failed")
            );
            None
        }
        Err(e) => {
            println!("  pytorch peer not run ({python}: {e}); set LEAP_TORCH_PYTHON to a Python with torch");
            None
        }
    }
}
