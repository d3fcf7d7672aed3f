//! The simulator on the arm with seven joints (`scenarios/egg_panda7.toml`): the paper's
//! experiment with joint 7 free is safe and passive, its log has a column per joint and the
//! null-space power, and a file whose `q0` does not match the arm is refused naming the field.

use safeteach_sim::log::log_columns;
use safeteach_sim::scenario::Scenario;
use safeteach_sim::simulate::simulate;
use safeteach_sim::summary::summary;
use std::path::Path;

fn egg7() -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/egg_panda7.toml");
    Scenario::from_path(&p).expect("egg_panda7.toml")
}

#[test]
fn the_egg_on_seven_joints_is_safe_and_passive() {
    let sc = egg7();
    assert_eq!(sc.arm.dof(), 7);
    // The tool starts where the paper's does (joint 7 at the angle the 6-DoF arm locks it at).
    let six = Scenario::egg().unwrap();
    assert!((sc.start_position - six.start_position).norm() < 1e-12);
    let sim = simulate(&sc, |_| {}).unwrap();
    let s = summary(&sim, &sc);
    assert!(s.safe.value, "{}", s.safe.reason);
    assert!(s.passive.value, "{}", s.passive.reason);
    // The operator pulls the tool to the egg: the barrier acts and holds it out.
    let m = s.obstacles[0].closest.min_margin_m.expect("an approach");
    assert!(m > 0.0 && m < 0.05, "closest approach {m} m");
    assert_eq!(sim.guided.dof, 7);
    // The null-space torque acted on the redundant joint.
    let p_ns: f64 = sim
        .guided
        .samples
        .iter()
        .map(|x| x.record.p_nullspace.abs())
        .sum();
    assert!(p_ns > 0.0);
}

#[test]
fn the_log_has_a_column_per_joint() {
    let c7 = log_columns(7, 1);
    let c6 = log_columns(6, 1);
    for name in ["q7", "qd7", "tau7", "tau_un7", "tau_nom7", "p_ns"] {
        assert!(c7.iter().any(|c| c == name), "{name} missing");
        assert!(!c6.iter().any(|c| c == name), "{name} in the 6-joint log");
    }
    // Five joint groups and p_ns more.
    assert_eq!(c7.len(), c6.len() + 5 + 1);
}

#[test]
fn a_start_configuration_of_the_wrong_length_is_refused() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/egg_panda7.toml"),
    )
    .unwrap();
    let bad = text.replace(", -1.5707963267948966]\narmature", "]\narmature");
    assert_ne!(bad, text);
    let e = Scenario::from_str(&bad, "bad.toml", None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.toml") && e.contains("robot.q0") && e.contains("needs 7 values"),
        "{e}"
    );
    let bad = text.replace("armature = [0.1]", "armature = [0.1, 0.2]");
    let e = Scenario::from_str(&bad, "bad.toml", None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("robot.armature") && e.contains("1 or 7"), "{e}");
}

/// `tau_nom` (Fig. 5's τ_un, `Controller::nominal_torque`) is the torque commanded on every step
/// that the filter leaves alone, on seven joints as on six: there the command carries the
/// null-space posture torque and all of gravity, and `Jᵀ G_ξ = Jᵀ J̄ᵀ G` alone would miss
/// `Nᵀ G`. The bound is rounding: the same sums in another order, on torques of tens of Nm.
#[test]
fn the_nominal_torque_is_the_command_on_unchanged_steps() {
    use safeteach::{StepFlag, StepStatus};
    for sc in [egg7(), Scenario::egg().unwrap()] {
        let sim = simulate(&sc, |_| {}).unwrap();
        let n = sim.guided.dof;
        let mut compared = 0;
        for x in &sim.guided.samples {
            let r = &x.record;
            if r.status != StepStatus::Nominal || r.flags.contains(StepFlag::TorqueClamped) {
                continue;
            }
            compared += 1;
            for j in 0..n {
                let scale = x.tau[j].abs().max(1.0);
                assert!(
                    (x.tau[j] - x.tau_nominal[j]).abs() <= 1e-12 * scale,
                    "t = {} s, joint {}: tau {} vs tau_nom {}",
                    r.time,
                    j + 1,
                    x.tau[j],
                    x.tau_nominal[j]
                );
            }
        }
        assert!(compared > 1000, "{compared} nominal steps");
    }
}
