//! Hand-written multilayer perceptron: forward, backward and AdamW without an autograd graph.
//!
//! Training speed is a requirement: at least PyTorch's on the same network and
//! batch, measured side by side by `benches/train.rs` (docs/performance.md). The
//! time of a small MLP step is the matmuls plus whatever is spent around them,
//! so this module keeps "around" small:
//!
//! * all parameters of a network live in one contiguous `Vec<f32>` (per layer:
//!   weight `[out, in]` row-major, as `torch.nn.Linear`, then bias `[out]`), so
//!   AdamW is one fused pass over four slices;
//! * activations, gradients and partial sums are preallocated in [`MlpWork`];
//! * matmuls go straight into those buffers through the `gemm` crate (the
//!   kernel candle's CPU backend uses; AVX-512 kernels where the CPU has them)
//!   with strided operands, so transposes are free;
//! * bias + activation is one pass after the forward matmul; the activation
//!   derivative and the bias gradient (a column sum) are one pass after the
//!   backward matmul;
//! * elementwise passes run compiled for the CPU's widest vectors (`simd`);
//! * they are split into fixed-size row chunks with rayon and
//!   column sums are reduced chunk by chunk in a fixed order, so the numbers do
//!   not depend on the number of threads.

use crate::LeapError;
use gemm::Parallelism;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Hidden-layer nonlinearity. The output layer is always linear.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// max(0, x): one compare per element, which keeps the elementwise work far
    /// below the matmuls (the default).
    #[default]
    Relu,
    /// x * sigmoid(x): smooth, but an `exp` per element makes a step ~2x slower on CPU.
    Silu,
}

impl Activation {
    pub fn name(self) -> &'static str {
        match self {
            Activation::Relu => "relu",
            Activation::Silu => "silu",
        }
    }
}

/// Rows per elementwise chunk: fixed so that reductions are thread-count independent.
const CHUNK_ROWS: usize = 64;

/// Runs `f` compiled for the widest instruction set this CPU has (AVX-512 or
/// AVX2, detected at run time through `pulp`). The crate is built for the
/// baseline x86-64 (SSE2), so without this the elementwise passes between the
/// AVX-512 matmuls run 4 lanes wide, or scalar, and take a fifth of a training
/// step. Elementwise arithmetic keeps its order, so the numbers are the same.
/// Callers mark the closure `#[inline(always)]`: a closure that is not inlined
/// into pulp's target-feature function is compiled for the baseline again.
#[inline(always)]
pub(crate) fn simd<R>(f: impl FnOnce() -> R) -> R {
    pulp::Arch::new().dispatch(f)
}

/// A fully connected network `sizes[0] -> sizes[1] -> ... -> sizes[L]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    pub sizes: Vec<usize>,
    pub activation: Activation,
    /// Per layer: weight `[out, in]` row-major then bias `[out]`.
    pub params: Vec<f32>,
}

impl Mlp {
    /// PyTorch's default `nn.Linear` initialisation: weights and biases uniform
    /// in ±1/sqrt(fan_in), so a model trained here starts where a PyTorch one would.
    pub fn new(sizes: &[usize], activation: Activation, rng: &mut impl rand::Rng) -> Mlp {
        use rand::RngExt;
        let n = Self::param_count(sizes);
        let mut params = vec![0.0f32; n];
        let mut off = 0;
        for l in 0..sizes.len().saturating_sub(1) {
            let (i, o) = (sizes[l], sizes[l + 1]);
            let bound = 1.0 / (i.max(1) as f32).sqrt();
            for p in &mut params[off..off + o * i + o] {
                *p = rng.random_range(-bound..bound);
            }
            off += o * i + o;
        }
        Mlp {
            sizes: sizes.to_vec(),
            activation,
            params,
        }
    }

    pub fn param_count(sizes: &[usize]) -> usize {
        sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }

    pub fn n_layers(&self) -> usize {
        self.sizes.len().saturating_sub(1)
    }

    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    pub fn output_dim(&self) -> usize {
        *self.sizes.last().unwrap_or(&0)
    }

