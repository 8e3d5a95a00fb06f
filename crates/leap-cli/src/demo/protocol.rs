//! The demo's evaluation protocol: which specimens and damages, their
//! recordings, and before / after / oracle / baseline errors on held-out data.
//!
//! Recording is the expensive part and is independent per recording, so all of
//! them are simulated in parallel first (seeded per recording, so the thread count
//! does not change a number); the adaptations then run one at a time, which keeps
//! their timings free of contention.

use std::collections::{BTreeMap, BTreeSet};

use anyhow::{bail, Context as _, Result};
use leap_data::Segment;
use leap_hsa::{CatalogueEntry, DamageKind, DamageState, Handedness, HsaSpec, Specimen};
use leap_method::baselines::{FineTunedLastLayer, LinearPoseModel};
use leap_method::trust::coverage_counts;
use leap_method::{
    adapt, adapt_guarded, component_error_reduction, mae_per_component, mse_per_component,
    mse_reduction, paper_units, predict_adapted, predict_adapted_with_std, AdaptConfig,
    AdaptTimings, GuardConfig, GuardedAdaptation, LeapModel, TrustedWeights, Window, Wrench,
};
use leap_sim::RecordSpec;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde_json::json;

use super::report::*;
use super::DemoSettings;
use crate::progress::CliProgress;
use crate::units::units_note;

/// SplitMix64 of (seed, stream): independent seeds for the demo's streams.
pub fn mix_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaseKind {
    VerticalCut,
    HorizontalCut,
    Repaired(u32),
    Sequential(u32),
}

/// One damage state of a case and the indices of its recordings.
pub struct StatePlan {
    pub hsa: HsaSpec,
    pub window: usize,
    pub test: usize,
    /// Vertical cuts: a second test recording on the rig's clock right after
    /// the window, with another motion mix and no tare in between.
    pub test_cross: Option<usize>,
}

/// Rig-clock gap between the end of the window and the cross-mix test [s]
/// (the operator saves the window and starts the next recording).
pub const CROSS_GAP_S: f64 = 20.0;

/// The motion mix of the cross-mix test: mostly twisting and axial motion,
/// where the window's default mix is led by bending and mixtures.
pub fn cross_mix_weights() -> leap_sim::MotionWeights {
    leap_sim::MotionWeights {
        bending: 0.06,
        twisting: 0.32,
        compression: 0.22,
        extension: 0.22,
        buckling: 0.06,
        mixture: 0.07,
        rest: 0.05,
    }
}

/// Place a window on the rig's clock (tared at its start) and derive the
/// cross-mix test that follows it without a tare.
fn cross_pair(window: &mut RecordSpec, test: &mut RecordSpec, clock_seed: u64) {
    let t0 = (clock_seed % 86_400_000) as f64 / 1000.0;
    window.sensors.rig.start_s = Some(t0);
    window.sensors.rig.tare_s = Some(t0);
    test.sensors.rig.start_s = Some(t0 + window.seconds + CROSS_GAP_S);
    test.sensors.rig.tare_s = Some(t0);
    test.motion.weights = cross_mix_weights();
}

/// One fresh specimen: its intact recording, then one or more damage states.
pub struct Case {
    pub kind: CaseKind,
    pub specimen: String,
    pub intact: usize,
    pub states: Vec<StatePlan>,
}

pub struct Cases {
    pub cases: Vec<Case>,
    pub jobs: Vec<RecordSpec>,
}

