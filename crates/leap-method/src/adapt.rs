//! Adaptation: per-component least squares for the ensemble weights (Algorithm 1).
//!
//! For a window of N samples, every member i of the ensemble predicts
//! `W(P_n, z_i)`; per wrench component c these form the N x K matrix `Y_c`, and
//! the weights solve `min_a ||Y_c a - y_c||^2`. Neither network changes.
//!
//! The ensemble forward pass exploits that z enters only the first layer: its
//! pre-activation is `W1x x_n + b1 + W1z z_i`, so `W1x x_n + b1` is computed
//! once for the window, each member adds its own vector `W1z z_i`, and the
//! remaining layers run over N*K rows, tile by tile through every layer on the
//! packed kernel of `crate::dense` (AVX2 CPUs), else chunk by chunk with `gemm`.
//!
//! The solve forms the K x K Gram matrix of each `Y_c` in f64 (one matmul), takes
//! its symmetric eigendecomposition and solves through it ([`Solver::NormalEquations`],
//! the default, ~100x cheaper than an SVD of `Y_c` for N = 3000), or takes the SVD
//! of `Y_c` itself ([`Solver::Svd`], accurate to a condition number of ~1e15
//! instead of ~1e7). Either gives the spectrum, hence the condition number
//! `sqrt(lambda_max / lambda_min)` of `Y_c`.
//!
//! Fallback: when the window is short (`N < min_samples_per_member * K`) or
//! `Y_c` is ill-conditioned (`cond > max_condition`, or singular), plain least
//! squares would fit noise with huge alternating weights. We then solve ridge
//! regression towards the uniform ensemble `a0 = 1/K` (a large penalty gives the
//! ensemble mean, a sensible prediction, rather than zero):
//! `min_a ||Y_c a - y_c||^2 + lambda ||a - a0||^2`, with lambda chosen per
//! component by generalised cross-validation (GCV, Golub, Heath & Wahba 1979) on
//! a log grid of `lambda_max * 10^-t`, t in [0, 14], computed in closed form
//! from the spectrum. The chosen lambda is reported in `Adaptation::ridge_lambda`
//! and the reason in `Adaptation::notes`.
//!
//! Blocked cross-validation (`AdaptConfig::blocked_cv_folds`, 5 by default; 0 gives the
//! paper's plain least squares on every well-posed window):
//! a well-conditioned window can still be fitted with large, cancelling weights that
//! only hold on the poses the window happened to visit. The window is cut into that
//! many contiguous time blocks; for each lambda of the grid above, plus lambda = 0
//! (plain least squares), the ridge towards `a0` is fitted on all blocks but one and
//! scored on the held-out block, and the lambda with the lowest held-out error over
//! all blocks is used on the whole window (plain least squares stays unless a penalty
//! lowers the held-out error by more than 1%). Contiguous blocks, not random samples,
//! because neighbouring samples of a 100 Hz recording are nearly copies of each
//! other: a random split would always pick lambda = 0. Only the window is used.

use crate::bundle::write_atomic;
use crate::dense::{PackedLayers, TILE_ROWS};
use crate::features::{build_inputs, check_wrenches, WRENCH_DIM};
use crate::mlp::{bias_act, forward_from, matmul_xwt, simd, Activation, MlpWork};
use crate::{LeapError, LeapModel, Pose, Wrench};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// An adaptation window: poses and reference wrenches of the damaged actuator.
#[derive(Clone, Copy, Debug)]
pub struct Window<'a> {
    pub poses: &'a [Pose],
    pub extra: Option<&'a [f64]>,
    pub wrenches: &'a [Wrench],
}

/// How the least squares is solved (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Solver {
    #[default]
    NormalEquations,
    Svd,
}

/// Adaptation settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdaptConfig {
    pub solver: Solver,
    /// Above this condition number of `Y_c`, ridge replaces plain least squares.
    pub max_condition: f64,
    /// Below `min_samples_per_member * K` samples, ridge replaces plain least squares.
    pub min_samples_per_member: f64,
    /// Always use ridge (with GCV), whatever the window.
    pub always_ridge: bool,
    /// Contiguous time blocks for choosing the regulariser by blocked cross-validation on
    /// a well-posed window (default 5; `0` or `1`: off, the paper's plain least squares).
    /// See the module docs.
    #[serde(default)]
    pub blocked_cv_folds: usize,
}

impl Default for AdaptConfig {
    fn default() -> Self {
        AdaptConfig {
            solver: Solver::NormalEquations,
            max_condition: 1e6,
            min_samples_per_member: 10.0,
            always_ridge: false,
            blocked_cv_folds: 5,
        }
    }
}

/// Wall time of each adaptation step (s).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AdaptTimings {
    /// Validation and pose features.
    pub preprocessing_s: f64,
    /// All K members over the window.
    pub ensemble_forward_s: f64,
    /// Gram matrices, spectra, weights, residuals.
    pub solve_s: f64,
    pub total_s: f64,
}

/// The fitted per-component ensemble weights, with the identity of the model
/// they belong to (weights are meaningless on other members).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnsembleWeights {
    pub format_version: u32,
    pub scheme_name: String,
    pub scheme_dim: usize,
    /// [`LeapModel::fingerprint`] of the model adapted.
    pub model_fingerprint: String,
    pub members: usize,
    /// `weights[i][c]`: weight of member i for wrench component c.
    pub weights: Vec<[f64; 6]>,
}

pub const WEIGHTS_FORMAT_VERSION: u32 = 1;

