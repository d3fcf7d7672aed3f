//! After `Data::new`, no algorithm of this crate touches the heap: the 1 ms control step must
//! not allocate.
//!
//! The counting global allocator is `allocation-counter`'s (a dev-dependency): it wraps
//! `std::alloc::System` and counts every `alloc` (and so every `alloc_zeroed` and `realloc`,
//! which its `GlobalAlloc` implementation routes through `alloc`) in a *per-thread* counter, so
//! the other tests that libtest runs in parallel on their own threads cannot disturb a
//! measurement. It is used rather than a hand-written one because the workspace forbids
//! `unsafe_code` and `unsafe impl GlobalAlloc` cannot be written without it. Linking this
//! test binary against the crate installs it as this binary's `#[global_allocator]`.
//!
//! The first test proves the counter is live (an allocation is counted), so that the zero
//! counts of the others cannot pass vacuously.

use allocation_counter::measure;
use safeteach_dynamics::*;
use std::hint::black_box;

#[test]
fn the_counting_allocator_is_installed_and_counts() {
    let info = measure(|| {
        black_box(vec![0u8; 32]);
    });
    assert_eq!(info.count_total, 1, "the counting allocator is not active");
    let info = measure(|| {
        let mut v: Vec<u64> = Vec::with_capacity(1);
        for i in 0..100 {
            v.push(black_box(i)); // reallocations are counted too
        }
        black_box(&v);
    });
    assert!(info.count_total > 1, "reallocations not counted");
    let info = measure(|| {
        black_box(1.0f64 + black_box(2.0));
    });
    assert_eq!(info.count_total, 0);
}

/// States to run every algorithm at: regular ones, the zero configuration (a singular Jacobian
/// for the Panda: joints 1, 3, 5 and 7 aligned), a nearly singular one, and high velocities.
fn states<const N: usize>(model: &Model<N>) -> Vec<(JointVec<N>, JointVec<N>, JointVec<N>)> {
    let lim = model.limits();
    let mid = JointVec::<N>::from_fn(|i, _| 0.5 * (lim.lower[i] + lim.upper[i]));
    let w = |k: usize| JointVec::<N>::from_fn(|i, _| ((k * 7 + i * 3) as f64 * 0.37).sin());
    let mut v = vec![
        (mid, JointVec::zeros(), JointVec::zeros()),
        (JointVec::zeros(), w(1), w(2) * 10.0),
    ];
    let mut almost = JointVec::<N>::zeros();
    almost[1] = 1e-9;
    v.push((almost, w(3), w(4)));
    for k in 0..4 {
        let q = JointVec::<N>::from_fn(|i, _| {
            let s = 0.5 + 0.45 * w(10 + k)[i];
            lim.lower[i] + s * (lim.upper[i] - lim.lower[i])
        });
        let qd = JointVec::<N>::from_fn(|i, _| lim.velocity[i] * w(20 + k)[i]);
        let tau = JointVec::<N>::from_fn(|i, _| lim.effort[i] * 0.3 * w(30 + k)[i]);
        v.push((q, qd, tau));
    }
    v
}

