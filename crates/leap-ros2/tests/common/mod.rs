//! Shared by the DDS test and benchmark: a tiny LEAP model bundle, trained in
//! seconds on the synthetic problem of leap-method, so no simulator is needed.

pub mod peer;
pub mod wrist;

use leap_ros2::netns::{reexec_in_private_netns, Netns, SKIP_ENV};

/// Runs the test `test` of this binary (by its exact name) in a private network namespace,
/// so DDS discovery stays off every real interface: true inside the namespace, where the
/// test body goes on; false outside, once the copy inside has passed, or when
/// `LEAP_SKIP_DDS_TESTS=1`. A failure inside (or of the re-exec) panics here.
#[allow(dead_code)]
pub fn inside_private_netns(test: &str, extra: &[&str]) -> bool {
    let mut args = vec![test, "--exact", "--nocapture", "--test-threads=1"];
    args.extend_from_slice(extra);
    match reexec_in_private_netns(&args) {
        Ok(Netns::Inside) => true,
        Ok(Netns::RanInside) => false,
        Ok(Netns::Skipped) => {
            eprintln!("skipped: {SKIP_ENV}=1");
            false
        }
        Err(e) => panic!("{e}"),
    }
}

use leap_method::synthetic::SyntheticProblem;
use leap_method::{Activation, EnsembleConfig, LeapModel, ModelConfig, NoProgress, TrainConfig};

#[allow(dead_code)]
pub fn tiny_model() -> (LeapModel, SyntheticProblem) {
    tiny(false)
}

/// The same with a servo-angle input (extra dimension 1), so the node needs JointState.
#[allow(dead_code)]
pub fn tiny_servo_model() -> (LeapModel, SyntheticProblem) {
    tiny(true)
}

fn tiny(servo: bool) -> (LeapModel, SyntheticProblem) {
    let problem = SyntheticProblem::new(4, 1, 7);
    let mut data = problem.campaign(2, 300, 1);
    if servo {
        for r in &mut data {
            // The servo sweep the Cyclone test drives (0.4 sin(0.37 k) rad), so its
            // adaptation window lies inside the training inputs and the guard judges it.
            r.extra = Some(
                (0..r.poses.len())
                    .map(|k| 0.4 * (k as f64 * 0.37).sin())
                    .collect(),
            );
        }
    }
    let model_cfg = ModelConfig {
        latent_dim: 2,
        encoder_hidden: vec![8],
        predictor_hidden: vec![16, 16],
        activation: Activation::Relu,
    };
    let train = TrainConfig {
        max_epochs: 3,
        batch_size: 256,
        ..TrainConfig::default()
    };
    let (mut model, _) = LeapModel::train(&problem.scheme, &data, &model_cfg, &train, &NoProgress)
        .expect("tiny model trains");
    model
        .build_ensemble(&EnsembleConfig {
            n_samples: 400,
            k: 6,
            n_restarts: 2,
            max_iterations: 100,
            ..EnsembleConfig::default()
        })
        .expect("ensemble builds");
    (model, problem)
}
