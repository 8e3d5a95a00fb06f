//! Multi-actuator LEAP on the synthetic problem: the carried member outputs against an
//! independent path (per-member prediction + hand-written adjoint), exact recovery of
//! known per-actuator weights on noise-free data, the prior of the ridge fallback, and
//! the bad-input errors.

#![allow(clippy::needless_range_loop)]

use leap_method::synthetic::SyntheticProblem;
use leap_method::*;
use nalgebra::{Isometry3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;

const ACTUATORS: usize = 3;
const K: usize = 6;

fn model() -> &'static LeapModel {
    static M: OnceLock<LeapModel> = OnceLock::new();
    M.get_or_init(|| {
        let p = SyntheticProblem::new(4, 2, 11);
        let data = p.campaign(2, 300, 1);
        let mc = ModelConfig {
            latent_dim: 3,
            encoder_hidden: vec![16],
            predictor_hidden: vec![32, 32],
            activation: Activation::Relu,
        };
        let tc = TrainConfig {
            max_epochs: 15,
            batch_size: 256,
            learning_rate: 3e-3,
            val_fraction: 0.0,
            seed: 2,
            ..TrainConfig::default()
        };
        let (mut m, _) = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
        m.build_ensemble(&EnsembleConfig {
            n_samples: 1000,
            k: K,
            n_restarts: 2,
            ..EnsembleConfig::default()
        })
        .unwrap();
        m
    })
}

/// Per actuator: poses and per-sample base transforms (a ring of bases, each turned by a
/// time-varying "servo" angle about its own z axis).
fn inputs(n: usize, seed: u64) -> (Vec<Vec<Pose>>, Vec<Vec<Pose>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut poses = Vec::new();
    let mut bases = Vec::new();
    for a in 0..ACTUATORS {
        poses.push(SyntheticProblem::poses(n, &mut rng));
        let ang = a as f64 * 2.0 * std::f64::consts::PI / ACTUATORS as f64;
        bases.push(
            (0..n)
                .map(|_| {
                    let servo = rng.random_range(-0.8..0.8);
                    Isometry3::new(
                        Vector3::new(0.045 * ang.cos(), 0.045 * ang.sin(), 0.0),
                        Vector3::new(0.26 * ang.sin(), -0.26 * ang.cos(), ang + servo),
                    )
                })
                .collect(),
        );
    }
    (poses, bases)
}

fn actuator_inputs<'a>(poses: &'a [Vec<Pose>], bases: &'a [Vec<Pose>]) -> Vec<ActuatorInputs<'a>> {
    poses
        .iter()
        .zip(bases)
        .map(|(p, b)| ActuatorInputs {
            poses: p,
            extra: None,
            t_common_base: b,
        })
        .collect()
}

/// The total wrench of known weights computed without the multi module: one member at a
/// time through `predict_at_latent`, carried by hand (R f, R tau + p x R f).
fn independent_total(
    m: &LeapModel,
    poses: &[Vec<Pose>],
    bases: &[Vec<Pose>],
    w: &[Vec<[f64; 6]>],
) -> Vec<Wrench> {
    let ens = m.ensemble().unwrap();
    let l = m.latent_dim();
    let n = poses[0].len();
    let mut out = vec![[0.0; 6]; n];
    for a in 0..poses.len() {
        for i in 0..ens.k {
            let z = &ens.centroids[i * l..(i + 1) * l];
            let pred = m.predict_at_latent(&poses[a], None, z).unwrap();
            for s in 0..n {
                let r = bases[a][s].rotation;
                let p = bases[a][s].translation.vector;
                let f = r * Vector3::new(pred[s][0], pred[s][1], pred[s][2]);
                let t = r * Vector3::new(pred[s][3], pred[s][4], pred[s][5]) + p.cross(&f);
                let wc = [f.x, f.y, f.z, t.x, t.y, t.z];
                for c in 0..6 {
                    out[s][c] += w[a][i][c] * wc[c];
                }
            }
        }
    }
    out
}

fn random_weights(seed: u64) -> Vec<Vec<[f64; 6]>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..ACTUATORS)
        .map(|_| {
            (0..K)
                .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
                .collect()
        })
        .collect()
}

fn as_multi(m: &LeapModel, w: &[Vec<[f64; 6]>]) -> MultiEnsembleWeights {
    let mut mw = MultiEnsembleWeights::uniform(m, w.len()).unwrap();
    for (a, e) in mw.actuators.iter_mut().enumerate() {
        e.weights = w[a].clone();
    }
    mw
}

#[test]
fn carried_members_agree_with_per_member_prediction_and_hand_adjoint() {
    let m = model();
    let (poses, bases) = inputs(200, 4);
    let acts = actuator_inputs(&poses, &bases);
    let truth = random_weights(5);
    let fast = predict_multi(m, &as_multi(m, &truth), &acts).unwrap();
    let slow = independent_total(m, &poses, &bases, &truth);
    let scale = slow
        .iter()
        .flat_map(|w| w.iter())
        .map(|v| v.abs())
        .fold(0.0, f64::max);
    for s in 0..fast.len() {
        for c in 0..6 {
            assert!(
                (fast[s][c] - slow[s][c]).abs() < 1e-5 * scale.max(1.0),
                "sample {s} comp {c}: {} vs {}",
                fast[s][c],
                slow[s][c]
            );
        }
    }
}

