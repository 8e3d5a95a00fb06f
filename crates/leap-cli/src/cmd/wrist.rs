//! `leap wrist adapt|predict|eval`: LEAP on a multi-HSA mechanism (the paper's 6-DoF
//! wrist) from wrist recordings and the mechanism file, so a lab with a real wrist runs
//! the same commands as the simulator's study.
//!
//! The mechanism file turns each row's platform pose and servo angles into every HSA's
//! LEAP input (top in its servo-turned base) and into the transform that carries its
//! predicted wrench into the base F/T frame; the weights are per HSA, per member and per
//! component ([`leap_method::multi`]). The reference for adaptation is the F/T column of
//! the window, or, with `--reference payload.toml`, the gravity wrench of a known payload
//! and the platform ([`leap_method::reference`]) for a wrist without an F/T sensor.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use leap_data::wrist::{read_wrist_csv, write_wrist_csv, WristSegment};
use leap_mechanism::Mechanism;
use leap_method::multi::{
    adapt_multi, predict_multi, ActuatorInputs, MultiAdaptation, MultiEnsembleWeights, MultiWindow,
};
use leap_method::reference::{PayloadReference, PointMass};
use leap_method::{mse_per_component, AdaptConfig, LeapModel, Pose, Wrench};
use nalgebra::Vector3;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::io;

#[derive(Debug, Subcommand)]
pub enum WristCommand {
    /// Fit per-HSA ensemble weights to a wrist window (F/T column, or a known payload).
    Adapt(WristAdaptArgs),
    /// Predict the base F/T wrench for the poses and servo angles of a wrist recording.
    Predict(WristPredictArgs),
    /// Errors of adapted weights against a wrist recording's F/T column.
    Eval(WristEvalArgs),
}

/// Model and mechanism shared by the wrist subcommands.
#[derive(Debug, Args, Clone)]
pub struct WristModelArgs {
    /// Model bundle written by `leap train` (trained on single-HSA data).
    #[arg(long)]
    pub model: PathBuf,
    /// Mechanism file (TOML; see crates/leap-mechanism/examples/). Default: the paper's wrist.
    #[arg(long)]
    pub mechanism: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct WristAdaptArgs {
    #[command(flatten)]
    pub common: WristModelArgs,
    /// Adaptation window: a wrist recording (CSV, wrist dataset schema).
    #[arg(long)]
    pub window: PathBuf,
    /// Output weights (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Samples drawn at random (seeded) from the window; 0: all (the paper: 60 s = 6000).
    #[arg(long, default_value_t = 6000)]
    pub samples: usize,
    /// Seed of the random selection.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Known payload (TOML) replacing the F/T column as the reference: mass, centre of
    /// mass and gravity direction per time interval (see docs/wrist-leap.md).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Also write the adaptation report (conditioning, ridge, timings) as JSON here.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct WristPredictArgs {
    #[command(flatten)]
    pub common: WristModelArgs,
    /// Weights written by `leap wrist adapt`.
    #[arg(long)]
    pub weights: PathBuf,
    /// Wrist recording (its F/T column, if any, is replaced).
    #[arg(long)]
    pub input: PathBuf,
    /// Output wrist CSV with the predicted base wrench.
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct WristEvalArgs {
    #[command(flatten)]
    pub common: WristModelArgs,
    #[arg(long)]
    pub weights: PathBuf,
    /// Wrist recording with the reference F/T wrench.
    #[arg(long)]
    pub data: PathBuf,
    /// Also write the result as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(cmd: WristCommand) -> Result<()> {
    match cmd {
        WristCommand::Adapt(a) => adapt(a),
        WristCommand::Predict(a) => predict(a),
        WristCommand::Eval(a) => eval(a),
    }
}

/// Every HSA's LEAP inputs over a stretch of wrist samples: `[actuator][sample]`.
#[derive(Clone, Debug, Default)]
pub struct WristInputs {
    /// Top in the servo-turned base (what a single-HSA model takes).
    pub poses: Vec<Vec<Pose>>,
    /// The servo-turned base in the wrist base (F/T) frame.
    pub t_base_actuator: Vec<Vec<Pose>>,
}

impl WristInputs {
    /// From platform poses and servo angles (one per slot per sample), as measured.
    pub fn derive(m: &Mechanism, t_base_platform: &[Pose], servo_rad: &[Vec<f64>]) -> WristInputs {
        let na = m.actuator_count();
        let n = t_base_platform.len();
        let mut out = WristInputs {
            poses: vec![Vec::with_capacity(n); na],
            t_base_actuator: vec![Vec::with_capacity(n); na],
        };
        for (p, s) in t_base_platform.iter().zip(servo_rad) {
            for (i, x) in m.actuator_inputs(p, s).into_iter().enumerate() {
                out.poses[i].push(x);
                out.t_base_actuator[i].push(m.t_base_actuator(i, s[i]));
            }
        }
        out
    }

    pub fn actuators(&self) -> Vec<ActuatorInputs<'_>> {
        self.poses
            .iter()
            .zip(&self.t_base_actuator)
            .map(|(p, t)| ActuatorInputs {
                poses: p,
                extra: None,
                t_common_base: t,
            })
            .collect()
    }

    pub fn samples(&self) -> usize {
        self.poses.first().map(|p| p.len()).unwrap_or(0)
    }

    /// The samples at `idx`, in that order.
    pub fn select(&self, idx: &[usize]) -> WristInputs {
        let pick = |v: &Vec<Vec<Pose>>| -> Vec<Vec<Pose>> {
            v.iter()
                .map(|a| idx.iter().map(|&i| a[i]).collect())
                .collect()
        };
        WristInputs {
            poses: pick(&self.poses),
            t_base_actuator: pick(&self.t_base_actuator),
        }
    }
}

/// `count` sample indices out of `n`, drawn without replacement (seeded) and sorted in
/// time (blocked cross-validation cuts the window into contiguous time blocks); all of
/// them when `count` is 0 or at least `n`.
pub fn random_window(n: usize, count: usize, seed: u64) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    if count == 0 || count >= n {
        return idx;
    }
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    idx.truncate(count);
    idx.sort_unstable();
    idx
}

