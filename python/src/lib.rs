//! The `leap` Python module: LEAP next to numpy and PyTorch, without a subprocess.
//!
//! Labs that record their HSAs in ROS 2 analyse in Python; this module lets them
//! load a bundle written by `leap train`, adapt it to a window of poses and
//! reference wrenches, predict, read datasets and run the simulator, all on numpy
//! arrays. It is a thin layer over leap-method, leap-data, leap-hsa and leap-sim:
//! the numbers are the library's, so they equal the CLI's, and errors carry the
//! CLI's messages (the same context, the same cause chain) as `leap.LeapError`.
//!
//! Layout conventions (documented in docs/python.md): poses are `(N, 7)` arrays
//! `px, py, pz, qw, qx, qy, qz` (m, unit quaternion) of the HSA top in its base
//! frame; wrenches are `(N, 6)` arrays `fx, fy, fz, tx, ty, tz` (N, N m).

mod arrays;
mod data;
mod model;
mod sim;

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    leap,
    LeapError,
    PyException,
    "A LEAP operation failed; the message is the one the `leap` CLI prints."
);

/// The cause chain of `e` on one line after `context`, as the CLI prints it: a
/// cause whose text is already in the message is not repeated.
pub(crate) fn chain(context: &str, e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = context.to_string();
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(c) = cause {
        let text = c.to_string();
        if !out.contains(&text) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&text);
        }
        cause = c.source();
    }
    out
}

/// A `LeapError` with the CLI's message for `e` under `context`.
pub(crate) fn leap_err(context: &str, e: &(dyn std::error::Error + 'static)) -> PyErr {
    LeapError::new_err(chain(context, e))
}

#[pymodule(name = "leap")]
fn leap_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("LeapError", py.get_type::<LeapError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<model::Model>()?;
    m.add_class::<model::Weights>()?;
    m.add_function(wrap_pyfunction!(data::read_dataset, m)?)?;
    let sim = PyModule::new(py, "sim")?;
    sim.add_function(wrap_pyfunction!(sim::record, &sim)?)?;
    m.add_submodule(&sim)?;
    // `import leap.sim` as well as `leap.sim.record`: a submodule made in Rust is
    // not a package member until it is registered.
    py.import("sys")?
        .getattr("modules")?
        .set_item("leap.sim", &sim)?;
    Ok(())
}
