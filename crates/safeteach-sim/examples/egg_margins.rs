//! Runs the built-in egg experiment in every dynamics form, with and without the filter, and
//! prints the smallest margin, the active time and the extremes of the torques.
use safeteach::DynamicsForm;
use safeteach_sim::run::{run, RunOptions};
use safeteach_sim::scenario::Scenario;

fn main() {
    let sc = Scenario::egg().expect("egg scenario");
    for (name, opt) in [
        (
            "exact",
            RunOptions {
                form: Some(DynamicsForm::Exact),
                ..Default::default()
            },
        ),
        (
            "exact6",
            RunOptions {
                form: Some(DynamicsForm::Exact6),
                ..Default::default()
            },
        ),
        (
            "paper",
            RunOptions {
                form: Some(DynamicsForm::Paper),
                ..Default::default()
            },
        ),
        (
            "kinematic",
            RunOptions {
                form: Some(DynamicsForm::Kinematic),
                ..Default::default()
            },
        ),
        (
            "no filter",
            RunOptions {
                with_filter: false,
                ..Default::default()
            },
        ),
    ] {
        let r = run(&sc, &opt).expect("run");
        let c = sc
            .obstacles
            .first()
            .map(|o| match o {
                safeteach::Obstacle::Sphere(s) => {
                    (nalgebra::Vector3::from(s.center), s.safety_distance)
                }
                other => panic!("the egg is a sphere, not {other:?}"),
            })
            .unwrap();
        let margins: Vec<f64> = r
            .samples
            .iter()
            .map(|s| (s.record.rho - c.0).norm() - c.1)
            .collect();
        let min_m = margins.iter().copied().fold(f64::INFINITY, f64::min);
        let min_h = r
            .samples
            .iter()
            .map(|s| s.record.min_h())
            .fold(f64::INFINITY, f64::min);
        let act: Vec<f64> = r
            .samples
            .iter()
            .filter(|s| s.record.active())
            .map(|s| s.record.time)
            .collect();
        let tau_max = r
            .samples
            .iter()
            .flat_map(|s| s.tau.iter())
            .fold(0.0, |m: f64, x| m.max(x.abs()));
        let tng = r
            .samples
            .iter()
            .map(|s| {
                s.tau
                    .iter()
                    .zip(&s.tau_nominal)
                    .fold(0.0, |m: f64, (a, b)| m.max((a - b).abs()))
            })
            .fold(0.0, f64::max);
        let kmax = r
            .samples
            .iter()
            .map(|s| {
                s.record.k_prime[(0, 0)]
                    .max(s.record.k_prime[(1, 1)])
                    .max(s.record.k_prime[(2, 2)])
            })
            .fold(0.0, f64::max);
        let tank_min = r
            .samples
            .iter()
            .map(|s| s.record.tank_energy)
            .fold(f64::INFINITY, f64::min);
        let flags = r
            .samples
            .iter()
            .fold(safeteach::StepFlags::default(), |a, s| a | s.record.flags);
        let rate = r
            .samples
            .iter()
            .map(|s| s.record.max_torque_rate)
            .fold(0.0, f64::max);
        println!(
            "{name:10} min margin {:+.4} m, min h {:+.4}, active {} steps [{:.3}, {:.3}] s, max|tau| {:.1} Nm, max rate {:.0} Nm/s, K' max {:.0}, tank min {:.3} J, flags {}, wall {:.3} s",
            min_m,
            min_h,
            act.len(),
            act.first().copied().unwrap_or(f64::NAN),
            act.last().copied().unwrap_or(f64::NAN),
            tau_max,
            rate,
            kmax,
            tank_min,
            flags,
            r.wall_s
        );
        let _ = tng;
    }
}
