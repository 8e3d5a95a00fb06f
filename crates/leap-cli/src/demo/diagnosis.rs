//! The demo's damage-diagnosis section: can the trained model tell which part of
//! the lattice broke, from one adaptation window alone?
//!
//! For every single damage coordinate (all 54, or a handful with `--quick`) one
//! fresh specimen (seed disjoint from the campaign's) is cut, burned or split and
//! recorded for the demo's adaptation-window length; `leap_method::diagnose` ranks
//! the candidate damage states against that window. Scored: the rank of the true
//! state (top-1, top-3), and whether the most probable coordinate (highest marginal
//! posterior) has the right kind, strut and height. Coordinate names are parsed
//! with leap-hsa here; leap-method only sees indices and names.
//!
//! Mistakes are classified to show the degeneracies: another strut at the same
//! kind and height (the three struts are the same lattice rotated by 120 degrees,
//! so only the direction of the bending torques tells them apart), another height
//! of the same strut (a cut strut is about as soft wherever it is cut), or another
//! kind. A PNG shows, for a few cases, the likelihood of every single coordinate
//! over the strut x height grids.

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Context, Result};
use leap_hsa::{DamageCoordinate, DamageKind, DamageState, Handedness, HsaSpec, Specimen};
use leap_method::{diagnose, DiagnoseConfig, Diagnosis, LeapModel, Window};
use leap_sim::RecordSpec;
use plotters::prelude::*;
use plotters::style::FontStyle;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use super::protocol::mix_seed;
use super::DemoSettings;
use crate::progress::CliProgress;

/// One evaluated coordinate.
#[derive(Clone, Debug, Serialize)]
pub struct CoordinateResult {
    /// The damage applied (paper notation).
    pub coordinate: String,
    pub specimen_seed: u64,
    /// 1-based rank of the true state among the scored states (None: not scored).
    pub rank: Option<usize>,
    /// Posterior of the true state.
    pub posterior_true: f64,
    /// The three most probable states and their posteriors.
    pub top: Vec<(String, f64)>,
    /// The coordinate with the highest marginal posterior.
    pub predicted_coordinate: String,
    pub kind_correct: bool,
    pub strut_correct: bool,
    pub height_correct: bool,
    /// How the top state differs from the truth: "correct", "other_strut",
    /// "other_height", "other_strut_and_height", "other_kind", "intact", "multiple".
    pub mistake: String,
    /// Log-likelihood of the best other single coordinate minus the true one's
    /// (> 0: the window prefers the wrong single).
    pub best_other_single_gap: f64,
    pub best_other_single: String,
    pub effective_samples: [f64; 6],
    /// Wall time of this diagnosis (the only field that differs between runs).
    pub timings: leap_method::diagnose::DiagnoseTimings,
}

/// `report.json`'s `diagnosis`.
#[derive(Clone, Debug, Serialize)]
pub struct DiagnosisReport {
    pub cases: usize,
    pub top1_accuracy: f64,
    pub top3_accuracy: f64,
    pub kind_accuracy: f64,
    pub strut_accuracy: f64,
    /// Same kind and same height (cuts) or zone (burns).
    pub height_accuracy: f64,
    /// Per kind ("vertical cut", ...): top-1 accuracy.
    pub top1_accuracy_by_kind: std::collections::BTreeMap<String, f64>,
    /// Count of each kind of mistake of the top state.
    pub mistakes: std::collections::BTreeMap<String, usize>,
    pub window_s: f64,
    pub config: DiagnoseConfig,
    /// Median and max wall time of one diagnosis (`diagnose_median_s`, `diagnose_max_s`).
    pub timings: std::collections::BTreeMap<String, f64>,
    pub scored_states_per_case: usize,
    pub per_coordinate: Vec<CoordinateResult>,
    pub how_to_read: String,
}

/// The coordinates evaluated: all of them, or two of each kind for `--quick`.
fn coordinates(s: &DemoSettings) -> Vec<DamageCoordinate> {
    if s.quick {
        ["VC A1", "VC C6", "HC B3", "HC A5", "B A0", "B C2"]
            .iter()
            .filter_map(|n| n.parse().ok())
            .collect()
    } else {
        DamageCoordinate::all()
    }
}

fn classify(truth: &DamageCoordinate, top: &[DamageCoordinate]) -> &'static str {
    match top {
        [] => "intact",
        [c] if c == truth => "correct",
        [c] if c.kind != truth.kind => "other_kind",
        [c] if c.strut != truth.strut && c.level == truth.level => "other_strut",
        [c] if c.strut == truth.strut => "other_height",
        [_] => "other_strut_and_height",
        _ => "multiple",
    }
}

