//! `leap track`: replays a recording through the online adapter
//! (`leap_method::online`) as if it arrived live, and writes what a live node would
//! have known at every sample: its wrench estimates, the weights over time, the damage
//! events it detected, and a PNG of the error over time with the events marked.
//!
//! The replay is also the engine of `leap demo online` ([`replay`]): member outputs are
//! computed in one batched network pass (the same numbers a live stream computes one
//! sample at a time), then the adapter runs sample by sample.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use leap_method::{
    member_rows, DetectedEvent, LeapModel, OnlineAdapter, OnlineConfig, SampleStatus,
    TrustedWeights, Wrench,
};
use serde::Serialize;

use crate::cmd::sim::{events_path, EventsFile};
use crate::io;
use crate::plot::{self, colors, Panel, Series};
use crate::progress::CliProgress;

#[derive(Debug, Args)]
pub struct TrackArgs {
    /// Model bundle written by `leap train`.
    #[arg(long)]
    pub model: PathBuf,
    /// Recording with reference wrenches (.csv or .leapbin); its segments are replayed in
    /// file order as one stream. A `<recording>.events.json` beside it (written by `leap
    /// sim record --events`) adds the true events and the detection delays.
    #[arg(long)]
    pub data: PathBuf,
    /// Output folder: predictions.csv, weights.csv, events.csv, events.json, track.json,
    /// error_over_time.png.
    #[arg(long)]
    pub out: PathBuf,
    /// The weights in use at the start, the prior of the tracking (default: the ensemble
    /// mean).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Forgetting factor per sample (memory 1 / (1 - lambda) samples).
    #[arg(long, default_value_t = OnlineConfig::default().forgetting)]
    pub forgetting: f64,
    /// CUSUM alarm level of the damage detector (residual variance rise).
    #[arg(long, default_value_t = OnlineConfig::default().detector.threshold)]
    pub threshold: f64,
    /// Alarm level of the step test (a jump of the wrench that the prediction does not
    /// make; chi-square with one degree of freedom under noise); 0 turns it off.
    #[arg(long, default_value_t = OnlineConfig::default().detector.step_threshold)]
    pub step_threshold: f64,
    /// Seconds between rows of weights.csv.
    #[arg(long, default_value_t = 1.0)]
    pub weights_every_s: f64,
}

/// Everything a replay produced.
pub struct Replay {
    pub t_s: Vec<f64>,
    /// Online estimate per sample (weights before the sample).
    pub online: Vec<Wrench>,
    /// The starting weights, never adapted (batch once).
    pub fixed: Vec<Wrench>,
    /// Standard deviation of the members' outputs per sample (where damage matters).
    pub spread: Vec<Wrench>,
    pub status: Vec<SampleStatus>,
    pub events: Vec<DetectedEvent>,
    /// (time, weights `[column][component]`) every `weights_every` samples.
    pub weights: Vec<(f64, Vec<[f64; 6]>)>,
    /// Wall time of each `push` (s): prediction, detector, weight update.
    pub update_s: Vec<f64>,
    /// Wall time of the batched member pass (s).
    pub members_s: f64,
    pub faults: u64,
}

/// Replays `poses`/`wrenches` (one stream) through an online adapter started at
/// `prior`. `reference` may hold NaN (a dead sensor); the adapter decides.
#[allow(clippy::too_many_arguments)]
pub fn replay(
    model: &LeapModel,
    prior: &TrustedWeights,
    cfg: &OnlineConfig,
    t_s: &[f64],
    poses: &[leap_method::Pose],
    extra: Option<&[f64]>,
    reference: &[Wrench],
    weights_every: usize,
) -> Result<Replay> {
    let t0 = Instant::now();
    let members = member_rows(model, poses, extra).context("evaluating the ensemble members")?;
    let members_s = t0.elapsed().as_secs_f64();
    let k = model.ensemble().context("the model has no ensemble")?.k;
    let mut ad = OnlineAdapter::for_model(model, &prior.weights, cfg.clone())?;
    let n = poses.len();
    let mut out = Replay {
        t_s: t_s.to_vec(),
        online: Vec::with_capacity(n),
        fixed: Vec::with_capacity(n),
        spread: Vec::with_capacity(n),
        status: Vec::with_capacity(n),
        events: Vec::new(),
        weights: Vec::new(),
        update_s: Vec::with_capacity(n),
        members_s,
        faults: 0,
    };
    let w0 = &prior.weights.weights;
    for s in 0..n {
        let row = &members[s * k * 6..(s + 1) * k * 6];
        let fixed: Wrench =
            std::array::from_fn(|c| (0..k).map(|i| w0[i][c] * row[i * 6 + c] as f64).sum());
        let spread: Wrench = std::array::from_fn(|c| {
            let mean = (0..k).map(|i| row[i * 6 + c] as f64).sum::<f64>() / k as f64;
            ((0..k)
                .map(|i| (row[i * 6 + c] as f64 - mean).powi(2))
                .sum::<f64>()
                / k as f64)
                .sqrt()
        });
        out.spread.push(spread);
        let t = Instant::now();
        let step = ad
            .push(t_s[s], row, Some(&reference[s]))
            .with_context(|| format!("online update at t = {} s", t_s[s]))?;
        out.update_s.push(t.elapsed().as_secs_f64());
        out.online.push(step.prediction);
        out.fixed.push(fixed);
        out.status.push(step.status);
        if let Some(e) = step.alarm {
            out.events.push(e);
        }
        if weights_every > 0 && s % weights_every == 0 {
            out.weights.push((t_s[s], ad.weights()));
        }
    }
    out.faults = ad.faults();
    Ok(out)
}

