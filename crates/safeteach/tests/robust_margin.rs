//! The robust margin of `external_torque_error` against an independent computation: the largest
//! loss of the barrier's slack `‖Δρ‖ (ḣ + γ hᶻ)` over the corners of the error box
//! `|τ̂_ext,j − τ_ext,j| ≤ δ_j`, each corner's true tool acceleration from the plant's forward
//! dynamics (the articulated-body algorithm, not `M_ξ⁻¹` or `J⁻¹`). A linear function on a box
//! attains its maximum at a corner, so the brute force over the 2⁶ corners is the exact worst case.

mod common;
use common::*;
use nalgebra::Vector3;
use safeteach::barrier::robust::robust_margin;
use safeteach::barrier::sphere::sphere_row;
use safeteach::barrier::BarrierState;
use safeteach::*;
use safeteach_dynamics::*;

/// The worst loss of slack over the box corners, through the forward dynamics at `(q, q̇)` with
/// the joint torque `tau` the arm receives when the estimate is exact: the arm feels `tau − e`
/// when the estimate exceeds the true torque by `e` (the command subtracts `τ̂_ext`).
/// Returns the worst loss and the scale of the accelerations involved (for the tolerance).
fn brute_force(
    m: &Model<6>,
    q: &JointVec<6>,
    qd: &JointVec<6>,
    tau: &JointVec<6>,
    dr: &Vector3<f64>,
    delta: &[f64; 6],
) -> (f64, f64) {
    let mut d = Data::new(m);
    forward_kinematics(m, &mut d, q);
    tool_jacobian(m, &mut d);
    let jac = d.jacobian;
    let qdd0 = forward_dynamics(m, &mut d, q, qd, tau).expect("forward dynamics");
    let mut worst = f64::NEG_INFINITY;
    let mut scale = qdd0.amax();
    for corner in 0..64u32 {
        let e = JointVec::<6>::from_fn(|j, _| {
            if corner & (1 << j) != 0 {
                delta[j]
            } else {
                -delta[j]
            }
        });
        let qdd = forward_dynamics(m, &mut d, q, qd, &(tau - e)).expect("forward dynamics");
        scale = scale.max(qdd.amax());
        // Slack ‖Δρ‖ ḣ holds Δρᵀ v̇; the J̇ q̇ part of v̇ is the same at every corner.
        let dv = (jac * (qdd - qdd0)).fixed_rows::<3>(0).into_owned();
        worst = worst.max(-dr.dot(&dv));
    }
    (worst, scale)
}

/// Random states near the start pose, random obstacles and bounds: the margin of every form
/// (the same true-dynamics sensitivity in each) equals the brute force.
#[test]
fn margin_is_the_worst_case_through_the_forward_dynamics() {
    let m = model();
    let mut d = Data::new(&m);
    let mut g = Gen(9);
    let mut checked = 0;
    for _ in 0..100 {
        let q = q0() + g.vec6(0.4);
        let qd = g.vec6(0.8);
        compute_control_terms(&m, &mut d, &q, &qd);
        if d.jacobian_condition > 200.0 {
            continue;
        }
        let rho = d.o_t_ee.translation.vector;
        let dir = Vector3::new(g.next(), g.next(), g.next()).normalize();
        let sphere = Sphere {
            center: (rho + dir * (0.06 + 0.1 * (g.next() + 1.0))).into(),
            safety_distance: 0.05,
        };
        let dr = rho - Vector3::from(sphere.center);
        let delta: [f64; 6] = std::array::from_fn(|_| 0.5 * (g.next() + 1.0));
        let u = g.vec6(20.0);
        let tau = d.jacobian.tr_mul(&(u + d.gxi));
        let (worst, scale) = brute_force(&m, &q, &qd, &tau, &dr, &delta);
        let margins = DynamicsForm::ALL.map(|f| {
            let z = Vec6::zeros();
            let st = BarrierState::new(f, 2.0, &d, g.vec6(10.0), &z, &z);
            let row = sphere_row(&sphere, 10.0, 1.0, 3, f, &st);
            robust_margin(
                &row,
                &st,
                &std::array::from_fn(|j| if j < 6 { delta[j] } else { 0.0 }),
            )
        });
        // Differences of two ABA solutions: each q̈ carries a rounding of about ε cond(M) |q̈|
        // (cond(M) ≲ 1e4 near the start pose), times |Δρ| ≤ 0.3 m and |J| ≲ 1 m.
        let tol = 1e-16 * 1e4 * (1.0 + scale) * 10.0;
        for (f, mg) in DynamicsForm::ALL.iter().zip(margins) {
            assert!(
                (mg - worst).abs() <= tol,
                "{f:?}: margin {mg} vs brute force {worst} (tol {tol})"
            );
        }
        assert!(worst > 0.0);
        checked += 1;
    }
    assert!(checked > 50, "only {checked} states checked");
}