/// Records the windows, diagnoses each, writes the PNG; returns the report section
/// and the plot file names.
pub fn run(
    model: &LeapModel,
    s: &DemoSettings,
    campaign_seeds: &[u64],
    progress: &CliProgress,
    out_dir: &Path,
) -> Result<(DiagnosisReport, Vec<String>)> {
    let coords = coordinates(s);
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(s.seed, 0xD1A6_2051));
    let mut seeds = Vec::new();
    while seeds.len() < coords.len() {
        let v: u64 = rng.random();
        if !campaign_seeds.contains(&v) && !seeds.contains(&v) {
            seeds.push(v);
        }
    }
    let specs: Vec<RecordSpec> = coords
        .iter()
        .zip(&seeds)
        .enumerate()
        .map(|(i, (c, &seed))| {
            let hsa = HsaSpec {
                specimen: Specimen::Seeded(seed),
                damage: DamageState::from_coordinates([*c]).expect("one coordinate"),
                repairs: vec![],
                handedness: Handedness::CounterClockwise,
            };
            RecordSpec::new(
                hsa,
                format!("demo-diagnosis-{}", c.to_string().replace(' ', "")),
                s.window_s,
                mix_seed(s.seed, 0xD1A6_0000 + i as u64),
            )
        })
        .collect();
    progress.start_phase("diagnosis recordings", specs.len() as u64);
    let windows: Vec<leap_data::Segment> = specs
        .par_iter()
        .map(|sp| {
            let seg = leap_sim::record_segment(sp)
                .with_context(|| format!("recording {} [{}]", sp.specimen_name, sp.hsa.damage));
            progress.advance(1);
            seg
        })
        .collect::<Result<_>>()?;
    progress.finish_phase();

    let names = &model.scheme().coordinate_names;
    let parse = |i: usize| -> Result<DamageCoordinate> {
        names[i]
            .parse::<DamageCoordinate>()
            .map_err(|e| anyhow!("model coordinate {:?}: {e}", names[i]))
    };
    let cfg = DiagnoseConfig::default();
    let mut results = Vec::new();
    let mut diagnoses: Vec<(DamageCoordinate, Diagnosis)> = Vec::new();
    progress.start_phase("diagnosis", coords.len() as u64);
    for ((c, seg), &seed) in coords.iter().zip(&windows).zip(&seeds) {
        let w = Window {
            poses: &seg.poses,
            extra: seg.servo_rad.as_deref(),
            wrenches: &seg.wrenches,
        };
        let d = diagnose(model, &w, &cfg).with_context(|| format!("diagnosing [{c}]"))?;
        let truth_idx = c.index();
        anyhow::ensure!(
            names.get(truth_idx).map(String::as_str) == Some(c.to_string().as_str()),
            "the model's damage scheme does not name coordinate {truth_idx} {c}"
        );
        let rank = d.rank_of(&[truth_idx]);
        let pred_idx = d.most_likely_coordinate().unwrap_or(truth_idx);
        let pred = parse(pred_idx)?;
        let top_state: Vec<DamageCoordinate> = d.ranking[0]
            .coordinates
            .iter()
            .map(|&i| parse(i))
            .collect::<Result<_>>()?;
        let (gap, other) = d
            .single_log_likelihood
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != truth_idx)
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, v)| (v - d.single_log_likelihood[truth_idx], names[i].clone()))
            .unwrap_or((f64::NAN, String::new()));
        results.push(CoordinateResult {
            coordinate: c.to_string(),
            specimen_seed: seed,
            rank: rank.map(|r| r + 1),
            posterior_true: rank.map(|r| d.ranking[r].posterior).unwrap_or(0.0),
            top: d
                .ranking
                .iter()
                .take(3)
                .map(|k| {
                    let l = if k.label.is_empty() {
                        "intact"
                    } else {
                        &k.label
                    };
                    (l.to_string(), k.posterior)
                })
                .collect(),
            predicted_coordinate: pred.to_string(),
            kind_correct: pred.kind == c.kind,
            strut_correct: pred.strut == c.strut,
            height_correct: pred.kind == c.kind && pred.level == c.level,
            mistake: classify(c, &top_state).to_string(),
            best_other_single_gap: gap,
            best_other_single: other,
            effective_samples: d.effective_samples,
            timings: d.timings.clone(),
        });
        diagnoses.push((*c, d));
        progress.advance(1);
    }
    progress.finish_phase();

    let n = results.len().max(1) as f64;
    let frac =
        |f: &dyn Fn(&CoordinateResult) -> bool| results.iter().filter(|r| f(r)).count() as f64 / n;
    let mut by_kind = std::collections::BTreeMap::new();
    for k in DamageKind::ALL {
        let of: Vec<&CoordinateResult> = coords
            .iter()
            .zip(&results)
            .filter(|(c, _)| c.kind == k)
            .map(|(_, r)| r)
            .collect();
        if !of.is_empty() {
            let hit = of.iter().filter(|r| r.rank == Some(1)).count();
            by_kind.insert(k.to_string(), hit as f64 / of.len() as f64);
        }
    }
    let mut mistakes = std::collections::BTreeMap::new();
    for r in &results {
        *mistakes.entry(r.mistake.clone()).or_insert(0) += 1;
    }
    let times: Vec<f64> = results.iter().map(|r| r.timings.total_s).collect();
    let med = super::report::MedianMax::of(&times);
    let report = DiagnosisReport {
        cases: results.len(),
        top1_accuracy: frac(&|r| r.rank == Some(1)),
        top3_accuracy: frac(&|r| r.rank.is_some_and(|k| k <= 3)),
        kind_accuracy: frac(&|r| r.kind_correct),
        strut_accuracy: frac(&|r| r.strut_correct),
        height_accuracy: frac(&|r| r.height_correct),
        top1_accuracy_by_kind: by_kind,
        mistakes,
        window_s: s.window_s,
        config: cfg,
        timings: [
            ("diagnose_median_s".to_string(), med.median),
            ("diagnose_max_s".to_string(), med.max),
        ]
        .into_iter()
        .collect(),
        scored_states_per_case: diagnoses.first().map(|d| d.1.ranking.len()).unwrap_or(0),
        per_coordinate: results,
        how_to_read:
            "one fresh specimen per single damage coordinate, one adaptation window each; \
            top-k: the true single-coordinate state is among the k most probable scored states \
            (intact, singles, and pairs/triples from the beam); kind/strut/height: of the \
            coordinate with the highest marginal posterior; height means same kind and same \
            height (cuts) or zone (burns)"
                .into(),
    };
    let plot = "diagnosis_likelihood_grids.png";
    let picks = pick_cases(&diagnoses, 4);
    likelihood_grids(&out_dir.join(plot), &picks)?;
    Ok((report, vec![plot.to_string()]))
}