    /// Offset of layer `l`'s weight in `params`; its bias follows at `+ out*in`.
    pub fn weight_offset(&self, l: usize) -> usize {
        self.sizes[..=l]
            .windows(2)
            .map(|w| w[0] * w[1] + w[1])
            .sum::<usize>()
    }

    pub fn weight(&self, l: usize) -> &[f32] {
        let o = self.weight_offset(l);
        &self.params[o..o + self.sizes[l] * self.sizes[l + 1]]
    }

    pub fn bias(&self, l: usize) -> &[f32] {
        let o = self.weight_offset(l) + self.sizes[l] * self.sizes[l + 1];
        &self.params[o..o + self.sizes[l + 1]]
    }

    /// FLOPs of one forward pass per row (2 per multiply-add).
    pub fn forward_flops_per_row(&self) -> f64 {
        self.sizes
            .windows(2)
            .map(|w| 2.0 * (w[0] * w[1]) as f64)
            .sum()
    }

    /// Checks that a parameter vector read from a file fits these sizes.
    pub fn from_parts(
        sizes: Vec<usize>,
        activation: Activation,
        params: Vec<f32>,
    ) -> Result<Mlp, LeapError> {
        let n = Self::param_count(&sizes);
        if params.len() != n {
            return Err(LeapError::dim("network parameters", n, params.len()));
        }
        Ok(Mlp {
            sizes,
            activation,
            params,
        })
    }
}

fn par_for(m: usize, n: usize, k: usize) -> Parallelism {
    if m * n * k >= 1 << 21 && rayon::current_num_threads() > 1 {
        Parallelism::Rayon(0)
    } else {
        Parallelism::None
    }
}

/// `y[m x n] (+)= x[m x k] * w[n x k]^T`, where row `j` of `w` starts at `w[j * w_ld]`
/// (so a column block of a wider weight is addressed without copying).
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul_xwt(
    m: usize,
    n: usize,
    k: usize,
    x: &[f32],
    x_ld: usize,
    w: &[f32],
    w_ld: usize,
    y: &mut [f32],
    accumulate: bool,
    par: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(k == 0 || x.len() >= (m - 1) * x_ld + k);
    assert!(k == 0 || w.len() >= (n - 1) * w_ld + k);
    assert!(y.len() >= m * n);
    if k == 0 {
        if !accumulate {
            y[..m * n].fill(0.0);
        }
        return;
    }
    // SAFETY: the asserts above bound every index gemm touches:
    // dst (i, j) -> i*n + j; lhs (i, p) -> i*x_ld + p; rhs (p, j) -> j*w_ld + p.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            y.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            x.as_ptr(),
            1,
            x_ld as isize,
            w.as_ptr(),
            w_ld as isize,
            1,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            if par {
                par_for(m, n, k)
            } else {
                Parallelism::None
            },
        );
    }
}

/// `dw[n x k] = dy[m x n]^T * x[m x k]` (weight gradient, overwritten).
pub(crate) fn matmul_dyt_x(
    m: usize,
    n: usize,
    k: usize,
    dy: &[f32],
    x: &[f32],
    dw: &mut [f32],
    par: bool,
) {
    assert!(dy.len() >= m * n && x.len() >= m * k && dw.len() >= n * k);
    if m == 0 {
        dw[..n * k].fill(0.0);
        return;
    }
    // SAFETY: dst (i, j) -> i*k + j (i < n, j < k); lhs = dy^T: (i, p) -> p*n + i;
    // rhs = x: (p, j) -> p*k + j, p < m. All within the asserted lengths.
    unsafe {
        gemm::gemm(
            n,
            k,
            m,
            dw.as_mut_ptr(),
            1,
            k as isize,
            false,
            dy.as_ptr(),
            n as isize,
            1,
            x.as_ptr(),
            1,
            k as isize,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            if par {
                par_for(n, k, m)
            } else {
                Parallelism::None
            },
        );
    }
}

