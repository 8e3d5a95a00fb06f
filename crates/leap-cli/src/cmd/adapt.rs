//! `leap adapt`: fit the ensemble weights to an adaptation window (the paper's
//! ~30 s of poses and reference wrenches of the damaged HSA). No network changes.
//!
//! The new weights are judged on the window before they replace the weights in use
//! (`--previous`, default the uniform ensemble; see `leap_method::trust`): a window that
//! cannot support them is refused with a non-zero exit unless `--force`, and a component
//! whose new weights do worse on held-out time keeps the weights in use. The verdict,
//! its figures and the posterior (for `leap predict`'s standard deviations) are written
//! into the weights file.

use anyhow::{bail, Context, Result};
use leap_method::{adapt_guarded, GuardConfig, LeapModel, TrustedWeights, Window};

use crate::cli::AdaptArgs;
use crate::io;
use crate::units::COMPONENTS;

/// Poses, servo angles and wrenches of one adaptation window, concatenated over
/// the file's segments and cut to the first `seconds`.
pub struct WindowData {
    pub poses: Vec<leap_method::Pose>,
    pub extra: Option<Vec<f64>>,
    pub wrenches: Vec<leap_method::Wrench>,
    pub seconds: f64,
    pub segments: usize,
}

pub fn load_window(path: &std::path::Path, seconds: f64) -> Result<WindowData> {
    if !(seconds.is_finite() && seconds > 0.0) {
        bail!("--seconds {seconds}: must be a positive number of seconds");
    }
    let segs = io::read_segments(&[path.to_path_buf()])?;
    let t0 = segs[0].1.t_s.first().copied().unwrap_or(0.0);
    let has_extra = segs[0].1.servo_rad.is_some();
    let mut w = WindowData {
        poses: Vec::new(),
        extra: has_extra.then(Vec::new),
        wrenches: Vec::new(),
        seconds: 0.0,
        segments: segs.len(),
    };
    for (_, s) in &segs {
        if s.servo_rad.is_some() != has_extra {
            bail!(
                "{}: some segments have a servo_rad column and others do not",
                path.display()
            );
        }
        for i in 0..s.poses.len() {
            let t = s.t_s[i] - t0;
            if t > seconds + 1e-9 {
                break;
            }
            w.poses.push(s.poses[i]);
            w.wrenches.push(s.wrenches[i]);
            if let (Some(e), Some(src)) = (w.extra.as_mut(), s.servo_rad.as_ref()) {
                e.push(src[i]);
            }
            w.seconds = w.seconds.max(t);
        }
    }
    Ok(w)
}

pub fn run(args: AdaptArgs) -> Result<()> {
    let model = LeapModel::load(&args.model)
        .with_context(|| format!("loading model bundle {}", args.model.display()))?;
    let previous = match &args.previous {
        Some(p) => {
            let w = TrustedWeights::load(p).with_context(|| {
                format!("loading the weights in use (--previous) {}", p.display())
            })?;
            w.weights
                .check_model(&model)
                .with_context(|| format!("--previous {}", p.display()))?;
            Some(w)
        }
        None => None,
    };
    let w = load_window(&args.window, args.seconds)?;
    if w.segments > 1 {
        eprintln!(
            "[leap] note: {} holds {} segments (specimens or damage states); adapting to all of them as one window",
            args.window.display(),
            w.segments
        );
    }
    let window = Window {
        poses: &w.poses,
        extra: w.extra.as_deref(),
        wrenches: &w.wrenches,
    };
    let guard = GuardConfig {
        force: args.force,
        ..GuardConfig::default()
    };
    let a = adapt_guarded(&model, &window, &guard, previous.as_ref())
        .with_context(|| format!("adapting to the window {}", args.window.display()))?;
    let j = &a.judgement;
    let wa = &j.window;
    println!(
        "window {}: {} samples ({:.1} s), about {:.1} independent (autocorrelation time {:.0} samples), \
         {} of {} pose features excited, {:.1}% outside the training poses",
        args.window.display(),
        w.poses.len(),
        w.seconds,
        wa.effective_samples,
        wa.autocorrelation_time_samples,
        wa.excited_features,
        wa.feature_excitation.len(),
        100.0 * wa.outside_fraction
    );
    if j.verdict.is_refusal() && !args.force {
        for r in &j.reasons {
            eprintln!("  {r}");
        }
        bail!(
            "{}: verdict {}: the window cannot support new ensemble weights; nothing written \
             (record a longer window with bending, twisting and axial motion, or pass --force)",
            args.window.display(),
            j.verdict
        );
    }
    a.weights
        .save(&args.out)
        .with_context(|| format!("saving ensemble weights to {}", args.out.display()))?;
    println!(
        "verdict: {}{}",
        j.verdict,
        if j.forced {
            " (forced: new weights written anyway)"
        } else {
            ""
        }
    );
    println!(
        "  component   condition number   held-out MSE new / in use (SI)   lambda      weights"
    );
    for (c, chk) in j.components.iter().enumerate() {
        println!(
            "  {:<9} {:>18.3e} {:>15.4e} / {:<13.4e} {:>10.3e}   {}",
            COMPONENTS[c],
            wa.condition_number[c],
            chk.heldout_mse_new.unwrap_or(f64::NAN),
            chk.heldout_mse_previous,
            chk.lambda,
            if chk.accepted { "new" } else { "kept" }
        );
    }
    if j.verdict.is_refusal() {
        for r in &j.reasons {
            println!("  reason: {r}");
        }
    }
    let t = &a.timings;
    println!(
        "  timings: preprocessing {:.4} s, ensemble forward {:.4} s, judgement and solve {:.4} s, total {:.4} s",
        t.preprocessing_s, t.ensemble_forward_s, t.solve_s, t.total_s
    );
    println!("  -> {}", args.out.display());
    Ok(())
}
