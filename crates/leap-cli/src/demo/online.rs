//! `leap demo online`: online adaptation and damage-event detection on the twin.
//!
//! Nobody announces a damage in the field, so every figure here comes from recordings in
//! which the damage happens mid-stream (`leap_sim::record_with_events`), replayed through
//! the online adapter (`leap_method::online`) exactly as a live node would see them:
//!
//! 1. **Showcase.** A fresh specimen, its weights adapted (guarded batch) on a separate
//!    30 s intact recording, then one 150 s stream: cut VC A1 at 30 s, burn B C2 at 90 s.
//!    Batch-once (those weights throughout) against online, in one error-over-time
//!    figure with the true and the detected events marked.
//! 2. **Detection delay** for every single vertical cut (24), horizontal cut (21) and
//!    burn (9), each on its own fresh specimen: weights adapted on a separate intact
//!    recording, then a stream intact for `pre_event_s` and damaged after. The delay is
//!    the first alarm at or after the event.
//! 3. **Recovery**, on the same streams: the time after the event until the online
//!    error (2 s windows) is within 20% of what a guarded batch adaptation on the 30 s
//!    after the event achieves on those same 30 s (in-sample for the batch: a strict bar).
//! 4. **False alarms** on intact streams (>= 30 min in all, sensor bias drift on, the
//!    campaign's normal motions), with a frozen F/T stretch and a NaN stretch injected in
//!    each: alarms per hour, and whether any fault was read as a damage.
//! 5. **Update time** per sample (median, p99) and the batch solve from the online cache
//!    at the end of a 30 s window (target <= 10 ms).
//!
//! Specimen seeds come from the demo seed through their own stream (disjoint from the
//! campaign's in practice: 64-bit draws). Everything is seeded; only wall-clock fields
//! vary between runs.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use leap_data::{MemorySink, RowSink, Segment};
use leap_hsa::{DamageCoordinate, DamageKind, HsaSpec, Specimen};
use leap_method::{
    adapt_guarded, AdaptConfig, GuardConfig, LeapModel, OnlineAdapter, OnlineConfig,
    TrustedWeights, Window, Wrench,
};
use leap_sim::{DamageSchedule, NoProgress, RecordSpec, SensorConfig};
use rayon::prelude::*;
use serde_json::{json, Value};

use crate::cmd::track::{self, Replay};
use crate::progress::CliProgress;

use super::protocol::mix_seed;

/// What decides the online study's numbers (written into the report).
#[derive(Clone, Debug, serde::Serialize)]
pub struct OnlineSettings {
    pub seed: u64,
    pub quick: bool,
    /// Intact recording for the starting weights (s).
    pub initial_window_s: f64,
    /// Showcase stream and its events.
    pub showcase_s: f64,
    pub showcase_events: String,
    /// Detection streams: intact for this long, then the damage.
    pub pre_event_s: f64,
    pub post_event_s: f64,
    /// Window of the batch reference for recovery (s after the event).
    pub recovery_window_s: f64,
    /// Intact streams for the false-alarm rate.
    pub false_alarm_streams: usize,
    pub false_alarm_stream_s: f64,
    pub coordinates: Vec<String>,
    pub online: OnlineConfig,
}

impl OnlineSettings {
    pub fn new(seed: u64, quick: bool) -> OnlineSettings {
        let all: Vec<String> = DamageCoordinate::all()
            .iter()
            .map(|c| c.to_string())
            .collect();
        if quick {
            OnlineSettings {
                seed,
                quick,
                initial_window_s: 6.0,
                showcase_s: 16.0,
                showcase_events: "6s: cut VC A1; 11s: burn B C2".into(),
                pre_event_s: 6.0,
                post_event_s: 6.0,
                recovery_window_s: 4.0,
                false_alarm_streams: 1,
                false_alarm_stream_s: 12.0,
                coordinates: ["VC A1", "HC B3", "B C0"].map(String::from).to_vec(),
                online: OnlineConfig {
                    detector: leap_method::DetectorConfig {
                        warmup_samples: 200,
                        holdoff_samples: 200,
                        ..Default::default()
                    },
                    ..OnlineConfig::default()
                },
            }
        } else {
            OnlineSettings {
                seed,
                quick,
                initial_window_s: 30.0,
                showcase_s: 150.0,
                showcase_events: "30s: cut VC A1; 90s: burn B C2".into(),
                pre_event_s: 15.0,
                post_event_s: 35.0,
                recovery_window_s: 30.0,
                false_alarm_streams: 4,
                false_alarm_stream_s: 450.0,
                coordinates: all,
                online: OnlineConfig::default(),
            }
        }
    }
}