impl Cases {
    /// Keeps the cases whose specimen name contains one of `names` (`leap demo --only`),
    /// and only their recordings; seeds stay those of the full plan, so a case gives the
    /// same numbers alone as in the full protocol.
    pub fn retain_named(&mut self, names: &[String]) -> Result<()> {
        self.cases
            .retain(|c| names.iter().any(|n| c.specimen.contains(n.as_str())));
        if self.cases.is_empty() {
            bail!(
                "--only {}: no case of the protocol has a specimen name containing it \
                 (names look like demo-vc-VCA3-s2, demo-hc-HCB3, demo-repaired-hsa13)",
                names.join(",")
            );
        }
        let old = std::mem::take(&mut self.jobs);
        let mut remap = BTreeMap::new();
        let mut keep = |i: &mut usize, jobs: &mut Vec<RecordSpec>| {
            *i = *remap.entry(*i).or_insert_with(|| {
                jobs.push(old[*i].clone());
                jobs.len() - 1
            });
        };
        for c in &mut self.cases {
            keep(&mut c.intact, &mut self.jobs);
            for st in &mut c.states {
                keep(&mut st.window, &mut self.jobs);
                keep(&mut st.test, &mut self.jobs);
                if let Some(x) = st.test_cross.as_mut() {
                    keep(x, &mut self.jobs);
                }
            }
        }
        Ok(())
    }
}

fn spec(specimen: u64, damage: DamageState, repairs: Vec<leap_hsa::DamageCoordinate>) -> HsaSpec {
    HsaSpec {
        specimen: Specimen::Seeded(specimen),
        damage,
        repairs,
        handedness: Handedness::CounterClockwise,
    }
}

/// Specimens and recordings of the whole protocol, deterministic in the seed.
pub fn plan_cases(
    s: &DemoSettings,
    catalogue: &[CatalogueEntry],
    campaign_seeds: &[u64],
) -> Result<Cases> {
    let taken: BTreeSet<u64> = campaign_seeds.iter().copied().collect();
    let mut used = BTreeSet::new();
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(s.seed, 0xDE70_5EED));
    let mut fresh = move || loop {
        let v: u64 = rng.random();
        if !taken.contains(&v) && used.insert(v) {
            return v;
        }
    };
    let mut jobs: Vec<RecordSpec> = Vec::new();
    let job = |hsa: HsaSpec, name: &str, seconds: f64, jobs: &mut Vec<RecordSpec>| {
        let i = jobs.len();
        jobs.push(RecordSpec::new(
            hsa,
            name,
            seconds,
            mix_seed(s.seed, 0x7E57_0000 + i as u64),
        ));
        i
    };
    let mut cases = Vec::new();
    let single = |kind: CaseKind,
                  c: leap_hsa::DamageCoordinate,
                  jobs: &mut Vec<RecordSpec>,
                  seed: u64,
                  copy: Option<usize>| {
        let name = format!(
            "demo-{}-{}{}",
            kind_slug(kind),
            c.to_string().replace(' ', ""),
            copy.map(|j| format!("-s{}", j + 1)).unwrap_or_default()
        );
        let intact = job(
            spec(seed, DamageState::intact(), vec![]),
            &name,
            s.intact_s,
            jobs,
        );
        let d = DamageState::from_coordinates([c]).expect("one coordinate");
        let window = job(spec(seed, d.clone(), vec![]), &name, s.window_s, jobs);
        let test = job(spec(seed, d.clone(), vec![]), &name, s.test_s, jobs);
        let test_cross = (kind == CaseKind::VerticalCut).then(|| {
            let i = job(spec(seed, d.clone(), vec![]), &name, s.test_s, jobs);
            let (head, tail) = jobs.split_at_mut(i);
            cross_pair(&mut head[window], &mut tail[0], mix_seed(seed, 0xC205_5000));
            i
        });
        Case {
            kind,
            specimen: name,
            intact,
            states: vec![StatePlan {
                hsa: spec(seed, d, vec![]),
                window,
                test,
                test_cross,
            }],
        }
    };
    let copies = s.specimens_per_vertical_cut.max(1);
    for j in 0..copies {
        for c in super::parse_coordinates(&s.vertical_cuts, DamageKind::VerticalCut)? {
            let seed = fresh();
            let copy = (copies > 1).then_some(j);
            cases.push(single(CaseKind::VerticalCut, c, &mut jobs, seed, copy));
        }
    }
    for c in super::parse_coordinates(&s.horizontal_cuts, DamageKind::HorizontalCut)? {
        let seed = fresh();
        cases.push(single(CaseKind::HorizontalCut, c, &mut jobs, seed, None));
    }
    let entry = |n: u32| -> Result<&CatalogueEntry> {
        catalogue
            .iter()
            .find(|e| e.hsa == n)
            .with_context(|| format!("HSA {n} is not in the paper's catalogue"))
    };
    for &n in &s.repaired_catalogue_hsas {
        let e = entry(n)?;
        let seed = fresh();
        let name = format!("demo-repaired-hsa{n}");
        let repairs: Vec<_> = e
            .damages
            .iter()
            .copied()
            .filter(|c| c.kind.is_cut())
            .collect();
        let intact = job(
            spec(seed, DamageState::intact(), vec![]),
            &name,
            s.intact_s,
            &mut jobs,
        );
        let hsa = spec(seed, e.damages.clone(), repairs);
        let window = job(hsa.clone(), &name, s.window_s, &mut jobs);
        let test = job(hsa.clone(), &name, s.test_s, &mut jobs);
        cases.push(Case {
            kind: CaseKind::Repaired(n),
            specimen: name,
            intact,
            states: vec![StatePlan {
                hsa,
                window,
                test,
                test_cross: None,
            }],
        });
    }
    for &n in &s.sequential_catalogue_hsas {
        let e = entry(n)?;
        if e.damages.len() < 2 {
            bail!("catalogue HSA {n} has fewer than two damages; it cannot be a sequential case");
        }
        let seed = fresh();
        let name = format!("demo-sequential-hsa{n}");
        let intact = job(
            spec(seed, DamageState::intact(), vec![]),
            &name,
            s.intact_s,
            &mut jobs,
        );
        let mut states = Vec::new();
        for k in 1..=e.damages.len() {
            let d = DamageState::from_coordinates(e.damages.coordinates()[..k].iter().copied())
                .with_context(|| format!("catalogue HSA {n}, first {k} damages"))?;
            let hsa = spec(seed, d, vec![]);
            let window = job(hsa.clone(), &name, s.window_s, &mut jobs);
            let test = job(hsa.clone(), &name, s.test_s, &mut jobs);
            states.push(StatePlan {
                hsa,
                window,
                test,
                test_cross: None,
            });
        }
        cases.push(Case {
            kind: CaseKind::Sequential(n),
            specimen: name,
            intact,
            states,
        });
    }
    Ok(Cases { cases, jobs })
}

