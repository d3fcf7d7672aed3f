//! Axis ranges, tick labels and the common grid.

use plotters::chart::MeshStyle;
use plotters::coord::ranged1d::Ranged;
use plotters::prelude::*;

/// Widens a degenerate range so that it can be drawn.
pub(crate) fn padded_if_flat(lo: f64, hi: f64) -> (f64, f64) {
    if hi - lo > 1e-12 * (1.0 + lo.abs().max(hi.abs())) {
        (lo, hi)
    } else {
        let w = (lo.abs() * 0.05).max(1e-3);
        (lo - w, hi + w)
    }
}

/// Range of the values with a margin of `frac` of the span on each side.
pub(crate) fn range_with_margin(values: impl IntoIterator<Item = f64>, frac: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return (-1.0, 1.0);
    }
    let (lo, hi) = padded_if_flat(lo, hi);
    let m = (hi - lo) * frac;
    (lo - m, hi + m)
}

/// Formats a tick value with `decimals` digits, without a negative zero.
pub(crate) fn tick(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Formats a tick value with as few decimals as it needs (`20`, `2.5`, `0.125`), without a negative zero.
pub(crate) fn tick_trim(v: &f64) -> String {
    trimmed(*v, 6)
}

/// Formats `v` with at most `decimals` decimals, trailing zeros dropped, without a negative zero.
pub(crate) fn trimmed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// Number of decimals that resolve ticks of a range of width `span` split in about 5 steps.
pub(crate) fn decimals_for(span: f64) -> usize {
    let step = span / 5.0;
    if step <= 0.0 || !step.is_finite() {
        return 2;
    }
    (-step.log10().floor()).clamp(0.0, 6.0) as usize
}

/// The light and bold grid lines of every 2D panel.
pub(crate) fn grid<'m, 'a, 'b, X, Y, DB>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB>
where
    X: Ranged,
    Y: Ranged,
    DB: DrawingBackend,
{
    mesh.light_line_style(BLACK.mix(0.04))
        .bold_line_style(BLACK.mix(0.12))
}
