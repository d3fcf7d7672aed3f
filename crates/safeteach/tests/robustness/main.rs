//! The bad-input matrix of `docs/robustness.md`, one test per row: poisoned inputs (NaN, ±∞,
//! huge values in every field, several at once, long sequences), a start inside the obstacle,
//! singular and near-singular Jacobians, a tank that would run dry, irregular time stamps and
//! invalid control periods.
//!
//! What every step must give, whatever the input: a finite command; within the effort limits
//! whenever the status is `Fault`; a tank never below `δ`; and the next valid input is handled
//! normally again (`Nominal` or `Constrained`).
//!
//! One module per group of rows: `poisoned`, `started_inside`, `singular`, `tank`, `time`;
//! `helpers` holds the inputs and the per-step checks they share.

#[path = "../common/mod.rs"]
mod common;
mod helpers;
mod poisoned;
mod singular;
mod started_inside;
mod tank;
mod time;
