//! End-to-end checks of the method on the synthetic problem: training,
//! split, determinism, ensemble, adaptation (exact recovery, ridge fallback),
//! inference paths, bundle round trip and every bad-input error.

#![allow(clippy::needless_range_loop)]

use leap_method::baselines::{oracle_predict, FineTunedLastLayer, LinearPoseModel};
use leap_method::synthetic::SyntheticProblem;
use leap_method::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;

fn problem() -> SyntheticProblem {
    SyntheticProblem::new(4, 2, 11)
}

fn small_config() -> (ModelConfig, TrainConfig) {
    (
        ModelConfig {
            latent_dim: 3,
            encoder_hidden: vec![16],
            predictor_hidden: vec![48, 48],
            activation: Activation::Relu,
        },
        TrainConfig {
            max_epochs: 60,
            batch_size: 256,
            learning_rate: 3e-3,
            patience: 15,
            val_fraction: 0.34,
            seed: 5,
            ..TrainConfig::default()
        },
    )
}

fn trained() -> &'static (LeapModel, TrainingSummary, Vec<LabelledRecording>) {
    static M: OnceLock<(LeapModel, TrainingSummary, Vec<LabelledRecording>)> = OnceLock::new();
    M.get_or_init(|| {
        let p = problem();
        let data = p.campaign(3, 500, 1);
        let (mc, tc) = small_config();
        let (mut m, s) = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
        m.build_ensemble(&EnsembleConfig {
            n_samples: 2000,
            k: 8,
            n_restarts: 3,
            ..EnsembleConfig::default()
        })
        .unwrap();
        (m, s, data)
    })
}

fn mse_sum(p: &[Wrench], t: &[Wrench]) -> f64 {
    mse_per_component(p, t).iter().sum()
}

#[test]
fn training_fits_and_latent_separates_damages() {
    let (m, s, _) = trained();
    // Normalised MSE of predicting the mean is 1; the problem is learnable to far below.
    let best_val = s.val_mse[s.best_epoch];
    assert!(
        best_val < 0.05,
        "validation MSE {best_val} (history {:?})",
        s.val_mse
    );
    assert!(s.train_loss.last().unwrap() < &(0.2 * s.train_loss[0]));
    let p = problem();
    let intact = vec![false; 4];
    let z0 = m.encode_mean(&intact).unwrap();
    for k in 0..4 {
        let mut d = vec![false; 4];
        d[k] = true;
        let rec = p.recording("test", d.clone(), 400, 99 + k as u64);
        let at_true = oracle_predict(m, &d, &rec.poses, None).unwrap();
        let at_intact = m.predict_at_latent(&rec.poses, None, &z0).unwrap();
        let (e_true, e_intact) = (
            mse_sum(&at_true, &rec.wrenches),
            mse_sum(&at_intact, &rec.wrenches),
        );
        assert!(
            e_true < 0.3 * e_intact,
            "damage {k}: MSE at its latent {e_true} vs intact latent {e_intact}"
        );
    }
}

#[test]
fn validation_split_is_by_specimen() {
    let (_, s, data) = trained();
    assert!(!s.val_specimens.is_empty() && !s.train_specimens.is_empty());
    for v in &s.val_specimens {
        assert!(!s.train_specimens.contains(v), "specimen {v} on both sides");
    }
    let per_spec = data
        .iter()
        .filter(|r| r.specimen == s.val_specimens[0])
        .map(|r| r.poses.len())
        .sum::<usize>();
    assert_eq!(s.val_samples, per_spec * s.val_specimens.len());
    assert_eq!(
        s.train_samples + s.val_samples,
        data.iter().map(|r| r.poses.len()).sum::<usize>()
    );
}

#[test]
fn training_is_deterministic_given_seed() {
    let p = problem();
    let data = p.campaign(2, 200, 2);
    let (mc, mut tc) = small_config();
    tc.max_epochs = 3;
    let (a, _) = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
    let (b, _) = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
    assert_eq!(a.predictor().params, b.predictor().params);
    assert_eq!(a.encoder().params, b.encoder().params);
    assert_eq!(a.fingerprint(), b.fingerprint());
    tc.seed += 1;
    let (c, _) = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
    assert_ne!(a.predictor().params, c.predictor().params);
}

