//! `leap.read_dataset`: the dataset schema (CSV or `.leapbin`) as numpy arrays.
//!
//! A file is returned as its segments (consecutive rows of one specimen in one
//! damage state, evenly sampled), because that is the unit the method trains
//! and adapts on; concatenating them is one `numpy.concatenate` away, splitting
//! them again is not.

use std::path::PathBuf;

use leap_data::Segment;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::arrays;
use crate::leap_err;

/// One segment as a dict: `specimen` and `damage` (str), `t_s` `(N,)`, `poses`
/// `(N, 7)`, `wrenches` `(N, 6)`, `servo_rad` `(N,)` or None.
pub fn segment_dict<'py>(py: Python<'py>, s: &Segment) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("specimen", &s.specimen)?;
    d.set_item("damage", &s.damage)?;
    d.set_item("t_s", arrays::vec_to_array(&s.t_s).into_pyarray(py))?;
    d.set_item("poses", arrays::poses_to_array(&s.poses).into_pyarray(py))?;
    d.set_item(
        "wrenches",
        arrays::wrenches_to_array(&s.wrenches).into_pyarray(py),
    )?;
    d.set_item(
        "servo_rad",
        s.servo_rad
            .as_ref()
            .map(|v| arrays::vec_to_array(v).into_pyarray(py)),
    )?;
    Ok(d)
}

/// Reads a dataset file (`.csv`, `.leapbin`, or a folder of them, as the CLI's
/// `--data`) into a list of segment dicts (see `segment_dict`).
#[pyfunction]
pub fn read_dataset<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyList>> {
    let p = path.clone();
    let segs = py
        .detach(move || {
            if p.is_dir() {
                leap_data::read_dir(&p)
            } else {
                leap_data::read_dataset(&p)
            }
        })
        .map_err(|e| {
            let what = if path.is_dir() {
                "reading dataset directory"
            } else {
                "reading dataset"
            };
            leap_err(&format!("{what} {}", path.display()), &e)
        })?;
    let list = PyList::empty(py);
    for s in &segs {
        list.append(segment_dict(py, s)?)?;
    }
    Ok(list)
}
