//! `leap diagnose`: which damage state of the lattice best explains an adaptation
//! window. The wrench predictor at each candidate's encoded latent is scored
//! against the window's measured wrenches (leap_method::diagnose); the ranking is
//! printed with posterior probabilities and optionally written as JSON.

use anyhow::{bail, Context, Result};
use leap_method::{diagnose, DiagnoseConfig, Diagnosis, LeapModel, Window};
use serde::Serialize;

use crate::cli::{DiagnoseArgs, NuisanceArg};
use crate::cmd::adapt::load_window;
use crate::io;
use crate::units::COMPONENTS;

#[derive(Serialize)]
struct DiagnoseReport<'a> {
    window: String,
    model: String,
    model_fingerprint: String,
    scheme: &'a str,
    window_seconds: f64,
    /// The `top` most probable states; the full set scored is `scored_states`.
    scored_states: usize,
    diagnosis: Diagnosis,
}

pub fn config_from(args: &DiagnoseArgs) -> Result<DiagnoseConfig> {
    if args.top == 0 {
        bail!("--top 0: must show at least one candidate");
    }
    if args.beam == 0 {
        bail!("--beam 0: the beam search needs a width of at least 1");
    }
    if args.max_samples < 20 {
        bail!(
            "--max-samples {}: at least 20 samples are needed",
            args.max_samples
        );
    }
    Ok(DiagnoseConfig {
        beam_width: args.beam,
        max_damages: args.max_damages,
        max_samples: args.max_samples,
        nuisance: match args.nuisance {
            NuisanceArg::None => leap_method::Nuisance::None,
            NuisanceArg::Offset => leap_method::Nuisance::Offset,
            NuisanceArg::Affine => leap_method::Nuisance::Affine,
        },
        include_intact: !args.no_intact,
        ..DiagnoseConfig::default()
    })
}

pub fn run(args: DiagnoseArgs) -> Result<()> {
    let cfg = config_from(&args)?;
    let model = LeapModel::load(&args.model)
        .with_context(|| format!("loading model bundle {}", args.model.display()))?;
    let w = load_window(&args.window, args.seconds)?;
    if w.segments > 1 {
        eprintln!(
            "[leap] note: {} holds {} segments (specimens or damage states); diagnosing them as one window",
            args.window.display(),
            w.segments
        );
    }
    let window = Window {
        poses: &w.poses,
        extra: w.extra.as_deref(),
        wrenches: &w.wrenches,
    };
    let mut d = diagnose(&model, &window, &cfg)
        .with_context(|| format!("diagnosing the window {}", args.window.display()))?;

    println!(
        "diagnosis of {} ({} samples, {:.1} s; {} scored after thinning) with model {}",
        args.window.display(),
        d.window_samples,
        w.seconds,
        d.samples_used,
        args.model.display()
    );
    println!(
        "  residual noise of the best state:   {}",
        (0..6)
            .map(|c| format!("{} {:.3e}", COMPONENTS[c], d.noise_std[c]))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "  independent samples (N / tau):      {}",
        (0..6)
            .map(|c| format!("{} {:.0}", COMPONENTS[c], d.effective_samples[c]))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let best_ll = d.ranking[0].log_likelihood;
    println!("  rank  posterior  log-lik. vs top  damage state");
    for (i, c) in d.ranking.iter().take(args.top).enumerate() {
        let label = if c.coordinates.is_empty() {
            "(intact)"
        } else {
            c.label.as_str()
        };
        println!(
            "  {:>4}  {:>9.3e}  {:>15.2}  {}",
            i + 1,
            c.posterior,
            c.log_likelihood - best_ll,
            label
        );
    }
    let mut marg: Vec<(usize, f64)> = d.marginals.iter().copied().enumerate().collect();
    marg.sort_by(|a, b| b.1.total_cmp(&a.1));
    println!(
        "  most probable damaged coordinates: {}",
        marg.iter()
            .take(5)
            .map(|(i, p)| format!("{} {:.3}", model.scheme().coordinate_names[*i], p))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("  note: {}", d.note);
    println!(
        "  timings: forward {:.4} s, scoring {:.4} s, total {:.4} s",
        d.timings.forward_s, d.timings.scoring_s, d.timings.total_s
    );
    if let Some(path) = &args.json {
        let scored = d.ranking.len();
        d.ranking.truncate(args.top);
        let r = DiagnoseReport {
            window: args.window.display().to_string(),
            model: args.model.display().to_string(),
            model_fingerprint: model.fingerprint(),
            scheme: &model.scheme().name,
            window_seconds: w.seconds,
            scored_states: scored,
            diagnosis: d,
        };
        io::write_json(path, &r)?;
        println!("  -> {}", path.display());
    }
    Ok(())
}
