//! `leap eval`: per-component MSE of an adapted ensemble against a recording's
//! reference wrenches, in SI and in the paper's units; with a posterior in the weights
//! file, also the fraction of errors inside the 1- and 2-sigma predictive bands.

use anyhow::{Context, Result};
use leap_method::{mse_per_component, predict_adapted_with_std};
use serde::Serialize;

use crate::cli::EvalArgs;
use crate::io;
use crate::units::{mse_to_paper_units, units_note, COMPONENTS};

#[derive(Serialize)]
struct EvalReport {
    data: String,
    model: String,
    weights: String,
    samples: usize,
    /// SI: N^2 and (N m)^2.
    mse: [f64; 6],
    /// Paper: N^2 and (N cm)^2.
    mse_paper: [f64; 6],
    mean_mse_paper: f64,
    /// Fraction of errors inside 1 and 2 predictive standard deviations per component
    /// (absent when the weights have no posterior).
    #[serde(skip_serializing_if = "Option::is_none")]
    coverage_1sigma: Option<[f64; 6]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    coverage_2sigma: Option<[f64; 6]>,
    /// The adaptation verdict stored in the weights file, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    verdict: Option<String>,
    units: serde_json::Value,
}

pub fn run(args: EvalArgs) -> Result<()> {
    let (model, weights) =
        super::predict::load_model_and_trusted_weights(&args.model, &args.weights)?;
    let segs = io::read_segments(std::slice::from_ref(&args.data))?;
    let mut pred = Vec::new();
    let mut std = Vec::new();
    let mut truth = Vec::new();
    for (_, s) in &segs {
        let what = || format!("predicting wrenches for {}", args.data.display());
        if weights.posterior.is_some() {
            let (p, sd) =
                predict_adapted_with_std(&model, &weights, &s.poses, s.servo_rad.as_deref())
                    .with_context(what)?;
            pred.extend(p);
            std.extend(sd);
        } else {
            let p = leap_method::predict_adapted(
                &model,
                &weights.weights,
                &s.poses,
                s.servo_rad.as_deref(),
            )
            .with_context(what)?;
            pred.extend(p);
        }
        truth.extend(s.wrenches.iter().copied());
    }
    let mse = mse_per_component(&pred, &truth);
    let ratio2 = weights
        .posterior
        .as_ref()
        .map_or([2.0; 6], |p| p.band_ratio_2());
    let cov = (!std.is_empty()).then(|| leap_method::trust::coverage(&pred, &std, &ratio2, &truth));
    let paper = mse_to_paper_units(&mse);
    println!("{} samples of {}", truth.len(), args.data.display());
    println!("  component   MSE (SI: N^2 / (N m)^2)   MSE (paper: N^2 / (N cm)^2)");
    for c in 0..6 {
        println!(
            "  {:<9} {:>24.5e} {:>29.5}",
            COMPONENTS[c], mse[c], paper[c]
        );
    }
    let mean_paper = paper.iter().sum::<f64>() / 6.0;
    println!("  mean MSE per component, paper units: {mean_paper:.5}");
    if let Some((c1, c2)) = &cov {
        let f = |c: &[f64; 6]| {
            c.iter()
                .map(|v| format!("{:.0}%", 100.0 * v))
                .collect::<Vec<_>>()
                .join(" ")
        };
        println!("  errors inside the 1-sigma band (target 68.3%): {}", f(c1));
        println!("  errors inside the 2-sigma band (target 95.4%): {}", f(c2));
    }
    if let Some(j) = &args.json {
        let r = EvalReport {
            data: args.data.display().to_string(),
            model: args.model.display().to_string(),
            weights: args.weights.display().to_string(),
            samples: truth.len(),
            mse,
            mse_paper: paper,
            mean_mse_paper: mean_paper,
            coverage_1sigma: cov.map(|c| c.0),
            coverage_2sigma: cov.map(|c| c.1),
            verdict: weights.verdict.map(|v| v.to_string()),
            units: units_note(),
        };
        io::write_json(j, &r)?;
        println!("  -> {}", j.display());
    }
    Ok(())
}
