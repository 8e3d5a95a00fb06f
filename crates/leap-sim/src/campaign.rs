//! The paper's training campaign (table "Data Quantity for Training"), scaled,
//! and the runner that records it to a dataset folder.
//!
//! | condition        | minutes | HSAs |
//! |------------------|---------|------|
//! | no damage        | 112     | 32   |
//! | one cut          | 146     | 32   |
//! | two cuts         | 27      | 6    |
//! | one burn         | 41      | 9    |
//! | 2+ cuts / burns  | 45      | 10   |
//!
//! Minutes are multiplied by `scale` and split evenly over the condition's HSAs,
//! with at least [`MIN_SECONDS_PER_HSA`] per HSA.
//!
//! # Which HSAs (the rule)
//! * **One cut** (32): the paper's catalogue rows with a single vertical cut and
//!   no repair (26 HSAs, 22 distinct coordinates; the paper's text says 21), in
//!   catalogue order, then the distinct coordinates of those rows again in the
//!   same order, cyclically, until there are 32.
//! * **No damage** (32): the same 32 physical HSAs recorded before they were cut
//!   (the paper had 45 HSAs in all, so its 32 intact and 32 one-cut recordings
//!   must largely be the same actuators). Item `intact_07` and `one_cut_07` share
//!   one specimen, `hsa07`; the specimen name keeps them together when a
//!   validation split is made by specimen.
//! * **Two cuts** (6): the catalogue's two-cut rows (HSA 28: HC A0, HC A1), then
//!   seeded draws of two distinct vertical cuts.
//! * **One burn** (9): catalogue HSAs 37-45, which under leap-hsa's burn-zone
//!   mapping are exactly the 9 burn coordinates B A0 .. B C2.
//! * **2+ cuts / burns** (10): the catalogue's other multi-damage rows without
//!   repair (HSAs 1, 4, 7, 22), then seeded draws of 2 or 3 damages with at
//!   least one burn, the rest from vertical cuts and burns.
//! * **Held out** (not in the table): the repaired HSAs 13, 20, 23, 35, every cut
//!   of the row glued, each as long as a one-cut HSA. Role
//!   [`Role::HeldOut`], written under `held_out/`, never under `train/`, so
//!   `leap train --data DIR/train` cannot see them.
//!
//! Every HSA other than the intact/one-cut pairs is its own seeded specimen.
//! All HSAs are counter-clockwise, as the paper's HSA design section states.
//! Specimen and recording seeds derive from the campaign seed, so a plan and its
//! data are reproducible, and each item's numbers do not depend on how many
//! threads record the campaign.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use leap_data::{create_writer, write_atomic, Format, Segment};
use leap_hsa::{
    embedded_catalogue, CatalogueEntry, DamageCoordinate, DamageKind, DamageState, Handedness,
    HsaSpec, Specimen,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::motion::MotionConfig;
use crate::record::{derive_seed, record_segment_with_progress, record_with_progress, RecordSpec};
use crate::sensors::SensorConfig;
use leap_method::{NoProgress, Progress};

/// No HSA gets less data than this, however small the scale.
pub const MIN_SECONDS_PER_HSA: f64 = 5.0;
/// Version of the manifest format.
pub const MANIFEST_VERSION: u32 = 1;
/// Subfolder of the training data.
pub const TRAIN_DIR: &str = "train";
/// Subfolder of the held-out (repaired) HSAs.
pub const HELD_OUT_DIR: &str = "held_out";

/// What a recording is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Role {
    /// Part of the training set.
    Train,
    /// Kept out of training on purpose (repaired HSAs), for out-of-distribution
    /// evaluation.
    HeldOut,
}

/// The rows of the paper's table, plus the held-out repaired HSAs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Condition {
    NoDamage,
    OneCut,
    TwoCuts,
    OneBurn,
    MultipleCutsBurns,
    Repaired,
}

impl Condition {
    /// Prefix of item names.
    pub fn slug(self) -> &'static str {
        match self {
            Condition::NoDamage => "intact",
            Condition::OneCut => "one_cut",
            Condition::TwoCuts => "two_cuts",
            Condition::OneBurn => "one_burn",
            Condition::MultipleCutsBurns => "multi",
            Condition::Repaired => "repaired",
        }
    }
}