#[test]
fn determinism_does_not_depend_on_thread_count() {
    let p = problem();
    let data = p.campaign(2, 300, 4);
    let (mc, mut tc) = small_config();
    tc.max_epochs = 2;
    tc.batch_size = 512;
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress)
                    .unwrap()
                    .0
            })
    };
    assert_eq!(run(1).predictor().params, run(3).predictor().params);
}

/// Per sample and component, the `truth`-weighted sum of the members' outputs
/// (`members[(i * n + s) * 6 + c]`, member i, sample s).
fn combination(members: &[f32], truth: &[[f64; 6]], n: usize) -> Vec<Wrench> {
    (0..n)
        .map(|s| {
            std::array::from_fn(|c| {
                (0..truth.len())
                    .map(|i| truth[i][c] * members[(i * n + s) * 6 + c] as f64)
                    .sum()
            })
        })
        .collect()
}

#[test]
fn solver_recovers_known_weights_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (k, n) = (30, 3000);
    let members: Vec<f32> = (0..k * n * 6)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let truth: Vec<[f64; 6]> = (0..k)
        .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
        .collect();
    let targets = combination(&members, &truth, n);
    for solver in [Solver::NormalEquations, Solver::Svd] {
        let cfg = AdaptConfig {
            solver,
            ..AdaptConfig::default()
        };
        let s = solve_ensemble_weights(&members, k, &targets, &cfg).unwrap();
        assert!(s.ridge_lambda.is_none());
        for i in 0..k {
            for c in 0..6 {
                assert!(
                    (s.weights[i][c] - truth[i][c]).abs() < 1e-9,
                    "{solver:?} member {i} comp {c}"
                );
            }
        }
        assert!(s.residual_rms.iter().all(|r| *r < 1e-9));
        assert!(s.condition_number.iter().all(|c| *c > 1.0 && *c < 10.0));
    }
}

#[test]
fn blocked_cv_keeps_exact_fits_and_shrinks_fits_of_noise() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let (k, n) = (30, 3000);
    let members: Vec<f32> = (0..k * n * 6)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let cv = AdaptConfig {
        blocked_cv_folds: 5,
        ..AdaptConfig::default()
    };
    let plain = AdaptConfig {
        blocked_cv_folds: 0,
        ..AdaptConfig::default()
    };
    // Targets that are an exact combination of the members: plain least squares, exactly.
    let truth: Vec<[f64; 6]> = (0..k)
        .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
        .collect();
    let exact = combination(&members, &truth, n);
    let s = solve_ensemble_weights(&members, k, &exact, &cv).unwrap();
    assert!(s.ridge_lambda.is_none(), "{:?}", s.notes);
    assert!((s.weights[3][2] - truth[3][2]).abs() < 1e-9);
    // Targets unrelated to the members: whatever plain least squares fits is noise, so
    // cross-validation must pull the weights to the uniform ensemble and say so.
    // A shorter (still well-posed: 20 samples per member) window, where fitting noise costs
    // about k/n = 5% of held-out error.
    let n = 600;
    let members: Vec<f32> = (0..k * n * 6)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let noise: Vec<Wrench> = (0..n)
        .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
        .collect();
    let p = solve_ensemble_weights(&members, k, &noise, &plain).unwrap();
    assert!(p.ridge_lambda.is_none(), "{:?}", p.notes);
    let c = solve_ensemble_weights(&members, k, &noise, &cv).unwrap();
    assert!(
        c.ridge_lambda.is_some() && c.notes.len() == 6,
        "{:?}",
        c.notes
    );
    assert!(c.notes[0].contains("cross-validation"), "{}", c.notes[0]);
    let dev = |w: &Vec<[f64; 6]>| {
        w.iter()
            .flatten()
            .map(|v| (v - 1.0 / k as f64).abs())
            .fold(0.0, f64::max)
    };
    assert!(
        dev(&c.weights) < 0.5 * dev(&p.weights),
        "cv {} plain {}",
        dev(&c.weights),
        dev(&p.weights)
    );
}

