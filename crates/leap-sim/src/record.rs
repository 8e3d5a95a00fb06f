//! Recordings like the paper's: a hand moves the top of one simulated HSA, the
//! physics runs at the instruments' rate (360 Hz) with its viscoelastic memory,
//! the instruments add their noise, and the result is low-pass filtered and
//! resampled to the dataset rate (100 Hz, the rate the paper adapted on).
//!
//! Rows stream into a [`RowSink`] as they are produced, so an hour of data needs
//! only the filter's few hundred samples of memory. Everything is seeded: the
//! motion and the sensor noise draw from two streams derived from the
//! recording's seed, the specimen's deviations from the specimen's own seed.
//!
//! A recording can also go through damage events ([`record_with_events`]): the
//! lattice changes mid-recording while motion, memory and sensors carry on.
//!
//! Also here: the quasi-static evaluation behind `leap sim wrench`.

use leap_data::{DataError, Row, RowSink, Segment};
use leap_hsa::{HsaModel, HsaSpec, HsaState};
use nalgebra::{Isometry3, Quaternion, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::events::DamageSchedule;
use crate::motion::{physics_servo, HandCoords, HandTrajectory, MotionConfig};
use crate::resample::Resampler;
use crate::sensors::{SensorConfig, SensorState};
use leap_method::{NoProgress, Progress};

/// The paper's motion-capture and F/T rate.
pub const PAPER_SAMPLE_HZ: f64 = 360.0;
/// The rate the paper's adaptation used.
pub const PAPER_OUTPUT_HZ: f64 = 100.0;
/// Feasibility margin: via-points are accepted only if the pose with every
/// hand coordinate enlarged by this factor passes `check_pose`, so the slow
/// wander and the interpolation between checked points stay inside the range.
const FEASIBILITY_MARGIN: f64 = 1.05;
/// Longest recording accepted (a week), to catch unit mistakes early.
const MAX_SECONDS: f64 = 7.0 * 24.0 * 3600.0;

/// One recording of one HSA in one damage state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordSpec {
    pub hsa: HsaSpec,
    /// The `specimen` column of every row.
    pub specimen_name: String,
    /// Length of the recording (output rows = seconds x output_hz).
    pub seconds: f64,
    /// Seed of the motion and the sensor noise.
    pub seed: u64,
    /// Physics and instrument rate (the paper: 360 Hz).
    pub sample_hz: f64,
    /// Dataset rate (the paper's adaptation: 100 Hz).
    pub output_hz: f64,
    pub sensors: SensorConfig,
    pub motion: MotionConfig,
}

impl RecordSpec {
    /// A recording at the paper's rates with default sensors and motions.
    pub fn new(hsa: HsaSpec, specimen_name: impl Into<String>, seconds: f64, seed: u64) -> Self {
        RecordSpec {
            hsa,
            specimen_name: specimen_name.into(),
            seconds,
            seed,
            sample_hz: PAPER_SAMPLE_HZ,
            output_hz: PAPER_OUTPUT_HZ,
            sensors: SensorConfig::default(),
            motion: MotionConfig::default(),
        }
    }

    /// Number of output rows this recording produces.
    pub fn output_rows(&self) -> u64 {
        (self.seconds * self.output_hz + 1e-9).floor().max(0.0) as u64
    }

    /// The `damage` column: what the damage vector sees (repaired links are
    /// invisible), in the paper's notation; empty when intact.
    pub fn damage_label(&self) -> String {
        self.hsa.damage.without(&self.hsa.repairs).to_string()
    }

