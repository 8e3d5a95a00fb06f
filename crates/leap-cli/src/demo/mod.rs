//! `leap demo`: the paper's single-HSA study on the embedded simulator.
//!
//! 1. The scaled training campaign (leap-sim's plan, training role only) is
//!    recorded in memory; LEAP is trained and its K = 30 ensemble built.
//! 2. On fresh specimens (seeds disjoint from the campaign's), one per
//!    vertical-cut coordinate: record the intact HSA and fit its weights (the
//!    paper's "unadapted" model), cut it, record an adaptation window and a
//!    separate test recording; compare before / after / oracle / baselines.
//! 3. Out of distribution, reported apart: repaired HSAs, HSAs damaged two and
//!    three times in sequence (catalogue HSAs 1, 4, 7, 22), horizontal cuts.
//! 4. A table on stdout; report.json and PNG plots in the report folder.
//!
//! Everything is seeded, so one seed gives one set of numbers; only wall-clock
//! fields differ between runs.

mod diagnosis;
pub mod online;
mod plots;
mod protocol;
pub mod report;
mod table;
pub mod tracing;
pub mod wrist;

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::{Context, Result};
use leap_hsa::{embedded_catalogue, DamageCoordinate, DamageKind};
use leap_method::{EnsembleConfig, LabelledRecording, LeapModel, ModelConfig, TrainConfig};
use leap_sim::Role;
use serde_json::json;

use crate::cli::DemoArgs;
use crate::io;
use crate::progress::CliProgress;

/// Everything that decides the demo's numbers (written into report.json).
#[derive(Clone, Debug, serde::Serialize)]
pub struct DemoSettings {
    pub scale: f64,
    pub seed: u64,
    pub quick: bool,
    pub epochs: usize,
    pub batch_size: usize,
    pub ensemble_k: usize,
    pub ensemble_samples: usize,
    /// Per campaign item, when set (quick runs): seconds recorded instead of the plan's.
    pub campaign_seconds_override: Option<f64>,
    pub intact_s: f64,
    pub window_s: f64,
    pub test_s: f64,
    pub vertical_cuts: Vec<String>,
    /// Fresh specimens, each with its own motion seeds, per vertical-cut coordinate.
    pub specimens_per_vertical_cut: usize,
    pub horizontal_cuts: Vec<String>,
    pub repaired_catalogue_hsas: Vec<u32>,
    pub sequential_catalogue_hsas: Vec<u32>,
    pub error_plots: usize,
    pub train_mlp_baseline: bool,
}

/// Default scale of the training campaign: measured to keep the whole demo under
/// 5 minutes on the project's 2-core machine (see README).
pub const DEFAULT_SCALE: f64 = 0.1;
pub const DEFAULT_EPOCHS: usize = 60;

impl DemoSettings {
    pub fn from_args(a: &DemoArgs) -> Result<DemoSettings> {
        let vc_all: Vec<String> = DamageCoordinate::vertical_cuts()
            .iter()
            .map(|c| c.to_string())
            .collect();
        let hc_all: Vec<String> = DamageCoordinate::horizontal_cuts()
            .iter()
            .map(|c| c.to_string())
            .collect();
        let mut s = if a.quick {
            DemoSettings {
                scale: 0.01,
                seed: a.seed,
                quick: true,
                epochs: 2,
                batch_size: 1024,
                ensemble_k: 30,
                ensemble_samples: 400,
                campaign_seconds_override: Some(4.0),
                intact_s: 4.0,
                window_s: 4.0,
                test_s: 3.0,
                vertical_cuts: ["VC A1", "VC B4", "VC C7"].map(String::from).to_vec(),
                specimens_per_vertical_cut: 1,
                horizontal_cuts: ["HC B3"].map(String::from).to_vec(),
                repaired_catalogue_hsas: vec![13],
                sequential_catalogue_hsas: vec![1],
                error_plots: 2,
                train_mlp_baseline: true,
            }
        } else {
            DemoSettings {
                scale: DEFAULT_SCALE,
                seed: a.seed,
                quick: false,
                epochs: DEFAULT_EPOCHS,
                batch_size: TrainConfig::default().batch_size,
                ensemble_k: 30,
                ensemble_samples: EnsembleConfig::default().n_samples,
                campaign_seconds_override: None,
                intact_s: 30.0,
                window_s: 30.0,
                test_s: 60.0,
                vertical_cuts: vc_all,
                specimens_per_vertical_cut: 3,
                horizontal_cuts: hc_all,
                repaired_catalogue_hsas: leap_sim::campaign::REPAIRED_CATALOGUE_HSAS.to_vec(),
                sequential_catalogue_hsas: vec![1, 4, 7, 22],
                error_plots: 4,
                train_mlp_baseline: true,
            }
        };
        if let Some(sc) = &a.scale {
            s.scale = crate::cli::parse_scale(sc)?;
            if a.quick {
                s.campaign_seconds_override = None;
            }
        }
        if let Some(e) = a.epochs {
            anyhow::ensure!(e > 0, "--epochs must be at least 1");
            s.epochs = e;
        }
        Ok(s)
    }
}