/// `dx[m x k] = dy[m x n] * w[n x k..]` using columns `0..k` of a weight with row stride `w_ld`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul_dy_w(
    m: usize,
    n: usize,
    k: usize,
    dy: &[f32],
    w: &[f32],
    w_ld: usize,
    dx: &mut [f32],
    par: bool,
) {
    if m == 0 || k == 0 {
        return;
    }
    assert!(dy.len() >= m * n && dx.len() >= m * k);
    assert!(n == 0 || w.len() >= (n - 1) * w_ld + k);
    // SAFETY: dst (i, j) -> i*k + j; lhs dy (i, p) -> i*n + p; rhs w (p, j) -> p*w_ld + j.
    unsafe {
        gemm::gemm(
            m,
            k,
            n,
            dx.as_mut_ptr(),
            1,
            k as isize,
            false,
            dy.as_ptr(),
            1,
            n as isize,
            w.as_ptr(),
            1,
            w_ld as isize,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            if par {
                par_for(m, k, n)
            } else {
                Parallelism::None
            },
        );
    }
}

/// `y = act(y + bias)` row by row (or just `y + bias` for the output layer);
/// stores the pre-activation in `pre` when the activation's derivative needs it.
pub(crate) fn bias_act(
    y: &mut [f32],
    cols: usize,
    bias: &[f32],
    act: Option<Activation>,
    pre: Option<&mut [f32]>,
    par: bool,
) {
    let chunk = CHUNK_ROWS * cols;
    let body = |(yc, pc): (&mut [f32], Option<&mut [f32]>)| {
        simd(
            #[inline(always)]
            || match (act, pc) {
                (Some(Activation::Silu), Some(pc)) => {
                    for (yr, pr) in yc.chunks_exact_mut(cols).zip(pc.chunks_exact_mut(cols)) {
                        for ((v, p), b) in yr.iter_mut().zip(pr.iter_mut()).zip(bias) {
                            let a = *v + b;
                            *p = a;
                            *v = a / (1.0 + (-a).exp());
                        }
                    }
                }
                (Some(Activation::Silu), None) => {
                    for yr in yc.chunks_exact_mut(cols) {
                        for (v, b) in yr.iter_mut().zip(bias) {
                            let a = *v + b;
                            *v = a / (1.0 + (-a).exp());
                        }
                    }
                }
                (Some(Activation::Relu), _) => {
                    for yr in yc.chunks_exact_mut(cols) {
                        for (v, b) in yr.iter_mut().zip(bias) {
                            *v = (*v + b).max(0.0);
                        }
                    }
                }
                (None, _) => {
                    for yr in yc.chunks_exact_mut(cols) {
                        for (v, b) in yr.iter_mut().zip(bias) {
                            *v += b;
                        }
                    }
                }
            },
        )
    };
    match (pre, par) {
        (Some(pre), true) => y
            .par_chunks_mut(chunk)
            .zip(pre.par_chunks_mut(chunk))
            .for_each(|(a, b)| body((a, Some(b)))),
        (Some(pre), false) => y
            .chunks_mut(chunk)
            .zip(pre.chunks_mut(chunk))
            .for_each(|(a, b)| body((a, Some(b)))),
        (None, true) => y.par_chunks_mut(chunk).for_each(|a| body((a, None))),
        (None, false) => y.chunks_mut(chunk).for_each(|a| body((a, None))),
    }
}

