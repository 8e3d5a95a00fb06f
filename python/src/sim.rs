//! `leap.sim.record`: one simulated recording of one HSA, as `leap sim record`.
//!
//! The keyword arguments are the CLI's flags (`--damage`, `--repair`,
//! `--specimen-seed`/`--ideal`, `--handedness`, `--seconds`, `--seed`, `--name`)
//! with the same defaults and checks, and the result has the columns of the
//! CSV the CLI writes, so `pandas.DataFrame(leap.sim.record(...))` is that file.

use leap_hsa::{DamageCoordinate, DamageState, Handedness, HsaSpec, Specimen};
use numpy::ndarray::Array1;
use numpy::IntoPyArray;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{chain, leap_err, LeapError};

/// The schema's numeric columns, in file order.
const COLUMNS: [&str; 14] = leap_data::NUMERIC_COLUMNS;

fn hsa_spec(
    damage: &str,
    repair: &str,
    specimen_seed: u64,
    ideal: bool,
    handedness: &str,
) -> PyResult<HsaSpec> {
    let state =
        DamageState::parse(damage).map_err(|e| leap_err(&format!("damage={damage:?}"), &e))?;
    let repairs: Vec<DamageCoordinate> = if repair.trim().is_empty() {
        Vec::new()
    } else {
        DamageState::parse(repair)
            .map_err(|e| leap_err(&format!("repair={repair:?}"), &e))?
            .coordinates()
            .to_vec()
    };
    let handedness = match handedness {
        "ccw" => Handedness::CounterClockwise,
        "cw" => Handedness::Clockwise,
        other => {
            return Err(PyValueError::new_err(format!(
                "handedness={other:?}: expected \"ccw\" (the paper's HSAs) or \"cw\""
            )))
        }
    };
    let spec = HsaSpec {
        specimen: if ideal {
            Specimen::Ideal
        } else {
            Specimen::Seeded(specimen_seed)
        },
        damage: state,
        repairs,
        handedness,
    };
    spec.validate()
        .map_err(|e| leap_err(&format!("damage={damage:?} repair={repair:?}"), &e))?;
    Ok(spec)
}

/// Records `seconds` of hand-like motion of one simulated HSA with noisy
/// sensors (360 Hz physics, 100 Hz rows) and returns the columns of `leap sim
/// record`'s CSV: float64 arrays `t_s, px_m, ..., tz_nm` (and `servo_rad` when
/// the motion drives one), and the strings `specimen` and `damage`.
#[pyfunction]
#[pyo3(signature = (*, damage="", specimen_seed=1, seconds=30.0, seed=0, repair="", ideal=false, handedness="ccw", name=None))]
#[allow(clippy::too_many_arguments)]
pub fn record<'py>(
    py: Python<'py>,
    damage: &str,
    specimen_seed: u64,
    seconds: f64,
    seed: u64,
    repair: &str,
    ideal: bool,
    handedness: &str,
    name: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(LeapError::new_err(format!(
            "seconds={seconds}: must be a positive duration"
        )));
    }
    let spec = hsa_spec(damage, repair, specimen_seed, ideal, handedness)?;
    let name = name.unwrap_or_else(|| {
        if ideal {
            "ideal".to_string()
        } else {
            format!("sim-{specimen_seed}")
        }
    });
    let rs = leap_sim::RecordSpec::new(spec, name.clone(), seconds, seed);
    let seg = py
        .detach(|| leap_sim::record_segment(&rs))
        .map_err(|e| LeapError::new_err(chain(&format!("recording {name}"), &e)))?;
    let n = seg.len();
    let mut cols: Vec<Vec<f64>> = (0..COLUMNS.len()).map(|_| Vec::with_capacity(n)).collect();
    for row in seg.rows() {
        let values = std::iter::once(row.t_s)
            .chain(row.p_m)
            .chain(row.q_wxyz)
            .chain(row.wrench);
        for (c, v) in cols.iter_mut().zip(values) {
            c.push(v);
        }
    }
    let d = PyDict::new(py);
    for (name, c) in COLUMNS.iter().zip(cols) {
        d.set_item(*name, Array1::from(c).into_pyarray(py))?;
    }
    if let Some(s) = &seg.servo_rad {
        d.set_item(
            leap_data::SERVO_COLUMN,
            Array1::from(s.clone()).into_pyarray(py),
        )?;
    }
    d.set_item(leap_data::SPECIMEN_COLUMN, &seg.specimen)?;
    d.set_item(leap_data::DAMAGE_COLUMN, &seg.damage)?;
    Ok(d)
}
