//! Proof that the projection QP allocates nothing once its workspace is built.
//!
//! Two independent counts:
//!
//! 1. In process, with a counting global allocator wrapping `std::alloc::System`: the
//!    `allocation-counter` dev-dependency's (it counts every `alloc`, `alloc_zeroed` and
//!    `realloc` in a per-thread counter, so the tests libtest runs in parallel on other
//!    threads cannot disturb a measurement). A hand-written `unsafe impl GlobalAlloc` is
//!    impossible here: the workspace forbids `unsafe_code` (`forbid`, which no `#[allow]`
//!    can lift). Linking this test binary against the crate installs it as the binary's
//!    `#[global_allocator]`.
//! 2. From outside, by valgrind (present on every machine kind of this project): the test
//!    re-runs this test binary under `valgrind --trace-malloc=yes`, which logs every
//!    `malloc`, `calloc`, `realloc` and `memalign`-family call of the process, and counts
//!    the calls logged between two markers that the child prints around the solves.
//!
//! Both first prove that their counter is live (a deliberate allocation is counted), so
//! that the zero counts cannot pass vacuously.

use allocation_counter::measure;
use nalgebra::SVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use safeteach::qp::{QpSolution, QpStatus, QpWorkspace};
use std::hint::black_box;
use std::io::Write;
use std::process::Command;

const NV: usize = 6;
const MAX: usize = 16;
type V = SVector<f64, NV>;

const CHILD_ENV: &str = "SAFETEACH_QP_ALLOC_CHILD";
const BEGIN: &str = "QP-ALLOC-BEGIN";
const END: &str = "QP-ALLOC-END";
const SANITY_BEGIN: &str = "QP-ALLOC-SANITY-BEGIN";
const SANITY_END: &str = "QP-ALLOC-SANITY-END";

#[test]
fn the_counting_allocator_counts() {
    let info = measure(|| {
        black_box(vec![0u8; 32]);
    });
    assert_eq!(info.count_total, 1, "the counting allocator is not active");
    let info = measure(|| {
        let mut v: Vec<u64> = Vec::with_capacity(1);
        for i in 0..100 {
            v.push(black_box(i));
        }
        black_box(&v);
    });
    assert!(info.count_total > 1, "reallocations are not counted");
}

#[test]
fn solving_allocates_nothing_in_process() {
    let problems = problems();
    let mut ws = QpWorkspace::<NV, MAX>::new();
    let mut counts = [0usize; 4];
    let info = measure(|| {
        for _round in 0..3 {
            for (k, a, b) in &problems {
                let s = black_box(&mut ws).solve(k, a, b).status;
                let w = black_box(&mut ws).solve_warm(k, a, b).status;
                for st in [s, w] {
                    counts[st as usize] += 1;
                }
            }
        }
        // Building a workspace does not allocate either: it is a plain value.
        black_box(QpWorkspace::<NV, MAX>::new());
    });
    assert_eq!(
        info.count_total, 0,
        "solving allocated {} times",
        info.count_total
    );
    let solved = QpStatus::Solved as usize;
    let infeasible = QpStatus::Infeasible as usize;
    let invalid = QpStatus::InvalidInput as usize;
    assert!(counts[solved] > 0 && counts[infeasible] > 0 && counts[invalid] > 0);
}

/// `solve_prioritized` allocates nothing either, also when it relaxes a level (the
/// bisection's solves, the bracket and the relaxed right-hand sides live on the stack).
#[test]
fn prioritized_solving_allocates_nothing_in_process() {
    let problems = prioritized_problems();
    let mut ws = QpWorkspace::<NV, MAX>::new();
    let mut relaxed = [0usize; 2];
    let info = measure(|| {
        for _round in 0..3 {
            for (k, a, b, n_hard) in &problems {
                let p = black_box(&mut ws).solve_prioritized(k, a, b, *n_hard);
                assert_eq!(p.status, QpStatus::Solved);
                relaxed[0] += usize::from(p.hard_relaxation > 0.0);
                relaxed[1] += usize::from(p.safety_relaxation > 0.0);
            }
        }
    });
    assert_eq!(
        info.count_total, 0,
        "solve_prioritized allocated {} times",
        info.count_total
    );
    // Both levels were relaxed inside the counted region.
    assert!(relaxed[0] > 0 && relaxed[1] > 0, "{relaxed:?}");
}

