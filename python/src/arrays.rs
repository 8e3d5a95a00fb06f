//! numpy arrays to and from the method's poses and wrenches.
//!
//! The `(N, 7)` pose layout is the dataset schema's columns in file order, so a
//! row of a CSV, of `leap.read_dataset` and of a numpy array mean the same pose;
//! quaternions go through leap-data's rule (renormalised within 1e-3 of unit,
//! an error beyond), so the same numbers give bit-identical poses on every path.

use leap_data::{DataError, Location, QUATERNION_NORM_TOLERANCE};
use leap_method::{Pose, Wrench};
use numpy::ndarray::{Array1, Array2, ArrayView1, ArrayView2};
use numpy::{AllowTypeChange, PyArrayLike1, PyArrayLike2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A float64 array accepted from anything numpy can convert (lists, float32, ...).
pub type FloatArray2<'py> = PyArrayLike2<'py, f64, AllowTypeChange>;
pub type FloatArray1<'py> = PyArrayLike1<'py, f64, AllowTypeChange>;

fn check_shape(a: &ArrayView2<'_, f64>, cols: usize, what: &str, layout: &str) -> PyResult<()> {
    if a.ncols() != cols {
        return Err(PyValueError::new_err(format!(
            "{what}: expected an (N, {cols}) array ({layout}), got shape {:?}",
            a.shape()
        )));
    }
    if a.nrows() == 0 {
        return Err(PyValueError::new_err(format!("{what}: no rows")));
    }
    Ok(())
}

/// Poses from an `(N, 7)` array `px, py, pz, qw, qx, qy, qz`; `what` names the
/// argument in errors (row numbers are 1-based, like the dataset's).
pub fn poses_from(a: ArrayView2<'_, f64>, what: &str) -> PyResult<Vec<Pose>> {
    check_shape(&a, 7, what, "px, py, pz, qw, qx, qy, qz")?;
    let mut out = Vec::with_capacity(a.nrows());
    for (i, r) in a.rows().into_iter().enumerate() {
        let p = [r[0], r[1], r[2]];
        let q = [r[3], r[4], r[5], r[6]];
        match leap_data::checked_pose(p, q) {
            Ok(pose) => out.push(pose),
            Err(norm) => {
                let e = DataError::BadValue {
                    path: what.into(),
                    location: Location::Row(i as u64 + 1),
                    column: "qw,qx,qy,qz".into(),
                    value: format!("({}, {}, {}, {})", q[0], q[1], q[2], q[3]),
                    reason: format!(
                        "has norm {norm}, not a unit quaternion (tolerance {QUATERNION_NORM_TOLERANCE})"
                    ),
                };
                return Err(crate::leap_err("", &e));
            }
        }
    }
    Ok(out)
}

/// Wrenches from an `(n, 6)` array; finiteness is the method's check (it names the sample).
pub fn wrenches_from(a: ArrayView2<'_, f64>, n: usize, what: &str) -> PyResult<Vec<Wrench>> {
    check_shape(&a, 6, what, "fx, fy, fz, tx, ty, tz")?;
    if a.nrows() != n {
        return Err(PyValueError::new_err(format!(
            "{what}: {} rows, but poses has {n}",
            a.nrows()
        )));
    }
    Ok(a.rows()
        .into_iter()
        .map(|r| [r[0], r[1], r[2], r[3], r[4], r[5]])
        .collect())
}

/// An optional extra input (servo angle, rad) with one value per pose.
pub fn extra_from(
    a: Option<ArrayView1<'_, f64>>,
    n: usize,
    what: &str,
) -> PyResult<Option<Vec<f64>>> {
    match a {
        None => Ok(None),
        Some(v) if v.len() != n => Err(PyValueError::new_err(format!(
            "{what}: {} values, but poses has {n}",
            v.len()
        ))),
        Some(v) => Ok(Some(v.to_vec())),
    }
}

/// `(N, 7)` pose rows in the schema's order.
pub fn poses_to_array(poses: &[Pose]) -> Array2<f64> {
    let mut a = Array2::zeros((poses.len(), 7));
    for (mut r, p) in a.rows_mut().into_iter().zip(poses) {
        let t = p.translation.vector;
        let q = p.rotation.quaternion();
        for (j, v) in [t.x, t.y, t.z, q.w, q.i, q.j, q.k].into_iter().enumerate() {
            r[j] = v;
        }
    }
    a
}

/// `(N, 6)` wrench rows.
pub fn wrenches_to_array(w: &[Wrench]) -> Array2<f64> {
    let mut a = Array2::zeros((w.len(), 6));
    for (mut r, x) in a.rows_mut().into_iter().zip(w) {
        for (dst, v) in r.iter_mut().zip(x) {
            *dst = *v;
        }
    }
    a
}

pub fn vec_to_array(v: &[f64]) -> Array1<f64> {
    Array1::from(v.to_vec())
}