/// Mean force and torque error magnitudes (N, N m).
pub fn error_magnitudes(pred: &[Wrench], truth: &[Wrench]) -> (f64, f64) {
    let n = pred.len().max(1) as f64;
    let mut ef = 0.0;
    let mut et = 0.0;
    for (p, t) in pred.iter().zip(truth) {
        ef += ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt();
        et += ((p[3] - t[3]).powi(2) + (p[4] - t[4]).powi(2) + (p[5] - t[5]).powi(2)).sqrt();
    }
    (ef / n, et / n)
}

/// Mean over the six components of MSE / variance of the reference: a dimensionless
/// error that weighs forces and torques alike (0 perfect, 1 as good as the mean).
pub fn normalised_mse(pred: &[Wrench], truth: &[Wrench]) -> f64 {
    let mse = mse_per_component(pred, truth);
    let n = truth.len().max(1) as f64;
    (0..6)
        .map(|c| {
            let mean = truth.iter().map(|w| w[c]).sum::<f64>() / n;
            let var = truth.iter().map(|w| (w[c] - mean).powi(2)).sum::<f64>() / n;
            mse[c] / var.max(1e-12)
        })
        .sum::<f64>()
        / 6.0
}

fn load_mechanism(path: Option<&Path>) -> Result<Mechanism> {
    match path {
        Some(p) => {
            Mechanism::load(p).with_context(|| format!("loading mechanism file {}", p.display()))
        }
        None => Ok(Mechanism::paper_wrist()),
    }
}

fn load_model(path: &Path) -> Result<LeapModel> {
    let m = LeapModel::load(path)
        .with_context(|| format!("loading model bundle {}", path.display()))?;
    if m.ensemble().is_none() {
        bail!(
            "model bundle {} has no ensemble: build it with `leap train`",
            path.display()
        );
    }
    Ok(m)
}

/// A wrist file's segments joined, checked against the mechanism's slot count.
struct WristData {
    t_s: Vec<f64>,
    platform: Vec<Pose>,
    servo: Vec<Vec<f64>>,
    wrench: Vec<Wrench>,
    segments: Vec<WristSegment>,
}

fn read_wrist(path: &Path, m: &Mechanism) -> Result<WristData> {
    let segments = read_wrist_csv(path)
        .with_context(|| format!("reading wrist recording {}", path.display()))?;
    let mut d = WristData {
        t_s: Vec::new(),
        platform: Vec::new(),
        servo: Vec::new(),
        wrench: Vec::new(),
        segments: Vec::new(),
    };
    for s in &segments {
        if s.slots() != m.actuator_count() {
            bail!(
                "{}: {} HSA slots in the file, the mechanism '{}' has {}",
                path.display(),
                s.slots(),
                m.name(),
                m.actuator_count()
            );
        }
        d.t_s.extend(&s.t_s);
        d.platform.extend(&s.t_base_platform);
        d.servo.extend(s.servo_rad.iter().cloned());
        d.wrench.extend(&s.base_wrench);
    }
    if d.t_s.is_empty() {
        bail!("{}: no samples", path.display());
    }
    d.segments = segments;
    Ok(d)
}

