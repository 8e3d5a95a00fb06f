//! The `leap` command tree (clap derive).
//!
//! Kept apart from the command bodies so that `--help` reads as the user manual:
//! every flag says what it means physically and what its default is.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// LEAP: damage-adaptive force/torque proprioception for Handed Shearing Auxetic actuators,
/// with an embedded HSA digital twin.
#[derive(Debug, Parser)]
#[command(name = "leap", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// The embedded HSA simulator: calibration, wrenches at given poses, recordings, campaigns.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Train the damage encoder and wrench predictor on recordings, build the latent ensemble.
    Train(TrainArgs),
    /// Fit the ensemble weights to an adaptation window of a (possibly damaged) HSA.
    Adapt(AdaptArgs),
    /// Predict wrenches for the poses of a file with an adapted ensemble.
    Predict(PredictArgs),
    /// Rank candidate damage states (which part of the lattice broke) from an adaptation window.
    Diagnose(DiagnoseArgs),
    /// Mean squared error of an adapted ensemble on a recording, per wrench component.
    Eval(EvalArgs),
    /// Replay a recording through online adaptation: weights tracked sample by sample,
    /// damage events detected, sensor faults held; CSV + JSON + a PNG of the error.
    Track(crate::cmd::track::TrackArgs),
    /// The paper's studies on the embedded simulator: single HSAs, the 6-DoF wrist, tracing.
    Demo(DemoArgs),
    /// Turn a ROS 2 bag (MCAP) into a dataset file: decode, time-align, resample.
    Import(ImportArgs),
    /// Write a dataset file (and optionally an adapted ensemble's predictions) as a ROS 2 bag.
    Export(ExportArgs),
    /// Run a live ROS 2 node: poses in, adapted wrench estimates out, adaptation on request.
    Ros2(Ros2Args),
    /// LEAP on a multi-HSA mechanism (the 6-DoF wrist): adapt, predict, eval with a mechanism file.
    #[command(subcommand)]
    Wrist(crate::cmd::wrist::WristCommand),
}

#[derive(Debug, Args)]
pub struct Ros2Args {
    /// Model bundle written by `leap train`.
    #[arg(long)]
    pub model: PathBuf,
    /// Initial ensemble weights (default: those in the config, else the ensemble mean). In
    /// wrist mode, a multi-actuator weights file as `leap wrist adapt` writes it.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Node configuration (TOML; see crates/leap-ros2/examples/node.toml, and wrist.toml for
    /// the 6-DoF wrist). Default: one HSA, pose from the tf pair hsa_base -> hsa_top.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The bag: a `.mcap` file or a rosbag2 directory holding one.
    pub bag: PathBuf,
    /// TOPICS.toml mapping topics / tf frames onto pose, wrench, servo and metadata.
    #[arg(long)]
    pub topics: PathBuf,
    /// Output dataset (.csv or .leapbin).
    #[arg(long)]
    pub out: PathBuf,
    /// Output format (default: from the extension of --out).
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// Also write the import report as JSON here.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

/// Bag formats `leap export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BagFormatArg {
    Mcap,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Bag format (ROS 2 MCAP storage, the rosbag2 default).
    #[arg(long, value_enum, default_value_t = BagFormatArg::Mcap)]
    pub format: BagFormatArg,
    /// Dataset file (.csv or .leapbin), e.g. from `leap sim record`.
    #[arg(long)]
    pub input: PathBuf,
    /// Output bag file.
    #[arg(long)]
    pub out: PathBuf,
    /// Model bundle: with --weights, predictions are exported on their own topic.
    #[arg(long, requires = "weights")]
    pub model: Option<PathBuf>,
    /// Ensemble weights written by `leap adapt`.
    #[arg(long, requires = "model")]
    pub weights: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Z spring constant and rest length of simulated specimens, beside the paper's figures.
    Characterize(CharacterizeArgs),
    /// Quasi-static wrench of one HSA at the poses of a file (no sensor noise unless --noise).
    Wrench(WrenchArgs),
    /// Record hand-like motions of one HSA with noisy sensors (360 Hz, written at 100 Hz).
    Record(RecordArgs),
    /// The paper's training campaign (table "Data Quantity for Training"), scaled.
    Campaign(CampaignArgs),
    /// Record the simulated 6-DoF soft wrist (teleoperation, hand loads, noisy camera,
    /// servo feedback and base F/T sensor at 100 Hz) into the wrist dataset CSV.
    WristRecord(crate::cmd::wrist_sim::WristRecordArgs),
    /// Range of motion of the simulated wrist beside the paper's table, and coverage of
    /// its per-HSA inputs by a single-HSA campaign.
    WristRom(crate::cmd::wrist_sim::WristRomArgs),
}

