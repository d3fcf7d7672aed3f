//! The closed-loop energy balance (63) of the egg experiment, with the operator pushing and the
//! reference moving (`docs/math.md`, "Passivity by ports").
//!
//! From the logged states alone (the plant's `q`, `q̇`, the true operator wrench, the reference
//! twist, the command and the tank's energy) the test builds the storage (60)
//! `W = ½ q̇ᵀ M(q) q̇ + ½ Δξᵀ K' Δξ + T` (`½ q̇ᵀ M q̇ = ½ ξ̇ᵀ M_ξ ξ̇`; the α cross term of (52) is not
//! part of the storage whose port is `(F_ext, ξ̇)`) and checks, at every sample,
//!
//! `W(t) − W(0) ≤ ∫ ξ̇ᵀ F_ext dt + ∫ ξ̇_dᵀ (u_A − F̂_ext) dt − ∫ ½ eᵀ D' e dt + ε`,  `e = ξ̇ − ξ̇_d`:
//! the operator's port, the moving reference's port (the paper's impedance force `u_A` times the
//! reference twist), minus the half of the damper's dissipation that the tank is not credited by
//! (58). The limits' torque correction `Δτ` changes the kinetic energy by `q̇ᵀΔτ`, which the tank
//! pays (or is credited), so it cancels in `W`: the second test checks that with an abrupt push
//! that the torque-rate rows shape.
//!
//! `ε` comes from the sampling: the command (and the operator's wrench) are held over each
//! period, and the integrals are one-point (left) rules on the samples. On a period, the error of
//! a one-point rule for a power `P` is at most `dt · |P(t_{k+1}) − P(t_k)|` (to first order), and
//! the power a held torque `τ_k` delivers differs from that of the state's torque by at most
//! `|q̇| |τ_{k+1} − τ_k|`; `ε = dt (Σ_k |ΔP_ext| + |ΔP_ref| + |Δ(eᵀD'e)| + |q̇_k| |Δτ_k|) +
//! dt max P_D` (the last for the tank's credit booked one period ahead) — `dt` times total
//! variations along the run, i.e. first order in `dt`, computed from the same logs.

use safeteach::{StepFlag, StepStatus};
use safeteach_dynamics::{forward_kinematics, mass_matrix, Data};
use safeteach_sim::run::joint_vec;
mod common;
use common::egg_edited_run;

/// What one run's balance gives (J).
#[derive(Debug)]
struct Balance {
    dt: f64,
    /// `max_t` of `W(t) − W(0) − ∫ports + ∫½eᵀD'e` (should be ≤ ε).
    residual: f64,
    /// `max_t |…|` of the same (the balance is an equality up to sampling while φ = 1).
    abs_residual: f64,
    /// The bound from the sampling.
    eps: f64,
    /// `max_t` of the residual with a tank that books the damper on `ξ̇` instead of `e`.
    wrong_residual: f64,
    /// What the paper's `−αΔξ` in (58) would have credited over the run.
    alpha_credit: f64,
    /// `∫ ξ̇ᵀ F_ext`, `∫ ξ̇_dᵀ (u_A − F̂_ext)`, `W(end) − W(0)`.
    ports: (f64, f64, f64),
    /// Steps on which the limits' torque correction was not zero.
    limits_active: usize,
    /// `max_t` of the residual with a tank that does not book the limits' `q̇ᵀΔτ`.
    unbooked_residual: f64,
}

fn balance(dt: f64) -> Balance {
    balance_of(dt, "ramp = 0.2", "ramp = 0.2")
}

