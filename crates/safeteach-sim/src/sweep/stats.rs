//! Statistics of a sweep: violation rates with their one-sided Clopper–Pearson upper bound,
//! quantiles of the margins, Spearman rank correlations of the drawn parameters with the margin,
//! per form ([`FormStats`]).

use super::statuses::NON_FAULT_BITS;
use super::{RunRow, SweepResult};
use safeteach::{DynamicsForm, StepFlag, StepFlags};

/// Confidence level of the upper bounds of the violation rate in `sweep.json`.
pub const CONFIDENCE: f64 = 0.95;

/// Number of worst runs (smallest margin) kept per form.
pub const WORST_RUNS: usize = 5;

/// `ln P(X ≤ x)` for `X ~ Binomial(n, p)`, summed in log space.
fn ln_binomial_cdf(x: usize, n: usize, p: f64) -> f64 {
    if p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return if x >= n { 0.0 } else { f64::NEG_INFINITY };
    }
    let (lp, lq) = (p.ln(), (-p).ln_1p());
    // ln pmf(k) by recurrence from ln pmf(0) = n ln(1 − p).
    let mut ln_pmf = n as f64 * lq;
    let mut acc = ln_pmf;
    for k in 0..x.min(n) {
        ln_pmf += ((n - k) as f64).ln() - ((k + 1) as f64).ln() + lp - lq;
        let (a, b) = if acc > ln_pmf {
            (acc, ln_pmf)
        } else {
            (ln_pmf, acc)
        };
        acc = a + (b - a).exp().ln_1p();
    }
    acc
}