#[test]
fn ridge_fallback_engages_on_short_window_and_is_reported() {
    let (m, _, _) = trained();
    let p = problem();
    let rec = p.recording("short", vec![true, false, true, false], 30, 5);
    let w = Window {
        poses: &rec.poses,
        extra: None,
        wrenches: &rec.wrenches,
    };
    let a = adapt(m, &w, &AdaptConfig::default()).unwrap();
    let lam = a
        .ridge_lambda
        .expect("ridge must engage on 30 samples for 8 members");
    assert!(lam.iter().all(|l| *l > 0.0));
    assert_eq!(a.notes.len(), 6);
    assert!(a.notes[0].contains("30 samples"), "{}", a.notes[0]);
    // On fresh data of the same damage the penalised weights still adapt (they
    // beat weights adapted to the intact HSA) and cost little against plain
    // least squares on the same 30 samples (this synthetic problem is nearly
    // noise-free, so the plain solve is no worse here).
    let plain = adapt(
        m,
        &w,
        &AdaptConfig {
            max_condition: f64::INFINITY,
            blocked_cv_folds: 0,
            min_samples_per_member: 0.0,
            ..AdaptConfig::default()
        },
    )
    .unwrap();
    assert!(plain.ridge_lambda.is_none());
    let fresh = p.recording("short", vec![true, false, true, false], 1000, 55);
    let (e_ridge, e_plain) = (
        mse_sum(
            &predict_adapted(m, &a.weights, &fresh.poses, None).unwrap(),
            &fresh.wrenches,
        ),
        mse_sum(
            &predict_adapted(m, &plain.weights, &fresh.poses, None).unwrap(),
            &fresh.wrenches,
        ),
    );
    let intact = p.recording("short", vec![false; 4], 2000, 56);
    let intact = adapt(
        m,
        &Window {
            poses: &intact.poses,
            extra: None,
            wrenches: &intact.wrenches,
        },
        &AdaptConfig::default(),
    )
    .unwrap();
    let e_intact = mse_sum(
        &predict_adapted(m, &intact.weights, &fresh.poses, None).unwrap(),
        &fresh.wrenches,
    );
    assert!(
        e_ridge < e_intact && e_ridge < 1.1 * e_plain,
        "ridge {e_ridge}, plain {e_plain}, intact weights {e_intact}"
    );
    // A long window of the same damage is solved by plain least squares unless ill-conditioned.
    let long = p.recording("long", vec![true, false, true, false], 2000, 6);
    let w = Window {
        poses: &long.poses,
        extra: None,
        wrenches: &long.wrenches,
    };
    let a = adapt(
        m,
        &w,
        &AdaptConfig {
            max_condition: f64::INFINITY,
            blocked_cv_folds: 0,
            ..AdaptConfig::default()
        },
    )
    .unwrap();
    assert!(a.ridge_lambda.is_none() && a.notes.is_empty());
}

