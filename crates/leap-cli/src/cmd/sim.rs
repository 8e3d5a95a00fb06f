//! `leap sim ...`: the embedded HSA digital twin from the command line.
//!
//! characterize: the paper's spring-constant measurement on simulated specimens;
//! wrench: the quasi-static model at given poses; record: one noisy recording;
//! campaign: the paper's scaled training campaign on disk.

use std::path::Path;

use anyhow::{bail, Context, Result};
use leap_hsa::{DamageCoordinate, DamageState, Handedness, HsaSpec, Specimen};
use serde_json::Value;

use crate::cli::{CampaignArgs, CharacterizeArgs, HandednessArg, HsaArgs, RecordArgs, WrenchArgs};
use crate::io;
use crate::plot::{self, colors, Panel, Series};
use crate::progress::CliProgress;

/// The HSA named by the common flags (`--damage`, `--repair`, `--specimen-seed`/`--ideal`,
/// `--handedness`), validated.
pub fn hsa_spec(a: &HsaArgs) -> Result<HsaSpec> {
    let damage =
        DamageState::parse(&a.damage).with_context(|| format!("--damage {:?}", a.damage))?;
    let repairs: Vec<DamageCoordinate> = if a.repair.trim().is_empty() {
        Vec::new()
    } else {
        DamageState::parse(&a.repair)
            .with_context(|| format!("--repair {:?}", a.repair))?
            .coordinates()
            .to_vec()
    };
    let spec = HsaSpec {
        specimen: if a.ideal {
            Specimen::Ideal
        } else {
            Specimen::Seeded(a.specimen_seed)
        },
        damage,
        repairs,
        handedness: match a.handedness {
            HandednessArg::Cw => Handedness::Clockwise,
            HandednessArg::Ccw => Handedness::CounterClockwise,
        },
    };
    spec.validate()
        .with_context(|| format!("--damage {:?} --repair {:?}", a.damage, a.repair))?;
    Ok(spec)
}

/// Default specimen name of a spec, written into the `specimen` column.
pub fn specimen_name(a: &HsaArgs) -> String {
    if a.ideal {
        "ideal".to_string()
    } else {
        format!("sim-{}", a.specimen_seed)
    }
}

// ---------------------------------------------------------------- characterize

pub fn characterize(args: CharacterizeArgs) -> Result<()> {
    if args.specimens == 0 {
        bail!("--specimens must be at least 1");
    }
    if !(args.reference_seconds.is_finite() && args.reference_seconds >= 0.0) {
        bail!(
            "--reference-seconds must be a finite number >= 0, got {}",
            args.reference_seconds
        );
    }
    if !(args.reference_pose_hz.is_finite() && args.reference_pose_hz > 0.0) {
        bail!(
            "--reference-pose-hz must be a finite number > 0, got {}",
            args.reference_pose_hz
        );
    }
    let mut c = leap_hsa::characterize(args.specimens, args.seed);
    if args.reference_seconds > 0.0 {
        let cfg = leap_sim::reference_check::CheckConfig {
            seconds: args.reference_seconds,
            pose_hz: args.reference_pose_hz,
            seed: args.reference_trajectory_seed.unwrap_or(args.seed),
            per_pose: args.reference_per_pose,
        };
        let progress = CliProgress::new();
        let (table, check) = leap_sim::reference_check::check_all(args.seed, &cfg, &progress)
            .context("checking the production model against the nonlinear reference")?;
        c.reference_error = Some(table);
        c.reference_check = Some(check);
    }
    println!("{}", c.table());
    if let Some(path) = &args.json {
        io::write_json(path, &c)?;
        let png = path.with_extension("png");
        let v = serde_json::to_value(&c).context("serialising the characterization")?;
        characterization_plot(&png, &v)?;
        println!("wrote {} and {}", path.display(), png.display());
    }
    Ok(())
}

/// The measurements file's Good et al. (2022) 8-row trend; embedded at build time so
/// the plot needs no file at run time.
const GOOD_8_ROWS_TWIST_DEG: [f64; 6] = [0.0, 30.0, 60.0, 90.0, 120.0, 150.0];
const GOOD_8_ROWS_K_N_PER_MM: [f64; 6] = [0.45, 0.498, 0.64, 0.65, 0.677, 0.725];
const GOOD_8_ROWS_LENGTH_MM: [f64; 6] = [100.0, 101.74, 103.49, 105.37, 107.57, 109.85];

fn points(v: &Value, list: &str, x: &str, y: &str) -> Vec<(f64, f64)> {
    v.get(list)
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(|p| Some((p.get(x)?.as_f64()?, p.get(y)?.as_f64()?)))
                .collect()
        })
        .unwrap_or_default()
}

