//! `gsgtrack._native`: the compiled part of the `gsgtrack` Python package.
//!
//! The Python-facing documentation is in the docstrings below and in the
//! type stubs (`python/gsgtrack/_native.pyi`); the top-level README's "From
//! Python" says how the package is built and tested. Every error reaching Python is an
//! exception: bad input is `ValueError`, a missing file `OSError`, a pair
//! prior's failure `gsgtrack.PriorError`, anything else
//! `gsgtrack.GsgtrackError` (both `RuntimeError`s).

mod arrays;
mod errors;
mod functions;
mod lie;
mod priors;
mod tracker;

use pyo3::prelude::*;

/// The compiled core of gsgtrack (import `gsgtrack`, not this module).
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("GsgtrackError", py.get_type::<errors::GsgtrackError>())?;
    m.add("PriorError", py.get_type::<errors::PriorError>())?;
    m.add_class::<tracker::Tracker>()?;
    m.add_class::<tracker::Reconstruction>()?;
    m.add_class::<priors::SimulatedPrior>()?;
    m.add_class::<priors::FilePrior>()?;
    m.add_class::<lie::SO3>()?;
    m.add_class::<lie::SE3>()?;
    m.add_class::<lie::Sim3>()?;
    m.add_function(wrap_pyfunction!(functions::run, m)?)?;
    m.add_function(wrap_pyfunction!(functions::solve_g2o, m)?)?;
    m.add_function(wrap_pyfunction!(functions::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(functions::resolve_config, m)?)?;
    Ok(())
}