impl EnsembleWeights {
    /// JSON, written to a temporary file in the same folder and renamed.
    pub fn save(&self, path: &Path) -> Result<(), LeapError> {
        let bytes = serde_json::to_vec_pretty(self)
            .map_err(|e| LeapError::file(path, format!("cannot serialise weights: {e}")))?;
        write_atomic(path, &bytes)
    }

    pub fn load(path: &Path) -> Result<EnsembleWeights, LeapError> {
        let bytes = std::fs::read(path).map_err(|e| LeapError::io(path, e))?;
        EnsembleWeights::from_json_slice(&bytes, path)
    }

    /// [`EnsembleWeights::load`] of JSON already in memory (a message, a fuzzer's
    /// input): the same checks; `path` only names the source in errors.
    pub fn from_json_slice(bytes: &[u8], path: &Path) -> Result<EnsembleWeights, LeapError> {
        let w: EnsembleWeights = serde_json::from_slice(bytes)
            .map_err(|e| LeapError::file(path, format!("not an ensemble weights file: {e}")))?;
        if w.format_version != WEIGHTS_FORMAT_VERSION {
            return Err(LeapError::file(
                path,
                format!(
                    "format version {} (this build reads {WEIGHTS_FORMAT_VERSION})",
                    w.format_version
                ),
            ));
        }
        if w.weights.len() != w.members {
            return Err(LeapError::file(
                path,
                format!("{} weight rows for {} members", w.weights.len(), w.members),
            ));
        }
        if let Some(i) = w
            .weights
            .iter()
            .position(|r| r.iter().any(|v| !v.is_finite()))
        {
            return Err(LeapError::file(
                path,
                format!("non-finite weight for member {i}"),
            ));
        }
        Ok(w)
    }

    /// Refuses weights fitted on another model or scheme.
    pub fn check_model(&self, model: &LeapModel) -> Result<(), LeapError> {
        let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
        if self.scheme_name != model.scheme.name || self.scheme_dim != model.scheme.dim {
            return Err(LeapError::Mismatch(format!(
                "weights are for damage scheme '{}' (dim {}), the model uses '{}' (dim {})",
                self.scheme_name, self.scheme_dim, model.scheme.name, model.scheme.dim
            )));
        }
        if self.members != ens.k {
            return Err(LeapError::Mismatch(format!(
                "weights have {} members, the model's ensemble {}",
                self.members, ens.k
            )));
        }
        let fp = model.fingerprint();
        if self.model_fingerprint != fp {
            return Err(LeapError::Mismatch(format!(
                "weights were fitted on model {}, this model is {fp}",
                self.model_fingerprint
            )));
        }
        Ok(())
    }
}

/// Result of [`adapt`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adaptation {
    pub weights: EnsembleWeights,
    /// Condition number of `Y_c` per component.
    pub condition_number: [f64; 6],
    /// RMS of `Y_c a_c - y_c` on the window, physical units.
    pub residual_rms: [f64; 6],
    /// Some when ridge was used for any component; 0 for components solved by plain least squares.
    pub ridge_lambda: Option<[f64; 6]>,
    pub timings: AdaptTimings,
    pub samples: usize,
    pub notes: Vec<String>,
}

/// Weights and diagnostics from [`solve_ensemble_weights`].
#[derive(Clone, Debug, PartialEq)]
pub struct WeightSolve {
    pub weights: Vec<[f64; 6]>,
    pub condition_number: [f64; 6],
    pub residual_rms: [f64; 6],
    pub ridge_lambda: Option<[f64; 6]>,
    pub notes: Vec<String>,
}

const COMPONENT: [&str; 6] = ["fx", "fy", "fz", "tx", "ty", "tz"];

/// Fits the ensemble weights of `model` on a window.
pub fn adapt(
    model: &LeapModel,
    window: &Window,
    cfg: &AdaptConfig,
) -> Result<Adaptation, LeapError> {
    let t0 = Instant::now();
    let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
    let n = window.poses.len();
    if n == 0 {
        return Err(LeapError::invalid("adaptation window", "no samples"));
    }
    check_wrenches(window.wrenches, n, "adaptation window")?;
    let x = build_inputs(
        window.poses,
        window.extra,
        model.extra_dim,
        &model.input_norm,
        "adaptation window",
    )?;
    let t1 = Instant::now();
    let members = ensemble_forward(model, &x, n, &ens.centroids, ens.k);
    let t2 = Instant::now();
    let s = solve_ensemble_weights(&members, ens.k, window.wrenches, cfg)?;
    let t3 = Instant::now();
    Ok(Adaptation {
        weights: EnsembleWeights {
            format_version: WEIGHTS_FORMAT_VERSION,
            scheme_name: model.scheme.name.clone(),
            scheme_dim: model.scheme.dim,
            model_fingerprint: model.fingerprint(),
            members: ens.k,
            weights: s.weights,
        },
        condition_number: s.condition_number,
        residual_rms: s.residual_rms,
        ridge_lambda: s.ridge_lambda,
        timings: AdaptTimings {
            preprocessing_s: (t1 - t0).as_secs_f64(),
            ensemble_forward_s: (t2 - t1).as_secs_f64(),
            solve_s: (t3 - t2).as_secs_f64(),
            total_s: (t3 - t0).as_secs_f64(),
        },
        samples: n,
        notes: s.notes,
    })
}