#[test]
fn adaptation_beats_intact_weights_on_unseen_double_damage_and_paths_agree() {
    let (m, _, _) = trained();
    let p = problem();
    let d = vec![false, true, false, true]; // never in training
    let intact = p.recording("spec", vec![false; 4], 3000, 20);
    let win = p.recording("spec", d.clone(), 3000, 21);
    let test = p.recording("spec", d, 1500, 22); // > 1024: the blocked ensemble path
    let cfg = AdaptConfig::default();
    let before = adapt(
        m,
        &Window {
            poses: &intact.poses,
            extra: None,
            wrenches: &intact.wrenches,
        },
        &cfg,
    )
    .unwrap();
    let after = adapt(
        m,
        &Window {
            poses: &win.poses,
            extra: None,
            wrenches: &win.wrenches,
        },
        &cfg,
    )
    .unwrap();
    let pb = predict_adapted(m, &before.weights, &test.poses, None).unwrap();
    let pa = predict_adapted(m, &after.weights, &test.poses, None).unwrap();
    let (eb, ea) = (
        mse_per_component(&pb, &test.wrenches),
        mse_per_component(&pa, &test.wrenches),
    );
    assert!(mse_reduction(eb, ea) > 0.5, "before {eb:?} after {ea:?}");
    assert!(after.timings.total_s >= after.timings.solve_s);
    let mut live = AdaptedPredictor::new(m, &after.weights).unwrap();
    for (i, pose) in test.poses.iter().enumerate().take(50) {
        let one = live.predict(pose, None).unwrap();
        for c in 0..6 {
            assert!(
                (one[c] - pa[i][c]).abs() < 1e-4 * (1.0 + pa[i][c].abs()),
                "sample {i} comp {c}"
            );
        }
    }
    // Baselines run and are finite.
    let w = Window {
        poses: &win.poses,
        extra: None,
        wrenches: &win.wrenches,
    };
    let ft = FineTunedLastLayer::fit(m, &w)
        .unwrap()
        .predict(&test.poses, None)
        .unwrap();
    let lin = LinearPoseModel::fit(&w)
        .unwrap()
        .predict(&test.poses, None)
        .unwrap();
    // The synthetic wrench is linear in the features: the linear baseline is near exact.
    assert!(mse_sum(&lin, &test.wrenches) < 1e-12 * (1.0 + mse_sum(&pb, &test.wrenches)) + 1e-9);
    // Fitting the last layer on the damaged window beats weights adapted on the
    // intact one.
    let (e_ft, e_before) = (mse_sum(&ft, &test.wrenches), mse_sum(&pb, &test.wrenches));
    assert!(
        e_ft < e_before,
        "fine-tuned {e_ft}, intact weights {e_before}"
    );
}