pub fn run(args: DemoArgs) -> Result<()> {
    let t_all = Instant::now();
    let settings = DemoSettings::from_args(&args)?;
    let progress = CliProgress::new();
    let mut timings: BTreeMap<String, f64> = BTreeMap::new();
    eprintln!(
        "[leap] demo: scale {} of the paper's campaign, seed {}, {} epochs{}",
        settings.scale,
        settings.seed,
        settings.epochs,
        if settings.quick { " (quick)" } else { "" }
    );

    // 1. Training campaign, in memory (its plan alone when a trained model is given:
    // the plan names the campaign's specimens, which the protocol must not reuse).
    let t = Instant::now();
    let mut plan = leap_sim::campaign_plan(settings.scale, settings.seed);
    plan.items.retain(|i| i.role == Role::Train);
    if let Some(sec) = settings.campaign_seconds_override {
        for i in &mut plan.items {
            i.seconds = sec;
        }
    }
    let campaign_specimen_seeds: Vec<u64> = plan
        .items
        .iter()
        .filter_map(|i| match i.spec.specimen {
            leap_hsa::Specimen::Seeded(s) => Some(s),
            leap_hsa::Specimen::Ideal => None,
        })
        .collect();
    let scheme = leap_hsa::damage_scheme();
    let model_cfg = ModelConfig::default();
    let train_cfg = TrainConfig {
        max_epochs: settings.epochs,
        batch_size: settings.batch_size,
        seed: settings.seed,
        ..TrainConfig::default()
    };
    let (model, training, data) = match &args.model {
        Some(path) => {
            let model = LeapModel::load(path)
                .with_context(|| format!("loading the model bundle --model {}", path.display()))?;
            anyhow::ensure!(
                model.ensemble().is_some(),
                "--model {}: the bundle has no ensemble (build one with `leap train`)",
                path.display()
            );
            eprintln!(
                "[leap] model: {} (not trained by this run; no MLP-without-latent baseline)",
                path.display()
            );
            let training = json!({"model_bundle": path.display().to_string()});
            (model, training, None)
        }
        None => {
            let campaign = leap_sim::campaign_segments_with_progress(&plan, &progress)
                .context("recording the training campaign")?;
            let data: Vec<LabelledRecording> = campaign
                .iter()
                .map(|(item, seg)| LabelledRecording {
                    specimen: item.specimen_name.clone(),
                    damage: item.spec.damage_vector(),
                    poses: seg.poses.clone(),
                    extra: None,
                    wrenches: seg.wrenches.clone(),
                })
                .collect();
            let campaign_rows: usize = data.iter().map(|r| r.poses.len()).sum();
            timings.insert("campaign_s".into(), t.elapsed().as_secs_f64());
            eprintln!(
                "[leap] campaign: {} recordings, {} samples ({:.1} min at 100 Hz)",
                data.len(),
                campaign_rows,
                campaign_rows as f64 / 6000.0
            );

            // 2. Train, build the ensemble.
            let t = Instant::now();
            let (mut model, summary) =
                LeapModel::train(&scheme, &data, &model_cfg, &train_cfg, &progress)
                    .context("training LEAP on the campaign")?;
            model
                .build_ensemble(&EnsembleConfig {
                    k: settings.ensemble_k,
                    n_samples: settings.ensemble_samples,
                    seed: settings.seed,
                    ..EnsembleConfig::default()
                })
                .context("building the latent ensemble")?;
            timings.insert("train_s".into(), t.elapsed().as_secs_f64());
            eprintln!(
                "[leap] trained: {} epochs (best {}), {:.0} samples/s",
                summary.epochs_run, summary.best_epoch, summary.samples_per_s
            );
            let training = json!({
                "campaign_recordings": campaign.len(),
                "campaign_samples": campaign_rows,
                "campaign_minutes": campaign_rows as f64 / 6000.0,
                "summary": summary,
                "model": model_cfg,
                "train_config": train_cfg,
            });
            (model, training, Some(data))
        }
    };
    if let Some(path) = &args.save_model {
        model
            .save(path)
            .with_context(|| format!("writing the model bundle --save-model {}", path.display()))?;
        eprintln!("[leap] model bundle written to {}", path.display());
    }

    // The wrist and tracing parts share this model; `leap demo wrist|tracing` stops after them.
    let parts = wrist::run_parts(&args, &model, &progress)?;
    if args.part != crate::cli::DemoPart::All && args.part != crate::cli::DemoPart::Single {
        return wrist::write_parts_report(&args, training, parts, t_all);
    }

    // Baseline trained once: an MLP without latent input on the intact campaign data.
    let t = Instant::now();
    let intact_mlp = match (&data, settings.train_mlp_baseline) {
        (Some(data), true) => {
            let (m, _) = leap_method::baselines::train_intact_mlp(
                &scheme, data, &model_cfg, &train_cfg, &progress,
            )
            .context("training the MLP-without-latent baseline on intact data")?;
            Some(m)
        }
        _ => None,
    };
    timings.insert("baseline_training_s".into(), t.elapsed().as_secs_f64());
    drop(data);

    // 3. The protocol on fresh specimens.
    let catalogue = embedded_catalogue();
    let mut cases = protocol::plan_cases(&settings, &catalogue, &campaign_specimen_seeds)?;
    if !args.only.is_empty() {
        cases.retain_named(&args.only)?;
    }
    let t = Instant::now();
    let recordings = protocol::record_all(&cases, &settings, &progress)?;
    timings.insert("protocol_recording_s".into(), t.elapsed().as_secs_f64());
    let t = Instant::now();
    let ctx = protocol::Context {
        model: &model,
        intact_mlp: intact_mlp.as_ref(),
        settings: &settings,
    };
    let outcome = protocol::evaluate_all(&ctx, &cases, &recordings, &progress)?;
    timings.insert("protocol_evaluation_s".into(), t.elapsed().as_secs_f64());

    // 4. Report (the folder appears only once there is something to put in it).
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating the report folder {}", args.out.display()))?;
    let t = Instant::now();
    let mut plots = plots::write_all(&args.out, &outcome, &settings)?;
    timings.insert("plots_s".into(), t.elapsed().as_secs_f64());
    // 5. Damage diagnosis on fresh specimens, one per single coordinate (not with --only).
    let t = Instant::now();
    let diag = if args.only.is_empty() {
        let (diag, diag_plots) = diagnosis::run(
            &model,
            &settings,
            &campaign_specimen_seeds,
            &progress,
            &args.out,
        )?;
        plots.extend(diag_plots);
        Some(diag)
    } else {
        None
    };
    timings.insert("diagnosis_s".into(), t.elapsed().as_secs_f64());
    timings.insert("total_s".into(), t_all.elapsed().as_secs_f64());

    let report = protocol::build_report(&outcome, &settings, training, timings.clone(), plots);
    let path = args.out.join("report.json");
    let mut parts = parts;
    if let Some(diag) = &diag {
        parts.push((
            "diagnosis".into(),
            serde_json::to_value(diag).context("serialising the diagnosis")?,
        ));
    }
    let merged = wrist::merge(&report, parts)?;
    io::write_json(&path, &merged)?;
    table::print(&report, &settings);
    if let Some(diag) = &diag {
        diagnosis::print(diag);
    }
    wrist::print_summary(&merged);
    println!("\nreport: {} (plots beside it)", path.display());
    println!(
        "wall time: {:.1} s (campaign {:.1} s, training {:.1} s, baseline training {:.1} s, protocol {:.1} s)",
        timings["total_s"],
        timings.get("campaign_s").copied().unwrap_or(0.0),
        timings.get("train_s").copied().unwrap_or(0.0),
        timings["baseline_training_s"],
        timings["protocol_recording_s"] + timings["protocol_evaluation_s"]
    );
    Ok(())
}

/// The coordinates of a kind named in settings, parsed.
pub fn parse_coordinates(names: &[String], kind: DamageKind) -> Result<Vec<DamageCoordinate>> {
    names
        .iter()
        .map(|n| {
            let c: DamageCoordinate = n
                .parse()
                .with_context(|| format!("demo coordinate {n:?}"))?;
            anyhow::ensure!(c.kind == kind, "demo coordinate {n:?} is not a {kind}");
            Ok(c)
        })
        .collect()
}
