//! Identities of rigid-body dynamics as property tests over states within the joint limits,
//! on the paper's 6-DoF Panda and the 7-DoF Panda. Each identity checks one algorithm against
//! another one (or against finite differences of a third), never against itself.

use nalgebra::SMatrix;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use safeteach_dynamics::*;

fn config() -> Config {
    Config {
        cases: 64,
        rng_seed: RngSeed::Fixed(0x5afe_7eac),
        failure_persistence: None,
        ..Config::default()
    }
}

/// A state from unit-interval samples: q within the limits, q̇ within the velocity limits,
/// τ within the effort limits.
fn state<const N: usize>(m: &Model<N>, u: &[f64]) -> (JointVec<N>, JointVec<N>, JointVec<N>) {
    let l = m.limits();
    let q = JointVec::<N>::from_fn(|i, _| l.lower[i] + u[i] * (l.upper[i] - l.lower[i]));
    let qd = JointVec::<N>::from_fn(|i, _| (2.0 * u[N + i] - 1.0) * l.velocity[i]);
    let tau = JointVec::<N>::from_fn(|i, _| (2.0 * u[2 * N + i] - 1.0) * l.effort[i]);
    (q, qd, tau)
}

fn rel(a: f64, scale: f64) -> f64 {
    a / scale.max(1.0)
}