    /// Check every setting; errors name the recording, the field and value.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |message: String| SimError::InvalidSpec {
            what: self.specimen_name.clone(),
            message,
        };
        if !self.seconds.is_finite() || self.seconds <= 0.0 || self.seconds > MAX_SECONDS {
            return Err(bad(format!(
                "seconds must be finite, > 0 and at most {MAX_SECONDS}, got {}",
                self.seconds
            )));
        }
        if !self.sample_hz.is_finite() || !(1.0..=100_000.0).contains(&self.sample_hz) {
            return Err(bad(format!(
                "sample_hz must be in [1, 100000] Hz, got {}",
                self.sample_hz
            )));
        }
        if !self.output_hz.is_finite() || self.output_hz <= 0.0 || self.output_hz > self.sample_hz {
            return Err(bad(format!(
                "output_hz must be > 0 and at most sample_hz ({}), got {}",
                self.sample_hz, self.output_hz
            )));
        }
        if self.output_rows() == 0 {
            return Err(bad(format!(
                "{} s at {} Hz is shorter than one output sample",
                self.seconds, self.output_hz
            )));
        }
        if self.specimen_name.contains(['\n', '\r']) {
            return Err(bad("specimen name must be one line".into()));
        }
        self.motion.validate().map_err(bad)?;
        self.sensors.validate().map_err(bad)?;
        self.hsa.validate().map_err(|source| SimError::Model {
            what: self.specimen_name.clone(),
            source,
        })?;
        Ok(())
    }
}

/// What a recording produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordStats {
    /// Output rows written.
    pub rows: u64,
    /// Physics steps taken (pre- and post-roll of the filter included).
    pub physics_steps: u64,
    pub sample_hz: f64,
    pub output_hz: f64,
    /// RMS of each recorded wrench component, `[fx, fy, fz, tx, ty, tz]`.
    pub wrench_rms: [f64; 6],
    /// Largest magnitude of each recorded wrench component.
    pub wrench_max_abs: [f64; 6],
}

/// Derive independent seeds for the streams of one recording (SplitMix64).
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed
        .wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(stream.wrapping_add(1)))
        .wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The top pose for hand coordinates `q` on this model.
pub fn hand_pose(model: &HsaModel, q: &HandCoords, servo: f64, gain: f64) -> Isometry3<f64> {
    let sign = model.spec().handedness.sign();
    q.pose(&model.rest_pose(sign * q.twist_rad, servo), gain)
}

/// The lattice twist the hand means with coordinates `q` (signed): the
/// trajectory is continuous, so the recorder always knows the branch a pose
/// alone could not tell.
pub fn hand_lattice_twist(model: &HsaModel, q: &HandCoords) -> f64 {
    model.spec().handedness.sign() * q.twist_rad
}

/// Build the hand trajectory of a recording on its model (the feasibility test
/// is the model's own `check_pose`, with a margin).
pub fn trajectory_for(
    spec: &RecordSpec,
    model: &HsaModel,
    tail_s: f64,
) -> Result<HandTrajectory, SimError> {
    trajectory_for_models(spec, &[model], tail_s)
}

/// As [`trajectory_for`], feasible on every model: a recording whose lattice changes
/// (damage events) moves only where each of its lattices can go.
pub fn trajectory_for_models(
    spec: &RecordSpec,
    models: &[&HsaModel],
    tail_s: f64,
) -> Result<HandTrajectory, SimError> {
    let servo = physics_servo(&spec.motion);
    let gain = spec.motion.bend_tilt_gain;
    for model in models {
        let rest = model.rest_pose(0.0, servo);
        model
            .check_pose(&rest, servo)
            .map_err(|source| SimError::Model {
                what: format!("{} (rest pose)", spec.specimen_name),
                source,
            })?;
    }
    let mut feasible = |q: &HandCoords| {
        let big = q.scaled(FEASIBILITY_MARGIN);
        // The hand moves in the frame of the first lattice, on the twist branch it
        // means; every later lattice of a damage schedule must accept the same pose.
        let pose = hand_pose(models[0], &big, servo, gain);
        let hint = hand_lattice_twist(models[0], &big);
        models
            .iter()
            .all(|model| model.check_pose_near(&pose, servo, hint).is_ok())
    };
    Ok(HandTrajectory::generate(
        &spec.motion,
        spec.seconds,
        tail_s,
        derive_seed(spec.seed, 1),
        &mut feasible,
    ))
}

/// Where the top settles in the hand (see `MotionConfig::holder_torsion_nm_per_rad`):
/// the pose the hand means, turned about the top's axis by the `phi` at which
/// the lattice's axial torque balances the hold; rigid holder: unchanged.
pub fn settle_in_hand(
    spec: &RecordSpec,
    model: &HsaModel,
    pose: &Isometry3<f64>,
    servo: f64,
    twist_hint_rad: f64,
    phi_guess_rad: f64,
) -> (Isometry3<f64>, f64) {
    match spec.motion.holder_torsion_nm_per_rad {
        Some(k) => model.settle_in_holder(pose, servo, twist_hint_rad, k, phi_guess_rad),
        None => (*pose, 0.0),
    }
}

