//! Inference with adapted ensemble weights: `y_c(P) = sum_i a_ic W_c(P, z_i)`.
//!
//! [`predict_adapted`] is the batched path (one ensemble forward pass over all
//! poses). [`AdaptedPredictor`] is the live path: it owns the predictor, the
//! members' first-layer shifts and every buffer, so one sample costs K rows
//! through the network and no allocation (100 Hz x 6 HSAs on a wrist).

use crate::adapt::{ensemble_forward, EnsembleBuffers, EnsembleWeights};
use crate::features::{build_inputs, pose_features, POSE_FEATURES};
use crate::trust::{component_mean_std, Posterior, TrustedWeights};
use crate::{LeapError, LeapModel, Pose, Wrench};

/// Batched weighted-ensemble prediction, physical units.
pub fn predict_adapted(
    model: &LeapModel,
    w: &EnsembleWeights,
    poses: &[Pose],
    extra: Option<&[f64]>,
) -> Result<Vec<Wrench>, LeapError> {
    w.check_model(model)?;
    let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
    let n = poses.len();
    let x = build_inputs(
        poses,
        extra,
        model.extra_dim,
        &model.input_norm,
        "predict_adapted input",
    )?;
    let members = ensemble_forward(model, &x, n, &ens.centroids, ens.k);
    Ok(combine(&members, n, &w.weights))
}

fn combine(members: &[f32], n: usize, weights: &[[f64; 6]]) -> Vec<Wrench> {
    let mut out = vec![[0.0f64; 6]; n];
    for (i, a) in weights.iter().enumerate() {
        let m = &members[i * n * 6..(i + 1) * n * 6];
        for (o, r) in out.iter_mut().zip(m.chunks_exact(6)) {
            for c in 0..6 {
                o[c] += a[c] * r[c] as f64;
            }
        }
    }
    out
}

/// One-sample-at-a-time adapted predictor holding all its buffers.
pub struct AdaptedPredictor {
    model: LeapModel,
    weights: Vec<[f64; 6]>,
    centroids: Vec<f32>,
    k: usize,
    x: Vec<f32>,
    members: Vec<f32>,
    buffers: EnsembleBuffers,
    /// The weights' posterior, when they came from a guarded adaptation: then
    /// [`AdaptedPredictor::predict_with_std`] gives a standard deviation too.
    posterior: Option<Posterior>,
    /// One component's member outputs (f64), reused for the std.
    member_column: Vec<f64>,
}

impl AdaptedPredictor {
    pub fn new(model: &LeapModel, w: &EnsembleWeights) -> Result<AdaptedPredictor, LeapError> {
        w.check_model(model)?;
        let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
        let mut m = model.clone();
        m.summary = None;
        Ok(AdaptedPredictor {
            buffers: EnsembleBuffers::new(model, 1, ens.k),
            x: vec![0.0; model.feature_dim()],
            members: vec![0.0; ens.k * 6],
            weights: w.weights.clone(),
            centroids: ens.centroids.clone(),
            k: ens.k,
            model: m,
            posterior: None,
            member_column: vec![0.0; ens.k],
        })
    }

    /// A predictor that also knows the weights' posterior (weights from
    /// [`crate::adapt_guarded`]); plain weights give no std.
    pub fn with_trusted(
        model: &LeapModel,
        w: &TrustedWeights,
    ) -> Result<AdaptedPredictor, LeapError> {
        let mut p = AdaptedPredictor::new(model, &w.weights)?;
        p.posterior = w.posterior.clone();
        Ok(p)
    }

    /// Whether [`AdaptedPredictor::predict_with_std`] returns a std.
    pub fn has_std(&self) -> bool {
        self.posterior.is_some()
    }

    /// The wrench and, when the weights carry a posterior, its predictive
    /// standard deviation per component (as [`crate::predict_adapted_with_std`]).
    pub fn predict_with_std(
        &mut self,
        pose: &Pose,
        extra: Option<f64>,
    ) -> Result<(Wrench, Option<Wrench>), LeapError> {
        let mean = self.predict(pose, extra)?;
        let Some(post) = &self.posterior else {
            return Ok((mean, None));
        };
        let mut std = [0.0f64; 6];
        for (c, sd) in std.iter_mut().enumerate() {
            for (i, y) in self.member_column.iter_mut().enumerate() {
                *y = self.members[i * 6 + c] as f64;
            }
            *sd = component_mean_std(&self.member_column, &self.weights, c, &post.components[c]).1;
        }
        Ok((mean, Some(std)))
    }

    /// The wrench for one pose (and servo angle if the model has one).
    pub fn predict(&mut self, pose: &Pose, extra: Option<f64>) -> Result<Wrench, LeapError> {
        let m = &self.model;
        match (extra, m.extra_dim) {
            (None, 0) | (Some(_), 1) => {}
            (None, _) => {
                return Err(LeapError::invalid(
                    "AdaptedPredictor input",
                    "the model needs an extra input (servo angle)",
                ))
            }
            (Some(_), _) => {
                return Err(LeapError::invalid(
                    "AdaptedPredictor input",
                    "the model takes no extra input",
                ))
            }
        }
        let feats = pose_features(pose);
        for j in 0..m.feature_dim() {
            let v = if j < POSE_FEATURES {
                feats[j]
            } else {
                extra.unwrap_or(0.0)
            };
            if !v.is_finite() {
                return Err(LeapError::NonFinite {
                    what: "AdaptedPredictor input".into(),
                    index: 0,
                    value: v,
                });
            }
            self.x[j] = ((v - m.input_norm.mean[j] as f64) / m.input_norm.std[j] as f64) as f32;
        }
        self.buffers
            .run(m, &self.x, 1, &self.centroids, self.k, &mut self.members);
        let mut out = [0.0f64; 6];
        for (a, r) in self.weights.iter().zip(self.members.chunks_exact(6)) {
            for c in 0..6 {
                out[c] += a[c] * r[c] as f64;
            }
        }
        Ok(out)
    }
}