fn check_all<const N: usize>(m: &Model<N>, u: &[f64]) {
    let (q, qd, tau) = state(m, u);
    let mut d = Data::new(m);
    compute_all_terms(m, &mut d, &q, &qd);
    let mass = d.mass;
    // M symmetric positive definite.
    assert!((mass - mass.transpose()).amax() == 0.0);
    assert!(d.mass_chol_ok, "M not positive definite at {q:?}");
    // C q̇ from RNEA equals the Coriolis matrix times q̇ (two different algorithms).
    let cq = d.coriolis * qd;
    assert!(
        rel((cq - d.coriolis_qd).amax(), d.coriolis_qd.amax()) < 1e-12,
        "C q̇ vs RNEA"
    );
    // J̇ q̇ from the bias acceleration equals the matrix J̇ times q̇.
    assert!(rel((d.jdot * qd - d.jdot_qd).amax(), d.jdot_qd.amax()) < 1e-12);
    let (g, nle, jac, jdot, cor) = (d.gravity, d.nle, d.jacobian, d.jdot, d.coriolis);

    // CRBA columns = RNEA(q, 0, eᵢ) − G.
    for i in 0..N {
        let mut e = JointVec::<N>::zeros();
        e[i] = 1.0;
        let t = inverse_dynamics(m, &mut d, &q, &JointVec::zeros(), &e);
        assert!(
            rel((t - g - mass.column(i)).amax(), mass.amax()) < 1e-12,
            "CRBA column {i}"
        );
    }
    // RNEA(q, q̇, 0) = C q̇ + G.
    let t = inverse_dynamics(m, &mut d, &q, &qd, &JointVec::zeros());
    assert!(rel((t - nle).amax(), nle.amax()) < 1e-12);
    // RNEA ∘ ABA = identity.
    let qdd = forward_dynamics(m, &mut d, &q, &qd, &tau).expect("ABA");
    let back = inverse_dynamics(m, &mut d, &q, &qd, &qdd);
    assert!(
        rel((back - tau).amax(), tau.amax()) < 1e-10,
        "RNEA(ABA(τ)) = {back} vs τ = {tau}"
    );
    // Passes 2–3 alone, after the kinematics at the same state, are the same computation: the
    // same result to the bit, whatever the data held before (here RNEA's and ABA's scratch).
    forward_kinematics_velocity(m, &mut d, &q, &qd);
    let split = forward_dynamics_from_kinematics(m, &mut d, &tau).expect("ABA passes 2-3");
    assert_eq!(
        split, qdd,
        "forward_dynamics_from_kinematics vs forward_dynamics"
    );
    // ABA agrees with the Cholesky solve M⁻¹ (τ − C q̇ − G).
    compute_all_terms(m, &mut d, &q, &qd);
    let qdd_chol = cholesky_solve(&d, &(tau - d.nle));
    assert!(rel((qdd - qdd_chol).amax(), qdd.amax()) < 1e-9);
    // The inverse factor: L L⁻¹ = I and M (L⁻ᵀ L⁻¹) = I. Substitution is backward stable, so
    // the residual is at most a few n ε ‖L‖ ‖L⁻¹‖ (resp. n ε κ(M)); 100 n ε leaves a margin.
    let eps = f64::EPSILON * 100.0 * N as f64;
    let (l, li) = (d.mass_chol, d.mass_chol_inv);
    let id = JointMat::<N>::identity();
    assert!(
        (l * li - id).amax() < eps * l.amax() * li.amax(),
        "L L⁻¹ ≠ I"
    );
    assert!(
        (0..N).all(|i| (i + 1..N).all(|j| li[(i, j)] == 0.0)),
        "L⁻¹ is not lower triangular"
    );
    let minv = mass_inverse_times(&d, &id);
    assert!(
        (mass * minv - id).amax() < eps * mass.amax() * minv.amax(),
        "M M⁻¹ ≠ I"
    );

    // Ṁ = C + Cᵀ, Ṁ by a central difference along q̇. Step 1e-6 s: truncation error
    // O(h² ‖∂³M‖ ‖q̇‖³) ≈ 1e-12, round-off ε ‖M‖ / h ≈ 1e-10; tolerance 1e-7 covers both.
    let h = 1e-6;
    let mut dp = Data::new(m);
    forward_kinematics(m, &mut dp, &(q + qd * h));
    mass_matrix(m, &mut dp);
    let mp = dp.mass;
    forward_kinematics(m, &mut dp, &(q - qd * h));
    mass_matrix(m, &mut dp);
    let mdot = (mp - dp.mass) / (2.0 * h);
    assert!(
        rel((mdot - cor - cor.transpose()).amax(), mdot.amax()) < 1e-7,
        "Ṁ ≠ C + Cᵀ"
    );

    // J against a central difference of the forward kinematics (same error budget).
    forward_kinematics(m, &mut dp, &q);
    for i in 0..N {
        let mut e = JointVec::<N>::zeros();
        e[i] = h;
        forward_kinematics(m, &mut dp, &(q + e));
        let (pp, rp) = (dp.o_t_ee.translation.vector, dp.o_t_ee.rotation);
        forward_kinematics(m, &mut dp, &(q - e));
        let (pm, rm) = (dp.o_t_ee.translation.vector, dp.o_t_ee.rotation);
        let v = (pp - pm) / (2.0 * h);
        // Small rotation R₊R₋ᵀ ≈ I + [2hω]×: read ω from its skew part (acos-based logarithms
        // lose half the digits at angles of 1e-6).
        let dr = rp.matrix() * rm.matrix().transpose();
        let w = nalgebra::Vector3::new(
            dr[(2, 1)] - dr[(1, 2)],
            dr[(0, 2)] - dr[(2, 0)],
            dr[(1, 0)] - dr[(0, 1)],
        ) / (4.0 * h);
        let col = jac.column(i);
        assert!(
            (col.fixed_rows::<3>(0) - v).amax() < 1e-7,
            "J linear column {i}"
        );
        assert!(
            (col.fixed_rows::<3>(3) - w).amax() < 1e-7,
            "J angular column {i}"
        );
    }
    // J̇ against a central difference of J along q̇.
    forward_kinematics(m, &mut dp, &(q + qd * h));
    tool_jacobian(m, &mut dp);
    let jp = dp.jacobian;
    forward_kinematics(m, &mut dp, &(q - qd * h));
    tool_jacobian(m, &mut dp);
    let jdot_fd = (jp - dp.jacobian) / (2.0 * h);
    assert!(
        rel((jdot_fd - jdot).amax(), jdot.amax()) < 1e-7,
        "J̇ vs finite difference"
    );

    // Operational space: M_ξ M_ξ⁻¹ = I and eq. (12) with F = J⁻ᵀ τ.
    let st = compute_all_terms(m, &mut d, &q, &qd);
    if st.is_valid() && d.jacobian_condition < 1e4 {
        let eye = d.mxi * d.mxi_inv;
        assert!((eye - SMatrix::<f64, 6, 6>::identity()).amax() < 1e-9 * d.jacobian_condition);
        if N == 6 {
            let f = d.jacobian_inverse.transpose() * tau;
            let xidd = jac * qdd + d.jdot_qd;
            let lhs = d.mxi * xidd + d.cxi * d.tool_velocity + d.gxi;
            assert!(
                rel((lhs - f).amax(), f.amax()) < 1e-9 * d.jacobian_condition,
                "eq. (12): {lhs} vs {f}"
            );
            // The simplification used by the controller: M_ξ⁻¹ C_ξ ξ̇ = J M⁻¹ C q̇ − J̇ q̇.
            let direct = d.mxi_inv * d.cxi * d.tool_velocity;
            assert!(
                rel((direct - d.mxi_inv_cxi_xid).amax(), direct.amax())
                    < 1e-9 * d.jacobian_condition
            );
        } else {
            // Dynamic consistency: J J̄ = I, and null-space torques do not accelerate the tool.
            let jjbar = jac * d.jacobian_inverse;
            assert!(
                (jjbar - SMatrix::<f64, 6, 6>::identity()).amax() < 1e-9 * d.jacobian_condition
            );
            let t0 = d.nullspace * tau;
            let acc = jac * cholesky_solve(&d, &t0);
            assert!(acc.amax() < 1e-9 * d.jacobian_condition * tau.amax());
            // Khatib's μ = C_ξ: for a joint velocity without null-space part, q̇ = J̄ ξ̇,
            // M_ξ⁻¹ C_ξ ξ̇ (from the Coriolis matrix and the matrix J̇) equals J M⁻¹ C q̇ − J̇ q̇
            // (from RNEA and the bias acceleration), two independent paths.
            let qd_task = d.jacobian_inverse * d.tool_velocity;
            compute_all_terms(m, &mut d, &q, &qd_task);
            let direct = d.mxi_inv * d.cxi * d.tool_velocity;
            assert!(
                rel((direct - d.mxi_inv_cxi_xid).amax(), direct.amax())
                    < 1e-9 * d.jacobian_condition,
                "C_ξ of the redundant arm: {direct} vs {}",
                d.mxi_inv_cxi_xid
            );
        }
    }
}