/// A few cases spread over the coordinate list (first, middle, a burn, a mistake).
fn pick_cases(
    d: &[(DamageCoordinate, Diagnosis)],
    k: usize,
) -> Vec<&(DamageCoordinate, Diagnosis)> {
    let n = d.len();
    if n <= k {
        return d.iter().collect();
    }
    let mut idx: Vec<usize> = (0..k).map(|j| j * (n - 1) / (k - 1)).collect();
    // Prefer showing one mistake if there is one, in place of the second case.
    if let Some(m) = d
        .iter()
        .position(|(c, dg)| dg.rank_of(&[c.index()]) != Some(0))
    {
        if !idx.contains(&m) {
            idx[1] = m;
        }
    }
    idx.sort_unstable();
    idx.dedup();
    idx.into_iter().map(|i| &d[i]).collect()
}

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();
const FAMILY: &str = "sans-serif";

/// Colour of a log10 relative likelihood in [-6, 0]: white (unlikely) to dark blue.
fn likelihood_color(log10_rel: f64) -> RGBColor {
    if !log10_rel.is_finite() {
        return RGBColor(245, 245, 245);
    }
    let t = (1.0 + log10_rel / 6.0).clamp(0.0, 1.0);
    RGBColor(
        (255.0 * (1.0 - t) + 8.0 * t) as u8,
        (255.0 * (1.0 - t) + 69.0 * t) as u8,
        (255.0 * (1.0 - t) + 148.0 * t) as u8,
    )
}