#[test]
fn adaptation_recovers_known_per_actuator_weights_exactly() {
    let m = model();
    let n = 1500;
    let (poses, bases) = inputs(n, 7);
    let acts = actuator_inputs(&poses, &bases);
    let truth = random_weights(8);
    // Targets as an exact combination of the very matrix the solver sees.
    let members = carried_member_outputs(m, &acts).unwrap();
    let targets = leap_method::multi::combine_carried(&members, n, &as_multi(m, &truth)).unwrap();
    let cfg = AdaptConfig {
        solver: Solver::Svd,
        max_condition: 1e12,
        blocked_cv_folds: 0,
        ..AdaptConfig::default()
    };
    let a = adapt_multi(
        m,
        &MultiWindow {
            actuators: &acts,
            wrenches: &targets,
        },
        &cfg,
    )
    .unwrap();
    assert!(a.ridge_lambda.is_none(), "{:?}", a.notes);
    assert_eq!(a.actuators, ACTUATORS);
    let cond = a.condition_number.iter().cloned().fold(0.0, f64::max);
    for ac in 0..ACTUATORS {
        for i in 0..K {
            for c in 0..6 {
                let got = a.weights.actuators[ac].weights[i][c];
                assert!(
                    (got - truth[ac][i][c]).abs() < 1e-7 * cond.max(1.0),
                    "actuator {ac} member {i} comp {c}: {got} vs {} (cond {cond:.2e})",
                    truth[ac][i][c]
                );
            }
        }
    }
    // And the adapted weights predict a fresh window of the same mechanism.
    let (p2, b2) = inputs(300, 9);
    let a2 = actuator_inputs(&p2, &b2);
    let pred = predict_multi(m, &a.weights, &a2).unwrap();
    let want = independent_total(m, &p2, &b2, &truth);
    let mse: f64 = mse_per_component(&pred, &want).iter().sum();
    let energy: f64 = want
        .iter()
        .flat_map(|w| w.iter())
        .map(|v| v * v)
        .sum::<f64>()
        / 300.0;
    assert!(mse < 1e-8 * energy, "mse {mse} energy {energy}");
}

#[test]
fn ridge_prior_is_every_actuator_at_its_ensemble_mean() {
    // A window far too short for 18 weights per component: ridge towards the prior, which
    // for targets produced by the uniform weights must return them (zero penalty cost).
    let m = model();
    let n = 40;
    let (poses, bases) = inputs(n, 12);
    let acts = actuator_inputs(&poses, &bases);
    let uniform = MultiEnsembleWeights::uniform(m, ACTUATORS).unwrap();
    let targets = predict_multi(m, &uniform, &acts).unwrap();
    let a = adapt_multi(
        m,
        &MultiWindow {
            actuators: &acts,
            wrenches: &targets,
        },
        &AdaptConfig::default(),
    )
    .unwrap();
    assert!(a.ridge_lambda.is_some());
    assert!(
        a.notes.iter().any(|s| s.contains("ensemble mean")),
        "{:?}",
        a.notes
    );
    for e in &a.weights.actuators {
        for r in &e.weights {
            for c in 0..6 {
                assert!((r[c] - 1.0 / K as f64).abs() < 1e-4, "{r:?}");
            }
        }
    }
}

#[test]
fn multi_weights_round_trip_and_bad_inputs_are_named() {
    let m = model();
    let (poses, bases) = inputs(50, 3);
    let acts = actuator_inputs(&poses, &bases);
    let w = as_multi(m, &random_weights(1));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.json");
    w.save(&path).unwrap();
    let back = MultiEnsembleWeights::load(&path).unwrap();
    // serde_json's float parsing may differ in the last bit.
    assert_eq!(back.actuator_count(), w.actuator_count());
    for (b, o) in back.actuators.iter().zip(&w.actuators) {
        assert_eq!(b.model_fingerprint, o.model_fingerprint);
        for (rb, ro) in b.weights.iter().zip(&o.weights) {
            for c in 0..6 {
                assert!((rb[c] - ro[c]).abs() < 1e-14, "{rb:?} vs {ro:?}");
            }
        }
    }
    back.check(m, ACTUATORS).unwrap();
    // Wrong actuator count.
    let e = predict_multi(m, &w, &acts[..2]).unwrap_err();
    assert!(e.to_string().contains("3 actuators"), "{e}");
    // Base transforms of the wrong length.
    let short = [ActuatorInputs {
        poses: &poses[0],
        extra: None,
        t_common_base: &bases[0][..10],
    }];
    let e = carried_member_outputs(m, &short).unwrap_err();
    assert!(
        e.to_string().contains("base transforms of actuator 0"),
        "{e}"
    );
    // Wrenches of the wrong length.
    let e = adapt_multi(
        m,
        &MultiWindow {
            actuators: &acts,
            wrenches: &[[0.0; 6]; 3],
        },
        &AdaptConfig::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("wrenches vs poses"), "{e}");
    // A non-finite base transform names the sample.
    let mut bad = bases[1].clone();
    bad[7].translation.vector.x = f64::NAN;
    let acts_bad = [
        acts[0],
        ActuatorInputs {
            poses: &poses[1],
            extra: None,
            t_common_base: &bad,
        },
    ];
    let e = carried_member_outputs(m, &acts_bad).unwrap_err();
    assert!(e.to_string().contains("sample 7"), "{e}");
    // A corrupted file is refused naming the file.
    std::fs::write(&path, "{\"format_version\": 1}").unwrap();
    let e = MultiEnsembleWeights::load(&path).unwrap_err();
    assert!(e.to_string().contains("w.json"), "{e}");
}