fn fresh_spec(seed: u64) -> HsaSpec {
    HsaSpec {
        handedness: leap_sim::CAMPAIGN_HANDEDNESS,
        ..HsaSpec::intact(Specimen::Seeded(seed))
    }
}

/// One stream with its events, concatenated back into one run of samples.
struct Stream {
    t_s: Vec<f64>,
    poses: Vec<leap_method::Pose>,
    wrenches: Vec<Wrench>,
}

fn concat(segs: Vec<Segment>) -> Stream {
    let mut s = Stream {
        t_s: Vec::new(),
        poses: Vec::new(),
        wrenches: Vec::new(),
    };
    for g in segs {
        s.t_s.extend(g.t_s);
        s.poses.extend(g.poses);
        s.wrenches.extend(g.wrenches);
    }
    s
}

fn record_stream(spec: &RecordSpec, events: &str) -> Result<Stream> {
    let schedule = DamageSchedule::parse(events)?;
    let mut sink = MemorySink::new();
    leap_sim::record_with_events(spec, &schedule, &mut sink, &NoProgress)
        .with_context(|| format!("recording {} with events {events:?}", spec.specimen_name))?;
    let segs = sink.take_segments();
    Box::new(sink).finish()?;
    Ok(concat(segs))
}

/// A specimen's starting weights: guarded batch adaptation on an intact recording.
fn initial_weights(model: &LeapModel, intact: &Segment) -> Result<TrustedWeights> {
    let g = adapt_guarded(
        model,
        &Window {
            poses: &intact.poses,
            extra: None,
            wrenches: &intact.wrenches,
        },
        &GuardConfig::default(),
        None,
    )
    .context("adapting the starting weights on the intact recording")?;
    Ok(g.weights)
}

/// Index of the first sample at or after `t`.
fn index_at(t_s: &[f64], t: f64) -> usize {
    t_s.partition_point(|&x| x < t - 1e-9)
}

/// Seconds after `te` until the online error over 2 s windows is within 20% of the batch
/// reference's on the same window; None if it never is within the reference window.
fn recovery_time(
    model: &LeapModel,
    stream: &Stream,
    r: &Replay,
    start: &TrustedWeights,
    te: f64,
    window_s: f64,
    var: &[f64; 6],
) -> Result<Option<f64>> {
    let (i0, i1) = (
        index_at(&stream.t_s, te),
        index_at(&stream.t_s, te + window_s),
    );
    if i1 <= i0 + 10 {
        return Ok(None);
    }
    let batch = adapt_guarded(
        model,
        &Window {
            poses: &stream.poses[i0..i1],
            extra: None,
            wrenches: &stream.wrenches[i0..i1],
        },
        &GuardConfig::default(),
        Some(start),
    )
    .context("batch reference adaptation after the event")?;
    let pred =
        leap_method::predict_adapted(model, &batch.weights.weights, &stream.poses[i0..i1], None)?;
    let e_batch = track::normalised_error(&pred, &stream.wrenches[i0..i1], var);
    let e_online = track::normalised_error(&r.online[i0..i1], &stream.wrenches[i0..i1], var);
    let w = 200usize.min(i1 - i0);
    let mut s_b: f64 = e_batch[..w].iter().sum();
    let mut s_o: f64 = e_online[..w].iter().sum();
    for j in 0..=(i1 - i0 - w) {
        if j > 0 {
            s_b += e_batch[j + w - 1] - e_batch[j - 1];
            s_o += e_online[j + w - 1] - e_online[j - 1];
        }
        if s_o <= 1.2 * s_b {
            return Ok(Some(stream.t_s[i0 + j] - te));
        }
    }
    Ok(None)
}

