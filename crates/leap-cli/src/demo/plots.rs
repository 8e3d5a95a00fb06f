//! The demo's PNGs: improvement per cut coordinate (paper Fig. 2C) and
//! prediction error over time before and after adaptation (paper appendix).

use std::path::Path;

use anyhow::Result;
use leap_hsa::{DamageCoordinate, DamageKind};

use super::protocol::Outcome;
use super::report::DamageResult;
use super::DemoSettings;
use crate::plot::{self, colors, Panel, Series};
use crate::units::COMPONENTS;

/// Mean MSE reduction per coordinate (over the specimens that carry it).
fn grid(results: &[DamageResult], kind: DamageKind) -> Vec<Vec<Option<f64>>> {
    let levels = kind.levels() as usize;
    let mut sums = vec![vec![(0.0, 0usize); levels]; 3];
    for r in results {
        if let Ok(c) = r.damage.parse::<DamageCoordinate>() {
            if c.kind == kind {
                let cell = &mut sums[c.strut.index()][c.level as usize];
                cell.0 += r.mse_reduction;
                cell.1 += 1;
            }
        }
    }
    sums.into_iter()
        .map(|row| {
            row.into_iter()
                .map(|(s, n)| (n > 0).then(|| s / n as f64))
                .collect()
        })
        .collect()
}

/// Writes every plot; returns the file names (relative to the report folder).
pub fn write_all(dir: &Path, o: &Outcome, _s: &DemoSettings) -> Result<Vec<String>> {
    let mut names = Vec::new();
    if !o.vertical.is_empty() {
        let name = "improvement_grid_vertical_cuts.png";
        plot::improvement_grid(
            &dir.join(name),
            "Vertical cuts: mean MSE reduction over specimens (strut x height)",
            &["A", "B", "C"],
            &grid(&o.vertical, DamageKind::VerticalCut),
        )?;
        names.push(name.to_string());
    }
    if !o.horizontal.is_empty() {
        let name = "improvement_grid_horizontal_cuts.png";
        plot::improvement_grid(
            &dir.join(name),
            "Horizontal cuts (out of distribution): MSE reduction (strut x height)",
            &["A", "B", "C"],
            &grid(&o.horizontal, DamageKind::HorizontalCut),
        )?;
        names.push(name.to_string());
    }
    for (i, tr) in o.traces.iter().enumerate() {
        let name = format!("error_over_time_{:02}.png", i + 1);
        let stride = (tr.t_s.len() / 1500).max(1);
        let panels: Vec<Panel> = (0..6)
            .map(|c| {
                let unit = if c < 3 { "N" } else { "N m" };
                let pts = |w: &[[f64; 6]]| -> Vec<(f64, f64)> {
                    tr.t_s
                        .iter()
                        .zip(w)
                        .step_by(stride)
                        .map(|(&t, e)| (t, e[c]))
                        .collect()
                };
                let band = |sign: f64| -> Vec<(f64, f64)> {
                    tr.t_s
                        .iter()
                        .zip(&tr.after_std)
                        .step_by(stride)
                        .map(|(&t, s)| (t, sign * tr.band_ratio_2[c] * s[c]))
                        .collect()
                };
                Panel {
                    title: format!("{} error", COMPONENTS[c]),
                    x_label: "time (s)".into(),
                    y_label: format!("prediction - reference ({unit})"),
                    series: vec![
                        Series {
                            label: "before adaptation".into(),
                            points: pts(&tr.before),
                            color: colors::BEFORE,
                        },
                        Series {
                            label: "after adaptation".into(),
                            points: pts(&tr.after),
                            color: colors::AFTER,
                        },
                        Series {
                            label: "95.4% band (predictive, after)".into(),
                            points: band(1.0),
                            color: colors::BAND,
                        },
                        Series {
                            label: String::new(),
                            points: band(-1.0),
                            color: colors::BAND,
                        },
                    ],
                }
            })
            .collect();
        plot::line_panels(&dir.join(&name), &tr.title, &panels, 2)?;
        names.push(name);
    }
    Ok(names)
}
