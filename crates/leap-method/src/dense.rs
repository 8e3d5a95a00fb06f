//! The ensemble forward pass's hidden and output layers as one packed, row-tiled kernel.
//!
//! Why not `gemm` here: the adaptation step runs the same three small layers
//! (h x h, h x h, h x 6) over N K = 90,000 rows. Called per chunk, `gemm` repacks
//! both operands on every call and the separate bias/activation pass sweeps each
//! chunk's activations once more; for 128-wide layers that kept the step at
//! ~1.4x its floor. Here the weights are packed once per [`PackedLayers`] (per
//! adaptation, or once per live predictor), a tile of rows goes through every
//! layer while its activations stay in L1/L2, and bias plus activation are
//! applied to the accumulators before they are stored.
//!
//! The kernel is written for AVX2 + FMA (`x86_64` only, chosen at run time) and
//! is used only on CPUs without AVX-512: there `gemm`'s AVX-512 kernels run twice
//! as wide, and this kernel has not been measured against them
//! ([`PackedLayers::new`] returns `None`, the caller keeps the `gemm` path).
//!
//! Numerics: every output row is a sum over the layer's inputs in input order,
//! independent of the tile and of the thread that computes it, so results are
//! deterministic and thread-count independent; they differ from the `gemm` path
//! only in f32 summation order (the test below bounds the difference).

use crate::mlp::{Activation, Mlp};
use std::sync::atomic::{AtomicBool, Ordering};

/// Rows that go through all layers together: small enough that the tile's
/// activations (2 x 96 x 256 f32 = 192 KiB at most for the widths used) stay in
/// L2, large enough that the per-tile overhead is noise.
pub(crate) const TILE_ROWS: usize = 96;

/// One layer's weight, transposed and cut into panels of `pw` output columns:
/// `panels[(p * k + kk) * pw + j] = W[p * pw + j, kk]` (zero past `n`).
struct Layer {
    k: usize,
    n: usize,
    pw: usize,
    panels: Vec<f32>,
    /// Padded to a whole number of panels.
    bias: Vec<f32>,
}

/// Layers `first..` of a predictor, packed for the kernel.
pub(crate) struct PackedLayers {
    layers: Vec<Layer>,
    activation: Activation,
    /// Widest layer output, for the tile buffers.
    max_width: usize,
}

/// Cleared by [`set_packed_kernel`]: the benches time both paths in one run.
static ENABLED: AtomicBool = AtomicBool::new(true);

