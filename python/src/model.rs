//! `leap.Model` and `leap.Weights`: a trained bundle and the ensemble weights
//! adapted to one damaged HSA.
//!
//! Adaptation and prediction are the library's `adapt` (default `AdaptConfig`,
//! as `leap adapt`) and `predict_adapted` (as `leap predict`). They run with the
//! GIL released, so Python threads (a ROS callback, a PyTorch data loader) keep
//! running while a window is solved.

use std::path::PathBuf;

use leap_method::{
    adapt, predict_adapted, AdaptConfig, Adaptation, EnsembleWeights, LeapModel, Window,
};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{self, FloatArray1, FloatArray2};
use crate::leap_err;

const COMPONENTS: [&str; 6] = ["fx", "fy", "fz", "tx", "ty", "tz"];

/// A model bundle written by `leap train` (`model.safetensors` + `model.json`).
#[pyclass(module = "leap", frozen)]
pub struct Model {
    inner: LeapModel,
    path: PathBuf,
}

#[pymethods]
impl Model {
    /// Loads the bundle folder `path`; errors name the file and what is wrong.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Model> {
        let p = path.clone();
        let inner = py
            .detach(move || LeapModel::load(&p))
            .map_err(|e| leap_err(&format!("loading model bundle {}", path.display()), &e))?;
        Ok(Model { inner, path })
    }

    /// Fits the ensemble weights to an adaptation window: `poses` `(N, 7)`,
    /// `wrenches` `(N, 6)` reference wrenches, `servo` `(N,)` when the model was
    /// trained with a servo angle. All N rows are used (`leap adapt` first cuts
    /// its file to `--seconds`, 30 by default).
    #[pyo3(signature = (poses, wrenches, servo=None))]
    fn adapt(
        &self,
        py: Python<'_>,
        poses: FloatArray2<'_>,
        wrenches: FloatArray2<'_>,
        servo: Option<FloatArray1<'_>>,
    ) -> PyResult<Weights> {
        let p = arrays::poses_from(poses.as_array(), "poses")?;
        let w = arrays::wrenches_from(wrenches.as_array(), p.len(), "wrenches")?;
        let e = arrays::extra_from(servo.as_ref().map(|s| s.as_array()), p.len(), "servo")?;
        let model = &self.inner;
        let a = py
            .detach(|| {
                let window = Window {
                    poses: &p,
                    extra: e.as_deref(),
                    wrenches: &w,
                };
                adapt(model, &window, &AdaptConfig::default())
            })
            .map_err(|e| leap_err("adapting to the window", &e))?;
        Ok(Weights {
            inner: a.weights.clone(),
            report: Some(a),
        })
    }

    /// Wrenches `(N, 6)` at `poses` `(N, 7)` with adapted `weights` (and `servo`
    /// `(N,)` when the model has one), in N and N m.
    #[pyo3(signature = (poses, weights, servo=None))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        poses: FloatArray2<'py>,
        weights: &Weights,
        servo: Option<FloatArray1<'py>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let p = arrays::poses_from(poses.as_array(), "poses")?;
        let e = arrays::extra_from(servo.as_ref().map(|s| s.as_array()), p.len(), "servo")?;
        let model = &self.inner;
        let w = &weights.inner;
        let out = py
            .detach(|| predict_adapted(model, w, &p, e.as_deref()))
            .map_err(|e| leap_err("predicting wrenches", &e))?;
        Ok(arrays::wrenches_to_array(&out).into_pyarray(py))
    }

    /// Number of ensemble members K (0 before an ensemble is built).
    #[getter]
    fn ensemble_size(&self) -> usize {
        self.inner.ensemble().map_or(0, |e| e.k)
    }

    /// Whether `adapt`/`predict` need a `servo` array (the model's extra input).
    #[getter]
    fn has_servo(&self) -> bool {
        self.inner.extra_dim() == 1
    }

    /// Name of the damage scheme (e.g. `hsa-54`).
    #[getter]
    fn scheme_name(&self) -> String {
        self.inner.scheme().name.clone()
    }

    /// Length of the binary damage vector.
    #[getter]
    fn damage_dim(&self) -> usize {
        self.inner.scheme().dim
    }

    /// Identity of the trained networks; adapted weights carry it.
    #[getter]
    fn fingerprint(&self) -> String {
        self.inner.fingerprint()
    }

    /// `(K, latent)` ensemble centroids in latent space.
    #[getter]
    fn centroids<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let e = self.inner.ensemble().ok_or_else(|| {
            leap_err("reading the centroids", &leap_method::LeapError::NoEnsemble)
        })?;
        let a = Array2::from_shape_vec((e.k, e.latent_dim), e.centroids.clone())
            .expect("k x latent_dim centroids");
        Ok(a.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        format!(
            "leap.Model({:?}, scheme={:?}, ensemble_size={}, has_servo={})",
            self.path.display().to_string(),
            self.inner.scheme().name,
            self.ensemble_size(),
            self.has_servo()
        )
    }
}

