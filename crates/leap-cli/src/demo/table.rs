//! The demo's table on stdout: what a newcomer reads first.

use super::report::{DamageResult, GroupSummary, Report};
use super::DemoSettings;
use crate::units::COMPONENTS;

fn pct(r: f64) -> String {
    if r.is_finite() {
        format!("{:>6.1}%", r * 100.0)
    } else {
        "    n/a".to_string()
    }
}

fn mean6(v: &[f64; 6]) -> f64 {
    v.iter().sum::<f64>() / 6.0
}

fn rows(title: &str, results: &[DamageResult]) {
    if results.is_empty() {
        return;
    }
    println!("\n{title}");
    println!(
        "  {:<18} {:>12} {:>12} {:>12} {:>9} {:>9}  verdict",
        "damage", "before", "after", "oracle", "MSE red.", "err red."
    );
    for r in results {
        let label = if r.repairs.is_empty() {
            r.damage.clone()
        } else {
            format!("{} glued", r.damage)
        };
        let kept: String = r
            .components_accepted
            .iter()
            .zip(COMPONENTS)
            .filter(|(a, _)| !**a)
            .map(|(_, n)| n)
            .collect::<Vec<_>>()
            .join(",");
        println!(
            "  {:<18} {:>12.4} {:>12.4} {:>12.4} {:>9} {:>9}  {}{}",
            label,
            mean6(&r.mse_before_paper),
            mean6(&r.mse_after_paper),
            mean6(&r.mse_oracle_paper),
            pct(r.mse_reduction),
            pct(r.component_error_reduction),
            r.verdict,
            if r.verdict == "partially_accepted" {
                format!(" (kept {kept})")
            } else {
                String::new()
            }
        );
    }
}

fn components(g: &GroupSummary) {
    println!(
        "  {:<10} {:>14} {:>14} {:>14}",
        "component", "before", "after", "oracle"
    );
    for (c, name) in COMPONENTS.iter().enumerate() {
        let unit = if c < 3 { "N^2" } else { "(N cm)^2" };
        println!(
            "  {:<10} {:>14.5} {:>14.5} {:>14.5}  {unit}",
            name, g.mean_mse_before_paper[c], g.mean_mse_after_paper[c], g.mean_mse_oracle_paper[c]
        );
    }
}