/// The paper's table: condition, minutes, HSAs.
pub const TRAINING_TABLE: [(Condition, f64, usize); 5] = [
    (Condition::NoDamage, 112.0, 32),
    (Condition::OneCut, 146.0, 32),
    (Condition::TwoCuts, 27.0, 6),
    (Condition::OneBurn, 41.0, 9),
    (Condition::MultipleCutsBurns, 45.0, 10),
];

/// The paper's repaired HSAs (catalogue numbers).
pub const REPAIRED_CATALOGUE_HSAS: [u32; 4] = [13, 20, 23, 35];

/// One HSA recording of the campaign.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignItem {
    /// Unique name, also the file stem (e.g. `one_cut_07`).
    pub name: String,
    /// The physical HSA (the `specimen` column): shared by an intact and a cut
    /// recording of the same actuator.
    pub specimen_name: String,
    pub spec: HsaSpec,
    pub seconds: f64,
    /// Seed of this recording's motion and sensor noise.
    pub seed: u64,
    pub role: Role,
    pub condition: Condition,
    /// The paper's catalogue row this HSA follows, if any.
    pub catalogue_hsa: Option<u32>,
}

/// A campaign: its items and the settings of every recording.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignPlan {
    pub items: Vec<CampaignItem>,
    pub scale: f64,
    pub seed: u64,
    pub sensors: SensorConfig,
    pub motion: MotionConfig,
    pub sample_hz: f64,
    pub output_hz: f64,
}

impl CampaignItem {
    /// The recording this item makes under `plan`'s settings.
    pub fn record_spec(&self, plan: &CampaignPlan) -> RecordSpec {
        RecordSpec {
            hsa: self.spec.clone(),
            specimen_name: self.specimen_name.clone(),
            seconds: self.seconds,
            seed: self.seed,
            sample_hz: plan.sample_hz,
            output_hz: plan.output_hz,
            sensors: plan.sensors.clone(),
            motion: plan.motion.clone(),
        }
    }

    /// Path of the item's file relative to the campaign folder.
    pub fn relative_path(&self, format: Format) -> PathBuf {
        let dir = match self.role {
            Role::Train => TRAIN_DIR,
            Role::HeldOut => HELD_OUT_DIR,
        };
        PathBuf::from(dir).join(format!("{}.{}", self.name, extension(format)))
    }
}

/// File extension of a dataset format.
pub fn extension(format: Format) -> &'static str {
    match format {
        Format::Csv => "csv",
        Format::Binary => "leapbin",
    }
}

fn vc(strut: leap_hsa::Strut, level: u8) -> DamageCoordinate {
    DamageCoordinate {
        kind: DamageKind::VerticalCut,
        strut,
        level,
    }
}

/// Handedness of every HSA of the campaign: the paper's HSA design section says
/// all its HSAs are counter-clockwise (its wrist appendix says clockwise). A
/// model trained on this campaign knows only HSAs of this handedness, so a
/// mechanism it serves must use it too.
pub const CAMPAIGN_HANDEDNESS: Handedness = Handedness::CounterClockwise;

fn spec_of(specimen: Specimen, damage: DamageState, repairs: Vec<DamageCoordinate>) -> HsaSpec {
    HsaSpec {
        specimen,
        damage,
        repairs,
        handedness: CAMPAIGN_HANDEDNESS,
    }
}

/// Distinct coordinates drawn uniformly from `pool`, `k` of them.
fn draw_distinct(
    rng: &mut ChaCha8Rng,
    pool: &[DamageCoordinate],
    k: usize,
    already: &mut Vec<DamageCoordinate>,
) {
    while already.len() < k {
        let c = pool[rng.random_range(0..pool.len())];
        if !already.contains(&c) {
            already.push(c);
        }
    }
}

/// The paper's training campaign with minutes scaled by `scale` (see the module
/// doc for the rule). A `scale` that is not finite and positive gives a plan that
/// [`CampaignPlan::validate`] (and so every runner) rejects.
pub fn campaign_plan(scale: f64, seed: u64) -> CampaignPlan {
    campaign_plan_from(&embedded_catalogue(), scale, seed)
}

