//! `leap sim wrist-record` and `leap sim wrist-rom`: the simulated 6-DoF soft
//! wrist from the command line. A mechanism file (`--mechanism`, default the
//! paper's wrist) says where the HSAs sit; per-slot flags say which printed
//! specimen sits in each slot and how it is damaged or repaired.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use leap_hsa::{DamageCoordinate, DamageState, Specimen};
use leap_mechanism::Mechanism;
use leap_sim::wrist::{
    input_coverage, range_of_motion, record_wrist_with_progress, HandLoadConfig, Payload,
    WristRecordSpec, WristRecording, WristSensorConfig, WristSpec,
};
use leap_sim::Progress;
use nalgebra::Vector3;

use crate::progress::CliProgress;

/// Which wrist: mechanism file and the HSA in each slot.
#[derive(Debug, Args, Clone)]
pub struct WristArgs {
    /// Mechanism file (TOML; see crates/leap-mechanism/examples/paper_wrist.toml).
    /// Default: the paper's wrist.
    #[arg(long)]
    pub mechanism: Option<PathBuf>,
    /// Damages per slot (slots numbered from 0, in the mechanism file's order), e.g.
    /// "1: VC A1; 3: B C2, HC B3". Slots not named are intact.
    #[arg(long, default_value = "")]
    pub damage: String,
    /// Glued cut links per slot, same form, e.g. "1: VC A1" (each must be among that slot's damages).
    #[arg(long, default_value = "")]
    pub repair: String,
    /// Specimen seeds, one per slot, comma separated (each seed is one printed HSA).
    /// Default: 101, 102, ... for slots 0, 1, ...
    #[arg(long)]
    pub specimen_seeds: Option<String>,
    /// Payload mass bolted to the platform [kg] (0: none).
    #[arg(long, default_value_t = 0.0)]
    pub payload_kg: f64,
    /// Payload centre of mass in the platform frame, "x,y,z" [m].
    #[arg(long, default_value = "0,0,0.02")]
    pub payload_com_m: String,
}

#[derive(Debug, Args)]
pub struct WristRecordArgs {
    #[command(flatten)]
    pub wrist: WristArgs,
    /// Length of the recording [s].
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Seed of the motions, loads and sensor noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Largest tilt of the wrist by the arm [rad] (0: upright).
    #[arg(long, default_value_t = 0.0)]
    pub arm_tilt_rad: f64,
    /// No hand loads on the platform (the F/T sensor then sees only weights).
    #[arg(long)]
    pub no_loads: bool,
    /// Perfect instruments (no camera, servo or F/T noise).
    #[arg(long)]
    pub no_noise: bool,
    /// Output CSV (wrist dataset schema).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the simulator's truth (poses, servo angles, wrenches, loads) as JSON here.
    #[arg(long)]
    pub truth: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct WristRomArgs {
    #[command(flatten)]
    pub wrist: WristArgs,
    /// Also compare the per-HSA inputs of a recording this long [s] with a
    /// single-HSA campaign's poses (0: skip).
    #[arg(long, default_value_t = 60.0)]
    pub coverage_seconds: f64,
    /// Seed of the coverage recordings (and of the reference check's).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seconds of a wrist recording over which each HSA's production model is
    /// checked against the nonlinear reference at the poses the wrist puts it
    /// through (0: skip).
    #[arg(long, default_value_t = 20.0)]
    pub reference_seconds: f64,
    /// Poses per second taken along that recording (at most its 100 Hz).
    #[arg(long, default_value_t = 5.0)]
    pub reference_pose_hz: f64,
    /// Write every checked pose's reference and production wrench into the
    /// JSON (`reference_check.per_hsa[].per_pose`).
    #[arg(long)]
    pub reference_per_pose: bool,
    /// Also bring this external wrench onto the unloaded wrist (servos at 0)
    /// in equal steps, on the production twins and on the nonlinear
    /// references, until each folds: "FX,FY,FZ,TX,TY,TZ" [N, N m], on the
    /// platform, base frame, torque about the platform origin ("0,0,-2.94,0,0,0"
    /// is a 0.3 kg payload at the platform origin).
    #[arg(long)]
    pub reference_load: Option<String>,
    /// Equal steps of that ramp (each costs the reference wrist about a second).
    #[arg(long, default_value_t = 20)]
    pub reference_load_steps: usize,
    /// Write the range of motion (and coverage, reference check, load ramp) as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn per_slot(text: &str, flag: &str, slots: usize) -> Result<Vec<Option<DamageState>>> {
    let mut out = vec![None; slots];
    for part in text.split(';').map(str::trim).filter(|p| !p.is_empty()) {
        let Some((slot, list)) = part.split_once(':') else {
            bail!("{flag} {text:?}: \"{part}\" is not of the form \"SLOT: DAMAGES\"");
        };
        let slot: usize = slot.trim().parse().with_context(|| {
            format!("{flag} {text:?}: slot \"{}\" is not a number", slot.trim())
        })?;
        if slot >= slots {
            bail!(
                "{flag} {text:?}: slot {slot} does not exist (the mechanism has slots 0..{})",
                slots - 1
            );
        }
        if out[slot].is_some() {
            bail!("{flag} {text:?}: slot {slot} is named twice");
        }
        let state = DamageState::parse(list.trim())
            .with_context(|| format!("{flag} {text:?}, slot {slot}"))?;
        out[slot] = Some(state);
    }
    Ok(out)
}

/// Parse `N` comma-separated finite numbers written as `form` ("x,y,z").
fn numbers<const N: usize>(text: &str, flag: &str, count: &str, form: &str) -> Result<[f64; N]> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("{flag} {text:?}: expected {count} numbers \"{form}\""))?;
    match <[f64; N]>::try_from(v) {
        Ok(a) if a.iter().all(|x| x.is_finite()) => Ok(a),
        _ => bail!("{flag} {text:?}: expected {count} finite numbers \"{form}\""),
    }
}