/// Record `spec` into `sink` (the caller finishes the sink).
pub fn record(spec: &RecordSpec, sink: &mut dyn RowSink) -> Result<RecordStats, SimError> {
    record_with_progress(spec, sink, &NoProgress)
}

/// As [`record`], reporting output rows to `progress` (`inc` only; the caller
/// owns `start`/`finish`, so a campaign can share one bar across threads).
pub fn record_with_progress(
    spec: &RecordSpec,
    sink: &mut dyn RowSink,
    progress: &dyn Progress,
) -> Result<RecordStats, SimError> {
    spec.validate()?;
    let model = HsaModel::build(&spec.hsa).map_err(|source| SimError::Model {
        what: spec.specimen_name.clone(),
        source,
    })?;
    record_on_model(spec, &model, sink, progress)
}

/// Record on a model already built for `spec.hsa` (a model is expensive to
/// build; several recordings of one HSA can share it).
pub fn record_on_model(
    spec: &RecordSpec,
    model: &HsaModel,
    sink: &mut dyn RowSink,
    progress: &dyn Progress,
) -> Result<RecordStats, SimError> {
    spec.validate()?;
    let stages = [ModelStage {
        t_start_s: 0.0,
        ramp_s: 0.0,
        model,
        label: spec.damage_label(),
    }];
    record_stages(spec, &stages, sink, progress)
}

/// Record `spec` with damage events: `spec.hsa` is the HSA at t = 0, and the
/// schedule changes its lattice during the recording (see [`crate::events`]). The
/// motion is feasible on every lattice of the schedule; the motion, the viscoelastic
/// memory and the sensors carry across the events; the `damage` column switches at
/// each event's time.
pub fn record_with_events(
    spec: &RecordSpec,
    schedule: &DamageSchedule,
    sink: &mut dyn RowSink,
    progress: &dyn Progress,
) -> Result<RecordStats, SimError> {
    spec.validate()?;
    let stages = schedule.stages(&spec.hsa, spec.seconds)?;
    let models: Vec<HsaModel> = stages
        .iter()
        .map(|st| {
            HsaModel::build(&st.hsa).map_err(|source| SimError::Model {
                what: format!("{} [{}]", spec.specimen_name, st.hsa.damage),
                source,
            })
        })
        .collect::<Result<_, _>>()?;
    let staged: Vec<ModelStage> = stages
        .iter()
        .zip(&models)
        .map(|(st, model)| ModelStage {
            t_start_s: st.t_start_s,
            ramp_s: st.ramp_s,
            model,
            label: st.hsa.damage.without(&st.hsa.repairs).to_string(),
        })
        .collect();
    record_stages(spec, &staged, sink, progress)
}

/// One lattice of a recording: in force from `t_start_s`, blended in over `ramp_s`.
struct ModelStage<'a> {
    t_start_s: f64,
    ramp_s: f64,
    model: &'a HsaModel,
    /// The `damage` column from `t_start_s` on.
    label: String,
}

