//! `leap predict`: wrenches from poses with an adapted ensemble, written in the
//! dataset schema (the input's poses and metadata, predicted wrench columns).
//!
//! When the weights carry a posterior (written by `leap adapt`) and the output is CSV,
//! six more columns give the predictive standard deviation of each component,
//! `fx_std_n, fy_std_n, fz_std_n, tx_std_nm, ty_std_nm, tz_std_nm` (N, N m; see
//! `leap_method::trust`). Readers of the dataset schema ignore them, so the file still
//! goes into `leap eval`.

use anyhow::{Context, Result};
use leap_data::{DAMAGE_COLUMN, NUMERIC_COLUMNS, SERVO_COLUMN, SPECIMEN_COLUMN};
use leap_method::{predict_adapted_with_std, EnsembleWeights, LeapModel, TrustedWeights};

use crate::cli::PredictArgs;
use crate::io::{self, PoseSegment};

/// Names of the standard-deviation columns `leap predict` appends to CSV outputs.
pub const STD_COLUMNS: [&str; 6] = [
    "fx_std_n",
    "fy_std_n",
    "fz_std_n",
    "tx_std_nm",
    "ty_std_nm",
    "tz_std_nm",
];

pub fn load_model_and_weights(
    model: &std::path::Path,
    weights: &std::path::Path,
) -> Result<(LeapModel, EnsembleWeights)> {
    let (m, w) = load_model_and_trusted_weights(model, weights)?;
    Ok((m, w.weights))
}

/// The model and the weights with their verdict and posterior, if the file has them.
pub fn load_model_and_trusted_weights(
    model: &std::path::Path,
    weights: &std::path::Path,
) -> Result<(LeapModel, TrustedWeights)> {
    let m = LeapModel::load(model)
        .with_context(|| format!("loading model bundle {}", model.display()))?;
    let w = TrustedWeights::load(weights)
        .with_context(|| format!("loading ensemble weights {}", weights.display()))?;
    Ok((m, w))
}

pub fn run(args: PredictArgs) -> Result<()> {
    let (model, weights) = load_model_and_trusted_weights(&args.model, &args.weights)?;
    let segs = io::read_poses(&args.input)?;
    let format = io::output_format(&args.out, args.format);
    let with_std = weights.posterior.is_some() && format == leap_data::Format::Csv;
    let mut all = Vec::with_capacity(segs.len());
    let mut stds = Vec::with_capacity(segs.len());
    for s in &segs {
        let what = || {
            format!(
                "predicting wrenches for {} (specimen {:?})",
                args.input.display(),
                s.specimen
            )
        };
        if with_std {
            let (m, sd) =
                predict_adapted_with_std(&model, &weights, &s.poses, s.servo_rad.as_deref())
                    .with_context(what)?;
            all.push(m);
            stds.push(sd);
        } else {
            let w = leap_method::predict_adapted(
                &model,
                &weights.weights,
                &s.poses,
                s.servo_rad.as_deref(),
            )
            .with_context(what)?;
            all.push(w);
        }
    }
    let n = if with_std {
        write_csv_with_std(&args.out, &segs, &all, &stds)?
    } else {
        io::write_rows(&args.out, format, &segs, &all)?
    };
    println!("predicted {n} wrenches -> {}", args.out.display());
    if with_std {
        println!(
            "  with predictive standard deviations: {}",
            STD_COLUMNS.join(", ")
        );
    } else if weights.posterior.is_some() {
        println!("  note: standard deviations are written to CSV outputs only");
    } else {
        println!("  note: the weights file has no posterior (adapt again for standard deviations)");
    }
    Ok(())
}

/// The dataset schema's CSV plus the standard-deviation columns, written atomically.
fn write_csv_with_std(
    path: &std::path::Path,
    segs: &[PoseSegment],
    mean: &[Vec<[f64; 6]>],
    std: &[Vec<[f64; 6]>],
) -> Result<usize> {
    let servo = segs.first().is_some_and(|s| s.servo_rad.is_some());
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<&str> = NUMERIC_COLUMNS.to_vec();
    if servo {
        header.push(SERVO_COLUMN);
    }
    header.extend([SPECIMEN_COLUMN, DAMAGE_COLUMN]);
    header.extend(STD_COLUMNS);
    w.write_record(&header)?;
    let mut n = 0;
    for ((seg, m), sd) in segs.iter().zip(mean).zip(std) {
        anyhow::ensure!(
            seg.servo_rad.is_some() == servo,
            "{}: some input segments have a servo angle and others do not",
            path.display()
        );
        for (i, pose) in seg.poses.iter().enumerate() {
            let t = pose.translation.vector;
            let q = pose.rotation.quaternion();
            let mut rec: Vec<String> = [seg.t_s[i], t.x, t.y, t.z, q.w, q.i, q.j, q.k]
                .iter()
                .chain(m[i].iter())
                .map(|v| format!("{v:e}"))
                .collect();
            if let Some(s) = &seg.servo_rad {
                rec.push(format!("{:e}", s[i]));
            }
            rec.push(seg.specimen.clone());
            rec.push(seg.damage.clone());
            rec.extend(sd[i].iter().map(|v| format!("{v:e}")));
            w.write_record(&rec)?;
            n += 1;
        }
    }
    let bytes = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    leap_data::write_atomic(path, &bytes).with_context(|| format!("writing {}", path.display()))?;
    Ok(n)
}