/// Turns the packed kernel off (`false`) or back on for the ensemble buffers
/// made from now on, so that a bench can time the `gemm` path beside it in the
/// same run (on a shared machine, only same-run comparisons mean anything).
#[doc(hidden)]
pub fn set_packed_kernel(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

/// Which kernel this CPU gets (see the module docs).
fn kernel_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
            && std::is_x86_feature_detected!("fma")
            && !std::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl PackedLayers {
    /// Packs layers `first..` of `mlp`, or `None` where the kernel is not used.
    pub(crate) fn new(mlp: &Mlp, first: usize) -> Option<PackedLayers> {
        if !kernel_available() || !ENABLED.load(Ordering::Relaxed) {
            return None;
        }
        Some(Self::pack(mlp, first))
    }

    fn pack(mlp: &Mlp, first: usize) -> PackedLayers {
        let nl = mlp.n_layers();
        let layers = (first..nl)
            .map(|l| {
                let (k, n) = (mlp.sizes[l], mlp.sizes[l + 1]);
                // Two 8-lane vectors per panel for hidden widths, one for the narrow
                // output layer (6 of 8 lanes used instead of 6 of 16).
                let pw = if n > 8 { 16 } else { 8 };
                let np = n.div_ceil(pw);
                let w = mlp.weight(l);
                let mut panels = vec![0.0f32; np * k * pw];
                for p in 0..np {
                    for kk in 0..k {
                        for j in 0..pw.min(n - p * pw) {
                            panels[(p * k + kk) * pw + j] = w[(p * pw + j) * k + kk];
                        }
                    }
                }
                let mut bias = mlp.bias(l).to_vec();
                bias.resize(np * pw, 0.0);
                Layer {
                    k,
                    n,
                    pw,
                    panels,
                    bias,
                }
            })
            .collect();
        PackedLayers {
            layers,
            activation: mlp.activation,
            max_width: mlp.sizes[first..].iter().copied().max().unwrap_or(0),
        }
    }

    /// Width of the tile buffers [`PackedLayers::forward_tile`] needs.
    pub(crate) fn max_width(&self) -> usize {
        self.max_width
    }

    /// Runs `rows` rows (at most [`TILE_ROWS`]) from `a` (`rows x k0`, row-major,
    /// the input of the first packed layer) through every packed layer; hidden
    /// layers get the activation, the last none. Both buffers hold at least
    /// `rows * max_width()` values; the output ends in the returned buffer
    /// (`rows x n_last`, row-major).
    pub(crate) fn forward_tile<'a>(
        &self,
        rows: usize,
        mut a: &'a mut [f32],
        mut b: &'a mut [f32],
    ) -> &'a [f32] {
        let nl = self.layers.len();
        for (li, layer) in self.layers.iter().enumerate() {
            assert!(a.len() >= rows * layer.k && b.len() >= rows * layer.n);
            let act = if li + 1 < nl {
                Some(self.activation)
            } else {
                None
            };
            // SAFETY: `new` checked the CPU features `avx2::dense` needs; the
            // assert bounds the rows read from `a` and written to `b`.
            #[cfg(target_arch = "x86_64")]
            unsafe {
                avx2::dense(layer, rows, a, b, act)
            };
            #[cfg(not(target_arch = "x86_64"))]
            unreachable!("PackedLayers is only built on x86_64");
            std::mem::swap(&mut a, &mut b);
        }
        a
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::Layer;
    use crate::mlp::Activation;
    use std::arch::x86_64::*;

    /// `y[rows x n] = act(x[rows x k] W^T + bias)`, row blocks of `MR` rows
    /// against every panel while the block's inputs are in L1.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn dense(
        layer: &Layer,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
        act: Option<Activation>,
    ) {
        match layer.pw {
            16 => rows_of::<6, 2>(layer, rows, x, y, act),
            _ => rows_of::<12, 1>(layer, rows, x, y, act),
        }
    }

    #[target_feature(enable = "avx2,fma")]
    unsafe fn rows_of<const MR: usize, const NV: usize>(
        layer: &Layer,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
        act: Option<Activation>,
    ) {
        let mut r = 0;
        while r + MR <= rows {
            block::<MR, NV>(layer, r, x, y, act);
            r += MR;
        }
        let rem = rows - r;
        // The tail block, with as many rows as are left (each a separate kernel).
        macro_rules! tail {
            ($($m:literal)*) => {
                match rem {
                    0 => {}
                    $($m => block::<$m, NV>(layer, r, x, y, act),)*
                    _ => unreachable!("tail of {rem} rows"),
                }
            };
        }
        if MR == 6 {
            tail!(1 2 3 4 5);
        } else {
            tail!(1 2 3 4 5 6 7 8 9 10 11);
        }
    }

    /// Rows `r0..r0 + M` against every panel.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn block<const M: usize, const NV: usize>(
        layer: &Layer,
        r0: usize,
        x: &[f32],
        y: &mut [f32],
        act: Option<Activation>,
    ) {
        let (k, n, pw) = (layer.k, layer.n, layer.pw);
        debug_assert_eq!(pw, NV * 8);
        let xp = x.as_ptr().add(r0 * k);
        for p in 0..n.div_ceil(pw) {
            let panel = layer.panels.as_ptr().add(p * k * pw);
            let mut acc = [[_mm256_setzero_ps(); NV]; M];
            // One input column: NV panel loads, M broadcasts, M x NV FMAs.
            macro_rules! step {
                ($kk:expr) => {{
                    let kk = $kk;
                    let mut bv = [_mm256_setzero_ps(); NV];
                    for (v, b) in bv.iter_mut().enumerate() {
                        *b = _mm256_loadu_ps(panel.add(kk * pw + v * 8));
                    }
                    for (r, accr) in acc.iter_mut().enumerate() {
                        let a = _mm256_broadcast_ss(&*xp.add(r * k + kk));
                        for (c, b) in accr.iter_mut().zip(&bv) {
                            *c = _mm256_fmadd_ps(a, *b, *c);
                        }
                    }
                }};
            }
            // Unrolled by four, so that the loop's own instructions do not share
            // the front end with the FMAs at every column.
            let mut kk = 0;
            while kk + 4 <= k {
                step!(kk);
                step!(kk + 1);
                step!(kk + 2);
                step!(kk + 3);
                kk += 4;
            }
            while kk < k {
                step!(kk);
                kk += 1;
            }
            let bias = layer.bias.as_ptr().add(p * pw);
            let cols = pw.min(n - p * pw);
            for (r, accr) in acc.iter_mut().enumerate() {
                for (v, c) in accr.iter_mut().enumerate() {
                    let t = _mm256_add_ps(*c, _mm256_loadu_ps(bias.add(v * 8)));
                    *c = match act {
                        Some(Activation::Relu) => _mm256_max_ps(t, _mm256_setzero_ps()),
                        _ => t,
                    };
                }
                let dst = y.as_mut_ptr().add((r0 + r) * n + p * pw);
                if cols == pw {
                    for (v, c) in accr.iter().enumerate() {
                        _mm256_storeu_ps(dst.add(v * 8), *c);
                    }
                } else {
                    let mut tmp = [0.0f32; 16];
                    for (v, c) in accr.iter().enumerate() {
                        _mm256_storeu_ps(tmp.as_mut_ptr().add(v * 8), *c);
                    }
                    std::ptr::copy_nonoverlapping(tmp.as_ptr(), dst, cols);
                }
                if act == Some(Activation::Silu) {
                    for v in std::slice::from_raw_parts_mut(dst, cols) {
                        *v /= 1.0 + (-*v).exp();
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::{forward_from, MlpWork};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The packed kernel against the plain `gemm` forward pass, on the adaptation's
    /// network and on odd widths and row counts that exercise every tail.
    #[test]
    fn packed_layers_match_the_plain_forward_pass() {
        if !kernel_available() {
            eprintln!("skipped: this CPU does not use the packed kernel");
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let cases: [(&[usize], Activation); 5] = [
            (&[12, 128, 128, 128, 6], Activation::Relu),
            (&[12, 256, 256, 256, 6], Activation::Relu),
            (&[12, 20, 37, 6], Activation::Relu),
            (&[12, 24, 9, 6], Activation::Silu),
            (&[12, 16, 7], Activation::Relu),
        ];
        for (sizes, act) in cases {
            let mlp = Mlp::new(sizes, act, &mut rng);
            let packed = PackedLayers::pack(&mlp, 1);
            for rows in [1, 5, 6, 7, 13, 50, TILE_ROWS] {
                let h1 = sizes[1];
                let input: Vec<f32> = (0..rows * h1)
                    .map(|_| rng.random_range(-1.0f32..2.0).max(0.0))
                    .collect();
                let mut work = MlpWork::new_serial(&mlp, rows, false);
                work.acts[1][..rows * h1].copy_from_slice(&input);
                forward_from(&mlp, &mut work, rows, 1);
                let want = work.output(rows);
                let w = packed.max_width();
                let (mut a, mut b) = (vec![0.0f32; rows * w], vec![f32::NAN; rows * w]);
                a[..rows * h1].copy_from_slice(&input);
                let got = packed.forward_tile(rows, &mut a, &mut b);
                let no = *sizes.last().unwrap();
                for (i, (g, r)) in got[..rows * no].iter().zip(want).enumerate() {
                    assert!(
                        (g - r).abs() <= 1e-5 * (1.0 + r.abs()),
                        "{sizes:?} {act:?}, {rows} rows, output {i}: packed {g}, plain {r}"
                    );
                }
            }
        }
    }
}