/// Relative trends: Good et al.'s HSAs are larger (FPU50, 8 rows), so only the
/// shape of the curve is comparable, not the absolute stiffness or length.
fn characterization_plot(path: &Path, v: &Value) -> Result<()> {
    let kz = points(v, "kz_vs_twist", "twist_deg", "kz_n_per_mm");
    let len = points(v, "rest_length_vs_twist", "twist_deg", "length_mm");
    // Reference value: the point nearest zero twist.
    let at_zero = |p: &[(f64, f64)], default: f64| -> f64 {
        p.iter()
            .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
            .map(|q| q.1)
            .unwrap_or(default)
    };
    let rel = |p: &[(f64, f64)]| -> Vec<(f64, f64)> {
        let base = at_zero(p, 1.0);
        p.iter().map(|&(x, y)| (x, y / base)).collect()
    };
    let delta = |p: &[(f64, f64)]| -> Vec<(f64, f64)> {
        let base = at_zero(p, 0.0);
        p.iter().map(|&(x, y)| (x, y - base)).collect()
    };
    let good_k: Vec<(f64, f64)> = GOOD_8_ROWS_TWIST_DEG
        .iter()
        .zip(GOOD_8_ROWS_K_N_PER_MM)
        .map(|(&x, y)| (x, y))
        .collect();
    let good_l: Vec<(f64, f64)> = GOOD_8_ROWS_TWIST_DEG
        .iter()
        .zip(GOOD_8_ROWS_LENGTH_MM)
        .map(|(&x, y)| (x, y))
        .collect();
    let panels = vec![
        Panel {
            title: "Z spring constant vs twist (relative to 0 deg)".into(),
            x_label: "twist (deg)".into(),
            y_label: "kz / kz(0)".into(),
            series: vec![
                Series {
                    label: "simulated ideal HSA".into(),
                    points: rel(&kz),
                    color: colors::AFTER,
                },
                Series {
                    label: "Good et al. 2022, 8 rows (measured)".into(),
                    points: rel(&good_k),
                    color: colors::REFERENCE,
                },
            ],
        },
        Panel {
            title: "Rest length vs twist (change from 0 deg)".into(),
            x_label: "twist (deg)".into(),
            y_label: "length change (mm)".into(),
            series: vec![
                Series {
                    label: "simulated ideal HSA".into(),
                    points: delta(&len),
                    color: colors::AFTER,
                },
                Series {
                    label: "Good et al. 2022, 8 rows (measured)".into(),
                    points: delta(&good_l),
                    color: colors::REFERENCE,
                },
            ],
        },
    ];
    plot::line_panels(path, "leap sim characterize", &panels, 2)
}

// ---------------------------------------------------------------- wrench

pub fn wrench(args: WrenchArgs) -> Result<()> {
    let spec = hsa_spec(&args.hsa)?;
    let segs = io::read_poses(&args.input)?;
    let mut all = Vec::with_capacity(segs.len());
    let mut first_row = 1usize;
    for (k, s) in segs.iter().enumerate() {
        let mut w = leap_sim::evaluate_wrenches(&spec, &s.poses, s.servo_rad.as_deref())
            .with_context(|| {
                format!(
                    "{}: segment {} (specimen {:?}), whose pose 0 is data row {first_row}",
                    args.input.display(),
                    k + 1,
                    s.specimen
                )
            })?;
        if args.noise {
            let dt = if s.t_s.len() >= 2 {
                ((s.t_s[s.t_s.len() - 1] - s.t_s[0]) / (s.t_s.len() - 1) as f64).max(1e-6)
            } else {
                0.01
            };
            let mut sensor = leap_sim::SensorState::new(
                &leap_sim::SensorConfig::default(),
                dt,
                args.noise_seed.wrapping_add(k as u64),
            );
            for x in &mut w {
                *x = sensor.measure_wrench(x);
            }
        }
        first_row += s.poses.len();
        all.push(w);
    }
    // The output carries the HSA that produced it, not whatever the input said.
    let name = specimen_name(&args.hsa);
    // The `damage` column is what the damage vector sees: repaired links are invisible.
    let damage = spec.damage.without(&spec.repairs).to_string();
    let segs: Vec<io::PoseSegment> = segs
        .into_iter()
        .map(|mut s| {
            if s.specimen.is_empty() {
                s.specimen = name.clone();
            }
            s.damage = damage.clone();
            s
        })
        .collect();
    let format = io::output_format(&args.out, args.format);
    let n = io::write_rows(&args.out, format, &segs, &all)?;
    println!(
        "{n} quasi-static wrenches{} of HSA [{}] ({}) -> {}",
        if args.noise {
            " with F/T sensor noise"
        } else {
            ""
        },
        if damage.is_empty() { "intact" } else { &damage },
        name,
        args.out.display()
    );
    Ok(())
}

