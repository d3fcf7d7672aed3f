//! Helpers shared by the closed-loop tests of the simulator.

use safeteach_sim::run::{run, RunOptions, RunResult};
use safeteach_sim::scenario::{Scenario, EGG_TOML};

/// The egg experiment with the text `from` of `scenarios/egg.toml` replaced by `to` (once), run
/// with the operator and the filter, without timing the steps.
#[allow(dead_code)] // each test binary uses its own subset of these helpers
pub fn egg_variant_run(from: &str, to: &str, name: &str) -> (Scenario, RunResult) {
    egg_edited_run(&[(from, to)], name)
}

/// The egg experiment with each `(from, to)` of `edits` applied in turn (each `from` found
/// exactly once), run as [`egg_variant_run`].
pub fn egg_edited_run(edits: &[(&str, &str)], name: &str) -> (Scenario, RunResult) {
    let mut text = EGG_TOML.to_string();
    for (from, to) in edits {
        assert_eq!(text.matches(from).count(), 1, "{from:?} not found once");
        text = text.replace(from, to);
    }
    let sc = Scenario::from_str(&text, name, None).unwrap();
    let r = run_untimed(&sc);
    (sc, r)
}

/// Runs `sc` with the operator and the filter, without timing the steps.
pub fn run_untimed(sc: &Scenario) -> RunResult {
    run(
        sc,
        &RunOptions {
            time_steps: false,
            ..Default::default()
        },
    )
    .unwrap()
}