/// In place `d = d * act'(.)`, and the column sums of the result (the bias
/// gradient of the layer that produced this activation) into `db`.
/// `partials` holds one row of `cols` per chunk; summed in chunk order.
#[allow(clippy::too_many_arguments)]
pub(crate) fn act_backward_colsum(
    d: &mut [f32],
    cols: usize,
    act: Option<Activation>,
    h: &[f32],
    pre: &[f32],
    partials: &mut [f32],
    db: &mut [f32],
    par: bool,
) {
    let chunk = CHUNK_ROWS * cols;
    let rows = d.len() / cols.max(1);
    let nchunks = rows.div_ceil(CHUNK_ROWS);
    let partials = &mut partials[..nchunks * cols];
    let body = |(ci, (dc, part)): (usize, (&mut [f32], &mut [f32]))| {
        simd(
            #[inline(always)]
            || {
                part.fill(0.0);
                let r0 = ci * chunk;
                match act {
                    Some(Activation::Relu) => {
                        let hc = &h[r0..r0 + dc.len()];
                        for (dr, hr) in dc.chunks_exact_mut(cols).zip(hc.chunks_exact(cols)) {
                            for ((g, &hv), s) in dr.iter_mut().zip(hr).zip(part.iter_mut()) {
                                // A select, not a branch, so that the row vectorises.
                                let v = if hv <= 0.0 { 0.0 } else { *g };
                                *g = v;
                                *s += v;
                            }
                        }
                    }
                    Some(Activation::Silu) => {
                        let pc = &pre[r0..r0 + dc.len()];
                        for (dr, pr) in dc.chunks_exact_mut(cols).zip(pc.chunks_exact(cols)) {
                            for ((g, &a), s) in dr.iter_mut().zip(pr).zip(part.iter_mut()) {
                                let sg = 1.0 / (1.0 + (-a).exp());
                                *g *= sg * (1.0 + a * (1.0 - sg));
                                *s += *g;
                            }
                        }
                    }
                    None => {
                        for dr in dc.chunks_exact(cols) {
                            for (g, s) in dr.iter().zip(part.iter_mut()) {
                                *s += *g;
                            }
                        }
                    }
                }
            },
        )
    };
    if par {
        d.par_chunks_mut(chunk)
            .zip(partials.par_chunks_mut(cols))
            .enumerate()
            .for_each(body);
    } else {
        d.chunks_mut(chunk)
            .zip(partials.chunks_mut(cols))
            .enumerate()
            .for_each(body);
    }
    db.fill(0.0);
    for part in partials.chunks_exact(cols) {
        for (b, p) in db.iter_mut().zip(part) {
            *b += p;
        }
    }
}

/// Preallocated buffers for a batch of up to `capacity` rows.
#[derive(Clone, Debug)]
pub struct MlpWork {
    capacity: usize,
    /// `acts[0]` is the input; `acts[l+1]` the output of layer `l` after its activation.
    pub acts: Vec<Vec<f32>>,
    /// Pre-activations of hidden layers (only for activations whose derivative needs them).
    pre: Vec<Vec<f32>>,
    /// `grads[l]`: gradient w.r.t. the pre-activation of layer `l-1`'s output (index like `acts`).
    pub grads: Vec<Vec<f32>>,
    partials: Vec<f32>,
    /// Whether kernels on these buffers may use several threads. Workers that
    /// already run in parallel over batch shards use serial buffers.
    pub parallel: bool,
}

impl MlpWork {
    /// Buffers whose kernels run on the calling thread only.
    pub fn new_serial(mlp: &Mlp, capacity: usize, with_backward: bool) -> MlpWork {
        let mut w = MlpWork::new(mlp, capacity, with_backward);
        w.parallel = false;
        w
    }

