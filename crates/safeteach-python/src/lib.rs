//! The Python package `safeteach` (its native part, `safeteach._safeteach`): the robot model,
//! the safety-filtered controller and the simulator, with numpy float64 arrays in and out.
//!
//! Every error is a `ValueError` whose message is the project's (it names the argument, field
//! and value at fault); nothing here panics on bad input. The simulator and URDF loading run
//! with the interpreter released.

mod controller;
mod convert;
mod model;
mod sim;

use pyo3::prelude::*;

/// The native module; `python/safeteach/__init__.py` re-exports it.
#[pymodule]
fn _safeteach(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<model::PyModel>()?;
    m.add_class::<controller::PyController>()?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sim::sweep, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