fn kind_slug(k: CaseKind) -> &'static str {
    match k {
        CaseKind::VerticalCut => "vc",
        CaseKind::HorizontalCut => "hc",
        CaseKind::Repaired(_) => "repaired",
        CaseKind::Sequential(_) => "sequential",
    }
}

/// Simulates every recording of the protocol, in parallel, in job order.
pub fn record_all(
    cases: &Cases,
    _s: &DemoSettings,
    progress: &CliProgress,
) -> Result<Vec<Segment>> {
    progress.start_phase("recordings", cases.jobs.len() as u64);
    let out: Result<Vec<Segment>> = cases
        .jobs
        .par_iter()
        .map(|spec| {
            let seg = leap_sim::record_segment(spec)
                .with_context(|| format!("recording {} [{}]", spec.specimen_name, spec.hsa.damage));
            progress.advance(1);
            seg
        })
        .collect();
    progress.finish_phase();
    out
}

/// Trained models and settings the evaluation needs.
pub struct Context<'a> {
    pub model: &'a LeapModel,
    pub intact_mlp: Option<&'a LeapModel>,
    pub settings: &'a DemoSettings,
}

/// Errors over time on one test recording, for the appendix-style plot.
pub struct ErrorTrace {
    pub title: String,
    pub t_s: Vec<f64>,
    pub before: Vec<Wrench>,
    pub after: Vec<Wrench>,
    /// Predictive standard deviation of the adapted weights.
    pub after_std: Vec<Wrench>,
    /// Per component, the 95.4% band's half-width over the std.
    pub band_ratio_2: [f64; 6],
}

/// Counts of test errors inside 1 and 2 predictive standard deviations.
#[derive(Clone, Copy, Debug, Default)]
pub struct CoverageCounts {
    pub in1: [usize; 6],
    pub in2: [usize; 6],
    pub n: usize,
}