/// Ensemble weights (`leap adapt`'s JSON): one weight per member and wrench component.
#[pyclass(module = "leap", frozen)]
pub struct Weights {
    inner: EnsembleWeights,
    report: Option<Adaptation>,
}

#[pymethods]
impl Weights {
    /// Reads a weights file written by `leap adapt` or `Weights.save`.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Weights> {
        let inner = EnsembleWeights::load(&path)
            .map_err(|e| leap_err(&format!("loading ensemble weights {}", path.display()), &e))?;
        Ok(Weights {
            inner,
            report: None,
        })
    }

    /// Writes the weights as the CLI does (JSON, temporary file then rename).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.inner.save(&path).map_err(|e| {
            leap_err(
                &format!("saving ensemble weights to {}", path.display()),
                &e,
            )
        })
    }

    /// `(K, 6)` array: `weights[i, c]` is member i's weight for component c.
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<[f64; 6]> = self.inner.weights.clone();
        arrays::wrenches_to_array(&rows).into_pyarray(py)
    }

    #[getter]
    fn members(&self) -> usize {
        self.inner.members
    }

    /// Fingerprint of the model these weights were fitted on.
    #[getter]
    fn model_fingerprint(&self) -> String {
        self.inner.model_fingerprint.clone()
    }

    /// Diagnostics of the adaptation that produced these weights (what `leap
    /// adapt` prints), or None for weights loaded from a file: a dict with
    /// `condition_number`, `residual_rms` (N, N m) and `ridge_lambda` (arrays
    /// over `components`, the last None when plain least squares sufficed),
    /// `samples`, `timings_s` and `notes`.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(a) = &self.report else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("components", COMPONENTS.to_vec())?;
        d.set_item(
            "condition_number",
            PyArray1::from_slice(py, &a.condition_number),
        )?;
        d.set_item("residual_rms", PyArray1::from_slice(py, &a.residual_rms))?;
        d.set_item(
            "ridge_lambda",
            a.ridge_lambda.map(|l| PyArray1::from_slice(py, &l)),
        )?;
        d.set_item("samples", a.samples)?;
        let t = PyDict::new(py);
        t.set_item("preprocessing", a.timings.preprocessing_s)?;
        t.set_item("ensemble_forward", a.timings.ensemble_forward_s)?;
        t.set_item("solve", a.timings.solve_s)?;
        t.set_item("total", a.timings.total_s)?;
        d.set_item("timings_s", t)?;
        d.set_item("notes", a.notes.clone())?;
        Ok(Some(d))
    }

    fn __repr__(&self) -> String {
        format!(
            "leap.Weights(members={}, scheme={:?}, model_fingerprint={:?})",
            self.inner.members, self.inner.scheme_name, self.inner.model_fingerprint
        )
    }
}