/// The physics and instrument loop over one or more lattices (`stages[0]` from
/// t = 0; later stages in time order).
fn record_stages(
    spec: &RecordSpec,
    stages: &[ModelStage],
    sink: &mut dyn RowSink,
    progress: &dyn Progress,
) -> Result<RecordStats, SimError> {
    let model = stages[0].model;
    let n_out = spec.output_rows();
    let dt = 1.0 / spec.sample_hz;
    let mut resampler = Resampler::new(13, spec.sample_hz, spec.output_hz);
    let n_in = resampler.inputs_needed(n_out);
    let pre = resampler.pre_roll() as i64;
    let tail_s = (n_in as f64 - pre as f64) / spec.sample_hz - spec.seconds + 1.0;
    let all: Vec<&HsaModel> = stages.iter().map(|s| s.model).collect();
    let mut traj = trajectory_for_models(spec, &all, tail_s.max(1.0))?;
    let servo = physics_servo(&spec.motion);
    let gain = spec.motion.bend_tilt_gain;
    let mut sensors = SensorState::new(&spec.sensors, dt, derive_seed(spec.seed, 2));
    // `state` belongs to the current stage; during a ramp `previous` keeps stepping the
    // lattice being left, both from the same memory at the event.
    let mut stage = 0usize;
    let mut state = model.new_state();
    let mut previous: Option<HsaState> = None;

    let mut row = Row {
        t_s: 0.0,
        p_m: [0.0; 3],
        q_wxyz: [1.0, 0.0, 0.0, 0.0],
        wrench: [0.0; 6],
        servo_rad: spec.motion.servo_rad,
        specimen: spec.specimen_name.clone(),
        damage: stages[0].label.clone(),
    };
    let mut label_stage = 0usize;
    let mut sum_sq = [0.0; 6];
    let mut max_abs = [0.0f64; 6];
    let mut rows = 0u64;
    let mut pending_progress = 0u64;
    let mut sink_error: Option<DataError> = None;
    let mut prev_q = Quaternion::new(1.0, 0.0, 0.0, 0.0);
    let mut sample = [0.0; 13];
    let mut phi_prev = 0.0;

    for i in 0..n_in as i64 {
        let t = (i - pre) as f64 * dt;
        while stage + 1 < stages.len() && t >= stages[stage + 1].t_start_s {
            stage += 1;
            previous = Some(state.clone());
        }
        let q = traj.coords_at(t);
        let pose = hand_pose(model, &q, servo, gain);
        let hint = hand_lattice_twist(model, &q);
        let cur = &stages[stage];
        // The top settles in the hand against the lattice in force (during a burn's
        // ramp, the new one: the blend below is of wrenches at one settled pose).
        let (pose, phi) = settle_in_hand(spec, cur.model, &pose, servo, hint, phi_prev);
        phi_prev = phi;
        let w_new = cur
            .model
            .step_near(&mut state, &pose, servo, hint + phi, dt);
        let blend = if cur.ramp_s > 0.0 {
            ((t - cur.t_start_s) / cur.ramp_s).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let w = match previous.as_mut() {
            Some(prev_state) if blend < 1.0 => {
                let w_old =
                    stages[stage - 1]
                        .model
                        .step_near(prev_state, &pose, servo, hint + phi, dt);
                w_old * (1.0 - blend) + w_new * blend
            }
            _ => {
                previous = None;
                w_new
            }
        };
        let w = [w[0], w[1], w[2], w[3], w[4], w[5]];
        if w.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NonFinite {
                what: spec.specimen_name.clone(),
                t_s: t,
                wrench: w,
            });
        }
        let mp = sensors.measure_pose(&pose);
        let mw = sensors.measure_wrench(&w);
        let mut mq = *mp.rotation.quaternion();
        // Keep the quaternion on one hemisphere from sample to sample, so the
        // filter averages neighbouring orientations, not q and -q.
        if mq.dot(&prev_q) < 0.0 {
            mq = -mq;
        }
        prev_q = mq;
        let p = mp.translation.vector;
        sample[..3].copy_from_slice(&[p.x, p.y, p.z]);
        sample[3..7].copy_from_slice(&[mq.w, mq.i, mq.j, mq.k]);
        sample[7..].copy_from_slice(&mw);

        resampler.push(&sample, |k, v| {
            if k >= n_out || sink_error.is_some() {
                return;
            }
            row.t_s = k as f64 / spec.output_hz;
            while label_stage + 1 < stages.len() && row.t_s >= stages[label_stage + 1].t_start_s {
                label_stage += 1;
                row.damage.clone_from(&stages[label_stage].label);
            }
            row.p_m = [v[0], v[1], v[2]];
            let uq = UnitQuaternion::from_quaternion(Quaternion::new(v[3], v[4], v[5], v[6]));
            let uq = uq.quaternion();
            row.q_wxyz = [uq.w, uq.i, uq.j, uq.k];
            row.wrench.copy_from_slice(&v[7..13]);
            for c in 0..6 {
                sum_sq[c] += v[7 + c] * v[7 + c];
                max_abs[c] = max_abs[c].max(v[7 + c].abs());
            }
            if let Err(e) = sink.push(&row) {
                sink_error = Some(e);
                return;
            }
            rows += 1;
            pending_progress += 1;
            if pending_progress >= 2000 {
                progress.inc(pending_progress);
                pending_progress = 0;
            }
        });
        if let Some(source) = sink_error.take() {
            return Err(SimError::Data {
                what: format!("writing recording \"{}\"", spec.specimen_name),
                source: Box::new(source),
            });
        }
    }
    progress.inc(pending_progress);
    debug_assert_eq!(rows, n_out);
    let rms = sum_sq.map(|s| (s / rows.max(1) as f64).sqrt());
    Ok(RecordStats {
        rows,
        physics_steps: n_in as u64,
        sample_hz: spec.sample_hz,
        output_hz: spec.output_hz,
        wrench_rms: rms,
        wrench_max_abs: max_abs,
    })
}

