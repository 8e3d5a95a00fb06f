//! The node's online mode: with `[online]` in the configuration, every actuator that has
//! a reference F/T topic tracks its ensemble weights continuously
//! (`leap_method::online`), the published estimate switches to the tracked weights
//! every `swap_every_s`, and a detected damage event is published as one JSON line on
//! `event_topic` (std_msgs/msg/String). The batch Trigger service stays as it was.
//!
//! Poses and reference wrenches arrive on separate topics with their own stamps; each
//! side waits in a short ring (`pending`) until the other side's sample with the nearest
//! stamp within the adaptation's `align_tolerance_s` arrives, never interpolated. A dead
//! F/T sensor sends nothing (nothing is updated) or NaN / frozen values (refused by the
//! adapter as sensor faults): either way the last good weights stay in use.

use crate::error::NodeError;
use leap_method::{
    DetectedEvent, DetectorConfig, EnsembleWeights, LeapModel, MemberEvaluator, OnlineAdapter,
    OnlineConfig, Pose, SampleStatus, Wrench,
};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// `[online]` of the node configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineNodeConfig {
    /// std_msgs/msg/String topic of the detected damage events (JSON).
    pub event_topic: String,
    /// Forgetting factor per reference sample.
    pub forgetting: f64,
    /// CUSUM alarm level of the damage detector.
    pub threshold: f64,
    /// Alarm level of the step test (0 = off; see `leap_method::step_test`).
    pub step_threshold: f64,
    /// Samples that only estimate the residual level before detection starts.
    pub warmup_samples: usize,
    /// Samples without detection after an alarm.
    pub holdoff_samples: usize,
    /// The published estimate takes the tracked weights this often (s of wall time).
    pub swap_every_s: f64,
    /// Unpaired poses or references kept while waiting for their partner.
    pub pending: usize,
}

impl Default for OnlineNodeConfig {
    fn default() -> Self {
        let d = OnlineConfig::default();
        OnlineNodeConfig {
            event_topic: "leap/damage_event".into(),
            forgetting: d.forgetting,
            threshold: d.detector.threshold,
            step_threshold: d.detector.step_threshold,
            warmup_samples: d.detector.warmup_samples,
            holdoff_samples: d.detector.holdoff_samples,
            swap_every_s: 1.0,
            pending: 64,
        }
    }
}

impl OnlineNodeConfig {
    /// The library's settings.
    pub fn online_config(&self) -> OnlineConfig {
        OnlineConfig {
            forgetting: self.forgetting,
            detector: DetectorConfig {
                threshold: self.threshold,
                step_threshold: self.step_threshold,
                warmup_samples: self.warmup_samples,
                holdoff_samples: self.holdoff_samples,
                ..DetectorConfig::default()
            },
            ..OnlineConfig::default()
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        self.online_config()
            .validate()
            .map_err(|e| format!("online: {e}"))?;
        if !(self.swap_every_s.is_finite() && self.swap_every_s > 0.0) {
            return Err(format!(
                "online.swap_every_s must be > 0, got {}",
                self.swap_every_s
            ));
        }
        if self.pending == 0 {
            return Err("online.pending must be at least 1".into());
        }
        Ok(())
    }
}

/// One actuator's online tracking.
pub struct OnlineTracker {
    evaluator: MemberEvaluator,
    adapter: OnlineAdapter,
    template: EnsembleWeights,
    poses: VecDeque<(f64, Vec<f32>)>,
    references: VecDeque<(f64, Wrench)>,
    tolerance_s: f64,
    cap: usize,
    swap_every_s: f64,
    last_swap: std::time::Instant,
    dirty: bool,
    /// Reference samples refused as sensor faults.
    pub faults: u64,
    /// Pairs that updated the weights.
    pub updates: u64,
}

impl OnlineTracker {
    pub fn new(
        model: &LeapModel,
        weights: &EnsembleWeights,
        cfg: &OnlineNodeConfig,
        tolerance_s: f64,
    ) -> Result<OnlineTracker, NodeError> {
        Ok(OnlineTracker {
            evaluator: MemberEvaluator::new(model)?,
            adapter: OnlineAdapter::for_model(model, weights, cfg.online_config())?,
            template: weights.clone(),
            poses: VecDeque::with_capacity(cfg.pending),
            references: VecDeque::with_capacity(cfg.pending),
            tolerance_s,
            cap: cfg.pending,
            swap_every_s: cfg.swap_every_s,
            last_swap: std::time::Instant::now(),
            dirty: false,
            faults: 0,
            updates: 0,
        })
    }

    /// A pose the node has just predicted for: its members wait for a reference.
    pub fn on_pose(
        &mut self,
        t_s: f64,
        pose: &Pose,
        extra: Option<f64>,
    ) -> Result<Option<DetectedEvent>, NodeError> {
        let m = self.evaluator.members(pose, extra)?.to_vec();
        if let Some(j) = nearest(&self.references, t_s, self.tolerance_s) {
            let (_, w) = self.references[j];
            self.references.drain(..=j);
            return self.update(t_s, &m, &w);
        }
        if self.poses.len() == self.cap {
            self.poses.pop_front();
        }
        self.poses.push_back((t_s, m));
        Ok(None)
    }