/// Stacks of `MAX` rows as the controller builds them: 12 hard rows (a torque box
/// `lo ≤ Jᵀu ≤ hi`) and 4 safety rows, two of which contradict each other (`a·u ≤ −1`,
/// `−a·u ≤ −1`), so that the safety level is relaxed; in every fourth stack a zero hard row
/// with `b < 0` makes the hard level contradict itself too.
fn prioritized_problems() -> Vec<(V, Vec<V>, Vec<f64>, usize)> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut problems = Vec::new();
    for t in 0..40 {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for _ in 0..NV {
            let r = V::from_fn(|_, _| rng.random_range(-1.0..1.0));
            a.extend([r, -r]);
            b.extend([rng.random_range(0.5..2.0), rng.random_range(0.5..2.0)]);
        }
        if t % 4 == 0 {
            a[0] = V::zeros();
            b[0] = -0.5;
        }
        let n_hard = a.len();
        let d = V::from_fn(|_, _| rng.random_range(-1.0..1.0));
        a.extend([d, -d]);
        b.extend([-1.0, -1.0]);
        for _ in 0..MAX - a.len() {
            a.push(V::from_fn(|_, _| rng.random_range(-1.0..1.0)));
            b.push(rng.random_range(0.0..1.0));
        }
        let k = V::from_fn(|_, _| rng.random_range(-3.0..3.0));
        problems.push((k, a, b, n_hard));
    }
    problems
}

/// The workspace and the solution own no heap memory at all (no drop glue).
#[test]
fn workspace_and_solution_own_no_heap_memory() {
    assert!(!std::mem::needs_drop::<QpWorkspace<NV, MAX>>());
    assert!(!std::mem::needs_drop::<QpSolution<NV, MAX>>());
}

/// The problems solved inside the counted region: every size 0..=MAX, infeasible,
/// zero-row, degenerate, extreme-scale and invalid cases.
fn problems() -> Vec<(V, Vec<V>, Vec<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut problems = Vec::new();
    for t in 0..200 {
        let m = t % (MAX + 1);
        let x0 = V::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let a: Vec<V> = (0..m)
            .map(|_| V::from_fn(|_, _| rng.random_range(-1.0..1.0)))
            .collect();
        let b: Vec<f64> = a
            .iter()
            .map(|ai| ai.dot(&x0) + rng.random_range(0.0..0.3))
            .collect();
        let k = x0 + V::from_fn(|_, _| rng.random_range(-3.0..3.0));
        problems.push((k, a, b));
    }
    let e = V::from_fn(|i, _| i as f64 + 1.0);
    problems.push((e, vec![e, -e], vec![-1.0, -1.0]));
    problems.push((e, vec![V::zeros(), e], vec![-1.0, 1.0]));
    problems.push((e, vec![e; 13], vec![0.5; 13]));
    problems.push((e * 1e200, vec![e * 1e-200, -e], vec![1e100, 3.0]));
    problems.push((e, vec![e * f64::NAN], vec![1.0]));
    problems.push((e, vec![e; MAX + 1], vec![1.0; MAX + 1]));
    problems
}

/// Writes `text` and a newline to stderr in one `write` call (no formatting, no allocation),
/// so that no line of valgrind's trace can end up inside the marker's line.
fn marker(text: &str) {
    let mut line = [0u8; 64];
    let n = text.len().min(63);
    line[..n].copy_from_slice(&text.as_bytes()[..n]);
    line[n] = b'\n';
    let _ = std::io::stderr().write_all(&line[..=n]);
}

