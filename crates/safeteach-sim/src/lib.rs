//! Simulation of the safe kinesthetic-teaching experiment: the plant (its own model), a
//! simulated operator, sensors, the reference trajectory, scenario files, the closed loop, logs,
//! figures and the report.
pub mod figures;
pub mod limits;
pub mod log;
pub mod operator;
pub mod output;
pub mod plant;
mod plot;
pub mod report;
pub mod run;
pub mod scenario;
pub mod sensors;
pub mod simulate;
pub mod summary;
pub mod sweep;
pub mod trajectory;
pub mod truth;