// ---------------------------------------------------------------- record

pub fn record(args: RecordArgs) -> Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds {}: must be a positive duration", args.seconds);
    }
    let spec = hsa_spec(&args.hsa)?;
    let name = args
        .name
        .clone()
        .unwrap_or_else(|| specimen_name(&args.hsa));
    let rs = leap_sim::RecordSpec::new(spec, name.clone(), args.seconds, args.seed);
    let schedule = match &args.events {
        Some(text) => Some(damage_schedule(text)?),
        None => None,
    };
    if let Some(s) = &schedule {
        // Checked before anything is written.
        s.stages(&rs.hsa, rs.seconds).with_context(|| {
            format!(
                "--events {text:?}",
                text = args.events.as_deref().unwrap_or("")
            )
        })?;
    }
    let format = io::output_format(&args.out, args.format);
    let mut sink = leap_data::create_writer(&args.out, format)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let stats = match &schedule {
        Some(s) => leap_sim::record_with_events(&rs, s, sink.as_mut(), &leap_sim::NoProgress),
        None => leap_sim::record(&rs, sink.as_mut()),
    }
    .with_context(|| format!("recording {} into {}", name, args.out.display()))?;
    sink.finish()
        .with_context(|| format!("finishing {}", args.out.display()))?;
    if let Some(s) = &schedule {
        let path = events_path(&args.out);
        let file = EventsFile {
            specimen: name.clone(),
            initial_damage: rs.damage_label(),
            seconds: rs.seconds,
            burn_ramp_s: leap_sim::BURN_RAMP_S,
            events: s.events.clone(),
        };
        io::write_json(&path, &file)?;
        println!("{} damage events -> {}", s.events.len(), path.display());
    }
    println!(
        "recorded {:.1} s of {} [{}] -> {} ({} rows)",
        args.seconds,
        name,
        rs.hsa.damage,
        args.out.display(),
        stats.rows
    );
    Ok(())
}

/// The damage events of a recording, written beside it (`<recording>.events.json`):
/// the dataset formats carry the damage per row, this file carries when and how
/// each change happened.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct EventsFile {
    pub specimen: String,
    pub initial_damage: String,
    pub seconds: f64,
    pub burn_ramp_s: f64,
    pub events: Vec<leap_sim::DamageEvent>,
}

/// Where the events of the recording `out` are written.
pub fn events_path(out: &Path) -> std::path::PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".events.json");
    out.with_file_name(name)
}

/// `--events`: a schedule inline, or a TOML file of `[[event]]` tables.
pub fn damage_schedule(text: &str) -> Result<leap_sim::DamageSchedule> {
    let path = Path::new(text.trim());
    if path.extension().is_some_and(|e| e == "toml") {
        let body = std::fs::read_to_string(path)
            .with_context(|| format!("--events: reading {}", path.display()))?;
        return toml::from_str(&body)
            .with_context(|| format!("--events: {} is not a damage schedule", path.display()));
    }
    leap_sim::DamageSchedule::parse(text).with_context(|| format!("--events {text:?}"))
}

// ---------------------------------------------------------------- campaign

pub fn campaign(args: CampaignArgs) -> Result<()> {
    let scale = crate::cli::parse_scale(&args.scale)?;
    let plan = match &args.catalogue {
        Some(path) => {
            let table = leap_hsa::load_catalogue(path).context("--catalogue")?;
            leap_sim::campaign_plan_from(&table, scale, args.seed)
        }
        None => leap_sim::campaign_plan(scale, args.seed),
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating campaign directory {}", args.out.display()))?;
    let progress = CliProgress::new();
    let manifest = leap_sim::run_campaign(&plan, &args.out, io::format_arg(args.format), &progress)
        .with_context(|| format!("running the campaign into {}", args.out.display()))?;
    let v = serde_json::to_value(&manifest).context("serialising the campaign manifest")?;
    let files = v
        .get("files")
        .or_else(|| v.get("items"))
        .and_then(Value::as_array)
        .map(|a| a.len())
        .unwrap_or(0);
    println!(
        "campaign at scale {scale} -> {} ({} recordings; manifest.json lists specimens, damages and roles)",
        args.out.display(),
        files
    );
    Ok(())
}