fn wrench6(text: &str, flag: &str) -> Result<[f64; 6]> {
    numbers(text, flag, "six", "fx,fy,fz,tx,ty,tz")
}

fn vector3(text: &str, flag: &str) -> Result<Vector3<f64>> {
    let [x, y, z] = numbers(text, flag, "three", "x,y,z")?;
    Ok(Vector3::new(x, y, z))
}

/// The mechanism named by `--mechanism`, or the paper's wrist.
pub fn load_mechanism(path: Option<&Path>) -> Result<Mechanism> {
    match path {
        Some(p) => Mechanism::load(p).with_context(|| format!("--mechanism {}", p.display())),
        None => Ok(Mechanism::paper_wrist()),
    }
}

/// The wrist named by the common flags, validated.
pub fn wrist_spec(a: &WristArgs) -> Result<WristSpec> {
    let m = load_mechanism(a.mechanism.as_deref())?;
    let n = m.actuator_count();
    let seeds: Vec<u64> = match &a.specimen_seeds {
        Some(text) => text
            .split(',')
            .map(|s| s.trim().parse::<u64>())
            .collect::<std::result::Result<_, _>>()
            .with_context(|| {
                format!("--specimen-seeds {text:?}: expected comma-separated integers")
            })?,
        None => (0..n as u64).map(|i| 101 + i).collect(),
    };
    if seeds.len() != n {
        bail!(
            "--specimen-seeds: {} seeds given, the mechanism \"{}\" has {n} slots",
            seeds.len(),
            m.name()
        );
    }
    let damages = per_slot(&a.damage, "--damage", n)?;
    let repairs = per_slot(&a.repair, "--repair", n)?;
    let mut spec = WristSpec::intact(m, &seeds)?;
    for (i, h) in spec.hsas.iter_mut().enumerate() {
        h.specimen = Specimen::Seeded(seeds[i]);
        if let Some(d) = &damages[i] {
            h.damage = d.clone();
        }
        if let Some(r) = &repairs[i] {
            h.repairs = r.coordinates().to_vec();
        }
        h.validate()
            .with_context(|| format!("--repair for slot {i} (damage \"{}\")", h.damage))?;
    }
    if !(a.payload_kg.is_finite() && a.payload_kg >= 0.0) {
        bail!("--payload-kg {}: must be a mass >= 0", a.payload_kg);
    }
    if a.payload_kg > 0.0 {
        spec.payload = Some(Payload {
            mass_kg: a.payload_kg,
            com_in_platform_m: vector3(&a.payload_com_m, "--payload-com-m")?,
        });
    }
    Ok(spec)
}

