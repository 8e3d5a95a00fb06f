//! Do no harm and calibrated uncertainty (`leap_method::trust`): the verdict on
//! windows that can and cannot support new weights, the per-component check against
//! the weights in use, the posterior's standard deviations on held-out data, and the
//! weights file round trip. Member outputs are synthetic (no training), except in the
//! last test, so every check runs in well under a second.

#![allow(clippy::needless_range_loop)]

use leap_method::synthetic::SyntheticProblem;
use leap_method::trust::{coverage, std_from_members};
use leap_method::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const K: usize = 8;
const F: usize = 9;

/// Member outputs of a synthetic ensemble: member i, component c is a fixed random
/// nonlinear function of the standardised features.
struct Toy {
    coef: Vec<f64>, // [i][c][j]
}

impl Toy {
    fn new(seed: u64) -> Toy {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Toy {
            coef: (0..K * 6 * F).map(|_| rng.sample(StandardNormal)).collect(),
        }
    }
    fn members(&self, x: &[f32], n: usize) -> Vec<f32> {
        let mut out = vec![0.0f32; K * n * 6];
        for i in 0..K {
            for s in 0..n {
                for c in 0..6 {
                    let mut v = 0.0f64;
                    for j in 0..F {
                        let xv = x[s * F + j] as f64;
                        v += self.coef[(i * 6 + c) * F + j] * (xv + 0.3 * xv * xv);
                    }
                    out[(i * n + s) * 6 + c] = v as f32;
                }
            }
        }
        out
    }
}

fn features(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * F)
        .map(|_| rng.sample::<f64, _>(StandardNormal) as f32)
        .collect()
}

fn targets(members: &[f32], n: usize, a: &[[f64; 6]], noise: f64, seed: u64) -> Vec<Wrench> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|s| {
            std::array::from_fn(|c| {
                let mut v: f64 = (0..K)
                    .map(|i| a[i][c] * members[(i * n + s) * 6 + c] as f64)
                    .sum();
                v += noise * rng.sample::<f64, _>(StandardNormal);
                v
            })
        })
        .collect()
}

fn uniform() -> Vec<[f64; 6]> {
    vec![[1.0 / K as f64; 6]; K]
}

fn truth_weights() -> Vec<[f64; 6]> {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    (0..K)
        .map(|_| std::array::from_fn(|_| rng.random_range(-0.5..1.0)))
        .collect()
}

fn judge(
    x: &[f32],
    t: &[Wrench],
    m: &[f32],
    prev: &[[f64; 6]],
    g: &GuardConfig,
) -> trust::JudgedWeights {
    judge_weights(m, K, t, x, F, prev, None, g).unwrap()
}

#[test]
fn informative_window_is_accepted_and_its_bands_are_calibrated_on_held_out_data() {
    let toy = Toy::new(1);
    let n = 2000;
    let x = features(n, 2);
    let m = toy.members(&x, n);
    let a = truth_weights();
    let t = targets(&m, n, &a, 0.5, 3);
    let j = judge(&x, &t, &m, &uniform(), &GuardConfig::default());
    assert_eq!(
        j.judgement.verdict,
        Verdict::Accepted,
        "{:?}",
        j.judgement.reasons
    );
    assert!(j.judgement.components.iter().all(|c| c.accepted));
    for i in 0..K {
        for c in 0..6 {
            assert!((j.weights[i][c] - a[i][c]).abs() < 0.05, "w[{i}][{c}]");
        }
    }
    // Held-out data from the same process: errors inside 1 and 2 sigma near 68% / 95%.
    let nt = 4000;
    let xt = features(nt, 4);
    let mt = toy.members(&xt, nt);
    let tt = targets(&mt, nt, &a, 0.5, 5);
    let (mean, std) = std_from_members(&mt, nt, K, &j.weights, &j.posterior);
    let (c1, c2) = coverage(&mean, &std, &j.posterior.band_ratio_2(), &tt);
    for c in 0..6 {
        assert!((c1[c] - 0.683).abs() < 0.05, "1 sigma {c1:?}");
        assert!((c2[c] - 0.954).abs() < 0.03, "2 sigma {c2:?}");
    }
}

