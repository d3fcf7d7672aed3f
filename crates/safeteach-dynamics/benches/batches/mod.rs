//! Timing in short batches, the contention-robust alternative to criterion on a shared machine,
//! for the benchmarks of this crate and of `safeteach` (which includes this file by path):
//! with `SAFETEACH_BENCH_BATCHES=1` each body is timed in 3000 batches of 50 calls (≈ 50 µs
//! each, shorter than a scheduler time slice) and the median, 10th percentile and minimum per
//! call are printed; criterion does not run.

use criterion::Criterion;
use std::hint::black_box;
use std::time::Instant;

/// Whether to time in short batches instead of running criterion.
pub fn batches_mode() -> bool {
    std::env::var_os("SAFETEACH_BENCH_BATCHES").is_some_and(|v| v != "0")
}

/// Median, 10th percentile and minimum time per call over 3000 batches of 50 calls.
pub fn time_batches<R>(id: &str, mut f: impl FnMut() -> R) {
    const BATCHES: usize = 3000;
    const CALLS: u32 = 50;
    for _ in 0..2000 {
        black_box(f());
    }
    let mut t: Vec<f64> = (0..BATCHES)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..CALLS {
                black_box(f());
            }
            start.elapsed().as_secs_f64() * 1e9 / f64::from(CALLS)
        })
        .collect();
    t.sort_by(f64::total_cmp);
    println!(
        "{id:45} median {:8.1} ns   p10 {:8.1} ns   min {:8.1} ns",
        t[BATCHES / 2],
        t[BATCHES / 10],
        t[0]
    );
}

/// Times `f` under the id `group/id`, with criterion or in short batches.
pub fn run<R>(c: &mut Criterion, group: &str, id: &str, mut f: impl FnMut() -> R) {
    if batches_mode() {
        time_batches(&format!("{group}/{id}"), f);
    } else {
        let mut g = c.benchmark_group(group);
        g.bench_function(id, |b| b.iter(&mut f));
        g.finish();
    }
}
