//! `leap.Model` and `leap.Weights`: a trained bundle and the ensemble weights
//! adapted to one damaged HSA.
//!
//! Adaptation is the library's guarded adaptation (`adapt_guarded` with the CLI's
//! default `GuardConfig`, exactly as `leap adapt`): new weights are judged on the
//! window against the weights in use, and a window that cannot support them raises
//! unless `force=True`. Prediction is `predict_adapted` (as `leap predict`), with the
//! posterior's standard deviation on request. Both run with the GIL released, so
//! Python threads (a ROS callback, a PyTorch data loader) keep running while a window
//! is solved.

use std::path::PathBuf;

use leap_method::{
    adapt_guarded, predict_adapted, predict_adapted_with_std, GuardConfig, GuardedAdaptation,
    LeapModel, TrustedWeights, Window,
};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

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
    ///
    /// As `leap adapt`: the new weights are judged on the window against
    /// `previous` (the weights in use; default the uniform ensemble), a component
    /// whose new weights do no better on held-out time keeps the old ones, and a
    /// window that cannot support new weights raises `LeapError` with the CLI's
    /// message unless `force=True`. The verdict is `weights.verdict`.
    #[pyo3(signature = (poses, wrenches, servo=None, previous=None, force=false))]
    fn adapt(
        &self,
        py: Python<'_>,
        poses: FloatArray2<'_>,
        wrenches: FloatArray2<'_>,
        servo: Option<FloatArray1<'_>>,
        previous: Option<&Weights>,
        force: bool,
    ) -> PyResult<Weights> {
        let p = arrays::poses_from(poses.as_array(), "poses")?;
        let w = arrays::wrenches_from(wrenches.as_array(), p.len(), "wrenches")?;
        let e = arrays::extra_from(servo.as_ref().map(|s| s.as_array()), p.len(), "servo")?;
        let model = &self.inner;
        if let Some(prev) = previous {
            prev.inner
                .weights
                .check_model(model)
                .map_err(|e| leap_err("the weights in use (previous)", &e))?;
        }
        let prev = previous.map(|w| &w.inner);
        let guard = GuardConfig {
            force,
            ..GuardConfig::default()
        };
        let a = py
            .detach(|| {
                let window = Window {
                    poses: &p,
                    extra: e.as_deref(),
                    wrenches: &w,
                };
                adapt_guarded(model, &window, &guard, prev)
            })
            .map_err(|e| leap_err("adapting to the window", &e))?;
        let j = &a.judgement;
        if j.verdict.is_refusal() && !force {
            let mut msg = format!(
                "adapting to the window: verdict {}: the window cannot support new ensemble \
                 weights (record a longer window with bending, twisting and axial motion, or \
                 pass force=True)",
                j.verdict
            );
            for r in &j.reasons {
                msg.push_str("\n  ");
                msg.push_str(r);
            }
            return Err(crate::LeapError::new_err(msg));
        }
        Ok(Weights {
            inner: a.weights.clone(),
            report: Some(a),
        })
    }

    /// Wrenches `(N, 6)` at `poses` `(N, 7)` with adapted `weights` (and `servo`
    /// `(N,)` when the model has one), in N and N m. With `return_std=True`, a
    /// tuple `(wrenches, std)`: the predictive standard deviation per component
    /// (the `*_std` columns of `leap predict`), which needs weights from a guarded
    /// adaptation (they carry the posterior).
    #[pyo3(signature = (poses, weights, servo=None, return_std=false))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        poses: FloatArray2<'py>,
        weights: &Weights,
        servo: Option<FloatArray1<'py>>,
        return_std: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let p = arrays::poses_from(poses.as_array(), "poses")?;
        let e = arrays::extra_from(servo.as_ref().map(|s| s.as_array()), p.len(), "servo")?;
        let model = &self.inner;
        let w = &weights.inner;
        if return_std {
            let (mean, std) = py
                .detach(|| predict_adapted_with_std(model, w, &p, e.as_deref()))
                .map_err(|e| leap_err("predicting wrenches with their standard deviation", &e))?;
            let t = PyTuple::new(
                py,
                [
                    arrays::wrenches_to_array(&mean).into_pyarray(py),
                    arrays::wrenches_to_array(&std).into_pyarray(py),
                ],
            )?;
            return Ok(t.into_any());
        }
        let out = py
            .detach(|| predict_adapted(model, &w.weights, &p, e.as_deref()))
            .map_err(|e| leap_err("predicting wrenches", &e))?;
        Ok(arrays::wrenches_to_array(&out).into_pyarray(py).into_any())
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
    inner: TrustedWeights,
    report: Option<GuardedAdaptation>,
}