#[test]
fn weights_save_load_and_refuse_other_model() {
    let (m, _, _) = trained();
    let p = problem();
    let win = p.recording("w", vec![true, false, false, false], 500, 30);
    let a = adapt(
        m,
        &Window {
            poses: &win.poses,
            extra: None,
            wrenches: &win.wrenches,
        },
        &AdaptConfig::default(),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("weights.json");
    a.weights.save(&path).unwrap();
    let back = EnsembleWeights::load(&path).unwrap();
    // serde_json's default float parser may be 1 ulp off (its `float_roundtrip`
    // feature is not enabled in this workspace), hence the relative 1e-15.
    assert_eq!(back.model_fingerprint, a.weights.model_fingerprint);
    for (x, y) in back
        .weights
        .iter()
        .flatten()
        .zip(a.weights.weights.iter().flatten())
    {
        assert!((x - y).abs() <= 1e-15 * y.abs().max(1e-300), "{x} vs {y}");
    }
    let mut other = m.clone();
    let mut params = other.predictor().params.clone();
    params[0] += 1.0;
    other = LeapModelEdit::with_predictor_params(other, params);
    let err = predict_adapted(&other, &back, &win.poses, None).unwrap_err();
    assert!(matches!(err, LeapError::Mismatch(_)), "{err}");
    std::fs::write(&path, b"{\"format_version\": 1").unwrap();
    let err = EnsembleWeights::load(&path).unwrap_err();
    assert!(err.to_string().contains("weights.json"), "{err}");
}

/// Test helper: a model with different predictor parameters.
struct LeapModelEdit;
impl LeapModelEdit {
    fn with_predictor_params(m: LeapModel, params: Vec<f32>) -> LeapModel {
        let dir = tempfile::tempdir().unwrap();
        m.save(dir.path()).unwrap();
        let mut back = LeapModel::load(dir.path()).unwrap();
        back.set_predictor_params(params).unwrap();
        back
    }
}

#[test]
fn bundle_round_trip_is_bit_exact() {
    let (m, _, _) = trained();
    let dir = tempfile::tempdir().unwrap();
    m.save(dir.path()).unwrap();
    let back = LeapModel::load(dir.path()).unwrap();
    assert_eq!(back.encoder(), m.encoder());
    assert_eq!(back.predictor(), m.predictor());
    assert_eq!(back.input_normalisation(), m.input_normalisation());
    assert_eq!(back.wrench_normalisation(), m.wrench_normalisation());
    assert_eq!(
        back.ensemble().unwrap().centroids,
        m.ensemble().unwrap().centroids
    );
    assert_eq!(back.scheme(), m.scheme());
    assert_eq!(back.fingerprint(), m.fingerprint());
    assert_eq!(
        back.training_summary().unwrap().epochs_run,
        m.training_summary().unwrap().epochs_run
    );
    // Only the two bundle files remain (temporaries renamed away).
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn bundle_corruption_is_reported_with_the_file_name() {
    let (m, _, _) = trained();
    let dir = tempfile::tempdir().unwrap();
    m.save(dir.path()).unwrap();
    let w = dir.path().join("model.safetensors");
    let j = dir.path().join("model.json");
    let good_w = std::fs::read(&w).unwrap();
    let good_j = std::fs::read_to_string(&j).unwrap();
    let expect = |needle: &str, file: &str| {
        let e = LeapModel::load(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains(file) && e.contains(needle),
            "error '{e}' should name {file} and say '{needle}'"
        );
    };
    std::fs::write(&w, &good_w[..good_w.len() / 2]).unwrap();
    expect("truncated", "model.safetensors");
    let mut flipped = good_w.clone();
    let last = flipped.len() - 3;
    flipped[last] ^= 0x40;
    std::fs::write(&w, &flipped).unwrap();
    expect("corrupted", "model.safetensors");
    std::fs::remove_file(&w).unwrap();
    expect("model.safetensors", "model.safetensors");
    std::fs::write(&w, &good_w).unwrap();
    std::fs::write(&j, &good_j[..good_j.len() / 3]).unwrap();
    expect("not a LEAP model description", "model.json");
    std::fs::write(
        &j,
        good_j.replacen("\"latent_dim\": 3", "\"latent_dim\": 4", 1),
    )
    .unwrap();
    expect("layer sizes", "model.json");
    std::fs::write(&j, &good_j).unwrap();
    assert!(LeapModel::load(dir.path()).is_ok());
}

#[test]
fn non_finite_inputs_name_the_sample() {
    let (m, _, _) = trained();
    let p = problem();
    let mut rec = p.recording("nan", vec![false; 4], 100, 40);
    rec.wrenches[7][2] = f64::NAN;
    let err = adapt(
        m,
        &Window {
            poses: &rec.poses,
            extra: None,
            wrenches: &rec.wrenches,
        },
        &AdaptConfig::default(),
    )
    .unwrap_err();
    assert!(
        matches!(err, LeapError::NonFinite { index: 7, .. }),
        "{err}"
    );
    rec.wrenches[7][2] = 0.0;
    rec.poses[12].translation.vector.x = f64::INFINITY;
    let err = m
        .predict_at_latent(&rec.poses, None, &[0.0; 3])
        .unwrap_err();
    assert!(
        matches!(err, LeapError::NonFinite { index: 12, .. }),
        "{err}"
    );
    let mut data = p.campaign(1, 50, 1);
    data[2].wrenches[3][0] = f64::NAN;
    let (mc, tc) = small_config();
    let err = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap_err();
    assert!(
        matches!(err, LeapError::NonFinite { index: 3, .. })
            && err.to_string().contains("recording 2"),
        "{err}"
    );
}

#[test]
fn dimension_mismatches_are_errors() {
    let (m, _, _) = trained();
    let p = problem();
    assert!(matches!(
        m.encode_mean(&[true; 5]).unwrap_err(),
        LeapError::DimensionMismatch {
            expected: 4,
            got: 5,
            ..
        }
    ));
    let rec = p.recording("x", vec![false; 4], 20, 1);
    let extra = vec![0.1; 20];
    let err = m
        .predict_at_latent(&rec.poses, Some(&extra), &[0.0; 3])
        .unwrap_err();
    assert!(err.to_string().contains("servo"), "{err}");
    assert!(matches!(
        m.predict_at_latent(&rec.poses, None, &[0.0; 2])
            .unwrap_err(),
        LeapError::DimensionMismatch { .. }
    ));
    let err = adapt(
        m,
        &Window {
            poses: &rec.poses,
            extra: None,
            wrenches: &rec.wrenches[..10],
        },
        &AdaptConfig::default(),
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            LeapError::DimensionMismatch {
                expected: 20,
                got: 10,
                ..
            }
        ),
        "{err}"
    );
    let mut data = p.campaign(1, 50, 1);
    data[1].damage.push(false);
    let (mc, tc) = small_config();
    let err = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap_err();
    assert!(
        matches!(
            err,
            LeapError::DimensionMismatch {
                expected: 4,
                got: 5,
                ..
            }
        ),
        "{err}"
    );
    let mut data = p.campaign(1, 50, 1);
    data[0].extra = Some(vec![0.0; 50]);
    assert!(LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).is_err());
}