/// [`campaign_plan`] from another HSA catalogue (a lab's own table, loaded with
/// [`leap_hsa::load_catalogue`]); conditions the table does not fill are drawn
/// as for the paper's.
pub fn campaign_plan_from(catalogue: &[CatalogueEntry], scale: f64, seed: u64) -> CampaignPlan {
    let per_hsa = |minutes: f64, hsas: usize| {
        let s = minutes * 60.0 * scale / hsas as f64;
        if s.is_finite() {
            // Whole hundredths of a second: an exact number of 100 Hz rows.
            ((s.max(MIN_SECONDS_PER_HSA)) * 100.0).round() / 100.0
        } else {
            s
        }
    };
    let seconds_of = |c: Condition| {
        let (_, m, n) = TRAINING_TABLE
            .iter()
            .find(|(cc, _, _)| *cc == c)
            .copied()
            .unwrap_or((c, 146.0, 32));
        per_hsa(m, n)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, 0xD4A9));
    let specimen_seed = |physical: u64| Specimen::Seeded(derive_seed(seed ^ 0x5EED_5EED, physical));
    let mut items: Vec<CampaignItem> = Vec::new();
    let push = |items: &mut Vec<CampaignItem>,
                name: String,
                specimen_name: String,
                spec: HsaSpec,
                condition: Condition,
                role: Role,
                catalogue_hsa: Option<u32>| {
        let index = items.len() as u64;
        items.push(CampaignItem {
            name,
            specimen_name,
            spec,
            seconds: seconds_of(condition),
            seed: derive_seed(seed, 1000 + index),
            role,
            condition,
            catalogue_hsa,
        });
    };

    // One cut: catalogue single vertical cuts, then their coordinates cyclically.
    let single_vc: Vec<(u32, DamageCoordinate)> = catalogue
        .iter()
        .filter(|e| !e.repaired && e.damages.len() == 1)
        .filter_map(|e| {
            let c = e.damages.coordinates()[0];
            (c.kind == DamageKind::VerticalCut).then_some((e.hsa, c))
        })
        .collect();
    let mut distinct: Vec<DamageCoordinate> = Vec::new();
    for (_, c) in &single_vc {
        if !distinct.contains(c) {
            distinct.push(*c);
        }
    }
    let one_cut_count = TRAINING_TABLE[1].2;
    let mut one_cut: Vec<(Option<u32>, DamageCoordinate)> = single_vc
        .iter()
        .take(one_cut_count)
        .map(|(h, c)| (Some(*h), *c))
        .collect();
    let mut k = 0;
    while one_cut.len() < one_cut_count {
        let c = if distinct.is_empty() {
            vc(leap_hsa::Strut::ALL[k % 3], (k / 3 % 8) as u8)
        } else {
            distinct[k % distinct.len()]
        };
        one_cut.push((None, c));
        k += 1;
    }
    // No damage: the same physical HSAs before the cut.
    for (i, (hsa, _)) in one_cut.iter().enumerate() {
        push(
            &mut items,
            format!("{}_{:02}", Condition::NoDamage.slug(), i + 1),
            format!("hsa{:02}", i + 1),
            spec_of(specimen_seed(i as u64 + 1), DamageState::intact(), vec![]),
            Condition::NoDamage,
            Role::Train,
            *hsa,
        );
    }
    for (i, (hsa, c)) in one_cut.iter().enumerate() {
        let damage = DamageState::from_coordinates([*c]).unwrap_or_default_intact();
        push(
            &mut items,
            format!("{}_{:02}", Condition::OneCut.slug(), i + 1),
            format!("hsa{:02}", i + 1),
            spec_of(specimen_seed(i as u64 + 1), damage, vec![]),
            Condition::OneCut,
            Role::Train,
            *hsa,
        );
    }
    let mut physical = one_cut_count as u64;

    // Two cuts.
    let verticals = DamageCoordinate::vertical_cuts();
    let mut two: Vec<(Option<u32>, DamageState)> = catalogue
        .iter()
        .filter(|e| {
            !e.repaired && e.damages.len() == 2 && e.damages.iter().all(|c| c.kind.is_cut())
        })
        .map(|e| (Some(e.hsa), e.damages.clone()))
        .collect();
    two.truncate(TRAINING_TABLE[2].2);
    while two.len() < TRAINING_TABLE[2].2 {
        let mut cs = Vec::new();
        draw_distinct(&mut rng, &verticals, 2, &mut cs);
        two.push((
            None,
            DamageState::from_coordinates(cs).unwrap_or_default_intact(),
        ));
    }
    for (i, (hsa, d)) in two.into_iter().enumerate() {
        physical += 1;
        push(
            &mut items,
            format!("{}_{:02}", Condition::TwoCuts.slug(), i + 1),
            format!("hsa{physical:02}"),
            spec_of(specimen_seed(physical), d, vec![]),
            Condition::TwoCuts,
            Role::Train,
            hsa,
        );
    }

    // One burn: catalogue HSAs 37-45 (the 9 burn coordinates).
    let mut burns: Vec<(Option<u32>, DamageState)> = catalogue
        .iter()
        .filter(|e| (37..=45).contains(&e.hsa) && !e.repaired)
        .map(|e| (Some(e.hsa), e.damages.clone()))
        .collect();
    let mut covered: Vec<DamageCoordinate> =
        burns.iter().flat_map(|(_, d)| d.iter().copied()).collect();
    for b in DamageCoordinate::burns() {
        if burns.len() >= TRAINING_TABLE[3].2 {
            break;
        }
        if !covered.contains(&b) {
            covered.push(b);
            burns.push((
                None,
                DamageState::from_coordinates([b]).unwrap_or_default_intact(),
            ));
        }
    }
    for (i, (hsa, d)) in burns.into_iter().enumerate() {
        physical += 1;
        push(
            &mut items,
            format!("{}_{:02}", Condition::OneBurn.slug(), i + 1),
            format!("hsa{physical:02}"),
            spec_of(specimen_seed(physical), d, vec![]),
            Condition::OneBurn,
            Role::Train,
            hsa,
        );
    }

    // 2+ cuts / burns.
    let mut multi: Vec<(Option<u32>, DamageState)> = catalogue
        .iter()
        .filter(|e| {
            !e.repaired
                && e.damages.len() >= 2
                && !(e.damages.len() == 2 && e.damages.iter().all(|c| c.kind.is_cut()))
        })
        .map(|e| (Some(e.hsa), e.damages.clone()))
        .collect();
    multi.truncate(TRAINING_TABLE[4].2);
    let burn_pool = DamageCoordinate::burns();
    let mut mixed_pool = verticals.clone();
    mixed_pool.extend(burn_pool.iter().copied());
    while multi.len() < TRAINING_TABLE[4].2 {
        let n = if rng.random::<bool>() { 2 } else { 3 };
        let mut cs = Vec::new();
        draw_distinct(&mut rng, &burn_pool, 1, &mut cs);
        draw_distinct(&mut rng, &mixed_pool, n, &mut cs);
        multi.push((
            None,
            DamageState::from_coordinates(cs).unwrap_or_default_intact(),
        ));
    }
    for (i, (hsa, d)) in multi.into_iter().enumerate() {
        physical += 1;
        push(
            &mut items,
            format!("{}_{:02}", Condition::MultipleCutsBurns.slug(), i + 1),
            format!("hsa{physical:02}"),
            spec_of(specimen_seed(physical), d, vec![]),
            Condition::MultipleCutsBurns,
            Role::Train,
            hsa,
        );
    }

    // Held out: the repaired HSAs, every cut glued.
    for e in catalogue.iter().filter(|e| e.repaired) {
        physical += 1;
        let repairs: Vec<DamageCoordinate> = e
            .damages
            .iter()
            .copied()
            .filter(|c| c.kind.is_cut())
            .collect();
        push(
            &mut items,
            format!("{}_{:02}", Condition::Repaired.slug(), e.hsa),
            format!("hsa{physical:02}-repaired"),
            spec_of(specimen_seed(physical), e.damages.clone(), repairs),
            Condition::Repaired,
            Role::HeldOut,
            Some(e.hsa),
        );
    }

    CampaignPlan {
        items,
        scale,
        seed,
        sensors: SensorConfig::default(),
        motion: MotionConfig::default(),
        sample_hz: crate::record::PAPER_SAMPLE_HZ,
        output_hz: crate::record::PAPER_OUTPUT_HZ,
    }
}