/// Predictions of K latent points over normalised inputs `x` (`n x feature_dim`),
/// physical units, member-major: `out[(i * n + s) * 6 + c]`.
pub(crate) fn ensemble_forward(
    model: &LeapModel,
    x: &[f32],
    n: usize,
    centroids: &[f32],
    k: usize,
) -> Vec<f32> {
    let mut out = vec![0.0f32; k * n * WRENCH_DIM];
    let mut buffers = EnsembleBuffers::new(model, n, k);
    buffers.run(model, x, n, centroids, k, &mut out);
    out
}

/// Buffers of one ensemble forward pass (reused by [`crate::AdaptedPredictor`]).
pub(crate) struct EnsembleBuffers {
    /// `W1x x + b1` for the window (`n x h1`).
    first: Vec<f32>,
    /// `W1z z_i` per member (`k x h1`).
    member_shift: Vec<f32>,
    /// One serial worker per thread; chunk j goes to worker j % workers, and
    /// each chunk is computed whole by one worker, so results do not depend on
    /// the number of threads.
    works: Vec<MlpWork>,
    /// Members per chunk when the window is short (n < ENSEMBLE_CHUNK_ROWS).
    members_per_chunk: usize,
    /// Samples per chunk (one member) when the window is long.
    samples_per_chunk: usize,
    /// Layers 1.. packed for the row-tiled kernel, where this CPU uses it
    /// (`crate::dense`); `None`: the `gemm` path through `works`.
    packed: Option<PackedLayers>,
    /// Two tile buffers for the packed path when it runs on the calling thread.
    tile: (Vec<f32>, Vec<f32>),
}

/// Rows per parallel task of the packed path (a multiple of the tile): enough tasks
/// (~90 for 90,000 rows) for rayon to balance two busy cores.
const PACKED_TASK_ROWS: usize = 8 * TILE_ROWS;

/// Rows (samples x members) per chunk of the ensemble forward pass: a chunk's
/// activations (1024 x 256 f32 = 1 MiB per layer) stay in one core's cache.
const ENSEMBLE_CHUNK_ROWS: usize = 1024;

impl EnsembleBuffers {
    pub(crate) fn new(model: &LeapModel, n: usize, k: usize) -> EnsembleBuffers {
        let h1 = model.predictor.sizes[1];
        let (mpc, spc) = if n >= ENSEMBLE_CHUNK_ROWS {
            (1, ENSEMBLE_CHUNK_ROWS)
        } else {
            ((ENSEMBLE_CHUNK_ROWS / n.max(1)).clamp(1, k.max(1)), n)
        };
        let nchunks = if mpc > 1 || spc == n {
            k.div_ceil(mpc)
        } else {
            k * n.div_ceil(spc)
        }
        .max(1);
        let workers = rayon::current_num_threads().clamp(1, nchunks);
        let packed = PackedLayers::new(&model.predictor, 1);
        let (works, tile) = match &packed {
            Some(pk) => {
                let len = TILE_ROWS * pk.max_width().max(h1);
                (Vec::new(), (vec![0.0; len], vec![0.0; len]))
            }
            None => (
                (0..workers)
                    .map(|_| MlpWork::new_serial(&model.predictor, (mpc * spc).max(1), false))
                    .collect(),
                (Vec::new(), Vec::new()),
            ),
        };
        EnsembleBuffers {
            first: vec![0.0; n * h1],
            member_shift: vec![0.0; k * h1],
            works,
            members_per_chunk: mpc,
            samples_per_chunk: spc,
            packed,
            tile,
        }
    }