/// The balance of the egg run with the control period `dt` and the text `from` replaced by `to`.
fn balance_of(dt: f64, from: &str, to: &str) -> Balance {
    let dt_text = format!("dt = {dt}");
    let (sc, r) = egg_edited_run(
        &[("dt = 0.001", &dt_text), (from, to)],
        "egg (energy balance)",
    );
    assert!(r.plant_failure.is_none());
    let s = &r.samples;
    assert_eq!(s.len(), (sc.file.duration / dt).round() as usize);
    let model = &sc.arm.six().expect("six joints").plant_model;
    let mut data = Data::new(model);
    let mut w0 = None;
    let (mut ports_ext, mut ports_ref, mut uncredited, mut extra, mut alpha_credit) =
        (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut residual, mut abs_residual, mut wrong_residual) = (0.0f64, 0.0f64, 0.0f64);
    let (mut variation, mut p_d_max) = (0.0, 0.0f64);
    let mut prev: Option<(f64, f64, f64)> = None;
    let (mut active, mut moving, mut limits_active) = (0, 0, 0);
    let (mut unbooked, mut unbooked_residual) = (0.0, 0.0f64);
    let mut w_end = 0.0;
    for (k, x) in s.iter().enumerate() {
        let rec = &x.record;
        // The balance needs the impedance on every step: a fault would drop it.
        assert!(
            !matches!(rec.status, StepStatus::Fault(_)),
            "fault at t = {}",
            rec.time
        );
        assert!(
            !rec.flags.contains(StepFlag::TankLimit),
            "tank_limit at t = {}",
            rec.time
        );
        forward_kinematics(model, &mut data, &joint_vec::<6>(&x.q));
        mass_matrix(model, &mut data);
        let qd = joint_vec::<6>(&x.qd);
        let kinetic = 0.5 * qd.dot(&(data.mass * qd));
        let w = kinetic + 0.5 * rec.dxi.dot(&(rec.k_prime * rec.dxi)) + rec.tank_energy;
        let w0 = *w0.get_or_insert(w);
        let e = rec.xid - rec.xid_ref;
        let p_ext = rec.xid.dot(&x.fext);
        // The reference's port carries the paper's impedance force; the limits' torque Δτ is
        // booked in the tank by the power it gives the arm (q̇ᵀΔτ) and appears in the kinetic
        // energy, so it needs no port of its own.
        let p_ref = rec.xid_ref.dot(&(rec.u_paper - rec.fext_hat));
        let diss = e.dot(&(rec.d_prime * e));
        // Residual at t_k: the integrals up to t_k (left rule), the tank booked up to t_k + dt.
        let res = w - w0 - ports_ext - ports_ref + uncredited;
        residual = residual.max(res);
        abs_residual = abs_residual.max(res.abs());
        // A tank crediting ½ ξ̇ᵀD'ξ̇ (the damper on ξ̇) would hold `extra` more (the torque does
        // not depend on the tank here: no damping_increased, asserted below).
        extra += dt * rec.tank_phi * 0.5 * (rec.xid.dot(&(rec.d_prime * rec.xid)) - diss);
        wrong_residual = wrong_residual.max(res + extra);
        let ea = e - rec.dxi * rec.alpha;
        alpha_credit += dt * rec.tank_phi * 0.5 * (ea.dot(&(rec.d_prime * ea)) - diss);
        ports_ext += dt * p_ext;
        ports_ref += dt * p_ref;
        uncredited += dt * 0.5 * diss;
        p_d_max = p_d_max.max(rec.p_d);
        if let Some((pe, pr, pd)) = prev {
            variation += (p_ext - pe).abs() + (p_ref - pr).abs() + (diss - pd).abs();
        }
        if let Some(next) = s.get(k + 1) {
            variation += qd.norm() * (joint_vec::<6>(&next.tau) - joint_vec::<6>(&x.tau)).norm();
        }
        prev = Some((p_ext, p_ref, diss));
        assert!(!rec.flags.contains(StepFlag::DampingIncreased));
        active += usize::from(rec.active());
        limits_active += usize::from(rec.dtau_limits.iter().any(|x| *x != 0.0));
        // Without booking q̇ᵀΔτ the tank would hold what it paid (or was credited) for it.
        let p_lim: f64 = (0..6).map(|j| x.qd[j] * rec.dtau_limits[j]).sum();
        unbooked += dt * rec.tank_sigma * p_lim.max(0.0) - dt * rec.tank_phi * (-p_lim).max(0.0);
        unbooked_residual = unbooked_residual.max(res + unbooked);
        moving += usize::from(rec.xid_ref.norm() > 1e-3);
        w_end = w - w0;
    }
    // The run exercised what the balance is about: the filter and a moving reference.
    assert!(
        active > 100 && moving > s.len() / 2,
        "{active} active, {moving} moving"
    );
    Balance {
        dt,
        residual,
        abs_residual,
        eps: dt * variation + dt * p_d_max,
        wrong_residual,
        alpha_credit,
        ports: (ports_ext, ports_ref, w_end),
        limits_active,
        unbooked_residual,
    }
}

