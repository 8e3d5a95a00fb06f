//! Damage diagnosis on the synthetic problem: a small LEAP model trained on
//! intact and single-damage recordings must rank the true single damage of an
//! unseen recording first, with a proper posterior; bad windows are refused.

use leap_method::synthetic::SyntheticProblem;
use leap_method::*;

fn trained() -> &'static (SyntheticProblem, LeapModel) {
    static M: std::sync::OnceLock<(SyntheticProblem, LeapModel)> = std::sync::OnceLock::new();
    M.get_or_init(train)
}

fn train() -> (SyntheticProblem, LeapModel) {
    let mut p = SyntheticProblem::new(6, 2, 21);
    p.noise = 0.02;
    let data = p.campaign(3, 400, 2);
    let mc = ModelConfig {
        latent_dim: 3,
        encoder_hidden: vec![16],
        predictor_hidden: vec![48, 48],
        activation: Activation::Relu,
    };
    let tc = TrainConfig {
        max_epochs: 60,
        batch_size: 256,
        learning_rate: 3e-3,
        patience: 15,
        val_fraction: 0.34,
        seed: 3,
        ..TrainConfig::default()
    };
    let (m, _) = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
    (p, m)
}

#[test]
fn the_true_single_damage_ranks_first_and_the_posterior_is_proper() {
    let (p, m) = trained();
    let cfg = DiagnoseConfig::default();
    for k in 0..6 {
        let mut d = vec![false; 6];
        d[k] = true;
        // A fresh recording with a sensor bias the offset nuisance must absorb.
        let mut rec = p.recording("fresh", d, 500, 900 + k as u64);
        for w in &mut rec.wrenches {
            w[2] += 0.05;
        }
        let window = Window {
            poses: &rec.poses,
            extra: None,
            wrenches: &rec.wrenches,
        };
        let dg = diagnose(m, &window, &cfg).unwrap();
        let top = &dg.ranking[0];
        assert_eq!(
            top.coordinates,
            vec![k],
            "damage d{k}: ranking starts {:?}",
            dg.ranking
                .iter()
                .take(4)
                .map(|c| (&c.label, c.posterior))
                .collect::<Vec<_>>()
        );
        assert_eq!(top.label, format!("d{k}"));
        assert_eq!(dg.most_likely_coordinate(), Some(k));
        assert_eq!(dg.rank_of(&[k]), Some(0));
        // Intact, 6 singles, and pairs from the beam (dim 6, max 2 damages).
        assert!(dg.ranking.len() > 7 && dg.ranking.len() <= 1 + 6 + 15);
        let total: f64 = dg.ranking.iter().map(|c| c.posterior).sum();
        assert!((total - 1.0).abs() < 1e-9, "posterior sums to {total}");
        assert!(dg
            .ranking
            .windows(2)
            .all(|w| w[0].log_likelihood + w[0].log_prior >= w[1].log_likelihood + w[1].log_prior));
        assert_eq!(dg.single_log_likelihood[k], 0.0);
        assert!(dg.single_log_likelihood.iter().all(|&v| v <= 0.0));
        // 500 i.i.d. samples: the correlation correction must not invent dependence.
        assert!(dg.effective_samples.iter().all(|&v| v > 100.0), "{dg:?}");
        // and with that much data the answer is confident, not only first
        assert!(top.posterior > 0.5, "d{k}: posterior {}", top.posterior);
    }
    // The negative control: an intact HSA is diagnosed intact.
    let rec = p.recording("fresh", vec![false; 6], 500, 950);
    let window = Window {
        poses: &rec.poses,
        extra: None,
        wrenches: &rec.wrenches,
    };
    let dg = diagnose(m, &window, &cfg).unwrap();
    assert!(
        dg.ranking[0].coordinates.is_empty() && dg.ranking[0].posterior > 0.5,
        "intact: ranking starts {:?}",
        dg.ranking
            .iter()
            .take(3)
            .map(|c| (&c.label, c.posterior))
            .collect::<Vec<_>>()
    );
}

#[test]
fn short_or_non_finite_windows_are_refused_with_a_reason() {
    let (p, m) = trained();
    let rec = p.recording("x", vec![false; 6], 10, 5);
    let w = Window {
        poses: &rec.poses,
        extra: None,
        wrenches: &rec.wrenches,
    };
    let e = diagnose(m, &w, &DiagnoseConfig::default()).unwrap_err();
    assert!(e.to_string().contains("at least 20"), "{e}");
    let mut rec = p.recording("x", vec![false; 6], 100, 5);
    rec.wrenches[7][3] = f64::NAN;
    let w = Window {
        poses: &rec.poses,
        extra: None,
        wrenches: &rec.wrenches,
    };
    let e = diagnose(m, &w, &DiagnoseConfig::default()).unwrap_err();
    assert!(e.to_string().contains("sample 7"), "{e}");
}