fn stats(v: &[f64]) -> Value {
    if v.is_empty() {
        return json!({"n": 0});
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    json!({
        "n": s.len(),
        "median": s[s.len() / 2],
        "max": s[s.len() - 1],
        "mean": s.iter().sum::<f64>() / s.len() as f64,
    })
}

/// How much one damage event changes what the F/T sensor reads, in units of the sensor's
/// white noise (with its quantisation): the stream with the event against the same stream
/// (same specimen, motion and noise draws) recorded without it. It separates a detector
/// that misses a visible change from a change no detector could see.
struct Detectability {
    /// Largest change over components in the first two samples from the event on.
    jump: f64,
    /// Largest RMS change over components in the 2 s from the event on.
    rms_2s: f64,
    /// Largest change earlier than the recording's anti-alias filter half-width (0.1 s)
    /// before the event: 0 when the two streams agree there, as they must (the zero-phase
    /// filter spreads a step over +-0.1 s).
    before: f64,
    /// What the detector competes with: the largest RMS over components of the online
    /// estimate's a priori residual in the 2 s before the event (misfit plus noise).
    misfit_before: f64,
    /// Largest difference of the recorded top positions in those 2 s, metres.
    pose_m: f64,
}

fn detectability(
    with: &Stream,
    without: &Stream,
    online: &[Wrench],
    te: f64,
    sensors: &SensorConfig,
) -> Option<Detectability> {
    let sf = (sensors.force_sigma_n.powi(2) + sensors.force_resolution_n.powi(2) / 12.0).sqrt();
    let st = (sensors.torque_sigma_nm.powi(2) + sensors.torque_resolution_nm.powi(2) / 12.0).sqrt();
    if with.t_s.len() != without.t_s.len()
        || online.len() != with.t_s.len()
        || !(sf > 0.0 && st > 0.0)
    {
        return None;
    }
    let sigma = [sf, sf, sf, st, st, st];
    let (i0, i1) = (index_at(&with.t_s, te), index_at(&with.t_s, te + 2.0));
    if i1 <= i0 + 2 {
        return None;
    }
    let d = |i: usize, c: usize| (with.wrenches[i][c] - without.wrenches[i][c]) / sigma[c];
    let max_abs = |r: std::ops::Range<usize>| {
        r.flat_map(|i| (0..6).map(move |c| (i, c)))
            .map(|(i, c)| d(i, c).abs())
            .fold(0.0f64, f64::max)
    };
    // The largest RMS over the six components of `f(sample, component)` over `r`.
    let largest_rms = |r: std::ops::Range<usize>, f: &dyn Fn(usize, usize) -> f64| {
        let n = r.len().max(1) as f64;
        (0..6)
            .map(|c| (r.clone().map(|i| f(i, c).powi(2)).sum::<f64>() / n).sqrt())
            .fold(0.0f64, f64::max)
    };
    let rms_2s = largest_rms(i0..i1, &d);
    let (b0, b1) = (index_at(&with.t_s, te - 2.1), index_at(&with.t_s, te - 0.1));
    let misfit_before = largest_rms(b0..b1, &|i, c| {
        (with.wrenches[i][c] - online[i][c]) / sigma[c]
    });
    let pose_m = (i0..i1)
        .map(|i| (with.poses[i].translation.vector - without.poses[i].translation.vector).norm())
        .fold(0.0f64, f64::max);
    Some(Detectability {
        jump: max_abs(i0..i0 + 2),
        rms_2s,
        before: max_abs(0..b1),
        misfit_before,
        pose_m,
    })
}

/// Runs the study on `model`; returns the report's `online` section.
pub fn run_online(
    model: &LeapModel,
    s: &OnlineSettings,
    out: &Path,
    progress: &CliProgress,
) -> Result<Value> {
    let t_all = Instant::now();
    let mut timings: BTreeMap<String, f64> = BTreeMap::new();
    let coords: Vec<DamageCoordinate> = s
        .coordinates
        .iter()
        .map(|c| c.parse().with_context(|| format!("demo coordinate {c:?}")))
        .collect::<Result<_>>()?;
    let seed_of = |stream: u64| mix_seed(s.seed, 0x0471_1E00_0000 + stream);

    // Recordings, in parallel: per case an intact window and an event stream.
    struct Case {
        name: String,
        events: String,
        event_t: Vec<f64>,
        intact: RecordSpec,
        stream: RecordSpec,
        /// Frozen and NaN stretches injected (false-alarm streams).
        faults: bool,
    }
    let mut cases = Vec::new();
    let showcase_t: Vec<f64> = DamageSchedule::parse(&s.showcase_events)?
        .events
        .iter()
        .map(|e| e.t_s)
        .collect();
    let mk = |i: u64, name: String, events: String, event_t: Vec<f64>, len: f64, faults: bool| {
        let spec = fresh_spec(seed_of(3 * i));
        Case {
            intact: RecordSpec::new(
                spec.clone(),
                format!("{name}-intact"),
                s.initial_window_s,
                seed_of(3 * i + 1),
            ),
            stream: RecordSpec::new(spec, name.clone(), len, seed_of(3 * i + 2)),
            name,
            events,
            event_t,
            faults,
        }
    };
    cases.push(mk(
        0,
        "showcase".into(),
        s.showcase_events.clone(),
        showcase_t,
        s.showcase_s,
        false,
    ));
    for (j, c) in coords.iter().enumerate() {
        let action = if c.kind == DamageKind::Burn {
            "burn"
        } else {
            "cut"
        };
        cases.push(mk(
            1 + j as u64,
            format!("{c}"),
            format!("{}s: {action} {c}", s.pre_event_s),
            vec![s.pre_event_s],
            s.pre_event_s + s.post_event_s,
            false,
        ));
    }
    for f in 0..s.false_alarm_streams {
        cases.push(mk(
            1000 + f as u64,
            format!("intact-{f}"),
            String::new(),
            vec![],
            s.false_alarm_stream_s,
            true,
        ));
    }
    let t = Instant::now();
    progress.start_phase("online: recordings", cases.len() as u64);
    // Each single-event stream also without its event, for the detectability figures.
    let recorded: Vec<(Segment, Stream, Option<Stream>)> = cases
        .par_iter()
        .map(|c| {
            let intact = leap_sim::record_segment(&c.intact)
                .with_context(|| format!("recording {}", c.intact.specimen_name))?;
            let stream = record_stream(&c.stream, &c.events)?;
            let without = if !c.faults && c.name != "showcase" {
                Some(record_stream(&c.stream, "")?)
            } else {
                None
            };
            progress.advance(1);
            Ok((intact, stream, without))
        })
        .collect::<Result<_>>()?;
    progress.finish_phase();
    timings.insert("recordings_s".into(), t.elapsed().as_secs_f64());

    // Replays, in parallel over the cases: a replay's per-sample updates are sequential by
    // nature, so one replay at a time left a core idle for most of the phase. Each replay is
    // deterministic on its own; the results are gathered in the cases' order below.
    let t = Instant::now();
    progress.start_phase("online: replays", cases.len() as u64);
    struct Replayed {
        r: Replay,
        start: TrustedWeights,
        stream: Stream,
        /// Recovery after each of the case's events, in order.
        recovery: Vec<Option<f64>>,
        detect: Option<Detectability>,
    }
    let replayed: Vec<Replayed> = cases
        .par_iter()
        .zip(recorded.into_par_iter())
        .map(|(c, (intact, mut stream, without))| -> Result<Replayed> {
            let start = initial_weights(model, &intact)?;
            let var = track::reference_variance(&intact.wrenches);
            let mut reference = stream.wrenches.clone();
            if c.faults {
                // A frozen driver for 5 s, a NaN burst for 2 s (at 1/3 and 2/3 of the stream).
                let (f0, f1) = (index_at(&stream.t_s, s.false_alarm_stream_s / 3.0), 500);
                let held = reference[f0];
                for r in reference.iter_mut().skip(f0).take(f1) {
                    *r = held;
                }
                let g0 = index_at(&stream.t_s, 2.0 * s.false_alarm_stream_s / 3.0);
                for r in reference.iter_mut().skip(g0).take(200) {
                    r[2] = f64::NAN;
                }
            }
            let r = track::replay(
                model,
                &start,
                &s.online,
                &stream.t_s,
                &stream.poses,
                None,
                &reference,
                100,
            )
            .with_context(|| format!("replaying {}", c.name))?;
            let recovery = if c.faults {
                Vec::new()
            } else {
                c.event_t
                    .iter()
                    .map(|&te| {
                        recovery_time(model, &stream, &r, &start, te, s.recovery_window_s, &var)
                    })
                    .collect::<Result<_>>()?
            };
            let detect = match (&without, c.event_t.first()) {
                (Some(w), Some(&te)) if !c.faults && c.name != "showcase" => {
                    detectability(&stream, w, &r.online, te, &c.stream.sensors)
                }
                _ => None,
            };
            if c.name == "showcase" {
                // Fixed weights over the whole stream, for the figure.
                stream.wrenches = reference;
            }
            progress.advance(1);
            Ok(Replayed {
                r,
                start,
                stream,
                recovery,
                detect,
            })
        })
        .collect::<Result<_>>()?;
    let mut delays: BTreeMap<String, Option<f64>> = BTreeMap::new();
    let mut recovery: BTreeMap<String, Option<f64>> = BTreeMap::new();
    let mut by_kind: BTreeMap<&str, (Vec<f64>, usize)> = BTreeMap::new();
    let mut false_alarms = 0usize;
    let mut intact_hours = 0.0f64;
    let mut faults_held = 0u64;
    let mut pre_event_hours = 0.0f64;
    // Which stream raised each pre-event alarm, when, and in which components: a reader
    // who sees one wants to look at that stream.
    let mut pre_event_list: Vec<Value> = Vec::new();
    let mut update_s = Vec::new();
    let mut showcase = None;
    let mut showcase_events = Vec::new();
    let mut detect: BTreeMap<&str, Vec<(String, bool, Detectability)>> = BTreeMap::new();
    for (c, x) in cases.iter().zip(replayed) {
        let Replayed {
            r,
            start,
            stream,
            recovery: rec,
            detect: det,
        } = x;
        update_s.extend_from_slice(&r.update_s);
        let alarms: Vec<f64> = r.events.iter().map(|e| e.t_s).collect();
        let end = stream.t_s[stream.t_s.len() - 1];
        if c.faults {
            false_alarms += alarms.len();
            intact_hours += end / 3600.0;
            faults_held += r.faults;
        } else if let Some(&te) = c.event_t.first() {
            pre_event_hours += te / 3600.0;
            for e in r.events.iter().filter(|e| e.t_s < te) {
                pre_event_list.push(json!({
                    "stream": c.name, "t_s": e.t_s, "event_t_s": te,
                    "components": e.components, "test": e.test,
                    "step_statistic": e.step_statistic,
                }));
            }
        }
        if c.name == "showcase" {
            let d = track::detection_delays(&c.event_t, &alarms, end);
            for ((ev, dd), rr) in c.events.split(';').zip(&d).zip(&rec) {
                let label = ev.split_once(':').map_or(ev, |x| x.1).trim().to_string();
                delays.insert(format!("showcase {label}"), *dd);
                recovery.insert(format!("showcase {label}"), *rr);
            }
            showcase_events = r.events.clone();
            showcase = Some((stream, r, start));
        } else if !c.faults {
            let d = track::detection_delays(&c.event_t, &alarms, end)[0];
            delays.insert(c.name.clone(), d);
            recovery.insert(c.name.clone(), rec.first().copied().flatten());
            let kind = match c.name.get(..2) {
                Some("VC") => "vertical_cuts",
                Some("HC") => "horizontal_cuts",
                _ => "burns",
            };
            let e = by_kind.entry(kind).or_default();
            e.1 += 1;
            if let Some(d) = d {
                e.0.push(d);
            }
            if let Some(x) = det {
                detect
                    .entry(kind)
                    .or_default()
                    .push((c.name.clone(), d.is_some(), x));
            }
        }
    }
    progress.finish_phase();
    timings.insert("replays_s".into(), t.elapsed().as_secs_f64());

    // The batch solve from the cache at the end of a 30 s window (K = 30, 3000 samples).
    let (stream, r, start) = showcase.context("the showcase stream is missing")?;
    let batch_ms = batch_solve_ms(model, &start, &stream, &s.online)?;

    let plot_path = out.join("online_error_over_time.png");
    showcase_plot(
        &plot_path,
        &stream,
        &r,
        &s.showcase_events,
        &showcase_events,
    )?;

    let summary: BTreeMap<&str, Value> = by_kind
        .iter()
        .map(|(k, (d, n))| {
            let mut v = stats(d);
            v["detected"] = json!(d.len());
            v["of"] = json!(n);
            (*k, v)
        })
        .collect();
    let detectability: BTreeMap<&str, Value> = detect
        .iter()
        .map(|(k, v)| {
            let pick = |det: bool, f: fn(&Detectability) -> f64| -> Vec<f64> {
                v.iter().filter(|x| x.1 == det).map(|x| f(&x.2)).collect()
            };
            let per_event: BTreeMap<&str, Value> = v
                .iter()
                .map(|(n, det, x)| {
                    (
                        n.as_str(),
                        json!({"detected": det, "jump": x.jump, "rms_2s": x.rms_2s,
                               "misfit_rms_before": x.misfit_before,
                               "before": x.before, "pose_change_m": x.pose_m}),
                    )
                })
                .collect();
            let rms: Vec<f64> = v.iter().map(|x| x.2.rms_2s).collect();
            (
                *k,
                json!({
                    "detected": {"jump": stats(&pick(true, |x| x.jump)),
                                 "rms_2s": stats(&pick(true, |x| x.rms_2s))},
                    "missed": {"jump": stats(&pick(false, |x| x.jump)),
                               "rms_2s": stats(&pick(false, |x| x.rms_2s))},
                    "misfit_rms_before": stats(&v.iter().map(|x| x.2.misfit_before).collect::<Vec<_>>()),
                    "rms_2s_above_misfit": v.iter().filter(|x| x.2.rms_2s > x.2.misfit_before).count(),
                    "rms_2s_below_1": rms.iter().filter(|&&r| r < 1.0).count(),
                    "rms_2s_below_3": rms.iter().filter(|&&r| r < 3.0).count(),
                    "of": v.len(),
                    "largest_change_before_event":
                        v.iter().map(|x| x.2.before).fold(0.0f64, f64::max),
                    "per_event": per_event,
                }),
            )
        })
        .collect();
    let rec_vals: Vec<f64> = recovery.values().flatten().copied().collect();
    timings.insert("total_s".into(), t_all.elapsed().as_secs_f64());
    let fa_rate = if intact_hours > 0.0 {
        false_alarms as f64 / intact_hours
    } else {
        f64::NAN
    };
    Ok(json!({
        "settings": s,
        "detection_delay_s": {
            "per_event": delays,
            "summary": summary,
        },
        "detectability": {
            "definition": "each single-event stream against the same stream (specimen, motion \
                           and noise draws) recorded without its event: the change of the F/T \
                           reading in units of the sensor's white noise with its quantisation \
                           (force and torque separately), largest over the six components; \
                           jump: first two samples from the event; rms_2s: RMS over the 2 s \
                           from the event (the issue's detection-delay target); \
                           misfit_rms_before: the online estimate's residual over the 2 s \
                           before the event in the same units, what a detector competes with",
            "by_kind": detectability,
        },
        "false_alarms_per_hour": fa_rate,
        "false_alarms": {
            "alarms": false_alarms,
            "intact_minutes": intact_hours * 60.0,
            "sensor_fault_samples_held": faults_held,
            "note": "each intact stream carries a 5 s frozen F/T stretch and a 2 s NaN stretch; \
                     an alarm there would count here",
            "pre_event_alarms_in_detection_streams": pre_event_list.len(),
            "pre_event_alarm_list": pre_event_list,
            "pre_event_minutes": pre_event_hours * 60.0,
        },
        "recovery_s": {
            "per_event": recovery,
            "summary": stats(&rec_vals),
            "recovered": rec_vals.len(),
            "of": recovery.len(),
            "definition": "seconds after the event until the online error over 2 s windows is \
                           within 20% of a guarded batch adaptation on the 30 s after the event, \
                           evaluated on those same 30 s",
        },
        "update_us": track::timing_us(&update_s),
        "batch_solve_from_cache_ms": batch_ms,
        "plot": plot_path.file_name().map(|p| p.to_string_lossy().to_string()),
        "timings_s": timings,
    }))
}

/// Wall time (ms) of the batch solve from the online cache over the last 30 s of the
/// showcase's first window: median of 5, with the member outputs already cached.
fn batch_solve_ms(
    model: &LeapModel,
    start: &TrustedWeights,
    stream: &Stream,
    cfg: &OnlineConfig,
) -> Result<Value> {
    let n = stream.t_s.len().min(cfg.window_samples);
    let members = leap_method::member_rows(model, &stream.poses[..n], None)?;
    let k = model.ensemble().context("no ensemble")?.k;
    let mut ad = OnlineAdapter::for_model(model, &start.weights, cfg.clone())?;
    for j in 0..n {
        ad.push(
            stream.t_s[j],
            &members[j * k * 6..(j + 1) * k * 6],
            Some(&stream.wrenches[j]),
        )?;
    }
    let time = |cfg: &AdaptConfig| -> Result<(f64, f64)> {
        let mut times = Vec::new();
        for _ in 0..5 {
            let t = Instant::now();
            ad.batch_solve(n, cfg)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        Ok((times[2], times[0]))
    };
    let (cv_med, cv_min) = time(&AdaptConfig::default())?;
    let plain = AdaptConfig {
        blocked_cv_folds: 0,
        ..AdaptConfig::default()
    };
    let (pl_med, pl_min) = time(&plain)?;
    Ok(json!({
        "median": cv_med,
        "min": cv_min,
        "plain_least_squares_median": pl_med,
        "plain_least_squares_min": pl_min,
        "samples": n,
        "members": k,
        "note": "median/min: the default solve (5-block cross-validation of the ridge penalty); \
                 plain_least_squares: blocked_cv_folds = 0 (the paper's solve, GCV ridge fallback)",
    }))
}

fn showcase_plot(
    path: &Path,
    stream: &Stream,
    r: &Replay,
    events: &str,
    detected: &[leap_method::DetectedEvent],
) -> Result<()> {
    let true_t: Vec<f64> = DamageSchedule::parse(events)?
        .events
        .iter()
        .map(|e| e.t_s)
        .collect();
    let mut rr = Replay {
        t_s: r.t_s.clone(),
        online: Vec::new(),
        fixed: Vec::new(),
        spread: Vec::new(),
        status: Vec::new(),
        events: detected.to_vec(),
        weights: Vec::new(),
        update_s: Vec::new(),
        members_s: 0.0,
        faults: 0,
    };
    rr.online.clone_from(&r.online);
    track::error_plot(
        path,
        &format!("leap demo online: fresh specimen, {events}"),
        &rr,
        &stream.wrenches,
        &true_t,
        &[
            ("online (recursive weights, forgetting)", &r.online),
            ("batch once (adapted on the intact specimen)", &r.fixed),
        ],
    )
}

/// The lines people look for first.
pub fn print_summary(v: &Value) {
    println!("\nOnline adaptation (damage happens mid-stream)");
    if let Some(m) = v["detection_delay_s"]["summary"].as_object() {
        for (k, s) in m {
            println!(
                "  detection delay, {k}: detected {}/{}, median {:.2} s, max {:.2} s",
                s["detected"],
                s["of"],
                s["median"].as_f64().unwrap_or(f64::NAN),
                s["max"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    if let Some(m) = v["detectability"]["by_kind"].as_object() {
        for (k, d) in m {
            println!(
                "  detectability, {k}: {}/{} change the F/T reading by more than the residual's \
                 misfit in the 2 s after the event (RMS, missed ones median {:.1} noise sd)",
                d["rms_2s_above_misfit"],
                d["of"],
                d["missed"]["rms_2s"]["median"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    println!(
        "  false alarms: {:.2} per hour over {:.1} min of intact streams (sensor faults held: {} samples)",
        v["false_alarms_per_hour"].as_f64().unwrap_or(f64::NAN),
        v["false_alarms"]["intact_minutes"].as_f64().unwrap_or(0.0),
        v["false_alarms"]["sensor_fault_samples_held"]
    );
    println!(
        "  recovery to within 20% of a batch adaptation on the 30 s after the event: {}/{} events, median {:.1} s",
        v["recovery_s"]["recovered"],
        v["recovery_s"]["of"],
        v["recovery_s"]["summary"]["median"].as_f64().unwrap_or(f64::NAN)
    );
    println!(
        "  per-sample update: median {:.1} us, p99 {:.1} us; batch solve from the cache: {:.2} ms (plain least squares {:.2} ms)",
        v["update_us"]["median"].as_f64().unwrap_or(f64::NAN),
        v["update_us"]["p99"].as_f64().unwrap_or(f64::NAN),
        v["batch_solve_from_cache_ms"]["median"]
            .as_f64()
            .unwrap_or(f64::NAN),
        v["batch_solve_from_cache_ms"]["plain_least_squares_median"]
            .as_f64()
            .unwrap_or(f64::NAN)
    );
}