/// Which simulated HSA: its damages, repairs, manufacturing deviations and handedness.
#[derive(Debug, Args, Clone)]
pub struct HsaArgs {
    /// Damages in the order applied, paper notation, comma separated (e.g. "VC A1, HC B3");
    /// empty for an intact HSA.
    #[arg(long, default_value = "")]
    pub damage: String,
    /// Cut links glued back (must be among the damages), e.g. "VC A1".
    #[arg(long, default_value = "")]
    pub repair: String,
    /// Seed of the specimen's manufacturing deviations (each seed is one printed HSA).
    #[arg(long, default_value_t = 1, conflicts_with = "ideal")]
    pub specimen_seed: u64,
    /// The ideal specimen without manufacturing deviations.
    #[arg(long)]
    pub ideal: bool,
    /// Handedness of the lattice.
    #[arg(long, value_enum, default_value_t = HandednessArg::Ccw)]
    pub handedness: HandednessArg,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum HandednessArg {
    /// Clockwise.
    Cw,
    /// Counter-clockwise (the paper's HSAs).
    Ccw,
}

/// File format of a dataset; by default chosen from the extension (.csv or .leapbin).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    Csv,
    Bin,
}

#[derive(Debug, Args)]
pub struct CharacterizeArgs {
    /// Number of simulated specimens.
    #[arg(long, default_value_t = 5)]
    pub specimens: usize,
    /// Seed of the specimens' manufacturing deviations.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the characterization as JSON here (and a PNG plot beside it).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Seconds of recorded trajectory over which the production model is checked
    /// against the nonlinear reference (per HSA: intact, cut, burned, repaired);
    /// 0 skips the check.
    #[arg(long, default_value_t = 20.0)]
    pub reference_seconds: f64,
    /// Poses per second taken along that trajectory.
    #[arg(long, default_value_t = 2.5)]
    pub reference_pose_hz: f64,
    /// Seed of that trajectory (default: --seed; the checked HSAs stay those of --seed).
    #[arg(long)]
    pub reference_trajectory_seed: Option<u64>,
    /// Write every checked pose's reference and production wrench into the JSON
    /// (`reference_check.cases[].per_pose`).
    #[arg(long)]
    pub reference_per_pose: bool,
}

#[derive(Debug, Args)]
pub struct WrenchArgs {
    #[command(flatten)]
    pub hsa: HsaArgs,
    /// Poses in the dataset schema (wrench columns, if present, are ignored).
    #[arg(long)]
    pub input: PathBuf,
    /// Output in the dataset schema, with the simulated wrenches.
    #[arg(long)]
    pub out: PathBuf,
    /// Add the default force/torque sensor noise (seeded by --noise-seed).
    #[arg(long)]
    pub noise: bool,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0)]
    pub noise_seed: u64,
    /// Output format (default: from the extension of --out).
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
}

#[derive(Debug, Args)]
pub struct RecordArgs {
    #[command(flatten)]
    pub hsa: HsaArgs,
    /// Length of the recording in seconds.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// Seed of the motion and of the sensor noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Specimen name written in the `specimen` column (default: from the specimen seed).
    #[arg(long)]
    pub name: Option<String>,
    /// Output file (.csv or .leapbin).
    #[arg(long)]
    pub out: PathBuf,
    /// Output format (default: from the extension of --out).
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// Damage events during the recording, e.g. "30s: cut VC A1; 75s: burn B C2; 140s:
    /// repair VC A1", or a TOML file ([[event]] t_s, action, coordinate). The list is
    /// written beside the output as <out>.events.json.
    #[arg(long)]
    pub events: Option<String>,
}

#[derive(Debug, Args)]
pub struct CampaignArgs {
    /// Fraction of the paper's data quantities (1.0 = 371 minutes; "paper" also accepted).
    #[arg(long, default_value = "0.05")]
    pub scale: String,
    /// Seed of specimens, damages and motions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory (one file per HSA and damage state, plus manifest.json).
    #[arg(long)]
    pub out: PathBuf,
    /// File format of the recordings.
    #[arg(long, value_enum, default_value_t = FormatArg::Bin)]
    pub format: FormatArg,
    /// HSA catalogue to follow instead of the paper's embedded table: measurements.json, a
    /// file with its `rows`, or a bare array of rows (hsa, damages in printed numbering,
    /// repaired).
    #[arg(long)]
    pub catalogue: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset files or directories (the dataset schema; .csv or .leapbin).
    #[arg(long, required = true, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Output model bundle directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Training epochs (default: leap-method's).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seed of initialisation, batching, validation split and ensemble sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Mini-batch size (default: leap-method's).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Learning rate (default: leap-method's).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Hidden width of the wrench predictor (default: leap-method's).
    #[arg(long)]
    pub hidden: Option<usize>,
    /// Number of ensemble members (k-means centroids).
    #[arg(long, default_value_t = 30)]
    pub ensemble_k: usize,
    /// Number of sampled damage vectors clustered into the ensemble (default: leap-method's).
    #[arg(long)]
    pub ensemble_samples: Option<usize>,
}