proptest! {
    #![proptest_config(config())]
    #[test]
    fn identities_hold_on_panda6(u in proptest::collection::vec(0.0..1.0f64, 18)) {
        check_all(&panda::panda6().unwrap(), &u);
    }
    #[test]
    fn identities_hold_on_panda7(u in proptest::collection::vec(0.0..1.0f64, 21)) {
        check_all(&panda::panda7().unwrap(), &u);
    }
    /// With joint armature every algorithm agrees again (RNEA, CRBA, ABA each add it in their
    /// own place), and `M` grows by exactly `diag(armature)`.
    #[test]
    fn identities_hold_with_armature(u in proptest::collection::vec(0.0..1.0f64, 21)) {
        let plain = panda::panda7().unwrap();
        let a = JointVec::<7>::from_fn(|i, _| 0.02 * (i + 1) as f64);
        let m = plain.with_armature(a).unwrap();
        check_all(&m, &u);
        let (q, _, _) = state(&m, &u);
        let (mut d0, mut d1) = (Data::new(&plain), Data::new(&m));
        forward_kinematics(&plain, &mut d0, &q);
        mass_matrix(&plain, &mut d0);
        forward_kinematics(&m, &mut d1, &q);
        mass_matrix(&m, &mut d1);
        // One addition per diagonal entry: exact to one rounding of M's entries (≤ 2 kg m²).
        prop_assert!((d1.mass - d0.mass - SMatrix::<f64, 7, 7>::from_diagonal(&a)).amax() < 1e-15);
    }
}