/// `--reference payload.toml`: the payload, optionally the platform (default: the
/// mechanism file's mass and centre of mass), and gravity per time interval.
#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadFile {
    pub payload: PointMass,
    pub platform: Option<PointMass>,
    #[serde(default)]
    pub min_orientation_change_rad: Option<f64>,
    /// Gravity in the wrist base frame while the wrist was held one way.
    pub orientation: Vec<OrientationInterval>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OrientationInterval {
    pub from_s: f64,
    pub to_s: f64,
    pub gravity_in_base_mps2: [f64; 3],
}

impl PayloadFile {
    pub fn load(path: &Path) -> Result<PayloadFile> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading payload file {}", path.display()))?;
        toml::from_str(&text).with_context(|| format!("payload file {}", path.display()))
    }

    /// The reference of `m`'s platform plus the payload.
    pub fn reference(&self, m: &Mechanism) -> PayloadReference {
        let c = m.platform_com_m();
        PayloadReference {
            payload: self.payload.clone(),
            platform: self.platform.clone().unwrap_or(PointMass {
                mass_kg: m.platform_mass_kg(),
                com_in_platform_m: [c.x, c.y, c.z],
            }),
            min_orientation_change_rad: self.min_orientation_change_rad.unwrap_or(0.2),
        }
    }

    /// Gravity per sample time; samples outside every interval get `None` (not used).
    pub fn gravity_at(&self, t_s: f64) -> Option<Vector3<f64>> {
        self.orientation
            .iter()
            .find(|o| t_s >= o.from_s && t_s <= o.to_s)
            .map(|o| Vector3::from(o.gravity_in_base_mps2))
    }
}

fn adapt(a: WristAdaptArgs) -> Result<()> {
    let m = load_mechanism(a.common.mechanism.as_deref())?;
    let model = load_model(&a.common.model)?;
    let data = read_wrist(&a.window, &m)?;
    let inputs = WristInputs::derive(&m, &data.platform, &data.servo);
    let (inputs, targets, what) = match &a.reference {
        None => {
            let idx = random_window(inputs.samples(), a.samples, a.seed);
            let targets: Vec<Wrench> = idx.iter().map(|&i| data.wrench[i]).collect();
            (
                inputs.select(&idx),
                targets,
                "the window's F/T column".to_string(),
            )
        }
        Some(p) => {
            let pf = PayloadFile::load(p)?;
            let keep: Vec<usize> = (0..data.t_s.len())
                .filter(|&i| pf.gravity_at(data.t_s[i]).is_some())
                .collect();
            if keep.is_empty() {
                bail!(
                    "{}: no sample of {} lies in any orientation interval",
                    p.display(),
                    a.window.display()
                );
            }
            let picked: Vec<usize> = random_window(keep.len(), a.samples, a.seed)
                .into_iter()
                .map(|j| keep[j])
                .collect();
            let poses: Vec<Pose> = picked.iter().map(|&i| data.platform[i]).collect();
            let g: Vec<Vector3<f64>> = picked
                .iter()
                .map(|&i| {
                    pf.gravity_at(data.t_s[i])
                        .expect("kept samples have gravity")
                })
                .collect();
            let targets =
                pf.reference(&m)
                    .reference_wrenches(&poses, &g, &p.display().to_string())?;
            (
                inputs.select(&picked),
                targets,
                format!("the payload of {}", p.display()),
            )
        }
    };
    let acts = inputs.actuators();
    let res = adapt_multi(
        &model,
        &MultiWindow {
            actuators: &acts,
            wrenches: &targets,
        },
        &AdaptConfig::default(),
    )
    .with_context(|| format!("adapting to {}", a.window.display()))?;
    let mut weights = res.weights.clone();
    weights.actuator_names = data.segments[0]
        .hsas
        .iter()
        .map(|h| h.specimen.clone())
        .collect();
    weights.save(&a.out)?;
    print_adaptation(&res, &what);
    println!("  -> {}", a.out.display());
    if let Some(r) = &a.report {
        io::write_json(r, &res)?;
        println!("  report -> {}", r.display());
    }
    Ok(())
}

fn print_adaptation(res: &MultiAdaptation, what: &str) {
    let ens = res
        .weights
        .actuators
        .first()
        .map(|e| e.members)
        .unwrap_or(0);
    println!(
        "adapted {} HSAs x {ens} members on {} samples against {what} in {:.2} s",
        res.actuators, res.samples, res.timings.total_s
    );
    let comps = ["fx", "fy", "fz", "tx", "ty", "tz"];
    for c in 0..6 {
        println!(
            "  {:<3} condition number {:>10.3e}  residual rms {:>10.4e}{}",
            comps[c],
            res.condition_number[c],
            res.residual_rms[c],
            match res.ridge_lambda {
                Some(l) if l[c] > 0.0 => format!("  ridge lambda {:.3e}", l[c]),
                _ => String::new(),
            }
        );
    }
    for n in &res.notes {
        println!("  note: {n}");
    }
}