/// Per-component variance of the reference (floor: 1e-12), to make components comparable.
pub fn reference_variance(w: &[Wrench]) -> [f64; 6] {
    let n = w.len().max(1) as f64;
    std::array::from_fn(|c| {
        let m = w.iter().map(|r| r[c]).sum::<f64>() / n;
        (w.iter().map(|r| (r[c] - m).powi(2)).sum::<f64>() / n).max(1e-12)
    })
}

/// Normalised squared error per sample, mean over components of `err_c^2 / var_c`;
/// NaN where the reference is not finite.
pub fn normalised_error(pred: &[Wrench], truth: &[Wrench], var: &[f64; 6]) -> Vec<f64> {
    pred.iter()
        .zip(truth)
        .map(|(p, t)| (0..6).map(|c| (p[c] - t[c]).powi(2) / var[c]).sum::<f64>() / 6.0)
        .collect()
}

/// Mean of `e` over consecutive bins of `bin` samples (NaN samples skipped), with the
/// bin's middle time.
pub fn binned(t_s: &[f64], e: &[f64], bin: usize) -> Vec<(f64, f64)> {
    t_s.chunks(bin)
        .zip(e.chunks(bin))
        .filter_map(|(t, v)| {
            let good: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            (!good.is_empty()).then(|| {
                (
                    0.5 * (t[0] + t[t.len() - 1]),
                    good.iter().sum::<f64>() / good.len() as f64,
                )
            })
        })
        .collect()
}

/// A vertical marker line as a plot series.
pub fn marker(x: f64, y0: f64, y1: f64, label: &str, color: plotters::style::RGBColor) -> Series {
    Series {
        label: label.to_string(),
        points: vec![(x, y0), (x, y1)],
        color,
    }
}

/// Percentiles of wall times, in microseconds.
#[derive(Debug, Clone, Serialize)]
pub struct TimingUs {
    pub median: f64,
    pub p99: f64,
    pub max: f64,
    pub samples: usize,
}

pub fn timing_us(s: &[f64]) -> TimingUs {
    let mut v: Vec<f64> = s.iter().map(|x| x * 1e6).collect();
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        if v.is_empty() {
            0.0
        } else {
            v[((v.len() - 1) as f64 * p).round() as usize]
        }
    };
    TimingUs {
        median: q(0.5),
        p99: q(0.99),
        max: q(1.0),
        samples: v.len(),
    }
}

#[derive(Serialize)]
struct TrueEventReport {
    t_s: f64,
    action: String,
    coordinate: String,
    /// First alarm at or after the event, before the next event (s after the event).
    detection_delay_s: Option<f64>,
}

#[derive(Serialize)]
struct TrackReport {
    data: String,
    samples: usize,
    config: OnlineConfig,
    detected_events: Vec<DetectedEvent>,
    true_events: Vec<TrueEventReport>,
    sensor_faults: u64,
    mse_online: [f64; 6],
    mse_starting_weights: [f64; 6],
    update_us: TimingUs,
    member_pass_s: f64,
}