/// Collects rows into a [`Segment`] in memory.
struct SegmentSink {
    segment: Segment,
}

impl RowSink for SegmentSink {
    fn push(&mut self, row: &Row) -> Result<(), DataError> {
        self.segment.push_unchecked(row);
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<(), DataError> {
        Ok(())
    }
}

/// Record `spec` into memory.
pub fn record_segment(spec: &RecordSpec) -> Result<Segment, SimError> {
    record_segment_with_progress(spec, &NoProgress)
}

/// As [`record_segment`], reporting output rows to `progress`.
pub fn record_segment_with_progress(
    spec: &RecordSpec,
    progress: &dyn Progress,
) -> Result<Segment, SimError> {
    spec.validate()?;
    let mut sink = SegmentSink {
        segment: Segment::new(
            spec.specimen_name.clone(),
            spec.damage_label(),
            spec.motion.servo_rad.is_some(),
        ),
    };
    sink.segment.t_s.reserve(spec.output_rows() as usize);
    record_with_progress(spec, &mut sink, progress)?;
    Ok(sink.segment)
}

/// Quasi-static wrenches of the HSA `spec` at the given top poses (no noise, no
/// memory): the evaluation behind `leap sim wrench`. `servo` gives one base
/// angle per pose (the physics sees 0 when absent). Every pose is checked
/// against the model's physical range first; the error names the pose's index
/// and value.
pub fn evaluate_wrenches(
    spec: &HsaSpec,
    poses: &[Isometry3<f64>],
    servo: Option<&[f64]>,
) -> Result<Vec<[f64; 6]>, SimError> {
    if let Some(s) = servo {
        if s.len() != poses.len() {
            return Err(SimError::Mismatch {
                what: "wrench evaluation".into(),
                message: format!("{} poses but {} servo angles", poses.len(), s.len()),
            });
        }
    }
    let model = HsaModel::build(spec).map_err(|source| SimError::Model {
        what: spec.damage.to_string(),
        source,
    })?;
    let mut out = Vec::with_capacity(poses.len());
    for (i, pose) in poses.iter().enumerate() {
        let a = servo.map_or(0.0, |s| s[i]);
        let describe = || {
            let t = pose.translation.vector;
            let q = pose.rotation.quaternion();
            format!(
                "p_m = [{}, {}, {}], q_wxyz = [{}, {}, {}, {}], servo_rad = {a}",
                t.x, t.y, t.z, q.w, q.i, q.j, q.k
            )
        };
        model.check_pose(pose, a).map_err(|source| SimError::Pose {
            index: i,
            pose: describe(),
            source,
        })?;
        let w = model.wrench_quasi_static(pose, a);
        let w = [w[0], w[1], w[2], w[3], w[4], w[5]];
        if w.iter().any(|v| !v.is_finite()) {
            return Err(SimError::Pose {
                index: i,
                pose: describe(),
                source: leap_hsa::HsaError::NonFinite {
                    quantity: "wrench".into(),
                    value: w
                        .iter()
                        .copied()
                        .find(|v| !v.is_finite())
                        .unwrap_or(f64::NAN),
                },
            });
        }
        out.push(w);
    }
    Ok(out)
}