#[test]
fn weights_already_right_are_kept() {
    let toy = Toy::new(6);
    let n = 1500;
    let x = features(n, 7);
    let m = toy.members(&x, n);
    let a = truth_weights();
    let t = targets(&m, n, &a, 1.0, 8);
    let j = judge(&x, &t, &m, &a, &GuardConfig::default());
    assert!(
        matches!(
            j.judgement.verdict,
            Verdict::KeptPrevious | Verdict::PartiallyAccepted
        ),
        "{:?}",
        j.judgement.verdict
    );
    let kept = j
        .judgement
        .components
        .iter()
        .filter(|c| !c.accepted)
        .count();
    assert!(kept >= 4, "{:?}", j.judgement.components);
    // Whatever it chose, kept or accepted, is no worse than the truth on fresh
    // data from the same process (not the guard's own held-out split).
    let nf = 3000;
    let xf = features(nf, 70);
    let mf = toy.members(&xf, nf);
    let tf = targets(&mf, nf, &a, 1.0, 80);
    let (chosen, truth) = (mse_of(&mf, nf, &j.weights, &tf), mse_of(&mf, nf, &a, &tf));
    for c in 0..6 {
        assert!(
            chosen[c] <= 1.01 * truth[c],
            "component {c}: {} fresh against {} for the truth ({:?})",
            chosen[c],
            truth[c],
            j.judgement.components[c]
        );
    }
}

#[test]
fn windows_that_cannot_support_weights_are_refused_and_keep_the_previous_weights() {
    let toy = Toy::new(9);
    let a = truth_weights();
    let prev = uniform();
    let g = GuardConfig::default();
    let check = |x: &[f32], n: usize, want: Verdict, what: &str| {
        let m = toy.members(x, n);
        let t = targets(&m, n, &a, 0.1, 10);
        let j = judge(x, &t, &m, &prev, &g);
        assert_eq!(
            j.judgement.verdict, want,
            "{what}: {:?}",
            j.judgement.reasons
        );
        assert!(!j.judgement.reasons.is_empty(), "{what}");
        assert_eq!(j.weights, prev, "{what}: weights must stay");
        // --force writes the candidate and says so.
        let f = judge(
            x,
            &t,
            &m,
            &prev,
            &GuardConfig {
                force: true,
                ..g.clone()
            },
        );
        assert_eq!(f.judgement.verdict, want);
        assert!(f.judgement.forced);
        assert_eq!(f.weights, f.candidate, "{what}");
    };
    // Two samples (0.02 s at 100 Hz).
    check(
        &features(2, 11),
        2,
        Verdict::InsufficientExcitation,
        "two samples",
    );
    // Constant pose.
    let n = 1000;
    let c: Vec<f32> = (0..n).flat_map(|_| [0.3f32; F]).collect();
    check(&c, n, Verdict::InsufficientExcitation, "constant");
    // One motion: only two features move.
    let mut one = features(n, 12);
    for s in 0..n {
        for j in 2..F {
            one[s * F + j] = 0.1;
        }
    }
    check(&one, n, Verdict::InsufficientExcitation, "one motion");
    // Slow motion: 1000 samples of a strongly autocorrelated path hold few independent
    // looks (about 11 here), against a bar of 20.
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut v = [0.0f64; F];
    let slow: Vec<f32> = (0..n)
        .flat_map(|_| {
            for j in 0..F {
                v[j] = 0.998 * v[j] + 0.063 * rng.sample::<f64, _>(StandardNormal);
            }
            v.map(|x| x as f32)
        })
        .collect();
    let m = toy.members(&slow, n);
    let t = targets(&m, n, &a, 0.1, 14);
    let strict = GuardConfig {
        min_effective_samples: 20.0,
        ..g.clone()
    };
    let j = judge(&slow, &t, &m, &prev, &strict);
    assert!(
        j.judgement.window.autocorrelation_time_samples > 50.0,
        "{:?}",
        j.judgement.window
    );
    assert_eq!(j.judgement.verdict, Verdict::InsufficientExcitation);
    // The same number of independent samples passes that bar.
    let x = features(n, 17);
    let m = toy.members(&x, n);
    let t = targets(&m, n, &a, 0.1, 18);
    let j = judge(&x, &t, &m, &prev, &strict);
    assert!(j.judgement.window.effective_samples > 500.0);
    assert!(
        !j.judgement.verdict.is_refusal(),
        "{:?}",
        j.judgement.reasons
    );
    // Far outside the training poses.
    let far: Vec<f32> = features(n, 15).iter().map(|v| v + 6.0).collect();
    check(&far, n, Verdict::OutsideTrainingPoses, "outside");
}