/// Runs in the child process only (under valgrind): the solves between the markers (also
/// `solve_prioritized` on stacks that relax a level).
#[test]
fn child_solves_between_markers() {
    if std::env::var_os(CHILD_ENV).is_none() {
        return;
    }
    let problems = problems();
    let prioritized = prioritized_problems();
    let mut ws = QpWorkspace::<NV, MAX>::new();
    let mut counts = [0usize; 4];
    // valgrind counts the whole process, and libtest's main thread allocates a little
    // (its bookkeeping of the running test) just after it has spawned this test's thread;
    // let it finish and block in its wait before the counted region starts.
    std::thread::sleep(std::time::Duration::from_millis(300));
    // The first write to stderr happens here, outside the counted regions.
    marker(SANITY_BEGIN);
    black_box(vec![0u8; 64]);
    marker(SANITY_END);
    marker(BEGIN);
    for _round in 0..2 {
        for (k, a, b) in &problems {
            let s = black_box(&mut ws).solve(k, a, b).status;
            let w = black_box(&mut ws).solve_warm(k, a, b).status;
            for st in [s, w] {
                counts[st as usize] += 1;
            }
        }
        for (k, a, b, n_hard) in &prioritized {
            let p = black_box(&mut ws).solve_prioritized(k, a, b, *n_hard);
            counts[p.status as usize] += 1;
        }
        black_box(QpWorkspace::<NV, MAX>::new());
    }
    marker(END);
    let solved = QpStatus::Solved as usize;
    let infeasible = QpStatus::Infeasible as usize;
    let invalid = QpStatus::InvalidInput as usize;
    assert!(counts[solved] > 0 && counts[infeasible] > 0 && counts[invalid] > 0);
}

/// Allocation calls logged by `--trace-malloc` between the `begin` and `end` lines.
fn allocations_between(log: &str, begin: &str, end: &str) -> Option<usize> {
    let mut inside = false;
    let mut count = 0;
    for line in log.lines() {
        if line.ends_with(begin) {
            inside = true;
        } else if line.ends_with(end) {
            return inside.then_some(count);
        } else if inside && line.starts_with("--") {
            // e.g. "--1234-- malloc(64) = 0x4A5B040"; frees are not allocations.
            let call = line.split("-- ").nth(1).unwrap_or("");
            if call.contains('(') && !call.starts_with("free(") {
                count += 1;
            }
        }
    }
    None
}

#[test]
fn solving_allocates_nothing_under_valgrind() {
    if std::env::var_os(CHILD_ENV).is_some() {
        return;
    }
    let exe = std::env::current_exe().expect("test binary path");
    let out = Command::new("valgrind")
        .args([
            "--tool=memcheck",
            "--trace-malloc=yes",
            "--log-fd=2",
            "--error-exitcode=99",
        ])
        .arg(&exe)
        .args([
            "--exact",
            "child_solves_between_markers",
            "--test-threads=1",
            "--nocapture",
        ])
        .env(CHILD_ENV, "1")
        .output()
        .expect("valgrind is needed for this test (it is installed on every machine kind)");
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "child under valgrind failed: {:?}\n{}",
        out.status,
        log.lines().rev().take(40).collect::<Vec<_>>().join("\n")
    );
    let tail = || log.lines().rev().take(60).collect::<Vec<_>>().join("\n");
    let Some(sanity) = allocations_between(&log, SANITY_BEGIN, SANITY_END) else {
        panic!("sanity markers missing from the valgrind log:\n{}", tail());
    };
    assert!(
        sanity >= 1,
        "valgrind's malloc trace counted nothing: the check is not live"
    );
    let Some(n) = allocations_between(&log, BEGIN, END) else {
        panic!("markers missing from the valgrind log:\n{}", tail());
    };
    assert_eq!(n, 0, "solving allocated {n} times");
}