/// Runs every public algorithm once per state, each under its own measurement; returns the
/// (name, allocations) of each and asserts all are zero.
fn check_no_alloc<const N: usize>(label: &str, model: &Model<N>, links: &[&str]) {
    let mut data = Data::new(model);
    // Points on links, resolved before the step (a name lookup is not part of it).
    let offset = nalgebra::Vector3::new(0.02, -0.03, 0.05);
    let frames: Vec<FrameRef<N>> = links.iter().map(|l| model.frame(l).unwrap()).collect();
    let states = states(model);
    let mut counts: Vec<(&'static str, u64)> =
        Vec::with_capacity(states.len() * (20 + 2 * frames.len()));
    let mut statuses = Vec::with_capacity(states.len());
    for (q, qd, tau) in &states {
        // Each measurement holds no allocation of its own: the names are `'static`, the
        // results go to `black_box`, and `counts` has room for them.
        let mut run = |name: &'static str, f: &mut dyn FnMut(&mut Data<N>)| {
            let info = measure(|| f(&mut data));
            counts.push((name, info.count_total));
        };
        run("compute_all_terms", &mut |d| {
            black_box(compute_all_terms(model, d, q, qd));
        });
        run("compute_control_terms", &mut |d| {
            black_box(compute_control_terms(model, d, q, qd));
        });
        run("inverse_dynamics", &mut |d| {
            black_box(inverse_dynamics(model, d, q, qd, tau));
        });
        run("forward_dynamics", &mut |d| {
            black_box(forward_dynamics(model, d, q, qd, tau));
        });
        run("forward_kinematics", &mut |d| {
            forward_kinematics(model, d, q)
        });
        run("forward_kinematics_velocity", &mut |d| {
            forward_kinematics_velocity(model, d, q, qd)
        });
        run("tool_jacobian", &mut |d| tool_jacobian(model, d));
        run("tool_jacobian_dot_qd", &mut |d| {
            tool_jacobian_dot_qd(model, d)
        });
        run("jacobian_time_variation", &mut |d| {
            jacobian_time_variation(model, d)
        });
        for frame in &frames {
            run("point_kinematics", &mut |d| {
                black_box(point_kinematics(model, d, frame, &offset));
            });
            run("point_position, velocity, jacobian, jdot_qd", &mut |d| {
                black_box(point_position(model, d, frame, &offset));
                black_box(point_velocity(model, d, frame, &offset));
                black_box(point_jacobian(model, d, frame, &offset));
                black_box(point_jacobian_dot_qd(model, d, frame, &offset));
            });
        }
        run("mass_matrix", &mut |d| mass_matrix(model, d));
        run("cholesky_factor", &mut |d| {
            black_box(cholesky_factor(d));
        });
        run("cholesky_solve", &mut |d| {
            black_box(cholesky_solve(d, tau));
        });
        run("coriolis_qd", &mut |d| coriolis_qd(model, d));
        run("gravity", &mut |d| gravity(model, d));
        run("nonlinear_effects", &mut |d| nonlinear_effects(model, d));
        run("coriolis_matrix", &mut |d| coriolis_matrix(model, d));
        run("operational_space (full)", &mut |d| {
            black_box(operational_space(model, d, true));
        });
        run("operational_space", &mut |d| {
            black_box(operational_space(model, d, false));
        });
        statuses.push(data.os_status);
        // The path that finds no Cholesky factor.
        data.mass_chol_ok = false;
        let info = measure(|| {
            black_box(operational_space(model, &mut data, true));
        });
        counts.push(("operational_space (mass not factored)", info.count_total));
    }
    let total: u64 = counts.iter().map(|c| c.1).sum();
    let offenders: Vec<_> = counts.iter().filter(|c| c.1 > 0).collect();
    println!(
        "{label}: {} algorithm calls at {} states, {total} allocations; operational-space \
         statuses {statuses:?}",
        counts.len(),
        states.len()
    );
    assert!(
        offenders.is_empty(),
        "{label}: allocations in {offenders:?}"
    );
    // The states reach both a regular and a singular operational space.
    assert!(
        statuses.iter().any(|s| s.is_valid()),
        "{label}: no regular state"
    );
    assert!(
        statuses.contains(&OperationalSpaceStatus::Singular),
        "{label}: no singular state"
    );
}

#[test]
fn panda6_algorithms_do_not_allocate() {
    check_no_alloc("panda6", &panda::panda6().unwrap(), PANDA_LINKS);
}

#[test]
fn panda7_algorithms_do_not_allocate() {
    check_no_alloc("panda7", &panda::panda7().unwrap(), PANDA_LINKS);
}

#[test]
fn fr3_algorithms_do_not_allocate() {
    check_no_alloc(
        "fr3",
        &fr3::fr3().unwrap(),
        &["base", "link4", "link7", "hand_tcp"],
    );
}

/// The base, the elbow, a link of a locked joint in panda6, a link merged by a fixed joint.
const PANDA_LINKS: &[&str] = &["panda_link0", "panda_link4", "panda_link7", "panda_hand"];