#[pymethods]
impl Weights {
    /// Reads a weights file written by `leap adapt` or `Weights.save`.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Weights> {
        let inner = TrustedWeights::load(&path)
            .map_err(|e| leap_err(&format!("loading ensemble weights {}", path.display()), &e))?;
        Ok(Weights {
            inner,
            report: None,
        })
    }

    /// Writes the weights as the CLI does (JSON with verdict and posterior,
    /// temporary file then rename).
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
        let rows: Vec<[f64; 6]> = self.inner.weights.weights.clone();
        arrays::wrenches_to_array(&rows).into_pyarray(py)
    }

    #[getter]
    fn members(&self) -> usize {
        self.inner.weights.members
    }

    /// The guarded adaptation's verdict (`accepted`, `partially_accepted`,
    /// `kept_previous`, `insufficient_excitation`, `outside_training_poses`), or
    /// None for weights that never went through it (a plain weights file).
    #[getter]
    fn verdict(&self) -> Option<&'static str> {
        self.inner.verdict.map(|v| v.as_str())
    }

    /// Whether the weights carry a posterior (needed for `predict(..., return_std=True)`).
    #[getter]
    fn has_posterior(&self) -> bool {
        self.inner.posterior.is_some()
    }

    /// Fingerprint of the model these weights were fitted on.
    #[getter]
    fn model_fingerprint(&self) -> String {
        self.inner.weights.model_fingerprint.clone()
    }

    /// Diagnostics of the adaptation that produced these weights (what `leap
    /// adapt` prints), or None for weights loaded from a file: a dict with
    /// `verdict`, `forced`, `reasons`, `samples`, `effective_samples`, per
    /// component (arrays over `components`) `condition_number`,
    /// `heldout_mse_new` (NaN when the window was too short to hold a block out),
    /// `heldout_mse_previous`, `ridge_lambda` and `accepted`, and `timings_s`.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(a) = &self.report else {
            return Ok(None);
        };
        let j = &a.judgement;
        let d = PyDict::new(py);
        d.set_item("components", COMPONENTS.to_vec())?;
        d.set_item("verdict", j.verdict.as_str())?;
        d.set_item("forced", j.forced)?;
        d.set_item("reasons", j.reasons.clone())?;
        d.set_item("samples", j.window.samples)?;
        d.set_item("effective_samples", j.window.effective_samples)?;
        d.set_item(
            "condition_number",
            PyArray1::from_slice(py, &j.window.condition_number),
        )?;
        let per = |f: &dyn Fn(&leap_method::trust::ComponentCheck) -> f64| -> Vec<f64> {
            j.components.iter().map(f).collect()
        };
        d.set_item(
            "heldout_mse_new",
            PyArray1::from_vec(py, per(&|c| c.heldout_mse_new.unwrap_or(f64::NAN))),
        )?;
        d.set_item(
            "heldout_mse_previous",
            PyArray1::from_vec(py, per(&|c| c.heldout_mse_previous)),
        )?;
        d.set_item("ridge_lambda", PyArray1::from_vec(py, per(&|c| c.lambda)))?;
        d.set_item(
            "accepted",
            j.components.iter().map(|c| c.accepted).collect::<Vec<_>>(),
        )?;
        let t = PyDict::new(py);
        t.set_item("preprocessing", a.timings.preprocessing_s)?;
        t.set_item("ensemble_forward", a.timings.ensemble_forward_s)?;
        t.set_item("solve", a.timings.solve_s)?;
        t.set_item("total", a.timings.total_s)?;
        d.set_item("timings_s", t)?;
        Ok(Some(d))
    }

    fn __repr__(&self) -> String {
        format!(
            "leap.Weights(members={}, scheme={:?}, model_fingerprint={:?})",
            self.inner.weights.members,
            self.inner.weights.scheme_name,
            self.inner.weights.model_fingerprint
        )
    }
}