impl CoverageCounts {
    fn add(&mut self, in1: [usize; 6], in2: [usize; 6], n: usize) {
        for c in 0..6 {
            self.in1[c] += in1[c];
            self.in2[c] += in2[c];
        }
        self.n += n;
    }
}

pub struct Outcome {
    pub vertical: Vec<DamageResult>,
    pub horizontal: Vec<DamageResult>,
    pub repaired: Vec<DamageResult>,
    pub sequential: Vec<SequentialHsa>,
    pub traces: Vec<ErrorTrace>,
    pub adapt_total_s: Vec<f64>,
    pub adapt_pre_s: Vec<f64>,
    pub adapt_fwd_s: Vec<f64>,
    pub adapt_reg_s: Vec<f64>,
    /// Calibration on the vertical cuts' test recordings and on every other group.
    pub coverage_vertical: CoverageCounts,
    pub coverage_ood: CoverageCounts,
}

fn window_of(seg: &Segment) -> Window<'_> {
    Window {
        poses: &seg.poses,
        extra: seg.servo_rad.as_deref(),
        wrenches: &seg.wrenches,
    }
}

fn diff(pred: &[Wrench], truth: &[Wrench]) -> Vec<Wrench> {
    pred.iter()
        .zip(truth)
        .map(|(p, t)| std::array::from_fn(|c| p[c] - t[c]))
        .collect()
}