    /// The same buffers on the `gemm` path, whatever the CPU: the reference the
    /// packed kernel is tested against.
    #[cfg(test)]
    fn gemm_path(model: &LeapModel, n: usize, k: usize) -> EnsembleBuffers {
        let mut b = EnsembleBuffers::new(model, n, k);
        if b.packed.take().is_some() {
            let (mpc, spc) = (b.members_per_chunk, b.samples_per_chunk);
            let workers = rayon::current_num_threads().clamp(1, k * n.div_ceil(spc.max(1)));
            b.works = (0..workers)
                .map(|_| MlpWork::new_serial(&model.predictor, (mpc * spc).max(1), false))
                .collect();
        }
        b
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn run(
        &mut self,
        model: &LeapModel,
        x: &[f32],
        n: usize,
        centroids: &[f32],
        k: usize,
        out: &mut [f32],
    ) {
        let p = &model.predictor;
        let f = model.feature_dim();
        let l = model.latent_dim();
        let in_w = f + l;
        let h1 = p.sizes[1];
        let w1 = p.weight(0);
        let nl = p.n_layers();
        let big = n * h1 > 1 << 16;
        // Pose part of the first layer, once.
        matmul_xwt(
            n,
            h1,
            f,
            x,
            f,
            w1,
            in_w,
            &mut self.first[..n * h1],
            false,
            big,
        );
        bias_act(&mut self.first[..n * h1], h1, p.bias(0), None, None, big);
        // Latent part, once per member.
        for i in 0..k {
            let z = &centroids[i * l..(i + 1) * l];
            for h in 0..h1 {
                let row = &w1[h * in_w + f..h * in_w + in_w];
                self.member_shift[i * h1 + h] = row.iter().zip(z).map(|(a, b)| a * b).sum();
            }
        }
        let act = if nl > 1 { Some(p.activation) } else { None };
        let (std, mean) = (&model.wrench_norm.std, &model.wrench_norm.mean);
        if let Some(packed) = &self.packed {
            let (first, shift) = (&self.first, &self.member_shift);
            // Rows r = i * n + s (member i, sample s), tile by tile through every layer.
            let run_rows = |r_start: usize, dst: &mut [f32], a: &mut [f32], b: &mut [f32]| {
                for (ti, dt) in dst.chunks_mut(TILE_ROWS * 6).enumerate() {
                    let r0 = r_start + ti * TILE_ROWS;
                    let rows = dt.len() / 6;
                    first_layer_rows(&mut a[..rows * h1], r0, n, h1, first, shift, act);
                    let o = packed.forward_tile(rows, &mut *a, &mut *b);
                    for (d, s) in dt.chunks_exact_mut(6).zip(o.chunks_exact(6)) {
                        for c in 0..6 {
                            d[c] = s[c] * std[c] + mean[c];
                        }
                    }
                }
            };
            let out = &mut out[..k * n * 6];
            if k * n <= PACKED_TASK_ROWS || rayon::current_num_threads() == 1 {
                let (a, b) = (&mut self.tile.0, &mut self.tile.1);
                run_rows(0, out, a, b);
            } else {
                let len = self.tile.0.len();
                out.par_chunks_mut(PACKED_TASK_ROWS * 6)
                    .enumerate()
                    .for_each_init(
                        || (vec![0.0f32; len], vec![0.0f32; len]),
                        |(a, b), (t, dst)| run_rows(t * PACKED_TASK_ROWS, dst, a, b),
                    );
            }
            return;
        }
        let (mpc, spc) = (self.members_per_chunk, self.samples_per_chunk);
        let nw = self.works.len();
        // Chunks: (first member, first sample, output rows), output contiguous in [member][sample] order.
        type Chunk<'a> = (usize, usize, &'a mut [f32]);
        let mut groups: Vec<Vec<Chunk>> = (0..nw).map(|_| Vec::new()).collect();
        let mut j = 0;
        if mpc > 1 || spc >= n {
            for (c, dst) in out[..k * n * 6].chunks_mut(mpc * n * 6).enumerate() {
                groups[j % nw].push((c * mpc, 0, dst));
                j += 1;
            }
        } else {
            for (i, member) in out[..k * n * 6].chunks_mut(n * 6).enumerate() {
                for (b, dst) in member.chunks_mut(spc * 6).enumerate() {
                    groups[j % nw].push((i, b * spc, dst));
                    j += 1;
                }
            }
        }
        let first = &self.first;
        let shift = &self.member_shift;
        let run_chunk = |work: &mut MlpWork, i0: usize, s0: usize, dst: &mut [f32]| {
            let rows = dst.len() / 6;
            // Either several whole members (s0 = 0, rows = mc * n) or a block of one member.
            let len = rows.min(n - s0);
            simd(
                #[inline(always)]
                || {
                    let h = &mut work.acts[1][..rows * h1];
                    for (jj, hm) in h.chunks_mut(len * h1).enumerate() {
                        let s = &shift[(i0 + jj) * h1..(i0 + jj + 1) * h1];
                        let fr_all = &first[s0 * h1..(s0 + len) * h1];
                        let rows = hm.chunks_exact_mut(h1).zip(fr_all.chunks_exact(h1));
                        // One loop per activation, so that each vectorises.
                        match act {
                            Some(Activation::Relu) => {
                                for (hr, fr) in rows {
                                    for ((o, a), b) in hr.iter_mut().zip(fr).zip(s) {
                                        *o = (a + b).max(0.0);
                                    }
                                }
                            }
                            Some(Activation::Silu) => {
                                for (hr, fr) in rows {
                                    for ((o, a), b) in hr.iter_mut().zip(fr).zip(s) {
                                        let v = a + b;
                                        *o = v / (1.0 + (-v).exp());
                                    }
                                }
                            }
                            None => {
                                for (hr, fr) in rows {
                                    for ((o, a), b) in hr.iter_mut().zip(fr).zip(s) {
                                        *o = a + b;
                                    }
                                }
                            }
                        }
                    }
                },
            );
            forward_from(p, work, rows, 1);
            let o = work.output(rows);
            for (d, s) in dst.chunks_exact_mut(6).zip(o.chunks_exact(6)) {
                for c in 0..6 {
                    d[c] = s[c] * std[c] + mean[c];
                }
            }
        };
        if nw == 1 {
            for (i0, s0, dst) in groups.pop().unwrap_or_default() {
                run_chunk(&mut self.works[0], i0, s0, dst);
            }
        } else {
            self.works
                .par_iter_mut()
                .zip(groups.into_par_iter())
                .for_each(|(work, group)| {
                    for (i0, s0, dst) in group {
                        run_chunk(work, i0, s0, dst);
                    }
                });
        }
    }
}

/// The first hidden layer of rows `r0..` (row `r = i * n + s`: member `i`, sample `s`):
/// `act(first[s] + shift[i])`, into `dst` (`rows x h1`).
fn first_layer_rows(
    dst: &mut [f32],
    r0: usize,
    n: usize,
    h1: usize,
    first: &[f32],
    shift: &[f32],
    act: Option<Activation>,
) {
    simd(
        #[inline(always)]
        || {
            for (j, hr) in dst.chunks_exact_mut(h1).enumerate() {
                let (i, s) = ((r0 + j) / n, (r0 + j) % n);
                let fr = &first[s * h1..(s + 1) * h1];
                let sr = &shift[i * h1..(i + 1) * h1];
                // One loop per activation, so that each vectorises.
                match act {
                    Some(Activation::Relu) => {
                        for ((o, a), b) in hr.iter_mut().zip(fr).zip(sr) {
                            *o = (a + b).max(0.0);
                        }
                    }
                    Some(Activation::Silu) => {
                        for ((o, a), b) in hr.iter_mut().zip(fr).zip(sr) {
                            let v = a + b;
                            *o = v / (1.0 + (-v).exp());
                        }
                    }
                    None => {
                        for ((o, a), b) in hr.iter_mut().zip(fr).zip(sr) {
                            *o = a + b;
                        }
                    }
                }
            }
        },
    )
}