/// `DamageState::from_coordinates` on coordinates this module chose itself
/// (distinct, at most 3) cannot fail; fall back to intact rather than panic.
trait OrIntact {
    fn unwrap_or_default_intact(self) -> DamageState;
}
impl<E> OrIntact for Result<DamageState, E> {
    fn unwrap_or_default_intact(self) -> DamageState {
        self.unwrap_or_else(|_| DamageState::intact())
    }
}

impl CampaignPlan {
    /// Check the plan before any work: scale, names, and every recording.
    pub fn validate(&self) -> Result<(), SimError> {
        if !self.scale.is_finite() || self.scale <= 0.0 {
            return Err(SimError::InvalidSpec {
                what: "campaign".into(),
                message: format!("scale must be finite and > 0, got {}", self.scale),
            });
        }
        let mut names = std::collections::HashSet::new();
        for item in &self.items {
            if !names.insert(item.name.as_str()) {
                return Err(SimError::InvalidSpec {
                    what: "campaign".into(),
                    message: format!("item name \"{}\" appears twice", item.name),
                });
            }
            if item.name.is_empty()
                || !item
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            {
                return Err(SimError::InvalidSpec {
                    what: "campaign".into(),
                    message: format!(
                        "item name \"{}\" must be non-empty ASCII letters, digits, '_' or '-' (it is a file name)",
                        item.name
                    ),
                });
            }
            item.record_spec(self).validate()?;
        }
        Ok(())
    }

