//! Model bundle: `model.safetensors` (weights) + `model.json` (everything else).
//!
//! Tensor names in `model.safetensors` (all f32, little endian), laid out as
//! PyTorch's `nn.Linear` (`weight` is `[out, in]`) and numbered as an
//! `nn.Sequential` of Linear and activation modules, so that
//! `torch.nn.Sequential(Linear, ReLU, Linear, ReLU, Linear).load_state_dict(
//! {k[len("predictor."):]: v for k, v in sd.items() if k.startswith("predictor.")})`
//! loads the wrench predictor:
//!
//! | name | shape | meaning |
//! |---|---|---|
//! | `encoder.{2j}.weight`, `encoder.{2j}.bias` | `[out, in]`, `[out]` | layer j of D; the last layer's output is `[mu (latent), logvar (latent)]` |
//! | `predictor.{2j}.weight`, `predictor.{2j}.bias` | `[out, in]`, `[out]` | layer j of W; input `[features, z]` |
//! | `normalisation.input_mean`, `normalisation.input_std` | `[9 + extra]` | features are `(x - mean) / std` |
//! | `normalisation.wrench_mean`, `normalisation.wrench_std` | `[6]` | wrench = `out * std + mean` (N, N m) |
//! | `ensemble.centroids` | `[K, latent]` | the ensemble's latent points (absent before `build_ensemble`) |
//!
//! Features are `[tx, ty, tz, r00, r10, r20, r01, r11, r21, (servo)]` (metres,
//! rotation-matrix columns 0 and 1, radians). `model.json` holds the format
//! version, scheme, architecture, activation, normalisation (copy, for
//! reading), ensemble settings, training summary, and the length and FNV-1a
//! hash of `model.safetensors`, so a truncated or swapped weights file is
//! reported instead of loaded. Both files are written to a temporary file in
//! the bundle folder and renamed.

use crate::ensemble::{Ensemble, EnsembleConfig};
use crate::features::{Normalisation, WRENCH_DIM};
use crate::mlp::{Activation, Mlp};
use crate::model::{Fnv, LeapModel, ModelConfig};
use crate::train::TrainingSummary;
use crate::{DamageScheme, LeapError};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

pub const MODEL_FORMAT_VERSION: u32 = 1;
pub const WEIGHTS_FILE: &str = "model.safetensors";
pub const META_FILE: &str = "model.json";

/// Writes `bytes` to a temporary file next to `path`, syncs it and renames it
/// over `path`, so readers see the old file or the new one, never half of one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), LeapError> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    remove_stale_temporaries(dir, &name);
    let tmp = dir.join(format!(
        ".{name}.tmp-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(LeapError::io(path, e));
    }
    Ok(())
}