/// (weights, condition number, residual rms, ridge lambda if used, note).
pub(crate) type ComponentSolve = (Vec<f64>, f64, f64, Option<f64>, Option<String>);

struct Spectrum {
    lam: Vec<f64>,
    v: DMatrix<f64>,
}

/// Solves the per-component weights from member outputs (`[(i * n + s) * 6 + c]`,
/// physical units) and reference wrenches. Public so that the solver can be
/// checked on synthetic member outputs.
pub fn solve_ensemble_weights(
    members: &[f32],
    k: usize,
    targets: &[Wrench],
    cfg: &AdaptConfig,
) -> Result<WeightSolve, LeapError> {
    let n = targets.len();
    if k == 0 || members.len() != k * n * 6 {
        return Err(LeapError::dim(
            "member outputs (members x samples x 6)",
            k * n * 6,
            members.len(),
        ));
    }
    if n == 0 {
        return Err(LeapError::invalid("adaptation window", "no samples"));
    }
    let results: Vec<ComponentSolve> = (0..6)
        .into_par_iter()
        .map(|c| {
            // Y_c column-major (n x k): column i = member i.
            let mut y = vec![0.0f64; n * k];
            for i in 0..k {
                for s in 0..n {
                    y[i * n + s] = members[(i * n + s) * 6 + c] as f64;
                }
            }
            let t: Vec<f64> = targets.iter().map(|w| w[c]).collect();
            solve_component(&y, &t, n, k, cfg, COMPONENT[c])
        })
        .collect();
    let mut weights = vec![[0.0f64; 6]; k];
    let mut cond = [0.0; 6];
    let mut rms = [0.0; 6];
    let mut lams = [0.0; 6];
    let mut any_ridge = false;
    let mut notes = Vec::new();
    for (c, (a, cn, r, lam, note)) in results.into_iter().enumerate() {
        for i in 0..k {
            weights[i][c] = a[i];
        }
        cond[c] = cn;
        rms[c] = r;
        if let Some(l) = lam {
            any_ridge = true;
            lams[c] = l;
        }
        if let Some(nt) = note {
            notes.push(nt);
        }
    }
    if let Some(i) = weights
        .iter()
        .position(|r| r.iter().any(|v| !v.is_finite()))
    {
        return Err(LeapError::invalid(
            "adaptation",
            format!("non-finite weight for member {i}: are the member outputs finite?"),
        ));
    }
    Ok(WeightSolve {
        weights,
        condition_number: cond,
        residual_rms: rms,
        ridge_lambda: if any_ridge { Some(lams) } else { None },
        notes,
    })
}

/// Gram matrix `Y^T Y`, `Y^T t` and `t^T t` over rows `s0..s1` of a column-major
/// `y` (`n x k`): the sufficient statistics of the least squares on those rows.
struct BlockStats {
    g: DMatrix<f64>,
    b: DVector<f64>,
    tt: f64,
}

fn block_stats(y: &[f64], t: &[f64], n: usize, k: usize, s0: usize, s1: usize) -> BlockStats {
    let m = s1 - s0;
    assert!(s0 <= s1 && s1 <= n && y.len() >= n * k && t.len() >= n);
    let mut g = vec![0.0f64; k * k];
    let mut b = vec![0.0f64; k];
    if m > 0 {
        let y0 = y[s0..].as_ptr();
        // SAFETY: dst (i, j) -> i*k + j; lhs = Y^T: (i, p) -> s0 + i*n + p;
        // rhs = Y: (p, j) -> s0 + j*n + p, with i, j < k and p < m = s1 - s0.
        unsafe {
            gemm::gemm(
                k,
                k,
                m,
                g.as_mut_ptr(),
                1,
                k as isize,
                false,
                y0,
                1,
                n as isize,
                y0,
                n as isize,
                1,
                1.0f64,
                1.0f64,
                false,
                false,
                false,
                gemm::Parallelism::None,
            );
        }
        // SAFETY: dst (i, 0) -> i; lhs as above; rhs t: (p, 0) -> s0 + p.
        unsafe {
            gemm::gemm(
                k,
                1,
                m,
                b.as_mut_ptr(),
                1,
                1,
                false,
                y0,
                1,
                n as isize,
                t[s0..].as_ptr(),
                1,
                1,
                1.0f64,
                1.0f64,
                false,
                false,
                false,
                gemm::Parallelism::None,
            );
        }
    }
    BlockStats {
        g: DMatrix::from_row_slice(k, k, &g),
        b: DVector::from_vec(b),
        tt: t[s0..s1].iter().map(|v| v * v).sum(),
    }
}

/// Row ranges of the blocked cross-validation, or `None` when the window is too
/// short for a well-posed fit on all blocks but one.
fn cv_blocks(n: usize, k: usize, folds: usize) -> Option<Vec<(usize, usize)>> {
    (folds >= 2 && n >= folds * k * 2).then(|| {
        (0..folds)
            .map(|f| (f * n / folds, (f + 1) * n / folds))
            .collect()
    })
}