pub fn print(r: &Report, s: &DemoSettings) {
    let sh = &r.single_hsa;
    println!(
        "\nLEAP on single HSAs (embedded simulator), seed {}, scale {}",
        s.seed, s.scale
    );
    println!("MSE per component in the paper's units: forces N^2, torques (N cm)^2 (report.json also has SI).");
    println!(
        "before = intact weights of the same specimen (the paper's unadapted model); after = adapted on {} s of the damaged HSA;\noracle = W at the encoder's latent of the true damage vector. Errors on a separate {} s test recording.",
        s.window_s, s.test_s
    );
    rows(
        "Vertical cuts on fresh specimens (mean MSE over components):",
        &sh.per_damage,
    );
    println!(
        "\nVertical cuts, mean MSE per component over {} cuts:",
        sh.summary.cases
    );
    components(&sh.summary);
    let g = &sh.summary;
    println!(
        "\n  mean MSE reduction            {}   95% CI [{}, {}] over {} specimens ({} per cut; t-interval)   (paper: 87%)",
        pct(sh.mean_mse_reduction),
        pct(sh.mean_mse_reduction_ci95[0]).trim(),
        pct(sh.mean_mse_reduction_ci95[1]).trim(),
        g.cases,
        sh.seeds_per_damage
    );
    if let Some(c) = &sh.cross_mix_protocol {
        println!(
            "  other motion mix, no re-tare  {}   95% CI [{}, {}] over {} specimens (window, then a test of another mix {} s later on the rig's clock)",
            pct(c.mse_reduction.mean),
            pct(c.mse_reduction.ci95[0]).trim(),
            pct(c.mse_reduction.ci95[1]).trim(),
            c.cases,
            super::protocol::CROSS_GAP_S
        );
    }
    println!(
        "  worst case                    {}   ({} of {} specimens end worse than before adaptation)",
        pct(sh.worst_mse_reduction),
        g.cases_worse_than_before,
        g.cases
    );
    println!(
        "  mean component error reduction {}  on MAE; {} on MSE (paper: 85%)",
        pct(sh.mean_component_error_reduction),
        pct(sh.mean_component_mse_reduction).trim()
    );
    let verdicts: Vec<String> = sh
        .verdicts
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    println!("  verdicts                      {}", verdicts.join(", "));
    let u = &sh.uncertainty;
    let cov = |v: &[f64; 6]| {
        v.iter()
            .map(|x| format!("{:.0}%", 100.0 * x))
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!(
        "  errors inside 1 sigma (target 68%): {}   inside 2 sigma (target 95%): {}  [fx fy fz tx ty tz]",
        cov(&u.coverage_1sigma),
        cov(&u.coverage_2sigma)
    );
    println!(
        "  median MSE reduction          {}   (median over cuts)",
        pct(sh.summary.median_mse_reduction)
    );
    println!(
        "  pooled MSE reduction          {}   (1 - sum after / sum before over all cuts)",
        pct(sh.pooled_mse_reduction)
    );
    println!(
        "  oracle MSE reduction          {}   (true damage vector through the encoder)",
        pct(sh.summary.mean_oracle_mse_reduction)
    );
    println!(
        "  {:<37} {:>8} {:>19} {:>8} {:>8}",
        "baseline (MSE reduction over specimens)", "mean", "95% CI", "median", "worst"
    );
    for (name, sp) in &g.baselines_spread {
        println!(
            "  {:<37} {:>8} {:>9}..{:<8} {:>8} {:>8}",
            name,
            pct(sp.mean),
            pct(sp.ci95[0]).trim(),
            pct(sp.ci95[1]).trim(),
            pct(sp.median),
            pct(sp.worst)
        );
    }
    let st = &sh.adapt_steps_s;
    println!(
        "  adaptation compute per window: median {:.4} s, max {:.4} s (paper: 5 s preprocessing + 2 s regression)",
        sh.adapt_compute_s.median, sh.adapt_compute_s.max
    );
    println!(
        "    preprocessing median {:.4} / max {:.4} s; ensemble forward {:.4} / {:.4} s; regression {:.4} / {:.4} s",
        st.preprocessing.median,
        st.preprocessing.max,
        st.ensemble_forward.median,
        st.ensemble_forward.max,
        st.regression.median,
        st.regression.max
    );

    let ood = &sh.out_of_distribution;
    println!("\nOut of distribution (not in the table's headline numbers):");
    rows(
        "  Repaired HSAs (cut, then glued; the damage vector sees no damage):",
        &ood.repaired.per_damage,
    );
    if let Some(g) = &ood.repaired.summary {
        println!(
            "  repaired: mean MSE reduction {}, worst {}",
            pct(g.mean_mse_reduction),
            pct(g.mse_reduction.worst)
        );
    }
    rows("  Horizontal cuts:", &ood.horizontal_cut.per_damage);
    if let Some(g) = &ood.horizontal_cut.summary {
        println!(
            "  horizontal cuts: mean MSE reduction {}, worst {}",
            pct(g.mean_mse_reduction),
            pct(g.mse_reduction.worst)
        );
    }
    for h in &ood.sequential.hsas {
        println!(
            "\n  Sequential damage, catalogue HSA {} ({}):",
            h.catalogue_hsa, h.specimen
        );
        println!(
            "    {:<24} {:>12} {:>12} {:>12} {:>10}",
            "state", "intact w.", "previous w.", "adapted", "vs prev."
        );
        for st in &h.states {
            let prev = st
                .mse_previous_state_paper
                .map(|p| mean6(&p))
                .unwrap_or(f64::NAN);
            println!(
                "    {:<24} {:>12.4} {:>12.4} {:>12.4} {:>10}",
                st.damage,
                mean6(&st.mse_before_paper),
                prev,
                mean6(&st.mse_after_paper),
                pct(st.mse_reduction_vs_previous_state.unwrap_or(f64::NAN))
            );
        }
    }
    if let Some(v) = ood.sequential.mean_mse_reduction_vs_previous_state {
        println!(
            "  sequential: mean MSE reduction vs the previous state's weights {}",
            pct(v)
        );
    }
}
