//! Behaviour of the whole step in closed loop with the model's own forward dynamics: the tank,
//! the compliance variation (51), the Lyapunov function (52)–(53) and the status of bad input.

mod common;
use common::*;
use nalgebra::{UnitQuaternion, Vector3};
use safeteach::*;
use safeteach_dynamics::*;

/// A push that depends on the time and the tool position only.
fn push_only(
    f: impl Fn(f64, &Vector3<f64>) -> Vector3<f64>,
) -> impl FnMut(f64, &Vector3<f64>, &Vector3<f64>) -> Vector3<f64> {
    move |t, rho, _| f(t, rho)
}

/// Pushes of random direction, size and timing toward and past the egg.
fn random_push(seed: u64, center: Vector3<f64>) -> impl Fn(f64, &Vector3<f64>) -> Vector3<f64> {
    let mut g = Gen(seed);
    let pulses: Vec<(f64, f64, f64, Vector3<f64>)> = (0..6)
        .map(|i| {
            let start = 0.3 + i as f64 * 0.6 + 0.2 * g.next();
            let dur = 0.3 + 0.2 * (g.next() + 1.0);
            let gain = 300.0 + 300.0 * (g.next() + 1.0);
            let off = Vector3::new(g.next(), g.next(), g.next()) * 0.03;
            (start, dur, gain, off)
        })
        .collect();
    move |t, rho| {
        let mut f = Vector3::zeros();
        for (s, d, gain, off) in &pulses {
            if t >= *s && t < s + d {
                f += (center + off - rho) * *gain;
            }
        }
        let n = f.norm();
        if n > 80.0 {
            f * (80.0 / n)
        } else {
            f
        }
    }
}

/// The tank books every step by (10) and never needs its clamp at `δ`: the unclamped balance
/// `T_prev + dt (φ P_D − σ (P_K + P_u))` stays ≥ δ on every step (no `tank_limit`), also with a
/// small tank that cannot pay for the stiffenings, and the switches follow Sec. III-E.
#[test]
fn tank_balance_stays_above_delta_and_switches_as_specified() {
    for (seed, tank) in [
        (1u64, TankSettings::default()),
        (
            2,
            TankSettings {
                initial_energy: 0.15,
                upper_bound: 0.5,
                lower_bound: 0.1,
            },
        ),
    ] {
        let egg = egg([0.0, 0.12, 0.0]);
        // The paper's QP (obstacle rows only): the pushes here are force steps of up to 80 N,
        // which no command within the torque-rate limit answers in time; with the limit rows
        // seed 1 enters the egg at t = 0.38 s and driving the arm back out (and its joints back
        // inside their limits) is positive work that empties the tank (docs/findings.md, "Force
        // steps faster than the torque rate"). What this test checks is the tank's switching.
        let settings = Settings {
            tank: tank.clone(),
            limits: LimitSettings {
                enabled: false,
                ..LimitSettings::default()
            },
            ..Settings::default()
        };
        let mut ctrl = Controller::new(model(), settings, &[egg]).unwrap();
        let mut prev_energy = ctrl.tank_energy();
        let (mut active, mut draws, mut direct) = (0, 0, 0);
        closed_loop(
            &mut ctrl,
            q0(),
            4000,
            |_| hold_start(),
            push_only(random_push(seed, center(&egg))),
            |_, _| {},
            |_, cmd, _| {
                let r = &cmd.record;
                assert!(
                    !r.flags.contains(StepFlag::TankLimit),
                    "seed {seed}: tank_limit at t = {}, flags {}",
                    r.time,
                    r.flags
                );
                assert!(
                    r.tank_balance >= tank.lower_bound,
                    "unclamped balance {} < δ at t = {}",
                    r.tank_balance,
                    r.time
                );
                assert!(r.p_d >= 0.0, "P_D = {} < 0", r.p_d);
                let phi = if prev_energy < tank.upper_bound {
                    1.0
                } else {
                    0.0
                };
                assert_eq!(r.tank_phi, phi, "φ at t = {}", r.time);
                // What the tank pays: the stiffening, the paper's correction booked directly and
                // the limits' torque.
                let paid = r.p_k + r.p_u + r.p_limits;
                assert_eq!(
                    r.tank_sigma,
                    if paid > 0.0 { 1.0 } else { phi },
                    "σ at t = {}",
                    r.time
                );
                // (10) integrated over the period; refunds beyond T̄ are dropped, and at T̄
                // (φ = 0) the step's dissipation pays its draw first.
                let rate = if phi > 0.0 {
                    r.p_d - r.tank_sigma * paid
                } else {
                    (r.p_d - paid).min(0.0)
                };
                let balance = prev_energy + 1e-3 * rate;
                assert!((r.tank_balance - balance).abs() < 1e-12 * (1.0 + balance.abs()));
                let expect = balance.min(tank.upper_bound.max(prev_energy));
                assert!((r.tank_energy - expect).abs() < 1e-12 * (1.0 + expect.abs()));
                if r.flags.contains(StepFlag::DecompositionFailed) {
                    direct += 1;
                } else {
                    assert_eq!(
                        r.p_u, 0.0,
                        "P_u booked beside a variation at t = {}",
                        r.time
                    );
                }
                if paid > 0.0 {
                    draws += 1;
                }
                if r.active() {
                    active += 1;
                }
                prev_energy = r.tank_energy;
            },
        );
        println!("seed {seed}: {active} active steps, {draws} draws, {direct} booked directly");
        assert!(
            active > 100 && draws > 10,
            "the test did not exercise the filter: {active} active steps, {draws} draws"
        );
    }
}