/// Returns (weights, condition number, residual rms, ridge lambda if used, note).
pub(crate) fn solve_component(
    y: &[f64],
    t: &[f64],
    n: usize,
    k: usize,
    cfg: &AdaptConfig,
    name: &str,
) -> ComponentSolve {
    let prior = vec![1.0 / k as f64; k];
    solve_with_prior(y, t, n, k, cfg, name, &prior)
}

/// Least squares of `y (n x k, column-major) a = t`, ridge towards `prior` on fallback.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve_with_prior(
    y: &[f64],
    t: &[f64],
    n: usize,
    k: usize,
    cfg: &AdaptConfig,
    name: &str,
    prior: &[f64],
) -> ComponentSolve {
    // One pass of matmuls over the window gives the statistics of every
    // cross-validation block; the whole window's are their sum.
    let bounds = cv_blocks(n, k, cfg.blocked_cv_folds);
    let blocks: Vec<BlockStats> = match &bounds {
        Some(bounds) => bounds
            .iter()
            .map(|&(s0, s1)| block_stats(y, t, n, k, s0, s1))
            .collect(),
        None => vec![block_stats(y, t, n, k, 0, n)],
    };
    let mut gm = blocks[0].g.clone();
    let mut b = blocks[0].b.clone();
    let mut yy = blocks[0].tt;
    for bl in &blocks[1..] {
        gm += &bl.g;
        b += &bl.b;
        yy += bl.tt;
    }
    let spec = match cfg.solver {
        Solver::NormalEquations => {
            let e = SymmetricEigen::new(gm.clone());
            Spectrum {
                lam: e.eigenvalues.iter().map(|&l| l.max(0.0)).collect(),
                v: e.eigenvectors,
            }
        }
        Solver::Svd => {
            let ym = DMatrix::from_column_slice(n, k, y);
            let svd = ym.svd(false, true);
            let vt = svd.v_t.expect("v_t requested");
            Spectrum {
                lam: svd.singular_values.iter().map(|s| s * s).collect(),
                v: vt.transpose(),
            }
        }
    };
    let lmax = spec.lam.iter().cloned().fold(0.0, f64::max);
    let lmin = spec.lam.iter().cloned().fold(f64::INFINITY, f64::min);
    let cond = if lmin > 0.0 {
        (lmax / lmin).sqrt()
    } else {
        f64::INFINITY
    };
    let short = (n as f64) < cfg.min_samples_per_member * k as f64;
    let ill = cond.is_nan() || cond > cfg.max_condition;
    let cv_lambda = if !short && !ill && !cfg.always_ridge && lmax > 0.0 && bounds.is_some() {
        blocked_cv_lambda(&blocks, &gm, &b, k, prior, lmax)
    } else {
        None
    };
    let (a, lambda, note) = if let Some(lam) = cv_lambda {
        let a0 = DVector::from_column_slice(prior);
        let c = spec.v.tr_mul(&(&b - &gm * &a0));
        let mut a = a0;
        for i in 0..k {
            a += spec.v.column(i) * (c[i] / (spec.lam[i] + lam));
        }
        (
            a,
            Some(lam),
            Some(format!(
                "{name}: lambda = {lam:.3e} chosen by {}-block cross-validation over the window \
                 (ridge towards the uniform ensemble)",
                cfg.blocked_cv_folds
            )),
        )
    } else if !short && !ill && !cfg.always_ridge && lmax > 0.0 {
        let c = spec.v.tr_mul(&b);
        let mut a = DVector::zeros(k);
        for i in 0..k {
            a += spec.v.column(i) * (c[i] / spec.lam[i]);
        }
        (a, None, None)
    } else {
        let a0 = DVector::from_column_slice(prior);
        let b0 = &b - &gm * &a0;
        let r0 = (yy - 2.0 * a0.dot(&b) + a0.dot(&(&gm * &a0))).max(0.0);
        let c = spec.v.tr_mul(&b0);
        let mut best = (f64::INFINITY, lmax.max(1e-300));
        for step in 0..=140 {
            let lam = lmax.max(1e-300) * 10f64.powf(-(step as f64) / 10.0);
            let mut rss = r0;
            let mut df = 0.0;
            for i in 0..k {
                let d = spec.lam[i] + lam;
                rss -= c[i] * c[i] * (2.0 / d - spec.lam[i] / (d * d));
                df += spec.lam[i] / d;
            }
            let dof = n as f64 - df;
            if dof < 0.5 {
                continue;
            }
            let gcv = n as f64 * rss.max(0.0) / (dof * dof);
            if gcv < best.0 {
                best = (gcv, lam);
            }
        }
        let lam = best.1;
        let mut a = a0.clone();
        for i in 0..k {
            a += spec.v.column(i) * (c[i] / (spec.lam[i] + lam));
        }
        let why = if cfg.always_ridge {
            "ridge requested".to_string()
        } else if short {
            format!(
                "window of {n} samples < {} x {k} members",
                cfg.min_samples_per_member
            )
        } else {
            format!("condition number {cond:.3e} > {:.1e}", cfg.max_condition)
        };
        (
            a,
            Some(lam),
            Some(format!(
                "{name}: {why}: ridge towards the uniform ensemble, lambda = {lam:.3e} (GCV)"
            )),
        )
    };
    let mut pred = vec![0.0f64; n];
    for i in 0..k {
        for (p, v) in pred.iter_mut().zip(&y[i * n..(i + 1) * n]) {
            *p += v * a[i];
        }
    }
    let se: f64 = pred.iter().zip(t).map(|(p, v)| (p - v) * (p - v)).sum();
    (
        a.iter().copied().collect(),
        cond,
        (se / n as f64).sqrt(),
        lambda,
        note,
    )
}

