//! Helpers shared by the closed-loop tests of the simulator.

use safeteach_sim::run::{run, RunOptions, RunResult};
use safeteach_sim::scenario::{Scenario, EGG_TOML};

/// The egg experiment with the text `from` of `scenarios/egg.toml` replaced by `to` (once), run
/// with the operator and the filter, without timing the steps.
pub fn egg_variant_run(from: &str, to: &str, name: &str) -> (Scenario, RunResult) {
    assert_eq!(EGG_TOML.matches(from).count(), 1, "{from:?} not found once");
    let text = EGG_TOML.replace(from, to);
    let sc = Scenario::from_str(&text, name, None).unwrap();
    let r = run(
        &sc,
        &RunOptions {
            time_steps: false,
            ..Default::default()
        },
    )
    .unwrap();
    (sc, r)
}
