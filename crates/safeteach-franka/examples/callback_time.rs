//! The torque loop's callback without a robot: 5000 cycles of `Controller::<7>::step` on an FR3
//! near a sphere (constrained most of the time) and a moving obstacle, with the ring push and the
//! `limit_rate` check; prints the wall-time percentiles (ns).
//!
//! `cargo run --release -p safeteach-franka --example callback_time`

use safeteach_franka::session::bench::cycle_times;
use safeteach_franka::summary::Percentiles;

fn main() {
    let _warm = cycle_times(500);
    let t = cycle_times(5000);
    let p = Percentiles::of(&t);
    println!(
        "callback over 5000 cycles: p50 {} ns, p99 {} ns, p99.9 {} ns, max {} ns",
        p.p50, p.p99, p.p999, p.max
    );
}