/// The ridge penalty (towards `prior`) with the lowest held-out error over contiguous
/// time blocks of the window; `None` when plain least squares (lambda = 0) wins, or
/// when a block is too short to leave a well-posed fit on the rest.
fn blocked_cv_lambda(
    blocks: &[BlockStats],
    g_all: &DMatrix<f64>,
    b_all: &DVector<f64>,
    k: usize,
    prior: &[f64],
    lmax: f64,
) -> Option<f64> {
    let a0 = DVector::from_column_slice(prior);
    let mut lambdas = vec![0.0];
    lambdas.extend((0..=56).map(|step| lmax * 10f64.powf(-(step as f64) / 4.0)));
    let nl = lambdas.len();
    let mut sse = vec![0.0f64; nl];
    for bl in blocks {
        let g_tr = g_all - &bl.g;
        let b_tr = b_all - &bl.b;
        let e = SymmetricEigen::new(g_tr.clone());
        let lam_tr: Vec<f64> = e.eigenvalues.iter().map(|&l| l.max(0.0)).collect();
        let c = e.eigenvectors.tr_mul(&(&b_tr - &g_tr * &a0));
        // All lambdas at once: column l of `a` is the ridge fit at lambdas[l].
        let coef = DMatrix::from_fn(k, nl, |i, li| {
            let d = lam_tr[i] + lambdas[li];
            if d > 0.0 {
                c[i] / d
            } else {
                0.0
            }
        });
        let mut a = &e.eigenvectors * coef;
        for mut col in a.column_iter_mut() {
            col += &a0;
        }
        let ga = &bl.g * &a;
        for (li, s) in sse.iter_mut().enumerate() {
            // Held-out squared error t^T t - 2 a^T b + a^T G a on the block.
            *s += bl.tt - 2.0 * a.column(li).dot(&bl.b) + a.column(li).dot(&ga.column(li));
        }
    }
    let (best, best_sse) = sse
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(_, v)| v.is_finite())
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    // Plain least squares (the paper's solve) unless a penalty clearly generalises better
    // across blocks: rounding alone must not switch a noise-free fit to ridge.
    let plain = sse[0];
    let energy: f64 = blocks.iter().map(|b| b.tt).sum();
    let better = *best_sse < 0.99 * plain && plain - best_sse > 1e-12 * energy;
    (!plain.is_finite() || better).then(|| lambdas[best])
}

#[cfg(test)]
mod tests {
    //! The matmul-based cross-validation against the direct per-block sums it replaced.
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The blocked cross-validation written independently of the production path:
    /// per-block Gram matrices from scalar dot products, each penalty's weights by a
    /// direct solve of the ridge normal equations toward the prior (no
    /// eigendecomposition), each fold's error summed over its held-out rows (not
    /// from the sufficient statistics).
    fn reference_blocked_cv(
        y: &[f64],
        t: &[f64],
        n: usize,
        k: usize,
        folds: usize,
        lmax: f64,
    ) -> Option<f64> {
        let a0 = DVector::from_element(k, 1.0 / k as f64);
        let mut blocks = Vec::new();
        for f in 0..folds {
            let (s0, s1) = (f * n / folds, (f + 1) * n / folds);
            let mut g = DMatrix::<f64>::zeros(k, k);
            let mut b = DVector::<f64>::zeros(k);
            for i in 0..k {
                let ci = &y[i * n + s0..i * n + s1];
                b[i] = ci.iter().zip(&t[s0..s1]).map(|(a, c)| a * c).sum();
                for j in 0..k {
                    let cj = &y[j * n + s0..j * n + s1];
                    g[(i, j)] = ci.iter().zip(cj).map(|(a, c)| a * c).sum();
                }
            }
            let tt: f64 = t[s0..s1].iter().map(|v| v * v).sum();
            blocks.push((g, b, tt));
        }
        let g_all = blocks
            .iter()
            .fold(DMatrix::zeros(k, k), |acc, b| acc + &b.0);
        let b_all = blocks.iter().fold(DVector::zeros(k), |acc, b| acc + &b.1);
        let mut lambdas = vec![0.0];
        lambdas.extend((0..=56).map(|step| lmax * 10f64.powf(-(step as f64) / 4.0)));
        let mut sse = vec![0.0f64; lambdas.len()];
        for (f, (g_f, b_f, _)) in blocks.iter().enumerate() {
            let (s0, s1) = (f * n / folds, (f + 1) * n / folds);
            let g_tr = &g_all - g_f;
            let b_tr = &b_all - b_f;
            for (li, &lam) in lambdas.iter().enumerate() {
                // (G + lam I) a = b + lam a0: least squares pulled toward the prior
                let lhs = &g_tr + DMatrix::<f64>::identity(k, k) * lam;
                let rhs = &b_tr + &a0 * lam;
                let a = lhs.lu().solve(&rhs).expect("training folds are full rank");
                sse[li] += (s0..s1)
                    .map(|s| {
                        let p: f64 = (0..k).map(|i| a[i] * y[i * n + s]).sum();
                        (t[s] - p).powi(2)
                    })
                    .sum::<f64>();
            }
        }
        let (best, best_sse) = sse
            .iter()
            .enumerate()
            .skip(1)
            .min_by(|x, y| x.1.total_cmp(y.1))?;
        let energy: f64 = blocks.iter().map(|b| b.2).sum();
        let better = *best_sse < 0.99 * sse[0] && sse[0] - best_sse > 1e-12 * energy;
        better.then(|| lambdas[best])
    }