/// For each true event, the delay to the first alarm in [event, next event).
pub fn detection_delays(true_t: &[f64], alarms: &[f64], end_s: f64) -> Vec<Option<f64>> {
    true_t
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            let next = true_t.get(i + 1).copied().unwrap_or(end_s + 1.0);
            alarms.iter().find(|&&a| a >= t && a < next).map(|a| a - t)
        })
        .collect()
}

pub fn run(args: TrackArgs) -> Result<()> {
    if !(args.weights_every_s.is_finite() && args.weights_every_s > 0.0) {
        bail!("--weights-every-s {}: must be > 0", args.weights_every_s);
    }
    let model = LeapModel::load(&args.model)
        .with_context(|| format!("loading model bundle {}", args.model.display()))?;
    let prior = match &args.weights {
        Some(p) => TrustedWeights::load(p)
            .with_context(|| format!("loading ensemble weights {}", p.display()))?,
        None => TrustedWeights::uniform(&model)?,
    };
    let cfg = OnlineConfig {
        forgetting: args.forgetting,
        detector: leap_method::DetectorConfig {
            threshold: args.threshold,
            step_threshold: args.step_threshold,
            ..OnlineConfig::default().detector
        },
        ..OnlineConfig::default()
    };
    cfg.validate()
        .context("--forgetting / --threshold / --step-threshold")?;
    let segs = leap_data::read_dataset(&args.data)
        .with_context(|| format!("reading {}", args.data.display()))?;
    if segs.is_empty() {
        bail!("{}: no samples", args.data.display());
    }
    let servo = segs[0].servo_rad.is_some();
    if segs.iter().any(|s| s.servo_rad.is_some() != servo) {
        bail!(
            "{}: some segments have a servo angle and others do not",
            args.data.display()
        );
    }
    let mut t_s = Vec::new();
    let mut poses = Vec::new();
    let mut wrenches = Vec::new();
    let mut extra: Option<Vec<f64>> = servo.then(Vec::new);
    for s in &segs {
        if let (Some(last), Some(first)) = (t_s.last(), s.t_s.first()) {
            if first < last {
                bail!(
                    "{}: segment of specimen {:?} [{}] starts at {first} s, before the previous \
                     one ends ({last} s): one stream must run forward in time",
                    args.data.display(),
                    s.specimen,
                    s.damage
                );
            }
        }
        t_s.extend_from_slice(&s.t_s);
        poses.extend_from_slice(&s.poses);
        wrenches.extend_from_slice(&s.wrenches);
        if let (Some(e), Some(v)) = (extra.as_mut(), s.servo_rad.as_ref()) {
            e.extend_from_slice(v);
        }
    }
    let extra = if model.extra_dim() == 0 { None } else { extra };
    let n = t_s.len();
    let dt = if n > 1 {
        (t_s[n - 1] - t_s[0]) / (n - 1) as f64
    } else {
        0.01
    };
    let every = ((args.weights_every_s / dt.max(1e-9)).round() as usize).max(1);
    let progress = CliProgress::new();
    progress.start_phase("online replay", 1);
    let r = replay(
        &model,
        &prior,
        &cfg,
        &t_s,
        &poses,
        extra.as_deref(),
        &wrenches,
        every,
    )
    .with_context(|| format!("replaying {}", args.data.display()))?;
    progress.advance(1);
    progress.finish_phase();

    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    write_predictions(&args.out.join("predictions.csv"), &segs, &r)?;
    write_weights(&args.out.join("weights.csv"), &r)?;
    write_events_csv(&args.out.join("events.csv"), &r.events)?;
    io::write_json(&args.out.join("events.json"), &r.events)?;

    let truth_file = events_path(&args.data);
    let truth: Option<EventsFile> = if truth_file.exists() {
        let bytes = std::fs::read(&truth_file)
            .with_context(|| format!("reading {}", truth_file.display()))?;
        Some(
            serde_json::from_slice(&bytes)
                .with_context(|| format!("{} is not an events file", truth_file.display()))?,
        )
    } else {
        None
    };
    let true_t: Vec<f64> = truth
        .as_ref()
        .map(|f| f.events.iter().map(|e| e.t_s).collect())
        .unwrap_or_default();
    let alarm_t: Vec<f64> = r.events.iter().map(|e| e.t_s).collect();
    let delays = detection_delays(&true_t, &alarm_t, t_s[n - 1]);
    let true_events: Vec<TrueEventReport> = truth
        .as_ref()
        .map(|f| {
            f.events
                .iter()
                .zip(&delays)
                .map(|(e, d)| TrueEventReport {
                    t_s: e.t_s,
                    action: e.action.as_str().into(),
                    coordinate: e.coordinate.to_string(),
                    detection_delay_s: *d,
                })
                .collect()
        })
        .unwrap_or_default();

    let good: Vec<usize> = (0..n)
        .filter(|&s| wrenches[s].iter().all(|v| v.is_finite()))
        .collect();
    let pick = |p: &[Wrench]| -> Vec<Wrench> { good.iter().map(|&s| p[s]).collect() };
    let truth_good = pick(&wrenches);
    let report = TrackReport {
        data: args.data.display().to_string(),
        samples: n,
        config: cfg.clone(),
        detected_events: r.events.clone(),
        true_events,
        sensor_faults: r.faults,
        mse_online: leap_method::mse_per_component(&pick(&r.online), &truth_good),
        mse_starting_weights: leap_method::mse_per_component(&pick(&r.fixed), &truth_good),
        update_us: timing_us(&r.update_s),
        member_pass_s: r.members_s,
    };
    io::write_json(&args.out.join("track.json"), &report)?;
    let png = args.out.join("error_over_time.png");
    error_plot(
        &png,
        &format!("leap track {}", args.data.display()),
        &r,
        &wrenches,
        &true_t,
        &[
            ("online (recursive, forgetting)", &r.online),
            ("starting weights, never adapted", &r.fixed),
        ],
    )?;
    println!(
        "tracked {n} samples of {}: {} damage event(s) detected{}, {} sensor-fault sample(s) held",
        args.data.display(),
        r.events.len(),
        if true_t.is_empty() {
            String::new()
        } else {
            format!(
                " ({} true: delays {})",
                true_t.len(),
                delays
                    .iter()
                    .map(|d| d.map_or("missed".to_string(), |d| format!("{d:.2} s")))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        },
        r.faults
    );
    for e in &r.events {
        println!(
            "  {:8.2} s  {}  (variance ratio {})",
            e.t_s,
            e.components.join(" "),
            e.variance_ratio
                .iter()
                .filter(|v| **v > 0.0)
                .map(|v| format!("{v:.1}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    println!(
        "  MSE online vs starting weights: {}",
        (0..6)
            .map(|c| format!(
                "{:.3e}/{:.3e}",
                report.mse_online[c], report.mse_starting_weights[c]
            ))
            .collect::<Vec<_>>()
            .join("  ")
    );
    println!(
        "  per-sample update: median {:.1} us, p99 {:.1} us (member pass {:.2} s for all samples)",
        report.update_us.median, report.update_us.p99, r.members_s
    );
    println!("  -> {}", args.out.display());
    Ok(())
}

/// Error over time (1 s bins of the normalised squared error) of the given predictions,
/// with true events (grey) and detected events (red) marked.
pub fn error_plot(
    path: &Path,
    title: &str,
    r: &Replay,
    truth: &[Wrench],
    true_t: &[f64],
    lines: &[(&str, &Vec<Wrench>)],
) -> Result<()> {
    let var = reference_variance(
        &truth
            .iter()
            .copied()
            .filter(|w| w.iter().all(|v| v.is_finite()))
            .collect::<Vec<_>>(),
    );
    let dt = if r.t_s.len() > 1 {
        (r.t_s[r.t_s.len() - 1] - r.t_s[0]) / (r.t_s.len() - 1) as f64
    } else {
        0.01
    };
    let bin = ((1.0 / dt.max(1e-9)).round() as usize).max(1);
    let palette = [
        colors::AFTER,
        colors::BEFORE,
        colors::BAND,
        colors::REFERENCE,
    ];
    let mut series: Vec<Series> = lines
        .iter()
        .enumerate()
        .map(|(i, (label, p))| Series {
            label: label.to_string(),
            points: binned(&r.t_s, &normalised_error(p, truth, &var), bin),
            color: palette[i % palette.len()],
        })
        .collect();
    let ymax = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .max(1e-6);
    for (i, &t) in true_t.iter().enumerate() {
        series.push(marker(
            t,
            0.0,
            ymax,
            if i == 0 { "damage event (true)" } else { "" },
            colors::REFERENCE,
        ));
    }
    for (i, e) in r.events.iter().enumerate() {
        series.push(marker(
            e.t_s,
            0.0,
            0.8 * ymax,
            if i == 0 {
                "damage event (detected)"
            } else {
                ""
            },
            plotters::style::RGBColor(230, 120, 0),
        ));
    }
    plot::line_panels(
        path,
        title,
        &[Panel {
            title: "error over time: mean over components of err^2 / var(reference), 1 s bins"
                .into(),
            x_label: "time (s)".into(),
            y_label: "normalised squared error".into(),
            series,
        }],
        1,
    )
}

fn write_csv(
    path: &Path,
    build: impl FnOnce(&mut csv::Writer<Vec<u8>>) -> Result<()>,
) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    build(&mut w)?;
    let bytes = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    leap_data::write_atomic(path, &bytes).with_context(|| format!("writing {}", path.display()))
}

const PRED: [&str; 6] = [
    "pred_fx_n",
    "pred_fy_n",
    "pred_fz_n",
    "pred_tx_nm",
    "pred_ty_nm",
    "pred_tz_nm",
];

/// The starting weights' prediction (batch once, never adapted).
const FIXED: [&str; 6] = [
    "start_fx_n",
    "start_fy_n",
    "start_fz_n",
    "start_tx_nm",
    "start_ty_nm",
    "start_tz_nm",
];

/// Standard deviation of the ensemble members' outputs.
const SPREAD: [&str; 6] = [
    "spread_fx_n",
    "spread_fy_n",
    "spread_fz_n",
    "spread_tx_nm",
    "spread_ty_nm",
    "spread_tz_nm",
];

fn status_str(s: &SampleStatus) -> &'static str {
    match s {
        SampleStatus::Tracking => "tracking",
        SampleStatus::NoReference => "no_reference",
        SampleStatus::Fault(leap_method::SensorFault::NonFinite) => "fault_non_finite",
        SampleStatus::Fault(leap_method::SensorFault::Frozen) => "fault_frozen",
    }
}

fn write_predictions(path: &Path, segs: &[leap_data::Segment], r: &Replay) -> Result<()> {
    write_csv(path, |w| {
        let mut header = vec!["t_s", "specimen", "damage"];
        header.extend(io::WRENCH_COLUMNS);
        header.extend(PRED);
        header.extend(FIXED);
        header.extend(SPREAD);
        header.push("status");
        w.write_record(&header)?;
        let mut s = 0;
        for seg in segs {
            for j in 0..seg.len() {
                let mut rec = vec![
                    format!("{}", r.t_s[s]),
                    seg.specimen.clone(),
                    seg.damage.clone(),
                ];
                rec.extend(seg.wrenches[j].iter().map(|v| format!("{v:e}")));
                rec.extend(r.online[s].iter().map(|v| format!("{v:e}")));
                rec.extend(r.fixed[s].iter().map(|v| format!("{v:e}")));
                rec.extend(r.spread[s].iter().map(|v| format!("{v:e}")));
                rec.push(status_str(&r.status[s]).into());
                w.write_record(&rec)?;
                s += 1;
            }
        }
        Ok(())
    })
}

fn write_weights(path: &Path, r: &Replay) -> Result<()> {
    write_csv(path, |w| {
        let m = r.weights.first().map_or(0, |x| x.1.len());
        let comps = ["fx", "fy", "fz", "tx", "ty", "tz"];
        let mut header = vec!["t_s".to_string()];
        for i in 0..m {
            for c in comps {
                header.push(format!("w{i}_{c}"));
            }
        }
        w.write_record(&header)?;
        for (t, ws) in &r.weights {
            let mut rec = vec![format!("{t}")];
            rec.extend(ws.iter().flatten().map(|v| format!("{v:e}")));
            w.write_record(&rec)?;
        }
        Ok(())
    })
}

fn write_events_csv(path: &Path, events: &[DetectedEvent]) -> Result<()> {
    write_csv(path, |w| {
        w.write_record([
            "t_s",
            "components",
            "ratio_fx",
            "ratio_fy",
            "ratio_fz",
            "ratio_tx",
            "ratio_ty",
            "ratio_tz",
            "test",
            "step_fx",
            "step_fy",
            "step_fz",
            "step_tx",
            "step_ty",
            "step_tz",
        ])?;
        for e in events {
            let mut rec = vec![format!("{}", e.t_s), e.components.join(" ")];
            rec.extend(e.variance_ratio.iter().map(|v| format!("{v:.4}")));
            rec.push(e.test.clone());
            rec.extend(e.step_statistic.iter().map(|v| format!("{v:.2}")));
            w.write_record(&rec)?;
        }
        Ok(())
    })
}