/// The controller's rows stage applies it: with a bound, each recorded `b_CBF` is lower than
/// without by the brute-force worst case `m`, faded above the boundary with the slope
/// `robust_gamma` = λ to `m − min(m, ‖Δρ‖ λ h⁺)` (the row's slack is `‖Δρ‖` times that of (41));
/// the row `a_CBF` is the same. λ = 0 charges `m` in full.
#[test]
fn controller_rows_are_tightened_by_the_worst_case() {
    for lambda in [0.0, 2.0, DEFAULT_ROBUST_GAMMA] {
        tightened_by_the_worst_case(lambda);
    }
}

fn tightened_by_the_worst_case(lambda: f64) {
    let m = model();
    let obstacles = [egg([0.0, 0.12, 0.0]), egg([0.1, 0.0, 0.05])];
    let delta = [0.5, 0.5, 0.4, 0.3, 0.2, 0.2];
    let robust = Settings {
        external_torque_error: PerJoint::Each(delta.to_vec()),
        robust_gamma: lambda,
        ..Settings::default()
    };
    let mut g = Gen(3);
    let (mut full, mut faded) = (0, 0);
    for _ in 0..20 {
        let mut plain = Controller::new(m.clone(), Settings::default(), &obstacles).unwrap();
        let mut tight = Controller::new(m.clone(), robust.clone(), &obstacles).unwrap();
        let input = StepInput {
            time: 0.0,
            q: q0() + g.vec6(0.2),
            qd: g.vec6(0.3),
            external: ExternalEstimate::JointTorque(g.vec6(2.0)),
            reference: hold_start(),
        };
        let (a, b) = (plain.step(&input).record, tight.step(&input).record);
        assert!(!matches!(a.status, StepStatus::Fault(_)), "{:?}", a.status);
        let jac = plain.data().jacobian;
        let tau = jac.tr_mul(&plain.data().gxi);
        for (i, o) in obstacles.iter().enumerate() {
            let dr = a.rho - center(o);
            let (worst, scale) = brute_force(&m, &input.q, &input.qd, &tau, &dr, &delta);
            let tol = 1e-16 * 1e4 * (1.0 + scale) * 10.0;
            assert_eq!(a.a_cbf[i], b.a_cbf[i]);
            let expect = (worst - dr.norm() * lambda * a.h[i].max(0.0)).clamp(0.0, worst);
            full += (expect == worst) as usize;
            faded += (expect < worst && expect > 0.0) as usize;
            let lowered = a.b_cbf[i] - b.b_cbf[i];
            assert!(
                (lowered - expect).abs() <= tol + 1e-14 * a.b_cbf[i].abs(),
                "λ = {lambda}, obstacle {i}: b lowered by {lowered}, expected {expect} \
                 (brute force {worst}, h = {})",
                a.h[i]
            );
        }
    }
    println!("λ = {lambda}: {full} rows charged in full, {faded} in part");
    if lambda == 0.0 {
        assert_eq!(full, 40);
    }
}