    /// Total output rows of the plan.
    pub fn total_rows(&self) -> u64 {
        self.items
            .iter()
            .map(|i| i.record_spec(self).output_rows())
            .sum()
    }

    /// Items of one role.
    pub fn items_with_role(&self, role: Role) -> impl Iterator<Item = &CampaignItem> {
        self.items.iter().filter(move |i| i.role == role)
    }
}

/// One file of a written campaign.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestItem {
    pub name: String,
    /// Relative to the campaign folder.
    pub file: String,
    pub specimen: String,
    /// The specimen's seed (`None` for the ideal specimen).
    pub specimen_seed: Option<u64>,
    /// The `damage` column (what the damage vector sees).
    pub damage: String,
    /// The damages as applied, repaired ones included.
    pub damage_applied: String,
    /// Glued links.
    pub repairs: Vec<String>,
    pub condition: Condition,
    pub role: Role,
    pub catalogue_hsa: Option<u32>,
    pub seconds: f64,
    pub rows: u64,
    /// Seed of the motion and sensor noise.
    pub seed: u64,
}

/// `manifest.json` of a campaign folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignManifest {
    pub version: u32,
    pub scale: f64,
    pub seed: u64,
    pub format: String,
    pub sample_hz: f64,
    pub output_hz: f64,
    pub train_dir: String,
    pub held_out_dir: String,
    pub sensors: SensorConfig,
    pub motion: MotionConfig,
    pub items: Vec<ManifestItem>,
}

impl CampaignManifest {
    /// Read a campaign's `manifest.json`.
    pub fn load(path: &Path) -> Result<CampaignManifest, SimError> {
        let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|e| SimError::InvalidSpec {
            what: path.display().to_string(),
            message: format!("not a campaign manifest: {e}"),
        })
    }
}

fn manifest_item(item: &CampaignItem, file: String, rows: u64) -> ManifestItem {
    ManifestItem {
        name: item.name.clone(),
        file,
        specimen: item.specimen_name.clone(),
        specimen_seed: match item.spec.specimen {
            Specimen::Seeded(s) => Some(s),
            Specimen::Ideal => None,
        },
        damage: item.spec.damage.without(&item.spec.repairs).to_string(),
        damage_applied: item.spec.damage.to_string(),
        repairs: item.spec.repairs.iter().map(|c| c.to_string()).collect(),
        condition: item.condition,
        role: item.role,
        catalogue_hsa: item.catalogue_hsa,
        seconds: item.seconds,
        rows,
        seed: item.seed,
    }
}