fn load_weights(path: &Path, model: &LeapModel, m: &Mechanism) -> Result<MultiEnsembleWeights> {
    let w = MultiEnsembleWeights::load(path)?;
    w.check(model, m.actuator_count())
        .with_context(|| format!("weights {}", path.display()))?;
    Ok(w)
}

fn predict(a: WristPredictArgs) -> Result<()> {
    let m = load_mechanism(a.common.mechanism.as_deref())?;
    let model = load_model(&a.common.model)?;
    let w = load_weights(&a.weights, &model, &m)?;
    let data = read_wrist(&a.input, &m)?;
    let mut out = Vec::new();
    for seg in &data.segments {
        let inputs = WristInputs::derive(&m, &seg.t_base_platform, &seg.servo_rad);
        let pred = predict_multi(&model, &w, &inputs.actuators())
            .with_context(|| format!("predicting for {}", a.input.display()))?;
        out.push(WristSegment {
            base_wrench: pred,
            ..seg.clone()
        });
    }
    write_wrist_csv(&a.out, &out).with_context(|| format!("writing {}", a.out.display()))?;
    println!("{} samples -> {}", data.t_s.len(), a.out.display());
    Ok(())
}

#[derive(Serialize)]
struct WristEvalReport {
    data: String,
    weights: String,
    samples: usize,
    mse: [f64; 6],
    mean_force_error_n: f64,
    mean_torque_error_nm: f64,
    normalised_mse: f64,
}

fn eval(a: WristEvalArgs) -> Result<()> {
    let m = load_mechanism(a.common.mechanism.as_deref())?;
    let model = load_model(&a.common.model)?;
    let w = load_weights(&a.weights, &model, &m)?;
    let data = read_wrist(&a.data, &m)?;
    let inputs = WristInputs::derive(&m, &data.platform, &data.servo);
    let pred = predict_multi(&model, &w, &inputs.actuators())
        .with_context(|| format!("predicting for {}", a.data.display()))?;
    let mse = mse_per_component(&pred, &data.wrench);
    let (ef, et) = error_magnitudes(&pred, &data.wrench);
    let r = WristEvalReport {
        data: a.data.display().to_string(),
        weights: a.weights.display().to_string(),
        samples: pred.len(),
        mse,
        mean_force_error_n: ef,
        mean_torque_error_nm: et,
        normalised_mse: normalised_mse(&pred, &data.wrench),
    };
    println!("{} samples of {}", r.samples, r.data);
    println!(
        "  mean force error {:.4} N, mean torque error {:.5} N m, normalised MSE {:.4}",
        ef, et, r.normalised_mse
    );
    if let Some(j) = &a.json {
        io::write_json(j, &r)?;
        println!("  -> {}", j.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use leap_sim::wrist::{WristModel, WristSpec};

    #[test]
    fn derived_inputs_and_carried_hsa_wrenches_reproduce_the_statics() {
        // The wiring LEAP relies on: per-HSA inputs derived from platform pose and servo
        // angles equal the statics' own, and the HSA wrenches carried by the derived base
        // transforms sum to the base F/T wrench.
        let m = Mechanism::paper_wrist();
        let spec = WristSpec::intact(m.clone(), &[1, 2, 3, 4, 5, 6]).unwrap();
        let wrist = WristModel::build(&spec).unwrap();
        let servo = [0.3, -0.2, 0.5, 0.1, -0.4, 0.2];
        let external = [0.5, -0.3, 2.0, 0.01, 0.0, -0.02];
        let eq = wrist.equilibrium(&servo, &|_| external, None).unwrap();
        let inputs = WristInputs::derive(&m, &[eq.t_base_platform], &[servo.to_vec()]);
        let mut total = [0.0; 6];
        for i in 0..6 {
            let d = inputs.poses[i][0].inverse() * eq.actuator_inputs[i];
            assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-12);
            let w =
                leap_method::carry_wrench(&inputs.t_base_actuator[i][0], &eq.actuator_wrenches[i]);
            for c in 0..6 {
                total[c] += w[c];
            }
        }
        for c in 0..6 {
            assert!(
                (total[c] - eq.base_wrench[c]).abs() < 1e-9 * (1.0 + eq.base_wrench[c].abs()),
                "component {c}: {total:?} vs {:?}",
                eq.base_wrench
            );
        }
        // And at rest the base carries the platform's weight plus the external load.
        assert!((eq.base_wrench[2] - (-m.platform_mass_kg() * 9.80665 + external[2])).abs() < 1e-4);
    }

    #[test]
    fn random_window_is_sorted_distinct_and_seeded() {
        let a = random_window(100, 30, 4);
        assert_eq!(a.len(), 30);
        assert!(a.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(a, random_window(100, 30, 4));
        assert_ne!(a, random_window(100, 30, 5));
        assert_eq!(random_window(10, 0, 1).len(), 10);
    }
}