#[test]
fn autocorrelation_time_counts_independent_samples() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut v = 0.0;
    // AR(1), phi = 0.95: tau = 39.
    let ar: Vec<f64> = (0..40000)
        .map(|_| {
            v = 0.95 * v + rng.sample::<f64, _>(StandardNormal);
            v
        })
        .collect();
    let tau = trust::integrated_autocorrelation_time(&ar);
    assert!((33.0..46.0).contains(&tau), "tau {tau}");
}

#[test]
fn guarded_adaptation_on_a_trained_model_round_trips_its_file_and_predicts_with_std() {
    let p = SyntheticProblem::new(3, 2, 21);
    let data = p.campaign(2, 300, 1);
    let (mc, tc) = (
        ModelConfig {
            latent_dim: 3,
            encoder_hidden: vec![16],
            predictor_hidden: vec![32],
            activation: Activation::Relu,
        },
        TrainConfig {
            max_epochs: 25,
            batch_size: 256,
            learning_rate: 3e-3,
            seed: 2,
            ..TrainConfig::default()
        },
    );
    let (mut model, _) = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
    model
        .build_ensemble(&EnsembleConfig {
            n_samples: 500,
            k: 6,
            n_restarts: 2,
            ..EnsembleConfig::default()
        })
        .unwrap();
    let d = vec![true, false, true];
    let win = p.recording("s", d.clone(), 1500, 30);
    let w = Window {
        poses: &win.poses,
        extra: None,
        wrenches: &win.wrenches,
    };
    let g = adapt_guarded(&model, &w, &GuardConfig::default(), None).unwrap();
    assert!(
        !g.judgement.verdict.is_refusal(),
        "{:?}",
        g.judgement.reasons
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.json");
    g.weights.save(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("\"verdict\""), "verdict in the file");
    // Old readers read the new file; the new reader reads it back whole.
    let plain = EnsembleWeights::load(&path).unwrap();
    let close = |a: &[[f64; 6]], b: &[[f64; 6]]| {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .all(|(x, y)| (x - y).abs() <= 1e-14 * (1.0 + y.abs()))
    };
    assert!(close(&plain.weights, &g.weights.weights.weights));
    let back = TrustedWeights::load(&path).unwrap();
    assert!(close(&back.weights.weights, &g.weights.weights.weights));
    assert_eq!(back.verdict, g.weights.verdict);
    assert_eq!(
        back.posterior.as_ref().unwrap().components.len(),
        g.weights.posterior.as_ref().unwrap().components.len()
    );
    assert_eq!(
        back.judgement.as_ref().unwrap().reasons,
        g.judgement.reasons
    );
    let test = p.recording("s", d, 500, 31);
    let (mean, std) = predict_adapted_with_std(&model, &back, &test.poses, None).unwrap();
    let plain_pred = predict_adapted(&model, &plain, &test.poses, None).unwrap();
    for (a, b) in mean.iter().zip(&plain_pred) {
        for c in 0..6 {
            assert!((a[c] - b[c]).abs() < 1e-9 * (1.0 + b[c].abs()));
        }
    }
    assert!(std
        .iter()
        .all(|s| s.iter().all(|v| v.is_finite() && *v > 0.0)));
    // The bands mean what they say on a fresh recording of the same state.
    let ratio2 = back.posterior.as_ref().unwrap().band_ratio_2();
    let (c1, c2) = coverage(&mean, &std, &ratio2, &test.wrenches);
    eprintln!("fresh coverage: 1 sigma {c1:?}, 2 sigma {c2:?}");
    for c in 0..6 {
        assert!((c1[c] - 0.683).abs() < 0.15, "1 sigma {c1:?}");
        assert!(c2[c] > 0.85, "2 sigma {c2:?}");
    }
    // The live one-sample predictor gives the batched mean and std (the node's path).
    let mut live = AdaptedPredictor::with_trusted(&model, &back).unwrap();
    assert!(live.has_std());
    for (s, pose) in test.poses.iter().enumerate().step_by(37) {
        let (m1, s1) = live.predict_with_std(pose, None).unwrap();
        let s1 = s1.expect("weights with a posterior give a std");
        // One row through the network against a batched GEMM: f32 rounding apart.
        for c in 0..6 {
            let (dm, ds) = ((m1[c] - mean[s][c]).abs(), (s1[c] - std[s][c]).abs());
            assert!(
                dm <= 1e-5 * (1.0 + mean[s][c].abs()),
                "{c}: {} vs {}",
                m1[c],
                mean[s][c]
            );
            assert!(
                ds <= 1e-5 * (1.0 + std[s][c]),
                "{c}: {} vs {}",
                s1[c],
                std[s][c]
            );
        }
    }
    let mut no_std = AdaptedPredictor::new(&model, &plain).unwrap();
    assert!(
        !no_std.has_std()
            && no_std
                .predict_with_std(&test.poses[0], None)
                .unwrap()
                .1
                .is_none()
    );
    // A second window of the same state against these weights: nothing new to learn,
    // so most components keep them.
    let again = p.recording("s", vec![true, false, true], 1500, 32);
    let w2 = Window {
        poses: &again.poses,
        extra: None,
        wrenches: &again.wrenches,
    };
    let g2 = adapt_guarded(&model, &w2, &GuardConfig::default(), Some(&back)).unwrap();
    assert!(!g2.judgement.verdict.is_refusal());
    let accepted = g2
        .judgement
        .components
        .iter()
        .filter(|c| c.accepted)
        .count();
    assert!(accepted <= 2, "{:?}", g2.judgement.components);
    // Weights without a posterior: a clear error, not silent zeros.
    let e = predict_adapted_with_std(&model, &TrustedWeights::plain(plain), &test.poses, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("posterior"), "{e}");
}

/// Mean over components of the MSE of weights `w` on member outputs `m` against `t`.
fn mse_of(m: &[f32], n: usize, w: &[[f64; 6]], t: &[Wrench]) -> [f64; 6] {
    std::array::from_fn(|c| {
        (0..n)
            .map(|s| {
                let p: f64 = (0..K)
                    .map(|i| w[i][c] * m[(i * n + s) * 6 + c] as f64)
                    .sum();
                (p - t[s][c]).powi(2)
            })
            .sum::<f64>()
            / n as f64
    })
}

#[test]
fn an_episode_no_weighting_explains_does_not_steer_the_weights() {
    // The window holds a real change (truth weights, not the uniform ones in use) and,
    // in its last fifth, an episode the ensemble cannot explain (a large error that a
    // contorted weighting of two members happens to follow). On fresh data without
    // the episode, the weights in use must not be replaced by worse ones. (The guard
    // without robust weighting and gap passes this one too; the next test is one it
    // fails.)
    let toy = Toy::new(21);
    let n = 2500;
    let x = features(n, 22);
    let m = toy.members(&x, n);
    let a = truth_weights();
    let mut t = targets(&m, n, &a, 0.3, 23);
    for s in 4 * n / 5..n {
        for c in 0..6 {
            let d = m[s * 6 + c] as f64 - m[(n + s) * 6 + c] as f64;
            t[s][c] += 12.0 * d + 20.0;
        }
    }
    let nt = 3000;
    let xt = features(nt, 24);
    let mt = toy.members(&xt, nt);
    let tt = targets(&mt, nt, &a, 0.3, 25);
    let prev = uniform();
    let before = mse_of(&mt, nt, &prev, &tt);
    let j = judge(&x, &t, &m, &prev, &GuardConfig::default());
    let after = mse_of(&mt, nt, &j.weights, &tt);
    for c in 0..6 {
        assert!(
            after[c] <= before[c] * 1.01,
            "component {c}: before {} after {} ({:?})",
            before[c],
            after[c],
            j.judgement.reasons
        );
    }
    // And the real change is still learnt.
    assert!(
        after.iter().sum::<f64>() < 0.5 * before.iter().sum::<f64>(),
        "before {before:?} after {after:?}"
    );
}

#[test]
fn heavy_tailed_errors_get_probability_bands_not_gaussian_ones() {
    // Student-t (3 dof) noise: one Gaussian std cannot hold 68.3% and 95.4% at once
    // (a std fitted by likelihood gives ~80% / 95%, a 68% one ~68% / 90%). The quantile
    // calibration on the window's held-out residuals gives both on fresh data.
    let toy = Toy::new(31);
    let a = truth_weights();
    let t_noise = |n: usize, seed: u64| -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n * 6)
            .map(|_| {
                let z: f64 = rng.sample(StandardNormal);
                let chi: f64 = (0..3)
                    .map(|_| rng.sample::<f64, _>(StandardNormal).powi(2))
                    .sum();
                0.5 * z / (chi / 3.0).sqrt()
            })
            .collect()
    };
    let make = |n: usize, seed: u64| {
        let x = features(n, seed);
        let m = toy.members(&x, n);
        let mut t = targets(&m, n, &a, 0.0, seed + 1);
        let e = t_noise(n, seed + 2);
        for s in 0..n {
            for c in 0..6 {
                t[s][c] += e[s * 6 + c];
            }
        }
        (x, m, t)
    };
    let n = 3000;
    let (x, m, t) = make(n, 32);
    let j = judge(&x, &t, &m, &uniform(), &GuardConfig::default());
    let nt = 6000;
    let (_, mt, tt) = make(nt, 40);
    let (mean, std) = std_from_members(&mt, nt, K, &j.weights, &j.posterior);
    let ratio = j.posterior.band_ratio_2();
    let (c1, c2) = coverage(&mean, &std, &ratio, &tt);
    for c in 0..6 {
        assert!((c1[c] - 0.683).abs() < 0.04, "1 sigma {c1:?}");
        assert!((c2[c] - 0.954).abs() < 0.02, "2 sigma {c2:?}");
        assert!(
            ratio[c] > 2.2,
            "heavy tails need a wider 95% band: {ratio:?}"
        );
    }
    // The Gaussian reading of the same std (2 x std) falls short of 95.4%.
    let (_, g2) = coverage(&mean, &std, &[2.0; 6], &tt);
    assert!(g2.iter().all(|v| *v < 0.93), "{g2:?}");
}