    pub fn new(mlp: &Mlp, capacity: usize, with_backward: bool) -> MlpWork {
        let keep_pre = mlp.activation == Activation::Silu && with_backward;
        let acts = mlp
            .sizes
            .iter()
            .map(|&s| vec![0.0f32; capacity * s])
            .collect();
        let pre = mlp
            .sizes
            .iter()
            .map(|&s| {
                if keep_pre {
                    vec![0.0f32; capacity * s]
                } else {
                    Vec::new()
                }
            })
            .collect();
        let grads = if with_backward {
            mlp.sizes
                .iter()
                .map(|&s| vec![0.0f32; capacity * s])
                .collect()
        } else {
            Vec::new()
        };
        let maxw = mlp.sizes.iter().copied().max().unwrap_or(0);
        let partials = if with_backward {
            vec![0.0f32; capacity.div_ceil(CHUNK_ROWS) * maxw]
        } else {
            Vec::new()
        };
        MlpWork {
            capacity,
            acts,
            pre,
            grads,
            partials,
            parallel: true,
        }
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The input rows (`rows x sizes[0]`) to fill before [`forward`].
    pub fn input_mut(&mut self, rows: usize) -> &mut [f32] {
        let w = self.acts[0].len() / self.capacity.max(1);
        &mut self.acts[0][..rows * w]
    }

    pub fn output(&self, rows: usize) -> &[f32] {
        let last = self.acts.last().expect("network has layers");
        let w = last.len() / self.capacity.max(1);
        &last[..rows * w]
    }
}

/// Forward pass of `rows` rows already written to `work.acts[0]`.
pub fn forward(mlp: &Mlp, work: &mut MlpWork, rows: usize) {
    forward_from(mlp, work, rows, 0)
}

/// Forward pass from layer `first` on, with `work.acts[first]` already filled
/// (the ensemble fills the first hidden layer itself, see `adapt`).
pub fn forward_from(mlp: &Mlp, work: &mut MlpWork, rows: usize, first: usize) {
    assert!(rows <= work.capacity);
    let nl = mlp.n_layers();
    let keep_pre = !work.pre.is_empty() && !work.pre[0].is_empty();
    let par = work.parallel;
    for l in first..nl {
        let (i, o) = (mlp.sizes[l], mlp.sizes[l + 1]);
        let (lo, hi) = work.acts.split_at_mut(l + 1);
        let x = &lo[l][..rows * i];
        let y = &mut hi[0][..rows * o];
        matmul_xwt(rows, o, i, x, i, mlp.weight(l), i, y, false, par);
        let act = if l + 1 < nl {
            Some(mlp.activation)
        } else {
            None
        };
        let pre = if keep_pre && act.is_some() {
            Some(&mut work.pre[l + 1][..rows * o])
        } else {
            None
        };
        bias_act(y, o, mlp.bias(l), act, pre, par);
    }
}

/// Backward pass. On entry `work.grads[L]` holds dLoss/d(output) for `rows`
/// rows and `out_bias_grad` its column sums (computed by the loss pass, fused).
/// Writes every parameter gradient into `grad` (same layout as `params`).
/// If `input_grad` is `Some((col0, ncols, buf))`, also writes dLoss/d(input
/// columns col0..col0+ncols) into `buf` (`rows x ncols`): the latent columns
/// through which the encoder is trained.
pub fn backward(
    mlp: &Mlp,
    work: &mut MlpWork,
    rows: usize,
    out_bias_grad: &[f32],
    grad: &mut [f32],
    mut input_grad: Option<(usize, usize, &mut [f32])>,
) {
    let nl = mlp.n_layers();
    assert_eq!(grad.len(), mlp.params.len());
    let keep_pre = !work.pre.is_empty() && !work.pre[0].is_empty();
    {
        let o = mlp.output_dim();
        let bo = mlp.weight_offset(nl - 1) + mlp.sizes[nl - 1] * o;
        grad[bo..bo + o].copy_from_slice(out_bias_grad);
    }
    for l in (0..nl).rev() {
        let (i, o) = (mlp.sizes[l], mlp.sizes[l + 1]);
        let woff = mlp.weight_offset(l);
        {
            let dy = &work.grads[l + 1][..rows * o];
            let x = &work.acts[l][..rows * i];
            matmul_dyt_x(
                rows,
                o,
                i,
                dy,
                x,
                &mut grad[woff..woff + o * i],
                work.parallel,
            );
        }
        if l > 0 {
            let (lo, hi) = work.grads.split_at_mut(l + 1);
            let dx = &mut lo[l][..rows * i];
            let dy = &hi[0][..rows * o];
            matmul_dy_w(rows, o, i, dy, mlp.weight(l), i, dx, work.parallel);
            let pboff = mlp.weight_offset(l - 1) + mlp.sizes[l - 1] * i;
            let pre: &[f32] = if keep_pre {
                &work.pre[l][..rows * i]
            } else {
                &[]
            };
            act_backward_colsum(
                dx,
                i,
                Some(mlp.activation),
                &work.acts[l][..rows * i],
                pre,
                &mut work.partials,
                &mut grad[pboff..pboff + i],
                work.parallel,
            );
        } else if let Some((c0, nc, buf)) = input_grad.take() {
            let dy = &work.grads[1][..rows * o];
            matmul_dy_w(
                rows,
                o,
                nc,
                dy,
                &mlp.weight(0)[c0..],
                i,
                &mut buf[..rows * nc],
                work.parallel,
            );
        }
    }
}

/// Squared-error loss over `rows x cols` outputs against targets: writes
/// `2 (out - target) / total_elems` (the gradient of the mean over the whole
/// batch, of which these rows may be a shard) into `dout`, its column sums into
/// `db`, and returns the sum of squared errors (reduced in f64, in chunk order).
pub(crate) fn mse_loss_grad(
    out: &[f32],
    target: &[f32],
    cols: usize,
    total_elems: usize,
    dout: &mut [f32],
    partials: &mut Vec<f64>,
    db: &mut [f32],
) -> f64 {
    let n = out.len();
    let scale = 2.0 / total_elems as f32;
    let chunk = CHUNK_ROWS * cols;
    let nchunks = n.div_ceil(chunk);
    partials.clear();
    partials.resize(nchunks * (cols + 1), 0.0);
    for (((d, o), t), part) in dout[..n]
        .chunks_mut(chunk)
        .zip(out.chunks(chunk))
        .zip(target.chunks(chunk))
        .zip(partials.chunks_mut(cols + 1))
    {
        let mut se = 0.0f64;
        for ((dr, or), tr) in d
            .chunks_exact_mut(cols)
            .zip(o.chunks_exact(cols))
            .zip(t.chunks_exact(cols))
        {
            for j in 0..cols {
                let e = or[j] - tr[j];
                se += (e * e) as f64;
                let g = scale * e;
                dr[j] = g;
                part[j] += g as f64;
            }
        }
        part[cols] = se;
    }
    let mut total = 0.0f64;
    let mut dbs = vec![0.0f64; cols];
    for part in partials.chunks_exact(cols + 1) {
        for j in 0..cols {
            dbs[j] += part[j];
        }
        total += part[cols];
    }
    for (b, s) in db.iter_mut().zip(&dbs) {
        *b = *s as f32;
    }
    total
}

/// Decoupled weight decay Adam (Loshchilov & Hutter), PyTorch's `AdamW` update.
#[derive(Clone, Debug)]
pub struct AdamW {
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub weight_decay: f32,
    t: i32,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl AdamW {
    pub fn new(n: usize, weight_decay: f32) -> AdamW {
        AdamW {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay,
            t: 0,
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    /// One fused pass over parameters, gradients and both moments.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32) {
        self.t += 1;
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let bc1 = 1.0 - b1.powi(self.t);
        let bc2 = 1.0 - b2.powi(self.t);
        let step = lr / bc1;
        let inv_sqrt_bc2 = 1.0 / bc2.sqrt();
        let decay = 1.0 - lr * self.weight_decay;
        const C: usize = 8192;
        params
            .par_chunks_mut(C)
            .zip(grads.par_chunks(C))
            .zip(self.m.par_chunks_mut(C))
            .zip(self.v.par_chunks_mut(C))
            .for_each(|(((p, g), m), v)| {
                simd(
                    #[inline(always)]
                    || {
                        for j in 0..p.len() {
                            let gj = g[j];
                            let mj = b1 * m[j] + (1.0 - b1) * gj;
                            let vj = b2 * v[j] + (1.0 - b2) * gj * gj;
                            m[j] = mj;
                            v[j] = vj;
                            p[j] = p[j] * decay - step * mj / (vj.sqrt() * inv_sqrt_bc2 + eps);
                        }
                    },
                )
            });
    }
}