pub fn evaluate_all(
    ctx: &Context,
    cases: &Cases,
    recs: &[Segment],
    progress: &CliProgress,
) -> Result<Outcome> {
    let mut out = Outcome {
        vertical: Vec::new(),
        horizontal: Vec::new(),
        repaired: Vec::new(),
        sequential: Vec::new(),
        traces: Vec::new(),
        adapt_total_s: Vec::new(),
        adapt_pre_s: Vec::new(),
        adapt_fwd_s: Vec::new(),
        adapt_reg_s: Vec::new(),
        coverage_vertical: CoverageCounts::default(),
        coverage_ood: CoverageCounts::default(),
    };
    let cfg = AdaptConfig::default();
    let guard = GuardConfig::default();
    let timed = |a: &AdaptTimings, out: &mut Outcome| {
        out.adapt_total_s.push(a.total_s);
        out.adapt_pre_s.push(a.preprocessing_s);
        out.adapt_fwd_s.push(a.ensemble_forward_s);
        out.adapt_reg_s.push(a.solve_s);
    };
    let mut vc_traces = 0usize;
    progress.start_phase("adapt+eval", cases.cases.len() as u64);
    for case in &cases.cases {
        let intact_rec = &recs[case.intact];
        // The paper's unadapted model: this specimen's intact weights, fitted as before
        // this change (blocked-CV ridge towards the uniform ensemble) so that "before"
        // does not move with the guard.
        let intact = adapt(ctx.model, &window_of(intact_rec), &cfg)
            .with_context(|| format!("{}: fitting the intact weights", case.specimen))?;
        let mut previous = TrustedWeights::plain(intact.weights.clone());
        let mut states = Vec::new();
        for (k, st) in case.states.iter().enumerate() {
            let win = &recs[st.window];
            let test = &recs[st.test];
            let guarded: GuardedAdaptation =
                adapt_guarded(ctx.model, &window_of(win), &guard, Some(&previous))
                    .with_context(|| format!("{} [{}]: adapting", case.specimen, st.hsa.damage))?;
            timed(&guarded.timings, &mut out);
            let j = &guarded.judgement;
            let extra = test.servo_rad.as_deref();
            let pred_before = predict_adapted(ctx.model, &intact.weights, &test.poses, extra)?;
            let (pred_after, std_after) =
                predict_adapted_with_std(ctx.model, &guarded.weights, &test.poses, extra)?;
            let ratio2 = guarded
                .weights
                .posterior
                .as_ref()
                .map_or([2.0; 6], |p| p.band_ratio_2());
            let (in1, in2, ncov) =
                coverage_counts(&pred_after, &std_after, &ratio2, &test.wrenches);
            if case.kind == CaseKind::VerticalCut {
                out.coverage_vertical.add(in1, in2, ncov);
            } else {
                out.coverage_ood.add(in1, in2, ncov);
            }
            let z = ctx.model.encode_mean(&st.hsa.damage_vector())?;
            let pred_oracle = ctx.model.predict_at_latent(&test.poses, extra, &z)?;
            let truth = &test.wrenches;
            let mse_before = mse_per_component(&pred_before, truth);
            let mse_after = mse_per_component(&pred_after, truth);
            let mse_oracle = mse_per_component(&pred_oracle, truth);
            let mae_before = mae_per_component(&pred_before, truth);
            let mae_after = mae_per_component(&pred_after, truth);
            let cross_mix = match st.test_cross {
                Some(i) => {
                    let t = &recs[i];
                    let ex = t.servo_rad.as_deref();
                    let before = mse_per_component(
                        &predict_adapted(ctx.model, &intact.weights, &t.poses, ex)?,
                        &t.wrenches,
                    );
                    let after = mse_per_component(
                        &predict_adapted(ctx.model, &guarded.weights.weights, &t.poses, ex)?,
                        &t.wrenches,
                    );
                    Some(CrossMix {
                        mse_before: before,
                        mse_after: after,
                        mse_reduction: mse_reduction(before, after),
                    })
                }
                None => None,
            };
            let sequential = matches!(case.kind, CaseKind::Sequential(_));
            let mse_prev = if sequential {
                let p = predict_adapted(ctx.model, &previous.weights, &test.poses, extra)?;
                Some(mse_per_component(&p, truth))
            } else {
                None
            };
            let mut baselines = super::protocol::baselines(ctx, win, test)?;
            // Variants of the solve, for the comparison behind the default.
            let mut cand = guarded.weights.weights.clone();
            cand.weights = guarded.candidate.clone();
            baselines.insert(
                "leap_shrink_to_previous_unguarded".to_string(),
                predict_adapted(ctx.model, &cand, &test.poses, extra)?,
            );
            let baselines_mse: BTreeMap<String, [f64; 6]> = baselines
                .iter()
                .map(|(n, p)| (n.clone(), mse_per_component(p, truth)))
                .collect();
            let baselines_red = baselines_mse
                .iter()
                .map(|(n, m)| (n.clone(), mse_reduction(mse_before, *m)))
                .collect();
            let repairs = st
                .hsa
                .repairs
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(", ");
            let r = DamageResult {
                damage: st.hsa.damage.to_string(),
                repairs,
                damage_vector: st.hsa.damage.without(&st.hsa.repairs).to_string(),
                specimen: case.specimen.clone(),
                mse_before,
                mse_after,
                mse_oracle,
                mse_previous_state: mse_prev,
                mse_before_paper: paper_units(mse_before),
                mse_after_paper: paper_units(mse_after),
                mse_oracle_paper: paper_units(mse_oracle),
                mse_previous_state_paper: mse_prev.map(paper_units),
                mae_before,
                mae_after,
                mse_reduction: mse_reduction(mse_before, mse_after),
                component_error_reduction: component_error_reduction(mae_before, mae_after),
                mse_reduction_vs_previous_state: mse_prev.map(|p| mse_reduction(p, mse_after)),
                baselines_mse,
                baselines_mse_reduction: baselines_red,
                condition_number: j.window.condition_number,
                ridge_lambda: Some(std::array::from_fn(|c| {
                    j.components.get(c).map(|x| x.lambda).unwrap_or(f64::NAN)
                })),
                window_samples: j.window.samples,
                test_samples: truth.len(),
                adapt_notes: j.reasons.clone(),
                verdict: j.verdict.to_string(),
                components_accepted: std::array::from_fn(|c| {
                    j.components.get(c).is_some_and(|x| x.accepted)
                }),
                window_effective_samples: j.window.effective_samples,
                coverage_1sigma: in1.map(|v| v as f64 / ncov.max(1) as f64),
                coverage_2sigma: in2.map(|v| v as f64 / ncov.max(1) as f64),
                component_mse_reduction: component_mse_reduction(mse_before, mse_after),
                cross_mix,
            };
            let want_trace = match case.kind {
                CaseKind::VerticalCut => {
                    vc_traces += 1;
                    vc_traces <= ctx.settings.error_plots.div_ceil(2)
                }
                CaseKind::Sequential(_) => {
                    out.sequential.is_empty() && out.traces.len() < ctx.settings.error_plots + 3
                }
                _ => false,
            };
            if want_trace {
                let before_label = if sequential && k > 0 {
                    // The appendix figure compares with the weights of the state before.
                    let p = predict_adapted(ctx.model, &previous.weights, &test.poses, extra)?;
                    diff(&p, truth)
                } else {
                    diff(&pred_before, truth)
                };
                out.traces.push(ErrorTrace {
                    title: format!(
                        "{} [{}]{}",
                        case.specimen,
                        st.hsa.damage,
                        if sequential && k > 0 {
                            ": before = weights of the previous state"
                        } else {
                            ": before = intact weights"
                        }
                    ),
                    t_s: test.t_s.iter().map(|t| t - test.t_s[0]).collect(),
                    before: before_label,
                    after: diff(&pred_after, truth),
                    after_std: std_after.clone(),
                    band_ratio_2: ratio2,
                });
            }
            previous = guarded.weights.clone();
            states.push(r);
        }
        match case.kind {
            CaseKind::VerticalCut => out.vertical.extend(states),
            CaseKind::HorizontalCut => out.horizontal.extend(states),
            CaseKind::Repaired(_) => out.repaired.extend(states),
            CaseKind::Sequential(n) => out.sequential.push(SequentialHsa {
                catalogue_hsa: n,
                specimen: case.specimen.clone(),
                states,
            }),
        }
        progress.advance(1);
    }
    progress.finish_phase();
    Ok(out)
}