/// One-sided Clopper–Pearson upper bound of a binomial rate at `confidence` for `x` events in
/// `n` trials: the `p` with `P(X ≤ x; n, p) = 1 − confidence` (`1 − (1 − confidence)^(1/n)` for
/// `x = 0`, ≈ 3/n at 95 %). 1 when `x = n`; NaN when `n = 0`.
pub fn clopper_pearson_upper(x: usize, n: usize, confidence: f64) -> f64 {
    if n == 0 {
        return f64::NAN;
    }
    if x >= n {
        return 1.0;
    }
    let alpha = 1.0 - confidence;
    if x == 0 {
        return 1.0 - alpha.powf(1.0 / n as f64);
    }
    let target = alpha.ln();
    let (mut lo, mut hi) = (x as f64 / n as f64, 1.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if ln_binomial_cdf(x, n, mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The `q`-quantile (0..=1) of sorted finite values by linear interpolation; NaN if empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    if i + 1 < sorted.len() {
        sorted[i] + (sorted[i + 1] - sorted[i]) * frac
    } else {
        sorted[i]
    }
}

/// Ranks (1-based, ties averaged).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for k in i..=j {
            r[idx[k]] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation of `x` and `y` over the pairs where both are finite; NaN when
/// fewer than 3 pairs or one side is constant.
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let (xs, ys): (Vec<f64>, Vec<f64>) = x
        .iter()
        .zip(y)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .unzip();
    if xs.len() < 3 {
        return f64::NAN;
    }
    let (rx, ry) = (ranks(&xs), ranks(&ys));
    let n = rx.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx <= 0.0 || syy <= 0.0 {
        return f64::NAN;
    }
    sxy / (sxx * syy).sqrt()
}

/// Statistics of one form.
#[derive(Clone, Debug, PartialEq)]
pub struct FormStats {
    /// The form.
    pub form: DynamicsForm,
    /// Runs.
    pub runs: usize,
    /// Runs with a violation.
    pub violations: usize,
    /// `violations / runs`.
    pub rate: f64,
    /// One-sided Clopper–Pearson upper bound at [`CONFIDENCE`].
    pub rate_upper: f64,
    /// Smallest, 5th percentile and median of the runs' min margin (m).
    pub min_margin: f64,
    /// 5th percentile (m).
    pub p5_margin: f64,
    /// Median (m).
    pub median_margin: f64,
    /// Largest `|τ|` over the runs (Nm).
    pub max_tau: f64,
    /// Largest `|τ|/τ_max` over the runs.
    pub max_effort_ratio: f64,
    /// Runs with at least one `effort_limit` step.
    pub effort_limit_runs: usize,
    /// Largest `|τ̇|` over the runs (Nm/s).
    pub max_torque_rate: f64,
    /// Runs with at least one `torque_rate_limit` step.
    pub torque_rate_runs: usize,
    /// Runs with a fault status.
    pub fault_runs: usize,
    /// Smallest distance of a joint to its position limits over the runs (rad; negative past).
    pub min_joint_margin: f64,
    /// Runs with a joint past its position limits on some step.
    pub position_limit_runs: usize,
    /// Largest `|q̇_j| / q̇_max,j` over the runs.
    pub max_speed_ratio: f64,
    /// Runs with a joint above its velocity limit on some step.
    pub velocity_limit_runs: usize,
    /// Runs whose passivity verdict failed (`summary::passivity`).
    pub not_passive_runs: usize,
    /// Union of the flags seen.
    pub flags: StepFlags,
    /// Indices into [`SweepResult::rows`] of the [`WORST_RUNS`] runs with the smallest margin.
    pub worst: Vec<usize>,
}

impl SweepResult {
    /// Statistics per form, in the order of `options.forms`.
    pub fn stats(&self) -> Vec<FormStats> {
        self.options
            .forms
            .iter()
            .map(|&form| {
                let idx: Vec<usize> = (0..self.rows.len())
                    .filter(|&i| self.rows[i].form == form)
                    .collect();
                let rows: Vec<&RunRow> = idx.iter().map(|&i| &self.rows[i]).collect();
                let n = rows.len();
                let violations = rows.iter().filter(|r| r.violation).count();
                let mut m: Vec<f64> = rows
                    .iter()
                    .map(|r| r.min_margin)
                    .filter(|x| x.is_finite())
                    .collect();
                m.sort_by(f64::total_cmp);
                let mut worst = idx.clone();
                worst.sort_by(|&a, &b| self.rows[a].min_margin.total_cmp(&self.rows[b].min_margin));
                worst.truncate(WORST_RUNS);
                let fault_bits = !NON_FAULT_BITS;
                FormStats {
                    form,
                    runs: n,
                    violations,
                    rate: if n > 0 {
                        violations as f64 / n as f64
                    } else {
                        f64::NAN
                    },
                    rate_upper: clopper_pearson_upper(violations, n, CONFIDENCE),
                    min_margin: m.first().copied().unwrap_or(f64::NAN),
                    p5_margin: quantile(&m, 0.05),
                    median_margin: quantile(&m, 0.5),
                    max_tau: rows.iter().map(|r| r.max_tau).fold(0.0, f64::max),
                    max_effort_ratio: rows.iter().map(|r| r.max_effort_ratio).fold(0.0, f64::max),
                    effort_limit_runs: rows.iter().filter(|r| r.effort_limit_steps > 0).count(),
                    max_torque_rate: rows.iter().map(|r| r.max_torque_rate).fold(0.0, f64::max),
                    torque_rate_runs: rows
                        .iter()
                        .filter(|r| r.flags.contains(StepFlag::TorqueRateLimit))
                        .count(),
                    fault_runs: rows.iter().filter(|r| r.statuses & fault_bits != 0).count(),
                    min_joint_margin: rows
                        .iter()
                        .map(|r| r.min_joint_margin)
                        .fold(f64::INFINITY, f64::min),
                    position_limit_runs: rows.iter().filter(|r| r.min_joint_margin < 0.0).count(),
                    max_speed_ratio: rows.iter().map(|r| r.max_speed_ratio).fold(0.0, f64::max),
                    velocity_limit_runs: rows.iter().filter(|r| r.max_speed_ratio > 1.0).count(),
                    not_passive_runs: rows.iter().filter(|r| !r.passive).count(),
                    flags: rows.iter().fold(StepFlags::default(), |a, r| a | r.flags),
                    worst,
                }
            })
            .collect()
    }

    /// Spearman correlation of each drawn parameter with the min margin, over the runs of
    /// `form`, sorted by decreasing absolute value (parameters that never vary are left out).
    pub fn correlations(&self, form: DynamicsForm) -> Vec<(String, f64)> {
        let rows: Vec<&RunRow> = self.rows.iter().filter(|r| r.form == form).collect();
        let y: Vec<f64> = rows.iter().map(|r| r.min_margin).collect();
        let mut c: Vec<(String, f64)> = self
            .parameter_names
            .iter()
            .enumerate()
            .map(|(k, n)| {
                let x: Vec<f64> = rows.iter().map(|r| r.params[k]).collect();
                (n.clone(), spearman(&x, &y))
            })
            .filter(|(_, r)| r.is_finite())
            .collect();
        c.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        c
    }

    /// Throughput: runs per second of wall time.
    pub fn throughput(&self) -> f64 {
        self.rows.len() as f64 / self.wall_s.max(1e-12)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clopper_pearson_matches_closed_forms() {
        // x = 0: 1 − 0.05^(1/n).
        let u = clopper_pearson_upper(0, 10_000, 0.95);
        assert!((u - (1.0 - 0.05f64.powf(1e-4))).abs() < 1e-15);
        assert!((u * 10_000.0 - 2.9953).abs() < 1e-3);
        // x = n − 1 of n: P(X ≤ n−1) = 1 − p^n = 0.05 → p = 0.95^(1/n).
        let u = clopper_pearson_upper(9, 10, 0.95);
        assert!((u - 0.95f64.powf(0.1)).abs() < 1e-9, "{u}");
        // A known value: x = 1, n = 10 → 0.3942 (one-sided 95 %).
        let u = clopper_pearson_upper(1, 10, 0.95);
        assert!((u - 0.39416).abs() < 1e-4, "{u}");
        assert_eq!(clopper_pearson_upper(10, 10, 0.95), 1.0);
    }

    #[test]
    fn spearman_and_quantiles() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert!((spearman(&x, &[2.0, 4.0, 8.0, 16.0, 32.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&x, &[5.0, 4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert!(spearman(&x, &[1.0; 5]).is_nan());
        assert_eq!(quantile(&[1.0, 2.0, 3.0], 0.5), 2.0);
        assert_eq!(quantile(&[1.0, 2.0], 0.25), 1.25);
    }
}