#[test]
fn the_robust_guard_learns_a_change_through_an_episode_that_bends_least_squares() {
    // A small real change (30% of the way from the weights in use to other weights) and,
    // in the window's last fifth, an episode whose error is a multiple of the difference
    // of two members, signed so that the weights in use look worse than the truth on
    // it: the shape of the demo's VC A3 specimen 1 (a compression episode that least
    // squares followed with |weights| summing to 54). Plain least squares bends to the
    // episode, and the held-out check then keeps the weights in use or takes bent
    // ones; biweight sample weights in the fit and in the judgement learn the change.
    // Without `GuardConfig::robust` this test fails (the second assertion shows how).
    let toy = Toy::new(21);
    let n = 2500;
    let x = features(n, 22);
    let m = toy.members(&x, n);
    let prev = uniform();
    let far = truth_weights();
    let a: Vec<[f64; 6]> = (0..K)
        .map(|i| std::array::from_fn(|c| prev[i][c] + 0.3 * (far[i][c] - prev[i][c])))
        .collect();
    let mut t = targets(&m, n, &a, 0.3, 23);
    let ep0 = n - n / 5;
    for c in 0..6 {
        let d = |s: usize| m[s * 6 + c] as f64 - m[(n + s) * 6 + c] as f64;
        let change = |s: usize| -> f64 {
            (0..K)
                .map(|i| (a[i][c] - prev[i][c]) * m[(i * n + s) * 6 + c] as f64)
                .sum()
        };
        let sign = (ep0..n).map(|s| d(s) * change(s)).sum::<f64>().signum();
        for s in ep0..n {
            t[s][c] += sign * 2.0 * d(s);
        }
    }
    let nt = 3000;
    let xt = features(nt, 24);
    let mt = toy.members(&xt, nt);
    let tt = targets(&mt, nt, &a, 0.3, 25);
    let before = mse_of(&mt, nt, &prev, &tt);
    let robust = judge(&x, &t, &m, &prev, &GuardConfig::default());
    let after = mse_of(&mt, nt, &robust.weights, &tt);
    for c in 0..6 {
        assert!(
            after[c] < 0.25 * before[c],
            "component {c}: before {} after {} ({:?})",
            before[c],
            after[c],
            robust.judgement.reasons
        );
    }
    let plain = GuardConfig {
        robust: false,
        heldout_gap: false,
        ..GuardConfig::default()
    };
    let j = judge(&x, &t, &m, &prev, &plain);
    let after_plain = mse_of(&mt, nt, &j.weights, &tt);
    let ratio = |v: [f64; 6]| (0..6).map(|c| v[c] / before[c]).sum::<f64>() / 6.0;
    assert!(
        ratio(after_plain) > 3.0 * ratio(after),
        "the guard without biweights: {:.3} of the error before, robust {:.3}",
        ratio(after_plain),
        ratio(after)
    );
}