#[test]
fn storage_obeys_the_port_balance_with_a_moving_reference_and_a_push() {
    let coarse = balance(1e-3);
    let fine = balance(5e-4);
    for b in [&coarse, &fine] {
        println!(
            "dt = {:.1} ms: residual max {:+.3e} J, |residual| max {:.3e} J, ε = {:.3e} J; \
             ∫ξ̇ᵀF_ext = {:+.4} J, ∫ξ̇_dᵀ(u − F̂) = {:+.4} J, W(end) − W(0) = {:+.4} J; \
             booking the damper on ξ̇: residual {:+.4} J; the −αΔξ of (58) would credit {:.4} J",
            b.dt * 1e3,
            b.residual,
            b.abs_residual,
            b.eps,
            b.ports.0,
            b.ports.1,
            b.ports.2,
            b.wrong_residual,
            b.alpha_credit
        );
        assert!(
            b.residual <= b.eps,
            "dt = {}: W rose {} J above its ports, ε = {}",
            b.dt,
            b.residual,
            b.eps
        );
        // The same check with a tank that books the damper on ξ̇ instead of ξ̇ − ξ̇_d fails,
        // by far more than the sampling allows.
        assert!(
            b.wrong_residual > 10.0 * b.eps,
            "dt = {}: the wrong booking went unnoticed ({} J, ε = {} J)",
            b.dt,
            b.wrong_residual,
            b.eps
        );
    }
    // First order: halving dt halves the sampling error (ratio ½ up to higher-order terms; 0.7
    // leaves room for the second-order part at these steps).
    println!(
        "|residual| ratio 0.5 ms / 1 ms = {:.3}, ε ratio = {:.3}",
        fine.abs_residual / coarse.abs_residual,
        fine.eps / coarse.eps
    );
    assert!(fine.abs_residual <= 0.7 * coarse.abs_residual);
    assert!(fine.eps <= 0.7 * coarse.eps);
}

/// The same balance with an abrupt grasp (the operator's force rises within 2 ms), where the
/// torque-rate rows of the limits correct the command (booked by `q̇ᵀΔτ`): the storage still
/// obeys its ports to the sampling bound, and the run did exercise the limits.
#[test]
fn storage_obeys_the_port_balance_when_the_limits_correct_the_command() {
    let b = balance_of(1e-3, "ramp = 0.2", "ramp = 0.002");
    println!(
        "abrupt push: residual max {:+.3e} J, |residual| max {:.3e} J, ε = {:.3e} J, W(end) − W(0) = {:+.4} J",
        b.residual, b.abs_residual, b.eps, b.ports.2
    );
    assert!(
        b.residual <= b.eps,
        "W rose {} J above its ports, ε = {}",
        b.residual,
        b.eps
    );
    assert!(
        b.limits_active > 20,
        "the limits corrected {} steps only",
        b.limits_active
    );
    println!(
        "without booking q̇ᵀΔτ: residual {:+.4} J",
        b.unbooked_residual
    );
    // A tank that left the limits' power out fails the same check (`residual ≤ ε`): measured
    // 0.50 J against ε = 0.26 J and a residual of 0.030 J with the booking.
    assert!(
        b.unbooked_residual > b.eps,
        "a tank without the limits' booking went unnoticed ({} J, ε = {} J)",
        b.unbooked_residual,
        b.eps
    );
}