/// Baseline predictions on the test recording (leap_method::baselines).
pub fn baselines(
    ctx: &Context,
    window: &Segment,
    test: &Segment,
) -> Result<BTreeMap<String, Vec<Wrench>>> {
    let mut out = BTreeMap::new();
    let w = window_of(window);
    let extra = test.servo_rad.as_deref();
    let ft = FineTunedLastLayer::fit(ctx.model, &w).context("fine-tuning the last layer")?;
    out.insert(
        "fine_tune_last_layer".to_string(),
        ft.predict(&test.poses, extra)?,
    );
    let lin = LinearPoseModel::fit(&w).context("fitting the linear pose model")?;
    out.insert(
        "linear_on_pose_features".to_string(),
        lin.predict(&test.poses, extra)?,
    );
    if let Some(m) = ctx.intact_mlp {
        let p = m.predict_at_latent(&test.poses, extra, &[])?;
        out.insert("mlp_without_latent_intact_data".to_string(), p);
    }
    // The default before the guard: blocked-CV ridge towards the uniform ensemble, unjudged.
    let old = adapt(ctx.model, &w, &AdaptConfig::default())
        .context("adapting with the unguarded ridge towards uniform")?;
    out.insert(
        "leap_ridge_to_uniform_unguarded".to_string(),
        predict_adapted(ctx.model, &old.weights, &test.poses, extra)?,
    );
    // The paper's Algorithm 1 exactly: plain least squares, no cross-validated penalty
    // (the default `adapt` adds one only where blocked cross-validation over the window asks).
    let plain = AdaptConfig {
        blocked_cv_folds: 0,
        ..AdaptConfig::default()
    };
    let a = adapt(ctx.model, &w, &plain).context("adapting with plain least squares")?;
    out.insert(
        "leap_plain_least_squares".to_string(),
        predict_adapted(ctx.model, &a.weights, &test.poses, extra)?,
    );
    Ok(out)
}

/// `mean_c (1 - after_c / before_c)` over components with error before.
pub fn component_mse_reduction(before: [f64; 6], after: [f64; 6]) -> f64 {
    let r: Vec<f64> = (0..6)
        .filter(|&c| before[c] > 0.0)
        .map(|c| 1.0 - after[c] / before[c])
        .collect();
    r.iter().sum::<f64>() / r.len().max(1) as f64
}