fn repairs_text(r: &[DamageCoordinate]) -> String {
    r.iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The recording as one wrist dataset segment (the measured channels).
pub fn to_segment(rec: &WristRecording) -> leap_data::wrist::WristSegment {
    leap_data::wrist::WristSegment {
        hsas: (0..rec.specimens.len())
            .map(|i| leap_data::wrist::HsaLabel {
                specimen: rec.specimens[i].clone(),
                damage: rec.damages[i].clone(),
                repairs: rec.repairs[i].clone(),
            })
            .collect(),
        t_s: rec.t_s.clone(),
        t_base_platform: rec.t_base_platform_measured.clone(),
        servo_rad: rec.servo_measured_rad.clone(),
        base_wrench: rec.base_wrench_measured.clone(),
    }
}

pub fn record(args: WristRecordArgs) -> Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds {}: must be a positive duration", args.seconds);
    }
    let wrist = wrist_spec(&args.wrist)?;
    let summary: Vec<String> = wrist
        .hsas
        .iter()
        .enumerate()
        .map(|(i, h)| {
            let mut s = format!("{i}: [{}]", h.damage);
            if !h.repairs.is_empty() {
                s.push_str(&format!(" repaired [{}]", repairs_text(&h.repairs)));
            }
            s
        })
        .collect();
    let mut spec = WristRecordSpec::new(wrist, args.seconds, args.seed);
    spec.arm_tilt_max_rad = args.arm_tilt_rad;
    if args.no_loads {
        spec.loads = HandLoadConfig::none();
    }
    if args.no_noise {
        spec.sensors = WristSensorConfig::none();
    }
    let progress = CliProgress::new();
    let rows = (args.seconds * spec.sample_hz).round() as u64;
    Progress::start(&progress, "wrist recording", rows);
    let started = std::time::Instant::now();
    let rec =
        record_wrist_with_progress(&spec, &progress).context("simulating the wrist recording")?;
    Progress::finish(&progress);
    let elapsed = started.elapsed().as_secs_f64();
    leap_data::wrist::write_wrist_csv(&args.out, &[to_segment(&rec)])
        .with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(truth) = &args.truth {
        crate::io::write_json(truth, &rec)
            .with_context(|| format!("writing {}", truth.display()))?;
    }
    println!(
        "recorded {:.1} s of the wrist \"{}\" ({}) -> {} ({} rows; {:.1} s to simulate, {:.2} Newton iterations per sample, {} samples with a reduced hand load, {} with servos held)",
        args.seconds,
        rec.mechanism_name,
        summary.join("; "),
        args.out.display(),
        rec.len(),
        elapsed,
        rec.newton_iterations as f64 / rec.len().max(1) as f64,
        rec.load_reductions,
        rec.servo_holds
    );
    Ok(())
}

