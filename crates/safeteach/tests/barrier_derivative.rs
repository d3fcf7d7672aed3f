//! ḣ of (40), as each dynamics form predicts it, against a central difference of h (31) along
//! short trajectories integrated with the model's own forward dynamics under the same u.
//! The exact forms must match to integration tolerance; the paper and kinematic forms' errors
//! are measured and printed (`--nocapture`), not hidden.

mod common;
use common::*;
use nalgebra::Vector3;
use safeteach::barrier::sphere::{barrier_derivative, barrier_value};
use safeteach::barrier::BarrierState;
use safeteach::*;
use safeteach_dynamics::*;

#[test]
fn hdot_prediction_matches_the_trajectory() {
    let m = model();
    let mut d = Data::new(&m);
    let mut g = Gen(42);
    let mut worst = [0.0f64; DynamicsForm::ALL.len()];
    let mut scale_seen = 0.0f64;
    for trial in 0..200 {
        let q = q0() + g.vec6(0.4);
        let qd = g.vec6(0.8);
        compute_all_terms(&m, &mut d, &q, &qd);
        if d.jacobian_condition > 200.0 {
            continue;
        }
        let rho = d.o_t_ee.translation.vector;
        // An obstacle 0.08–0.2 m away in a random direction.
        let dir = Vector3::new(g.next(), g.next(), g.next()).normalize();
        let sphere = Sphere {
            center: (rho + dir * (0.08 + 0.12 * (g.next() + 1.0) / 2.0)).into(),
            safety_distance: 0.05,
        };
        // The prediction each form's rows are built on, at this state (before `d` is reused
        // for the trajectories).
        let states = DynamicsForm::ALL.map(|f| {
            let z = Vec6::zeros();
            BarrierState::new(f, Settings::default().kinematic_mass, &d, z, &z, &z)
        });
        // A control u (forces up to 30 N, moments up to 2 Nm), applied as τ = Jᵀ(u + G_ξ).
        let mut u = g.vec6(30.0);
        for i in 3..6 {
            u[i] *= 2.0 / 30.0;
        }
        let tau = d.jacobian.tr_mul(&(u + d.gxi));
        // Central differences over ±δ and ±δ/2, each side integrated by RK4 (10 sub-steps,
        // local error O(δ⁵)), combined by Richardson extrapolation: truncation O(δ⁴ h⁽⁵⁾) with
        // δ = 1e-4 s, rounding ε |h| / δ ≈ 1e-11. Tolerance 1e-7 relative to max(1, |ḣ|).
        let central = |delta: f64, d: &mut Data<6>| {
            let (mut qa, mut va) = (q, qd);
            rk4(&m, d, &mut qa, &mut va, &tau, delta, 10);
            let (ra, vva) = tool_state(&m, d, &qa, &va);
            let (mut qb, mut vb) = (q, qd);
            rk4(&m, d, &mut qb, &mut vb, &tau, -delta, 10);
            let (rb, vvb) = tool_state(&m, d, &qb, &vb);
            (barrier_value(&sphere, 10.0, &ra, &vva) - barrier_value(&sphere, 10.0, &rb, &vvb))
                / (2.0 * delta)
        };
        let (f1, f2) = (central(1e-4, &mut d), central(5e-5, &mut d));
        let fd = (4.0 * f2 - f1) / 3.0;
        for (k, form) in DynamicsForm::ALL.into_iter().enumerate() {
            let pred = barrier_derivative(&sphere, 10.0, form, &states[k], &u);
            let err = (pred - fd).abs() / fd.abs().max(1.0);
            worst[k] = worst[k].max(err);
            // Only the exact forms predict the true ḣ; the paper and kinematic forms are
            // approximations by design (checked below to be measurably off).
            if matches!(form, DynamicsForm::Exact | DynamicsForm::Exact6) {
                assert!(
                    err < 1e-7,
                    "trial {trial} {form:?}: predicted ḣ {pred}, trajectory {fd}"
                );
            }
        }
        scale_seen = scale_seen.max(fd.abs());
    }
    let names = DynamicsForm::ALL.map(|f| format!("{f} {:.2e}", worst[f as usize]));
    println!(
        "max relative error of ḣ: {} (|ḣ| up to {scale_seen:.2})",
        names.join(", ")
    );
    // The paper form drops the coupling of moments and angular velocity into v̇, the kinematic
    // form all of the robot's dynamics: their errors are not round-off. These assertions
    // document that they are measurably wrong.
    for form in [DynamicsForm::Paper, DynamicsForm::Kinematic] {
        let w = worst[form as usize];
        assert!(w > 1e-3, "the {form} form unexpectedly matched: {w:.2e}");
    }
}