fn mean_arrays(v: &[[f64; 6]]) -> [f64; 6] {
    let n = v.len().max(1) as f64;
    std::array::from_fn(|c| v.iter().map(|a| a[c]).sum::<f64>() / n)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

pub fn summarize(results: &[DamageResult]) -> Option<GroupSummary> {
    if results.is_empty() {
        return None;
    }
    let before: Vec<_> = results.iter().map(|r| r.mse_before).collect();
    let after: Vec<_> = results.iter().map(|r| r.mse_after).collect();
    let oracle: Vec<_> = results.iter().map(|r| r.mse_oracle).collect();
    let names: BTreeSet<&String> = results
        .iter()
        .flat_map(|r| r.baselines_mse_reduction.keys())
        .collect();
    let baselines = names
        .into_iter()
        .map(|n| {
            (
                n.clone(),
                mean(
                    results
                        .iter()
                        .filter_map(|r| r.baselines_mse_reduction.get(n).copied()),
                ),
            )
        })
        .collect();
    let mb = mean_arrays(&before);
    let ma = mean_arrays(&after);
    let mo = mean_arrays(&oracle);
    let baselines_spread = results
        .iter()
        .flat_map(|r| r.baselines_mse_reduction.keys())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .map(|n| {
            let v: Vec<f64> = results
                .iter()
                .filter_map(|r| r.baselines_mse_reduction.get(n).copied())
                .collect();
            (n.clone(), Spread::of(&v))
        })
        .collect();
    let mut verdicts = BTreeMap::new();
    for r in results {
        *verdicts.entry(r.verdict.clone()).or_insert(0) += 1;
    }
    let samples: usize = results.iter().map(|r| r.test_samples).sum();
    let pooled = |f: fn(&DamageResult) -> [f64; 6]| -> [f64; 6] {
        std::array::from_fn(|c| {
            results
                .iter()
                .map(|r| f(r)[c] * r.test_samples as f64)
                .sum::<f64>()
                / samples.max(1) as f64
        })
    };
    Some(GroupSummary {
        mse_reduction: Spread::of(&results.iter().map(|r| r.mse_reduction).collect::<Vec<_>>()),
        baselines_spread,
        mean_component_mse_reduction: mean(results.iter().map(|r| r.component_mse_reduction)),
        cases_worse_than_before: results.iter().filter(|r| r.mse_reduction < 0.0).count(),
        verdicts,
        uncertainty: Uncertainty {
            coverage_1sigma: pooled(|r| r.coverage_1sigma),
            coverage_2sigma: pooled(|r| r.coverage_2sigma),
            samples,
        },
        cases: results.len(),
        mean_mse_reduction: mean(results.iter().map(|r| r.mse_reduction)),
        median_mse_reduction: MedianMax::of(
            &results.iter().map(|r| r.mse_reduction).collect::<Vec<_>>(),
        )
        .median,
        mean_component_error_reduction: mean(results.iter().map(|r| r.component_error_reduction)),
        mean_oracle_mse_reduction: mean(
            results
                .iter()
                .map(|r| mse_reduction(r.mse_before, r.mse_oracle)),
        ),
        mean_mse_before: mb,
        mean_mse_after: ma,
        mean_mse_oracle: mo,
        mean_mse_before_paper: paper_units(mb),
        mean_mse_after_paper: paper_units(ma),
        mean_mse_oracle_paper: paper_units(mo),
        baselines,
    })
}

pub fn build_report(
    o: &Outcome,
    s: &DemoSettings,
    training: serde_json::Value,
    timings: BTreeMap<String, f64>,
    plots: Vec<String>,
) -> Report {
    let summary = summarize(&o.vertical).unwrap_or(GroupSummary {
        cases: 0,
        mean_mse_reduction: f64::NAN,
        median_mse_reduction: f64::NAN,
        mean_component_error_reduction: f64::NAN,
        mean_oracle_mse_reduction: f64::NAN,
        mean_mse_before: [f64::NAN; 6],
        mean_mse_after: [f64::NAN; 6],
        mean_mse_oracle: [f64::NAN; 6],
        mean_mse_before_paper: [f64::NAN; 6],
        mean_mse_after_paper: [f64::NAN; 6],
        mean_mse_oracle_paper: [f64::NAN; 6],
        baselines: BTreeMap::new(),
        mse_reduction: Spread::of(&[]),
        baselines_spread: BTreeMap::new(),
        mean_component_mse_reduction: f64::NAN,
        cases_worse_than_before: 0,
        verdicts: BTreeMap::new(),
        uncertainty: Uncertainty {
            coverage_1sigma: [f64::NAN; 6],
            coverage_2sigma: [f64::NAN; 6],
            samples: 0,
        },
    });
    let seq_states: Vec<&DamageResult> = o.sequential.iter().flat_map(|h| &h.states).collect();
    let seq = SequentialGroup {
        mean_mse_reduction_vs_previous_state: (!seq_states.is_empty()).then(|| {
            mean(
                seq_states
                    .iter()
                    .filter_map(|r| r.mse_reduction_vs_previous_state),
            )
        }),
        mean_mse_reduction_vs_intact: (!seq_states.is_empty())
            .then(|| mean(seq_states.iter().map(|r| r.mse_reduction))),
        hsas: o.sequential.clone(),
    };
    let cross: Vec<f64> = o
        .vertical
        .iter()
        .filter_map(|r| r.cross_mix.as_ref().map(|c| c.mse_reduction))
        .collect();
    let cross_mix_protocol = (!cross.is_empty()).then(|| CrossMixSummary {
        protocol: format!(
            "the test recording follows the window on the rig's clock ({CROSS_GAP_S} s later) \
             without a tare, with another motion mix (twisting and axial motion); the \
             same-mix protocol (mean_mse_reduction) tests on a freshly tared recording of \
             the window's mix"
        ),
        cases: cross.len(),
        mse_reduction: Spread::of(&cross),
    });
    Report {
        single_hsa: SingleHsa {
            cross_mix_protocol,
            mean_mse_reduction: summary.mean_mse_reduction,
            mean_mse_reduction_ci95: summary.mse_reduction.ci95,
            median_mse_reduction: summary.mse_reduction.median,
            worst_mse_reduction: summary.mse_reduction.worst,
            seeds_per_damage: s.specimens_per_vertical_cut.max(1),
            verdicts: summary.verdicts.clone(),
            uncertainty: summary.uncertainty.clone(),
            mean_component_mse_reduction: summary.mean_component_mse_reduction,
            mean_component_error_reduction: summary.mean_component_error_reduction,
            pooled_mse_reduction: mse_reduction(summary.mean_mse_before, summary.mean_mse_after),
            baselines: summary.baselines.clone(),
            summary,
            per_damage: o.vertical.clone(),
            out_of_distribution: OutOfDistribution {
                repaired: OodGroup {
                    summary: summarize(&o.repaired),
                    per_damage: o.repaired.clone(),
                },
                sequential: seq,
                horizontal_cut: OodGroup {
                    summary: summarize(&o.horizontal),
                    per_damage: o.horizontal.clone(),
                },
            },
            adapt_compute_s: MedianMax::of(&o.adapt_total_s),
            adapt_steps_s: AdaptSteps {
                preprocessing: MedianMax::of(&o.adapt_pre_s),
                ensemble_forward: MedianMax::of(&o.adapt_fwd_s),
                regression: MedianMax::of(&o.adapt_reg_s),
            },
            paper: json!({
                "mean_mse_reduction": 0.87,
                "mean_component_error_reduction": 0.85,
                "unadapted_mse_per_component_mean": 1.78,
                "adaptation_data_s": 30,
                "preprocessing_s": 5,
                "regression_s": 2,
            }),
        },
        settings: {
            let mut v = serde_json::to_value(s).unwrap_or_default();
            if let Some(m) = v.as_object_mut() {
                m.insert("threads".into(), json!(rayon::current_num_threads()));
                m.insert("version".into(), json!(env!("CARGO_PKG_VERSION")));
            }
            v
        },
        training,
        units: units_note(),
        timings,
        plots,
    }
}