pub fn rom(args: WristRomArgs) -> Result<()> {
    check_reference_flags(&args)?;
    let wrist = wrist_spec(&args.wrist)?;
    let report = range_of_motion(&wrist).context("simulating the range of motion")?;
    let names = ["X", "Y", "Z", "roll", "pitch", "yaw"];
    let units = ["mm", "mm", "mm", "rad", "rad", "rad"];
    let scale = [1e3, 1e3, 1e3, 1.0, 1.0, 1.0];
    let (p, r, s) = (
        report.paper.as_array(),
        report.rigid.as_array(),
        report.simulated.as_array(),
    );
    println!(
        "range of motion of \"{}\" (stroke, end to end)",
        wrist.mechanism.name()
    );
    println!(
        "{:<6} {:>10} {:>12} {:>12} {:>10}  unit",
        "axis", "paper", "rigid IK", "simulated", "sim/paper"
    );
    for k in 0..6 {
        let limited = match report.statics_limited[k] {
            [false, false] => "",
            [true, false] => "  (+ end: the wrist folds before the IK's servo angles)",
            [false, true] => "  (- end: the wrist folds before the IK's servo angles)",
            [true, true] => "  (both ends: the wrist folds before the IK's servo angles)",
        };
        println!(
            "{:<6} {:>10.3} {:>12.3} {:>12.3} {:>10.2}  {}{limited}",
            names[k],
            p[k] * scale[k],
            r[k] * scale[k],
            s[k] * scale[k],
            report.simulated_over_paper[k],
            units[k]
        );
    }
    let coverage = if args.coverage_seconds > 0.0 {
        if !args.coverage_seconds.is_finite() {
            bail!(
                "--coverage-seconds {}: must be a duration",
                args.coverage_seconds
            );
        }
        let c = input_coverage(&wrist, args.coverage_seconds, args.seed)
            .context("simulating the coverage recordings")?;
        println!(
            "per-HSA inputs of {:.0} s of wrist data inside the single-HSA campaign's {:.1}-{:.1}% range \
             ({:.0} s of intact counter-clockwise HSAs): length, lateral, tilt, twist; all four",
            c.wrist_seconds,
            c.quantile * 100.0,
            100.0 - c.quantile * 100.0,
            c.reference_seconds
        );
        for (label, list) in [
            ("raw twist", &c.per_actuator_raw),
            ("handed twist", &c.per_actuator_handed),
        ] {
            println!("  {label}:");
            for (i, a) in list.iter().enumerate() {
                println!(
                    "    HSA {i}: {:>5.1}% {:>5.1}% {:>5.1}% {:>5.1}%; all {:>5.1}%",
                    a.per_feature[0] * 100.0,
                    a.per_feature[1] * 100.0,
                    a.per_feature[2] * 100.0,
                    a.per_feature[3] * 100.0,
                    a.all * 100.0
                );
            }
        }
        Some(c)
    } else {
        None
    };
    let reference_check = wrist_reference_check(&wrist, &args)?;
    let load_ramp = wrist_load_ramp(&wrist, &args)?;
    if let Some(path) = &args.json {
        let value = serde_json::json!({
            "mechanism": wrist.mechanism.name(),
            "range_of_motion": report,
            "coverage": coverage,
            "reference_check": reference_check,
            "load_ramp": load_ramp,
        });
        crate::io::write_json(path, &value)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The reference check's flags, before any work is done.
fn check_reference_flags(args: &WristRomArgs) -> Result<()> {
    if !(args.reference_seconds.is_finite() && args.reference_seconds >= 0.0) {
        bail!(
            "--reference-seconds must be a finite number >= 0, got {}",
            args.reference_seconds
        );
    }
    if !(args.reference_pose_hz.is_finite()
        && args.reference_pose_hz > 0.0
        && args.reference_pose_hz <= 100.0)
    {
        bail!(
            "--reference-pose-hz must lie in (0, 100] (the recording's rate), got {}",
            args.reference_pose_hz
        );
    }
    if let Some(text) = &args.reference_load {
        wrench6(text, "--reference-load")?;
    }
    if args.reference_load_steps == 0 || args.reference_load_steps > leap_sim::wrist::MAX_RAMP_STEPS
    {
        bail!(
            "--reference-load-steps must be 1 to {}, got {}",
            leap_sim::wrist::MAX_RAMP_STEPS,
            args.reference_load_steps
        );
    }
    Ok(())
}

/// `--reference-load`: the load brought onto both wrists in steps; printed
/// as a table.
fn wrist_load_ramp(
    wrist: &WristSpec,
    args: &WristRomArgs,
) -> Result<Option<leap_sim::wrist::LoadRamp>> {
    let Some(text) = &args.reference_load else {
        return Ok(None);
    };
    let cfg = leap_sim::wrist::LoadRampConfig {
        external: wrench6(text, "--reference-load")?,
        steps: args.reference_load_steps,
    };
    let model = leap_sim::wrist::WristModel::build(wrist).context("building the wrist")?;
    let progress = CliProgress::new();
    let r = leap_sim::wrist::load_ramp(&model, &cfg, &progress)
        .context("bringing the load onto both wrists")?;
    let e = &cfg.external;
    println!(
        "the load [{:.3} {:.3} {:.3} N, {:.4} {:.4} {:.4} N m] brought onto the unloaded wrist \
         (servos at 0) in {} steps, platform position [mm]:",
        e[0], e[1], e[2], e[3], e[4], e[5], cfg.steps
    );
    println!(
        "  {:>6}  {:>27}  {:>27}  {:>9}",
        "load", "production x y z", "reference x y z", "apart"
    );
    let xyz = |t: &Option<nalgebra::Isometry3<f64>>| match t {
        Some(t) => {
            let p = t.translation.vector * 1e3;
            format!("{:>8.3} {:>8.3} {:>9.3}", p.x, p.y, p.z)
        }
        None => format!("{:>27}", "folded"),
    };
    for s in &r.steps {
        let apart = match (s.position_difference_m, s.rotation_difference_rad) {
            (Some(dp), Some(dr)) => format!("{:.3} mm, {:.2} mrad", dp * 1e3, dr * 1e3),
            _ => "-".into(),
        };
        println!(
            "  {:>5.1}%  {}  {}  {}",
            s.fraction * 100.0,
            xyz(&s.production),
            xyz(&s.reference),
            apart
        );
    }
    println!(
        "  the production wrist stands to {:.1}% of the load, the reference wrist to {:.1}%",
        r.production_stands_to * 100.0,
        r.reference_stands_to * 100.0
    );
    for (who, f) in [
        ("production", &r.production_failure),
        ("reference", &r.reference_failure),
    ] {
        if let Some(f) = f {
            println!("  {who}: {f}");
        }
    }
    Ok(Some(r))
}

/// `--reference-seconds`: each HSA of the wrist against its nonlinear
/// reference at the poses a recording puts it through; printed as a table.
fn wrist_reference_check(
    wrist: &WristSpec,
    args: &WristRomArgs,
) -> Result<Option<leap_sim::wrist::WristReferenceCheck>> {
    check_reference_flags(args)?;
    if args.reference_seconds == 0.0 {
        return Ok(None);
    }
    let cfg = leap_sim::wrist::WristCheckConfig {
        seconds: args.reference_seconds,
        pose_hz: args.reference_pose_hz,
        seed: args.seed,
        per_pose: args.reference_per_pose,
    };
    let progress = CliProgress::new();
    let c = leap_sim::wrist::check_wrist(wrist, &cfg, &progress)
        .context("checking the wrist's HSAs against the nonlinear reference")?;
    let pct = |v: &[f64; 6]| {
        v.iter()
            .map(|e| format!("{:>7.1}%", e * 100.0))
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!(
        "production vs nonlinear reference at the wrist's poses, relative RMS error \
         [fx fy fz tx ty tz] ({:.0} s of recording at {} poses/s, seed {}):",
        c.seconds, c.pose_hz, c.seed
    );
    for r in &c.per_hsa {
        let damage = if r.damage.is_empty() {
            "intact".to_string()
        } else {
            r.damage.clone()
        };
        println!(
            "  {:<7} {:<14} {}  ({} poses, {} past buckling, {} without a reference)",
            r.case,
            damage,
            pct(&r.relative_rms_error),
            r.poses,
            r.poses_past_buckling,
            r.failed_poses.len()
        );
    }
    println!(
        "  pooled                 {}",
        pct(&c.pooled_relative_rms_error)
    );
    let f = |v: &[f64; 6]| {
        format!(
            "{:.3} {:.3} {:.3} N, {:.4} {:.4} {:.4} N m",
            v[0], v[1], v[2], v[3], v[4], v[5]
        )
    };
    println!(
        "  net wrench the reference HSAs leave on the platform at its recorded equilibrium, rms over {} poses: {} (the platform's load: {})",
        c.platform_poses,
        f(&c.platform_imbalance_rms),
        f(&c.platform_load_rms)
    );
    let pose = |t: &nalgebra::Isometry3<f64>| {
        let p = t.translation.vector * 1e3;
        let r = t.rotation.scaled_axis() * 1e3;
        format!(
            "x {:.3} y {:.3} z {:.3} mm, rotation [{:.2} {:.2} {:.2}] mrad",
            p.x, p.y, p.z, r.x, r.y, r.z
        )
    };
    println!("  the unloaded wrist at rest (servos at 0):");
    match &c.rest.production {
        Ok(t) => println!("    on the production twins:   {}", pose(t)),
        Err(e) => println!("    on the production twins:   no equilibrium ({e})"),
    }
    match &c.rest.reference {
        Ok(r) => println!(
            "    on the nonlinear references: {} ({} Newton iterations)",
            pose(&r.t_base_platform),
            r.iterations
        ),
        Err(e) => println!("    on the nonlinear references: no equilibrium ({e})"),
    }
    if let (Some(dp), Some(dr)) = (c.rest.position_difference_m, c.rest.rotation_difference_rad) {
        println!("    apart by {:.3} mm and {:.2} mrad", dp * 1e3, dr * 1e3);
    }
    Ok(Some(c))
}