    /// A reference wrench (NaN allowed: the adapter counts it as a fault).
    pub fn on_reference(
        &mut self,
        t_s: f64,
        w: &Wrench,
    ) -> Result<Option<DetectedEvent>, NodeError> {
        if let Some(j) = nearest(&self.poses, t_s, self.tolerance_s) {
            let m = std::mem::take(&mut self.poses[j].1);
            self.poses.drain(..=j);
            return self.update(t_s, &m, w);
        }
        if self.references.len() == self.cap {
            self.references.pop_front();
        }
        self.references.push_back((t_s, *w));
        Ok(None)
    }

    fn update(
        &mut self,
        t_s: f64,
        members: &[f32],
        w: &Wrench,
    ) -> Result<Option<DetectedEvent>, NodeError> {
        let step = self.adapter.push(t_s, members, Some(w))?;
        match step.status {
            SampleStatus::Tracking => {
                self.updates += 1;
                self.dirty = true;
            }
            SampleStatus::Fault(_) => self.faults += 1,
            SampleStatus::NoReference => {}
        }
        Ok(step.alarm)
    }

    /// The tracked weights when a swap is due (at most every `swap_every_s`, and only
    /// when good samples arrived since the last one: faults never change them).
    pub fn weights_if_due(&mut self) -> Option<EnsembleWeights> {
        if !self.dirty || self.last_swap.elapsed().as_secs_f64() < self.swap_every_s {
            return None;
        }
        self.dirty = false;
        self.last_swap = std::time::Instant::now();
        let mut w = self.template.clone();
        w.weights = self.adapter.weights();
        Some(w)
    }

    /// A batch adaptation was accepted: its weights become the tracking's prior.
    pub fn set_prior(&mut self, w: &EnsembleWeights) -> Result<(), NodeError> {
        self.adapter.set_prior(&w.weights)?;
        Ok(())
    }
}

fn nearest<T>(q: &VecDeque<(f64, T)>, t: f64, tol: f64) -> Option<usize> {
    q.iter()
        .enumerate()
        .map(|(j, (ts, _))| (j, (ts - t).abs()))
        .filter(|(_, d)| *d <= tol)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(j, _)| j)
}

/// The JSON line of `leap/damage_event`.
pub fn event_json(actuator: &str, e: &DetectedEvent) -> String {
    serde_json::json!({
        "actuator": actuator,
        "t_s": e.t_s,
        "components": e.components,
        "variance_ratio": e.variance_ratio,
        "statistic": e.statistic,
        "test": e.test,
        "step_statistic": e.step_statistic,
    })
    .to_string()
}

/// The tracker of actuator `a` when the node runs in online mode and `a` has a
/// reference topic.
pub(crate) fn tracker_for(
    config: &crate::NodeConfig,
    a: &crate::ActuatorConfig,
    model: &LeapModel,
    weights: &EnsembleWeights,
) -> Result<Option<OnlineTracker>, NodeError> {
    match (&config.online, &a.reference_topic) {
        (Some(o), Some(_)) => Ok(Some(OnlineTracker::new(
            model,
            weights,
            o,
            config.adaptation.align_tolerance_s,
        )?)),
        _ => Ok(None),
    }
}

fn publish_event(
    event_pub: Option<&ros2_client::dds::Publisher<String>>,
    actuator: &str,
    e: &DetectedEvent,
) {
    let text = event_json(actuator, e);
    tracing::warn!(target: "leap_ros2::damage_event", "{text}");
    if let Some(p) = event_pub {
        if let Err(err) = p.publish(text) {
            tracing::warn!("damage event publish failed: {err:?}");
        }
    }
}

/// The pose side of the node's loop: members for pairing, the tracked weights into
/// the published estimate when due.
#[allow(clippy::too_many_arguments)]
pub(crate) fn on_pose(
    model: &LeapModel,
    tracker: &mut Option<OnlineTracker>,
    predictor: &mut leap_method::AdaptedPredictor,
    actuator: &str,
    t_s: f64,
    pose: &Pose,
    extra: Option<f64>,
    event_pub: Option<&ros2_client::dds::Publisher<String>>,
) {
    let Some(tr) = tracker.as_mut() else { return };
    match tr.on_pose(t_s, pose, extra) {
        Ok(Some(e)) => publish_event(event_pub, actuator, &e),
        Ok(None) => {}
        Err(e) => tracing::warn!(actuator, "online tracking: {e}"),
    }
    if let Some(w) = tr.weights_if_due() {
        match leap_method::AdaptedPredictor::new(model, &w) {
            Ok(p) => *predictor = p,
            Err(e) => tracing::warn!(actuator, "online weights not used: {e}"),
        }
    }
}

/// The reference side of the node's loop.
pub(crate) fn on_reference(
    tracker: &mut Option<OnlineTracker>,
    actuator: &str,
    t_s: f64,
    w: &Wrench,
    event_pub: Option<&ros2_client::dds::Publisher<String>>,
) {
    let Some(tr) = tracker.as_mut() else { return };
    match tr.on_reference(t_s, w) {
        Ok(Some(e)) => publish_event(event_pub, actuator, &e),
        Ok(None) => {}
        Err(e) => tracing::warn!(actuator, "online tracking: {e}"),
    }
}