#[test]
fn ensemble_falls_back_when_fewer_distinct_latents_than_k() {
    let (m, _, _) = trained();
    let mut m = m.clone();
    // dim 4, at most 2 damages: 1 + 4 + 6 = 11 distinct vectors < 30.
    m.build_ensemble(&EnsembleConfig {
        n_samples: 3000,
        ..EnsembleConfig::default()
    })
    .unwrap();
    let e = m.ensemble().unwrap();
    assert_eq!(e.k, 11);
    assert!(e.note.as_deref().unwrap().contains("11 distinct"));
}

#[test]
fn extra_input_model_trains_and_requires_the_extra() {
    let p = problem();
    let mut data = p.campaign(2, 100, 8);
    for r in &mut data {
        r.extra = Some(
            (0..r.poses.len())
                .map(|i| (i as f64 * 0.01).sin())
                .collect(),
        );
    }
    let (mc, mut tc) = small_config();
    tc.max_epochs = 2;
    let (m, _) = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
    assert_eq!(m.extra_dim(), 1);
    assert_eq!(m.predictor().sizes[0], 13);
    assert!(m
        .predict_at_latent(&data[0].poses, None, &[0.0; 3])
        .is_err());
    assert!(m
        .predict_at_latent(&data[0].poses, data[0].extra.as_deref(), &[0.0; 3])
        .is_ok());
}

#[test]
fn intact_mlp_baseline_has_no_latent_and_needs_intact_data() {
    use leap_method::baselines::train_intact_mlp;
    let p = problem();
    let data = p.campaign(2, 300, 12);
    let (mc, mut tc) = small_config();
    tc.max_epochs = 30;
    let (m, s) = train_intact_mlp(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
    assert_eq!(m.latent_dim(), 0);
    assert_eq!(m.predictor().sizes[0], 9);
    assert_eq!(
        s.train_samples + s.val_samples,
        2 * 300,
        "only the intact recordings"
    );
    let rec = p.recording("t", vec![false; 4], 300, 77);
    let pred = m.predict_at_latent(&rec.poses, None, &[]).unwrap();
    let zero = vec![[0.0; 6]; 300];
    assert!(mse_sum(&pred, &rec.wrenches) < 0.2 * mse_sum(&zero, &rec.wrenches));
    let damaged: Vec<LabelledRecording> = data
        .into_iter()
        .filter(|r| r.damage.iter().any(|d| *d))
        .collect();
    assert!(train_intact_mlp(&p.scheme, &damaged, &mc, &tc, &NoProgress).is_err());
}

/// A kill inside a save leaves `.NAME.tmp-PID-N` beside the file (the node's soak sees it
/// in about 3 of 100 kills); the next save by another process removes those of writers
/// that no longer run and keeps the rest (a live writer's, other files' temporaries).
#[test]
fn a_save_removes_the_temporaries_of_dead_writers() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("w.json");
    // 4294967 is above Linux's largest pid (2^22), so no such process runs.
    let dead = dir.path().join(".w.json.tmp-4294967-0");
    let live = dir
        .path()
        .join(format!(".w.json.tmp-{}-999", std::process::id()));
    let other = dir.path().join(".other.json.tmp-4294967-0");
    for f in [&dead, &live, &other] {
        std::fs::write(f, b"{half a file").unwrap();
    }
    bundle::write_atomic(&target, b"{}").unwrap();
    assert_eq!(std::fs::read(&target).unwrap(), b"{}");
    if cfg!(target_os = "linux") {
        assert!(!dead.exists(), "the dead writer's temporary is still there");
    }
    assert!(live.exists() && other.exists());
}