/// Record every item of `plan` into `out_dir` (`train/`, `held_out/`,
/// `manifest.json`), specimens in parallel, each streamed to its own file that
/// appears only when complete. On failure the files this run completed are
/// removed, no manifest is written, and the first failing item (in plan order)
/// is reported.
pub fn run_campaign(
    plan: &CampaignPlan,
    out_dir: &Path,
    format: Format,
    progress: &dyn Progress,
) -> Result<CampaignManifest, SimError> {
    plan.validate()?;
    for d in [TRAIN_DIR, HELD_OUT_DIR] {
        let p = out_dir.join(d);
        std::fs::create_dir_all(&p).map_err(|source| SimError::Io { path: p, source })?;
    }
    progress.start("campaign", plan.total_rows());
    let failed = AtomicBool::new(false);
    let results: Vec<Result<ManifestItem, SimError>> = plan
        .items
        .par_iter()
        .map(|item| {
            if failed.load(Ordering::Relaxed) {
                return Err(SimError::InvalidSpec {
                    what: item.name.clone(),
                    message: "skipped after an earlier failure".into(),
                });
            }
            let rel = item.relative_path(format);
            let path = out_dir.join(&rel);
            let run = || -> Result<ManifestItem, SimError> {
                let data_err = |source| SimError::Data {
                    what: format!("campaign item \"{}\"", item.name),
                    source: Box::new(source),
                };
                let mut sink = create_writer(&path, format).map_err(data_err)?;
                let stats = record_with_progress(&item.record_spec(plan), &mut *sink, progress)?;
                sink.finish().map_err(data_err)?;
                Ok(manifest_item(
                    item,
                    rel.to_string_lossy().replace('\\', "/"),
                    stats.rows,
                ))
            };
            let r = run();
            if r.is_err() {
                failed.store(true, Ordering::Relaxed);
            }
            r
        })
        .collect();
    progress.finish();
    if results.iter().any(|r| r.is_err()) {
        for r in results.iter().flatten() {
            let _ = std::fs::remove_file(out_dir.join(&r.file));
        }
        // Report the first real failure, not a skip it caused.
        let mut first_skip = None;
        for r in results {
            if let Err(e) = r {
                match &e {
                    SimError::InvalidSpec { message, .. }
                        if message == "skipped after an earlier failure" =>
                    {
                        first_skip.get_or_insert(e);
                    }
                    _ => return Err(e),
                }
            }
        }
        return Err(first_skip.unwrap_or_else(|| SimError::InvalidSpec {
            what: "campaign".into(),
            message: "failed".into(),
        }));
    }
    let items: Vec<ManifestItem> = results.into_iter().flatten().collect();
    let manifest = CampaignManifest {
        version: MANIFEST_VERSION,
        scale: plan.scale,
        seed: plan.seed,
        format: extension(format).to_string(),
        sample_hz: plan.sample_hz,
        output_hz: plan.output_hz,
        train_dir: TRAIN_DIR.into(),
        held_out_dir: HELD_OUT_DIR.into(),
        sensors: plan.sensors.clone(),
        motion: plan.motion.clone(),
        items,
    };
    let path = out_dir.join("manifest.json");
    let bytes = serde_json::to_vec_pretty(&manifest).map_err(|e| SimError::InvalidSpec {
        what: "campaign manifest".into(),
        message: e.to_string(),
    })?;
    write_atomic(&path, &bytes).map_err(|source| SimError::Data {
        what: "campaign manifest".into(),
        source: Box::new(source),
    })?;
    Ok(manifest)
}

/// Record every item of `plan` in memory, in parallel, in plan order (training
/// and held-out items alike; filter on `item.role`).
pub fn campaign_segments(plan: &CampaignPlan) -> Result<Vec<(CampaignItem, Segment)>, SimError> {
    campaign_segments_with_progress(plan, &NoProgress)
}

/// As [`campaign_segments`], reporting rows to `progress`.
pub fn campaign_segments_with_progress(
    plan: &CampaignPlan,
    progress: &dyn Progress,
) -> Result<Vec<(CampaignItem, Segment)>, SimError> {
    plan.validate()?;
    progress.start("campaign", plan.total_rows());
    let out = plan
        .items
        .par_iter()
        .map(|item| {
            record_segment_with_progress(&item.record_spec(plan), progress)
                .map(|s| (item.clone(), s))
        })
        .collect::<Result<Vec<_>, _>>();
    progress.finish();
    out
}
