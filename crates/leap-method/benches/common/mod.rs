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

/// Our f32 matmul limit in this run: the best of three 2048^3 products on all threads
/// (best, not mean: the shared machine's load comes and goes, and a floor set during
/// a slow moment would flatter every ratio).
pub fn best_gemm_rate() -> f64 {
    (0..3)
        .map(|_| gemm_rate(2048, 2048, 2048, gemm::Parallelism::Rayon(0)))
        .fold(0.0, f64::max)
}

/// The rate that sets every floor of a run: the better of our 2048^3 product and
/// PyTorch's (MKL) on the same product in the same run, when torch is there, so that
/// a floor is the machine's limit as the best library here reaches it, not ours.
pub struct FloorRate {
    pub gflops: f64,
    pub gemm_gflops: f64,
    pub torch_gflops: Option<f64>,
}

impl FloorRate {
    pub fn measure() -> FloorRate {
        let gemm_gflops = best_gemm_rate();
        let torch_gflops = torch_peer(&["matmul", "--n", "2048", "--reps", "5"], "gflops");
        FloorRate {
            gflops: gemm_gflops.max(torch_gflops.unwrap_or(0.0)),
            gemm_gflops,
            torch_gflops,
        }
    }

    pub fn describe(&self) -> String {
        let torch = match self.torch_gflops {
            Some(t) => format!("PyTorch {t:.1}"),
            None => "PyTorch not measured".into(),
        };
        format!(
            "best f32 2048^3 matmul rate this run: gemm {:.1} GFLOP/s, {torch} -> floors at {:.1} GFLOP/s",
            self.gemm_gflops, self.gflops
        )
    }
}

pub fn min(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::INFINITY, f64::min)
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Runs `benches/pytorch/peer.py` with `args` and returns the number under `key`
/// of the JSON line it prints (see [`torch_peer_json`]).
pub fn torch_peer(args: &[&str], key: &str) -> Option<f64> {
    torch_peer_json(args)?.get(key).and_then(|x| x.as_f64())
}

/// Runs `benches/pytorch/peer.py` with `args` and returns the JSON line it prints.
/// The Python is `LEAP_TORCH_PYTHON`, else `python3`; `None` (with the reason
/// printed) when torch is not there, so the Rust figures still print on machines
/// without it.
pub fn torch_peer_json(args: &[&str]) -> Option<serde_json::Value> {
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
                    println!("  pytorch peer: {line}");
                    Some(v)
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