#[derive(Debug, Args)]
pub struct AdaptArgs {
    /// Model bundle directory written by `leap train`.
    #[arg(long)]
    pub model: PathBuf,
    /// Adaptation window: poses and reference wrenches of the HSA to adapt to.
    #[arg(long)]
    pub window: PathBuf,
    /// Output ensemble weights (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Use only the first this many seconds of the window.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// The weights in use (a file written by `leap adapt`): the new weights replace them
    /// only where they do better on held-out time of the window. Default: the uniform
    /// ensemble (the model's prediction before any adaptation).
    #[arg(long)]
    pub previous: Option<PathBuf>,
    /// Write the new weights even when the window is refused (too short, too little
    /// motion, outside the training poses); the verdict stays in the file.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Args)]
pub struct DiagnoseArgs {
    /// Model bundle directory written by `leap train`.
    #[arg(long)]
    pub model: PathBuf,
    /// Adaptation window: poses and reference wrenches of the damaged HSA.
    #[arg(long)]
    pub window: PathBuf,
    /// Use only the first this many seconds of the window.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// Number of candidate damage states printed (and written to --json).
    #[arg(long, default_value_t = 10)]
    pub top: usize,
    /// Also write the ranking as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// States of each size extended by one more damage in the beam search.
    #[arg(long, default_value_t = 4)]
    pub beam: usize,
    /// Largest number of damages searched (default: the model's damage scheme's).
    #[arg(long)]
    pub max_damages: Option<usize>,
    /// The window is thinned to at most this many evenly spaced samples.
    #[arg(long, default_value_t = 600)]
    pub max_samples: usize,
    /// Per-component nuisance fitted before scoring: a sensor offset (default), none, or
    /// offset and gain.
    #[arg(long, value_enum, default_value_t = NuisanceArg::Offset)]
    pub nuisance: NuisanceArg,
    /// Do not score the intact state.
    #[arg(long)]
    pub no_intact: bool,
}

/// Nuisance of `leap diagnose` (leap_method::Nuisance).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum NuisanceArg {
    None,
    Offset,
    Affine,
}

#[derive(Debug, Args)]
pub struct PredictArgs {
    #[arg(long)]
    pub model: PathBuf,
    /// Ensemble weights written by `leap adapt`.
    #[arg(long)]
    pub weights: PathBuf,
    /// Poses in the dataset schema (wrench columns, if present, are replaced).
    #[arg(long)]
    pub input: PathBuf,
    /// Output in the dataset schema with predicted wrenches.
    #[arg(long)]
    pub out: PathBuf,
    /// Output format (default: from the extension of --out).
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    #[arg(long)]
    pub model: PathBuf,
    #[arg(long)]
    pub weights: PathBuf,
    /// Recording with reference wrenches.
    #[arg(long)]
    pub data: PathBuf,
    /// Also write the result as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Which part of the demo runs (the LEAP model is trained once for all of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DemoPart {
    /// The single-HSA study, the wrist study, the tracing task and online adaptation.
    All,
    /// The single-HSA study (cuts, repairs, sequences, baselines).
    Single,
    /// The 6-DoF wrist: five-configuration study, payload adaptation, range of motion.
    Wrist,
    /// The tracing task with the wrist.
    Tracing,
    /// Online adaptation: damage mid-stream, detection delay, false alarms, recovery.
    Online,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Which part to run.
    #[arg(value_enum, default_value_t = DemoPart::All)]
    pub part: DemoPart,
    /// Report folder.
    #[arg(long, default_value = "leap-report")]
    pub out: PathBuf,
    /// Fraction of the paper's training data quantities, or "paper" for all of it.
    #[arg(long)]
    pub scale: Option<String>,
    /// Seed of everything (campaign, training, test specimens, motions).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A tiny run (seconds) that exercises every step; numbers are not meaningful.
    #[arg(long)]
    pub quick: bool,
    /// Training epochs (default: chosen with the scale).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Wrist study: also measure why the error matrix looks as it does (twin separation of
    /// the configurations, sensor-noise floors, fits with the true poses; about as long
    /// again as the wrist study; see docs/wrist-leap.md).
    #[arg(long)]
    pub wrist_diagnostics: bool,
    /// Use this trained model bundle (from `leap train` or `--save-model`) instead of
    /// training one: the fast loop for studying the adaptation. The campaign is not
    /// recorded, so the MLP-without-latent baseline is left out. The model should come
    /// from the same --scale and --seed (its campaign's specimens are kept out of the
    /// protocol by the plan, not by the bundle).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Also write the model trained by this run as a bundle here (for `--model`).
    #[arg(long)]
    pub save_model: Option<PathBuf>,
    /// Single-HSA part: evaluate only the cases whose specimen name contains one of these
    /// (comma-separated, e.g. `vc-VCA3-s2,hc-`); specimens and seeds stay those of the full
    /// protocol. The diagnosis part is skipped.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
}

/// `--scale 0.05` or `--scale paper` (= 1.0).
pub fn parse_scale(s: &str) -> anyhow::Result<f64> {
    if s.eq_ignore_ascii_case("paper") {
        return Ok(1.0);
    }
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| anyhow::anyhow!("--scale {s:?}: expected a positive number or \"paper\""))?;
    if !(v.is_finite() && v > 0.0 && v <= 10.0) {
        anyhow::bail!("--scale {s:?}: must be in (0, 10]");
    }
    Ok(v)
}