    /// The ensemble forward pass on the packed kernel (where this CPU uses it)
    /// against the `gemm` path: one sample (the live predictor), a short window
    /// (several members per chunk) and a long one (split over tasks and tiles).
    #[test]
    fn packed_ensemble_forward_matches_the_gemm_path() {
        use crate::synthetic::SyntheticProblem;
        use crate::{EnsembleConfig, ModelConfig, NoProgress, TrainConfig};
        let p = SyntheticProblem::new(6, 2, 4);
        let data = p.campaign(1, 200, 3);
        for (hidden, act) in [
            (vec![128, 128, 128], Activation::Relu),
            (vec![40, 24], Activation::Silu),
        ] {
            let cfg = ModelConfig {
                predictor_hidden: hidden.clone(),
                activation: act,
                ..ModelConfig::default()
            };
            let tc = TrainConfig {
                max_epochs: 1,
                val_fraction: 0.0,
                ..TrainConfig::default()
            };
            let (mut m, _) = LeapModel::train(&p.scheme, &data, &cfg, &tc, &NoProgress).unwrap();
            m.build_ensemble(&EnsembleConfig {
                n_samples: 500,
                k: 30,
                n_restarts: 1,
                ..EnsembleConfig::default()
            })
            .unwrap();
            let ens = m.ensemble().unwrap().clone();
            for n in [1usize, 7, 2500] {
                let win = p.recording("w", vec![false; 6], n, 8);
                let x = build_inputs(&win.poses, None, 0, &m.input_norm, "test").unwrap();
                let mut want = vec![0.0f32; ens.k * n * 6];
                EnsembleBuffers::gemm_path(&m, n, ens.k).run(
                    &m,
                    &x,
                    n,
                    &ens.centroids,
                    ens.k,
                    &mut want,
                );
                let mut got = vec![f32::NAN; ens.k * n * 6];
                EnsembleBuffers::new(&m, n, ens.k).run(&m, &x, n, &ens.centroids, ens.k, &mut got);
                let scale = want.iter().fold(0.0f32, |a, v| a.max(v.abs()));
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        (g - w).abs() <= 1e-5 * scale,
                        "{hidden:?} {act:?}, n {n}, output {i}: {g} vs {w}"
                    );
                }
            }
        }
    }

    #[test]
    fn matmul_cross_validation_matches_the_direct_sums() {
        let (n, k, folds) = (600, 8, 5);
        let mut chosen = 0;
        for (seed, noise) in [(1u64, 0.0), (2, 0.05), (3, 1.0), (4, 5.0), (5, 20.0)] {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            // Nearly collinear members (as ensemble members are) and a noisy target.
            let base: Vec<f64> = (0..n).map(|s| (s as f64 * 0.01).sin()).collect();
            let y: Vec<f64> = (0..k * n)
                .map(|j| base[j % n] + 0.05 * rng.random_range(-1.0..1.0))
                .collect();
            let t: Vec<f64> = (0..n)
                .map(|s| {
                    (0..k).map(|i| y[i * n + s] / k as f64).sum::<f64>()
                        + noise * rng.random_range(-1.0..1.0)
                })
                .collect();
            let blocks: Vec<BlockStats> = cv_blocks(n, k, folds)
                .unwrap()
                .into_iter()
                .map(|(s0, s1)| block_stats(&y, &t, n, k, s0, s1))
                .collect();
            let mut g = blocks[0].g.clone();
            let mut b = blocks[0].b.clone();
            for bl in &blocks[1..] {
                g += &bl.g;
                b += &bl.b;
            }
            // The summed block statistics are the window's.
            for i in 0..k {
                let ci = &y[i * n..(i + 1) * n];
                let bi: f64 = ci.iter().zip(&t).map(|(a, c)| a * c).sum();
                assert!((b[i] - bi).abs() <= 1e-9 * bi.abs().max(1.0), "b[{i}]");
                for j in 0..k {
                    let gij: f64 = ci
                        .iter()
                        .zip(&y[j * n..(j + 1) * n])
                        .map(|(a, c)| a * c)
                        .sum();
                    assert!(
                        (g[(i, j)] - gij).abs() <= 1e-9 * gij.abs().max(1.0),
                        "G[{i},{j}]"
                    );
                }
            }
            let lmax = SymmetricEigen::new(g.clone())
                .eigenvalues
                .iter()
                .cloned()
                .fold(0.0, f64::max);
            let prior = vec![1.0 / k as f64; k];
            let ours = blocked_cv_lambda(&blocks, &g, &b, k, &prior, lmax);
            let reference = reference_blocked_cv(&y, &t, n, k, folds, lmax);
            assert_eq!(ours, reference, "seed {seed}, noise {noise}");
            chosen += usize::from(ours.is_some());
        }
        // The cases cover both outcomes: plain least squares kept, and a penalty chosen.
        assert!(chosen > 0 && chosen < 5, "{chosen} of 5 chose a penalty");
    }
}