#[test]
fn compliance_variation_solves_51_and_stays_positive_definite() {
    let egg = egg([0.0, 0.12, 0.0]);
    let k = Mat6::from_diagonal(&Vec6::from(Settings::default().stiffness));
    let dmp = Mat6::from_diagonal(&Vec6::from(Settings::default().damping));
    for form in DynamicsForm::ALL {
        let mut ctrl = Controller::new(
            model(),
            Settings {
                form,
                ..Settings::default()
            },
            &[egg],
        )
        .unwrap();
        let (mut active, mut inactive, mut failed) = (0, 0, 0);
        closed_loop(
            &mut ctrl,
            q0(),
            3000,
            |_| hold_start(),
            push_only(random_push(7, center(&egg))),
            |_, _| {},
            |_, cmd, _| {
                let r = &cmd.record;
                if r.active() {
                    active += 1;
                    if r.flags.contains(StepFlag::DecompositionFailed) {
                        failed += 1;
                    } else {
                        let dk = r.k_prime - k;
                        let dd = r.d_prime - dmp;
                        // (51) explains the paper's correction Δu_A = u_A − k^d (the limits' torque
                        // is booked apart, by q̇ᵀΔτ).
                        let du = r.u_paper - r.kd;
                        let res = (dk * r.dxi - dd * (r.xid - r.xid_ref) - du).norm();
                        assert!(
                            res <= 1e-9 * du.norm(),
                            "(51) residual {res} for |Δu_A| = {} at t = {}",
                            du.norm(),
                            r.time
                        );
                        assert!((dk - dk.transpose()).amax() <= 1e-12 * dk.amax().max(1.0));
                        assert!(
                            dd.symmetric_eigenvalues().min() >= -1e-9 * dd.amax().max(1.0),
                            "ΔD not ⪰ 0"
                        );
                    }
                    assert!(positive_definite(&r.k_prime) && positive_definite(&r.d_prime));
                } else if r.status == StepStatus::Nominal {
                    inactive += 1;
                    assert_eq!(r.k_prime, k, "K' ≠ K while inactive at t = {}", r.time);
                    assert_eq!(r.d_prime, dmp, "D' ≠ D while inactive at t = {}", r.time);
                    assert_eq!(r.du, Vec6::zeros());
                }
            },
        );
        assert!(
            active > 50 && inactive > 50,
            "{form:?}: {active} active, {inactive} inactive"
        );
        println!("{form:?}: {active} active steps, {failed} without a decomposition");
    }
}

#[test]
fn lyapunov_decreases_without_obstacle_and_external_force() {
    // Set-point 6 cm and 0.15 rad away from the start, arm at rest, no obstacle, no force:
    // V (52) must decrease along the closed loop and α must satisfy (53) with exact eigenvalues.
    let m = model();
    let (p, r) = tool_pose(&m, &q0());
    let reference = Reference {
        position: p + Vector3::new(0.04, -0.03, 0.03),
        orientation: UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.1, 0.1)) * r,
        twist: Vec6::zeros(),
    };
    let mut ctrl = Controller::new(m, Settings::default(), &[]).unwrap();
    let k_c = ctrl.k_c();
    let mut prev_v = f64::INFINITY;
    let mut first_v = 0.0;
    let mut last_v = 0.0;
    closed_loop(
        &mut ctrl,
        q0(),
        3000,
        |_| reference,
        |_, _, _| Vector3::zeros(),
        |_, _| {},
        |_, cmd, c| {
            let rec = &cmd.record;
            let d = c.data();
            let ev = |mm: &Mat6| mm.symmetric_eigenvalues();
            let (ek, ed, em) = (ev(&rec.k_prime), ev(&rec.d_prime), ev(&d.mxi));
            let bound = (ek.min() / em.max())
                .sqrt()
                .min(2.0 * ek.min() / ed.max())
                .min(ed.min() / (2.0 * (em.max() + k_c * rec.dxi.norm())));
            assert!(
                rec.alpha > 0.0 && rec.alpha < bound,
                "α = {} not below (53) = {bound}",
                rec.alpha
            );
            if rec.time == 0.0 {
                first_v = rec.lyapunov_v;
            }
            // V changes between steps also through α(t) and M_ξ(q(t)); a strict decrease is
            // required up to the integration error of one period (1e-9 J).
            assert!(
                rec.lyapunov_v <= prev_v + 1e-9,
                "V rose from {prev_v} to {} at t = {}",
                rec.lyapunov_v,
                rec.time
            );
            prev_v = rec.lyapunov_v;
            last_v = rec.lyapunov_v;
        },
    );
    assert!(
        last_v < 1e-3 * first_v,
        "V did not converge: {first_v} → {last_v}"
    );
}