/// Removes the temporary files that an earlier writer of `name` in `dir` left when it was
/// killed inside a save (`.NAME.tmp-PID-N` of a process that no longer runs), so a node
/// restarted after crashes does not collect them beside its weights. Only on Linux, where
/// `/proc/PID` tells whether the writer still runs; files of a live writer are left alone,
/// and any error just leaves the file where it is.
fn remove_stale_temporaries(dir: &Path, name: &str) {
    if !cfg!(target_os = "linux") {
        return;
    }
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let Some(rest) = file.to_str().and_then(|f| f.strip_prefix(&prefix)) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

#[derive(Serialize, Deserialize)]
struct EnsembleMeta {
    k: usize,
    latent_dim: usize,
    config: EnsembleConfig,
    inertia: f64,
    note: Option<String>,
}

#[derive(Serialize, Deserialize)]
struct NormMeta {
    input: Normalisation,
    wrench: Normalisation,
}

#[derive(Serialize, Deserialize)]
struct ModelMeta {
    format: String,
    format_version: u32,
    scheme: DamageScheme,
    model_config: ModelConfig,
    activation: Activation,
    extra_dim: usize,
    input_features: Vec<String>,
    wrench_components: Vec<String>,
    encoder_sizes: Vec<usize>,
    predictor_sizes: Vec<usize>,
    tensors: BTreeMap<String, Vec<usize>>,
    normalisation: NormMeta,
    ensemble: Option<EnsembleMeta>,
    training_summary: Option<TrainingSummary>,
    weights_file: String,
    weights_bytes: u64,
    weights_fnv1a64: String,
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn layer_tensors(prefix: &str, mlp: &Mlp, out: &mut Vec<(String, Vec<usize>, Vec<u8>)>) {
    for l in 0..mlp.n_layers() {
        let (i, o) = (mlp.sizes[l], mlp.sizes[l + 1]);
        out.push((
            format!("{prefix}.{}.weight", 2 * l),
            vec![o, i],
            f32_bytes(mlp.weight(l)),
        ));
        out.push((
            format!("{prefix}.{}.bias", 2 * l),
            vec![o],
            f32_bytes(mlp.bias(l)),
        ));
    }
}

fn fnv_hex(bytes: &[u8]) -> String {
    let mut h = Fnv::new();
    h.bytes(bytes);
    format!("{:016x}", h.0)
}

fn feature_names(extra_dim: usize) -> Vec<String> {
    let mut v: Vec<String> = ["tx", "ty", "tz", "r00", "r10", "r20", "r01", "r11", "r21"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    if extra_dim == 1 {
        v.push("servo".into());
    }
    v
}

impl LeapModel {
    /// Writes `dir/model.safetensors` and `dir/model.json` (creating `dir`), each atomically.
    pub fn save(&self, dir: &Path) -> Result<(), LeapError> {
        std::fs::create_dir_all(dir).map_err(|e| LeapError::io(dir, e))?;
        let mut t = Vec::new();
        layer_tensors("encoder", &self.encoder, &mut t);
        layer_tensors("predictor", &self.predictor, &mut t);
        let f = self.feature_dim();
        t.push((
            "normalisation.input_mean".into(),
            vec![f],
            f32_bytes(&self.input_norm.mean),
        ));
        t.push((
            "normalisation.input_std".into(),
            vec![f],
            f32_bytes(&self.input_norm.std),
        ));
        t.push((
            "normalisation.wrench_mean".into(),
            vec![WRENCH_DIM],
            f32_bytes(&self.wrench_norm.mean),
        ));
        t.push((
            "normalisation.wrench_std".into(),
            vec![WRENCH_DIM],
            f32_bytes(&self.wrench_norm.std),
        ));
        if let Some(e) = &self.ensemble {
            t.push((
                "ensemble.centroids".into(),
                vec![e.k, e.latent_dim],
                f32_bytes(&e.centroids),
            ));
        }
        let wpath = dir.join(WEIGHTS_FILE);
        let views: Vec<(String, TensorView)> = t
            .iter()
            .map(|(n, s, b)| TensorView::new(Dtype::F32, s.clone(), b).map(|v| (n.clone(), v)))
            .collect::<Result<_, _>>()
            .map_err(|e| LeapError::file(&wpath, format!("cannot build tensor: {e}")))?;
        let bytes = safetensors::serialize(views, None)
            .map_err(|e| LeapError::file(&wpath, format!("cannot serialise: {e}")))?;
        let meta = ModelMeta {
            format: "leap-model".into(),
            format_version: MODEL_FORMAT_VERSION,
            scheme: self.scheme.clone(),
            model_config: self.config.clone(),
            activation: self.config.activation,
            extra_dim: self.extra_dim,
            input_features: feature_names(self.extra_dim),
            wrench_components: ["fx", "fy", "fz", "tx", "ty", "tz"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            encoder_sizes: self.encoder.sizes.clone(),
            predictor_sizes: self.predictor.sizes.clone(),
            tensors: t.iter().map(|(n, s, _)| (n.clone(), s.clone())).collect(),
            normalisation: NormMeta {
                input: self.input_norm.clone(),
                wrench: self.wrench_norm.clone(),
            },
            ensemble: self.ensemble.as_ref().map(|e| EnsembleMeta {
                k: e.k,
                latent_dim: e.latent_dim,
                config: e.config.clone(),
                inertia: e.inertia,
                note: e.note.clone(),
            }),
            training_summary: self.summary.clone(),
            weights_file: WEIGHTS_FILE.into(),
            weights_bytes: bytes.len() as u64,
            weights_fnv1a64: fnv_hex(&bytes),
        };
        let mpath = dir.join(META_FILE);
        let json = serde_json::to_vec_pretty(&meta)
            .map_err(|e| LeapError::file(&mpath, format!("cannot serialise: {e}")))?;
        write_atomic(&wpath, &bytes)?;
        write_atomic(&mpath, &json)
    }

    /// Reads a bundle written by [`LeapModel::save`]; every inconsistency is an error naming the file.
    pub fn load(dir: &Path) -> Result<LeapModel, LeapError> {
        let mpath = dir.join(META_FILE);
        let wpath = dir.join(WEIGHTS_FILE);
        let json = std::fs::read(&mpath).map_err(|e| LeapError::io(&mpath, e))?;
        let meta: ModelMeta = serde_json::from_slice(&json)
            .map_err(|e| LeapError::file(&mpath, format!("not a LEAP model description: {e}")))?;
        if meta.format != "leap-model" || meta.format_version != MODEL_FORMAT_VERSION {
            return Err(LeapError::file(&mpath, format!("format '{}' version {} (this build reads 'leap-model' version {MODEL_FORMAT_VERSION})", meta.format, meta.format_version)));
        }
        let bytes = std::fs::read(&wpath).map_err(|e| LeapError::io(&wpath, e))?;
        if bytes.len() as u64 != meta.weights_bytes {
            return Err(LeapError::file(
                &wpath,
                format!(
                    "{} bytes, but model.json expects {} (truncated or from another model)",
                    bytes.len(),
                    meta.weights_bytes
                ),
            ));
        }
        let h = fnv_hex(&bytes);
        if h != meta.weights_fnv1a64 {
            return Err(LeapError::file(&wpath, format!("content hash {h} differs from model.json's {} (corrupted or from another model)", meta.weights_fnv1a64)));
        }
        let st = SafeTensors::deserialize(&bytes)
            .map_err(|e| LeapError::file(&wpath, format!("not a safetensors file: {e}")))?;
        let cfg = &meta.model_config;
        if cfg.activation != meta.activation {
            return Err(LeapError::file(
                &mpath,
                "activation and model_config.activation disagree",
            ));
        }
        if meta.scheme.coordinate_names.len() != meta.scheme.dim {
            return Err(LeapError::file(
                &mpath,
                format!(
                    "scheme '{}' has dim {} but {} coordinate names",
                    meta.scheme.name,
                    meta.scheme.dim,
                    meta.scheme.coordinate_names.len()
                ),
            ));
        }
        if meta.extra_dim > 1 {
            return Err(LeapError::file(
                &mpath,
                format!("extra_dim {} (at most 1 supported)", meta.extra_dim),
            ));
        }
        // Sizes come from model.json: a corrupt one must neither overflow the size arithmetic
        // nor reserve more parameters than model.safetensors can hold (each width needs at
        // least that many f32 biases in it).
        let max_width = bytes.len() / 4;
        if let Some(w) = std::iter::once(cfg.latent_dim)
            .chain(cfg.encoder_hidden.iter().copied())
            .chain(cfg.predictor_hidden.iter().copied())
            .find(|&w| w > max_width)
        {
            return Err(LeapError::file(
                &mpath,
                format!(
                    "model_config has a layer of width {w}, more than the {} bytes of {WEIGHTS_FILE} can hold",
                    bytes.len()
                ),
            ));
        }
        let enc_sizes = LeapModel::encoder_sizes(&meta.scheme, cfg);
        let pred_sizes = LeapModel::predictor_sizes(meta.extra_dim, cfg);
        let param_bytes = |sizes: &[usize]| {
            sizes
                .windows(2)
                .try_fold(0usize, |n, w| {
                    n.checked_add(w[0].checked_mul(w[1])?.checked_add(w[1])?)
                })
                .and_then(|n| n.checked_mul(4))
        };
        for (net, sizes) in [("encoder", &enc_sizes), ("predictor", &pred_sizes)] {
            if param_bytes(sizes).is_none_or(|b| b > bytes.len()) {
                return Err(LeapError::file(
                    &mpath,
                    format!(
                        "{net} layer sizes {sizes:?} need more parameters than the {} bytes of {WEIGHTS_FILE} hold",
                        bytes.len()
                    ),
                ));
            }
        }
        if enc_sizes != meta.encoder_sizes || pred_sizes != meta.predictor_sizes {
            return Err(LeapError::file(&mpath, format!(
                "layer sizes {:?} / {:?} do not follow from the scheme and model_config ({:?} / {:?})",
                meta.encoder_sizes, meta.predictor_sizes, enc_sizes, pred_sizes
            )));
        }
        let get = |name: &str, shape: &[usize]| -> Result<Vec<f32>, LeapError> {
            let v = st
                .tensor(name)
                .map_err(|_| LeapError::file(&wpath, format!("tensor '{name}' is missing")))?;
            if v.dtype() != Dtype::F32 {
                return Err(LeapError::file(
                    &wpath,
                    format!("tensor '{name}' has dtype {:?}, expected F32", v.dtype()),
                ));
            }
            if v.shape() != shape {
                return Err(LeapError::file(
                    &wpath,
                    format!(
                        "tensor '{name}' has shape {:?}, expected {shape:?}",
                        v.shape()
                    ),
                ));
            }
            let d: Vec<f32> = v
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            if let Some(i) = d.iter().position(|x| !x.is_finite()) {
                return Err(LeapError::file(
                    &wpath,
                    format!("tensor '{name}' element {i} is {}", d[i]),
                ));
            }
            Ok(d)
        };
        let load_mlp = |prefix: &str, sizes: &[usize]| -> Result<Mlp, LeapError> {
            let mut params = Vec::with_capacity(Mlp::param_count(sizes));
            for l in 0..sizes.len().saturating_sub(1) {
                let (i, o) = (sizes[l], sizes[l + 1]);
                params.extend(get(&format!("{prefix}.{}.weight", 2 * l), &[o, i])?);
                params.extend(get(&format!("{prefix}.{}.bias", 2 * l), &[o])?);
            }
            Mlp::from_parts(sizes.to_vec(), cfg.activation, params)
        };
        let encoder = load_mlp("encoder", &enc_sizes)?;
        let predictor = load_mlp("predictor", &pred_sizes)?;
        let f = crate::features::POSE_FEATURES + meta.extra_dim;
        let input_norm = Normalisation {
            mean: get("normalisation.input_mean", &[f])?,
            std: get("normalisation.input_std", &[f])?,
        };
        let wrench_norm = Normalisation {
            mean: get("normalisation.wrench_mean", &[WRENCH_DIM])?,
            std: get("normalisation.wrench_std", &[WRENCH_DIM])?,
        };
        for (name, n) in [("input_std", &input_norm), ("wrench_std", &wrench_norm)] {
            if let Some(s) = n.std.iter().find(|s| s.is_nan() || **s <= 0.0) {
                return Err(LeapError::file(
                    &wpath,
                    format!("normalisation.{name} contains {s}, must be > 0"),
                ));
            }
        }
        let ensemble = match &meta.ensemble {
            None => {
                if st.tensor("ensemble.centroids").is_ok() {
                    return Err(LeapError::file(&mpath, "model.safetensors has ensemble.centroids but model.json describes no ensemble"));
                }
                None
            }
            Some(e) => {
                if e.latent_dim != cfg.latent_dim || e.k == 0 {
                    return Err(LeapError::file(&mpath, format!("ensemble latent_dim {} / k {} inconsistent with the model's latent_dim {}", e.latent_dim, e.k, cfg.latent_dim)));
                }
                Some(Ensemble {
                    centroids: get("ensemble.centroids", &[e.k, e.latent_dim])?,
                    k: e.k,
                    latent_dim: e.latent_dim,
                    config: e.config.clone(),
                    inertia: e.inertia,
                    note: e.note.clone(),
                })
            }
        };
        Ok(LeapModel {
            scheme: meta.scheme,
            config: cfg.clone(),
            extra_dim: meta.extra_dim,
            encoder,
            predictor,
            input_norm,
            wrench_norm,
            ensemble,
            summary: meta.training_summary,
            fingerprint_cache: Default::default(),
        })
    }
}

/// Paths of the two files of a bundle folder.
pub fn bundle_files(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join(WEIGHTS_FILE), dir.join(META_FILE))
}