/// One row per case, three grids per row (vertical cuts, horizontal cuts, burns),
/// strut x height; the true coordinate is outlined in red.
fn likelihood_grids(path: &Path, cases: &[&(DamageCoordinate, Diagnosis)]) -> Result<()> {
    REGISTER.call_once(|| {
        for st in [FontStyle::Normal, FontStyle::Bold] {
            let _ = plotters::style::register_font(FAMILY, st, FONT);
        }
    });
    let cell = 46i32;
    let gap = 40i32;
    let left = 40i32;
    let row_h = 3 * cell + 80;
    let widths: Vec<i32> = DamageKind::ALL
        .iter()
        .map(|k| k.levels() as i32 * cell)
        .collect();
    let w = left + widths.iter().sum::<i32>() + gap * 3;
    let h = 50 + row_h * cases.len() as i32 + 30;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new()
        .prefix(".leap-plot-")
        .suffix(".png")
        .tempfile_in(dir)
        .with_context(|| format!("creating a temporary plot file in {}", dir.display()))?;
    let e = |e: &dyn std::fmt::Display| anyhow!("plotting {}: {e}", path.display());
    {
        let root = BitMapBackend::new(tmp.path(), (w as u32, h as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let text = |s: String, x: i32, y: i32, size: i32| {
            Text::new(
                s,
                (x, y),
                TextStyle::from((FAMILY, size).into_font()).color(&BLACK),
            )
        };
        root.draw(&text(
            "Damage diagnosis: likelihood of each single coordinate, log10 relative to the best (strut x height)".into(),
            10,
            10,
            16,
        ))
        .map_err(|x| e(&x))?;
        for (r, (truth, d)) in cases.iter().enumerate() {
            let y0 = 50 + r as i32 * row_h;
            let top = &d.ranking[0];
            let label = if top.label.is_empty() {
                "intact"
            } else {
                &top.label
            };
            root.draw(&text(
                format!(
                    "true {truth}: top state {label} (posterior {:.2}), true state rank {}",
                    top.posterior,
                    d.rank_of(&[truth.index()])
                        .map(|k| (k + 1).to_string())
                        .unwrap_or_else(|| "-".into())
                ),
                left,
                y0,
                14,
            ))
            .map_err(|x| e(&x))?;
            let mut x0 = left;
            for (ki, kind) in DamageKind::ALL.iter().enumerate() {
                let gy = y0 + 40;
                root.draw(&text(kind.to_string(), x0, y0 + 20, 12))
                    .map_err(|x| e(&x))?;
                for strut in 0..3 {
                    if ki == 0 {
                        root.draw(&text(
                            ["A", "B", "C"][strut].into(),
                            left - 20,
                            gy + strut as i32 * cell + cell / 2 - 7,
                            13,
                        ))
                        .map_err(|x| e(&x))?;
                    }
                    for lvl in 0..kind.levels() as usize {
                        let idx = kind.offset() + strut * kind.levels() as usize + lvl;
                        let v = d
                            .single_log_likelihood
                            .get(idx)
                            .copied()
                            .unwrap_or(f64::NAN)
                            / std::f64::consts::LN_10;
                        let (cx, cy) = (x0 + lvl as i32 * cell, gy + strut as i32 * cell);
                        root.draw(&Rectangle::new(
                            [(cx + 1, cy + 1), (cx + cell - 1, cy + cell - 1)],
                            likelihood_color(v).filled(),
                        ))
                        .map_err(|x| e(&x))?;
                        if idx == truth.index() {
                            root.draw(&Rectangle::new(
                                [(cx + 1, cy + 1), (cx + cell - 1, cy + cell - 1)],
                                RGBColor(215, 48, 39).stroke_width(3),
                            ))
                            .map_err(|x| e(&x))?;
                        }
                        let s = if v > -0.05 {
                            "0".to_string()
                        } else if v > -99.5 {
                            format!("{v:.0}")
                        } else {
                            "<-99".into()
                        };
                        let color = if v > -3.0 { WHITE } else { BLACK };
                        root.draw(&Text::new(
                            s,
                            (cx + 8, cy + cell / 2 - 6),
                            TextStyle::from((FAMILY, 11).into_font()).color(&color),
                        ))
                        .map_err(|x| e(&x))?;
                    }
                }
                root.draw(&text(
                    format!("{} 0..{}", kind.level_name(), kind.levels() - 1),
                    x0,
                    gy + 3 * cell + 4,
                    11,
                ))
                .map_err(|x| e(&x))?;
                x0 += widths[ki] + gap;
            }
        }
        root.draw(&text(
            "red outline: the coordinate actually damaged; 0 = as likely as the best single, -6 or less = white".into(),
            10,
            h - 22,
            12,
        ))
        .map_err(|x| e(&x))?;
        root.present().map_err(|x| e(&x))?;
    }
    tmp.persist(path)
        .map_err(|x| anyhow!("renaming plot into {}: {}", path.display(), x.error))?;
    Ok(())
}

/// Printed after the demo's table.
pub fn print(r: &DiagnosisReport) {
    println!(
        "\nDamage diagnosis from one {:.0} s window ({} single coordinates, fresh specimens):",
        r.window_s, r.cases
    );
    println!(
        "  exact coordinate: top-1 {:.1}%, top-3 {:.1}%; kind {:.1}%, strut {:.1}%, height {:.1}%",
        100.0 * r.top1_accuracy,
        100.0 * r.top3_accuracy,
        100.0 * r.kind_accuracy,
        100.0 * r.strut_accuracy,
        100.0 * r.height_accuracy
    );
    let by_kind: Vec<String> = r
        .top1_accuracy_by_kind
        .iter()
        .map(|(k, v)| format!("{k} {:.0}%", 100.0 * v))
        .collect();
    println!("  top-1 by kind: {}", by_kind.join(", "));
    let m: Vec<String> = r.mistakes.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!("  top state vs truth: {}", m.join(", "));
    println!(
        "  {} states scored per window, {:.3} s median / {:.3} s max per diagnosis",
        r.scored_states_per_case, r.timings["diagnose_median_s"], r.timings["diagnose_max_s"]
    );
}