/// A fault record keeps the tool position and each obstacle's distance, margin and barrier
/// value `h` (31), computed here by another route: the tool velocity as `J q̇` (the tool
/// Jacobian) instead of the controller's recursive velocity pass, and (31) written out.
#[test]
fn a_fault_record_keeps_the_tool_position_and_the_barrier_values() {
    let m = model();
    let s = Settings::default();
    let obstacles = [egg([0.0, 0.08, 0.0]), egg([0.1, 0.0, 0.03])];
    let mut c = Controller::new(m.clone(), s.clone(), &obstacles).unwrap();
    // Joint 1 at 300 rad/s: beyond any arm's speed (MAX_SPEED_FACTOR × 2.175 rad/s), the one
    // kind of finite state that faults.
    let q = q0();
    let qd = JointVec::<6>::new(300.0, -0.2, 0.1, 0.3, -0.1, 0.2);
    let cmd = c.step(&StepInput {
        time: 0.0,
        q,
        qd,
        external: ExternalEstimate::JointTorque(JointVec::zeros()),
        reference: hold_start(),
    });
    let r = cmd.record;
    assert_eq!(r.status, StepStatus::Fault(FaultReason::InvalidState));
    let mut d = Data::new(&m);
    forward_kinematics(&m, &mut d, &q);
    tool_jacobian(&m, &mut d);
    let rho = d.o_t_ee.translation.vector;
    let v = (d.jacobian * qd).fixed_rows::<3>(0).into_owned();
    // The two routes to the same position and velocity differ by round-off of a few products
    // of O(1) numbers.
    assert!((r.rho - rho).norm() < 1e-12, "{} vs {}", r.rho, rho);
    assert_eq!(r.obstacles, obstacles.len());
    for (i, o) in obstacles.iter().enumerate() {
        let dr = rho - center(o);
        let dist = dr.norm();
        let margin = dist - 0.05;
        let h = margin.signum() * (2.0 * s.a_br * margin.abs()).sqrt() + dr.dot(&v) / dist;
        assert!((r.distance[i] - dist).abs() < 1e-12, "obstacle {i}");
        assert!((r.margin[i] - margin).abs() < 1e-12, "obstacle {i}");
        // h has a square root of the margin: round-off of 1e-16 m in the margin gives
        // ~1e-16·a_br/√(2 a_br s) in h, far below this bound for margins of centimetres.
        assert!(
            (r.h[i] - h).abs() < 1e-10,
            "obstacle {i}: {} vs {h}",
            r.h[i]
        );
        assert_eq!(
            r.flags.contains(StepFlag::Unsafe),
            r.h[..2].iter().any(|x| *x < 0.0)
        );
    }
}

/// A position-barrier gain so high that the barrier would ask for a faster torque ramp than the
/// rate limit gives (`γ_p t_r > 23/27`, docs/math.md) is refused with the field, its value and
/// the model's bound; the default is accepted, and so is the bound's neighbourhood below it.
#[test]
fn a_position_gain_beyond_the_rate_limit_is_refused() {
    let c = Controller::new(model(), Settings::default(), &[]).unwrap();
    let t_r = c.joint_limits().unwrap().ramp_time.max();
    let bound = 23.0 / (27.0 * t_r);
    let with = |g: f64| {
        let mut s = Settings::default();
        s.limits.position_gamma = g;
        Controller::new(model(), s, &[])
    };
    assert!(with(0.99 * bound).is_ok());
    match with(1.01 * bound) {
        Err(ControllerError::InvalidSetting {
            field,
            value,
            reason,
        }) => {
            assert_eq!(field, "limits.position_gamma");
            assert_eq!(value, format!("{:?}", 1.01 * bound));
            assert!(reason.contains(&format!("{bound:.2}")), "{reason}");
        }
        other => panic!("accepted γ_p = {}: {:?}", 1.01 * bound, other.map(|_| ())),
    }
}
