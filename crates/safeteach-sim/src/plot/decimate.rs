//! Decimation: fewer points to draw with the same picture. Time series keep each bucket's minimum
//! and maximum (so peaks and dips survive exactly); paths keep a step once it has moved a given
//! distance.

/// Min–max decimation of `(t[i], y(i))` to at most about `max_points` points: each of `max_points / 2`
/// buckets of consecutive steps keeps its minimum and its maximum, in time order; the first and the
/// last sample are always kept.
pub(crate) fn minmax_decimate(
    t: &[f64],
    y: impl Fn(usize) -> f64,
    max_points: usize,
) -> Vec<(f64, f64)> {
    let n = t.len();
    if n <= max_points {
        return (0..n).map(|i| (t[i], y(i))).collect();
    }
    let buckets = (max_points / 2).max(1);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    out.push((t[0], y(0)));
    for b in 0..buckets {
        let lo = b * n / buckets;
        let hi = ((b + 1) * n / buckets).max(lo + 1).min(n);
        let (mut imin, mut imax) = (lo, lo);
        let (mut vmin, mut vmax) = (y(lo), y(lo));
        for i in lo + 1..hi {
            let v = y(i);
            if v < vmin {
                vmin = v;
                imin = i;
            }
            if v > vmax {
                vmax = v;
                imax = i;
            }
        }
        let (a, c) = if imin <= imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        for i in [a, c] {
            if i > 0 && i < n - 1 && out.last().map(|p| p.0) != Some(t[i]) {
                out.push((t[i], y(i)));
            }
        }
    }
    out.push((t[n - 1], y(n - 1)));
    out
}

/// Indices of the steps drawn for the 3D paths `a` and `b` (same length): a step is kept when either
/// path has moved at least `tol` (m) since the last kept step, so straight, slow stretches cost few
/// points and the line does not zigzag between pixels; the first and last steps and `must` are always
/// kept. If that still leaves more than `max_points`, every k-th of them is kept (and `must`).
pub(crate) fn path_indices(
    a: &[[f64; 3]],
    b: &[[f64; 3]],
    tol: f64,
    max_points: usize,
    must: &[usize],
) -> Vec<usize> {
    let n = a.len();
    let dist =
        |p: &[f64; 3], q: &[f64; 3]| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>().sqrt();
    let mut idx = vec![0];
    let (mut la, mut lb) = (a[0], b[0]);
    for i in 1..n {
        if dist(&a[i], &la) >= tol || dist(&b[i], &lb) >= tol {
            idx.push(i);
            la = a[i];
            lb = b[i];
        }
    }
    idx.push(n - 1);
    if idx.len() > max_points {
        let step = idx.len().div_ceil(max_points.max(2));
        let last = n - 1;
        idx = idx.into_iter().step_by(step).collect();
        idx.push(last);
    }
    idx.extend(must.iter().copied().filter(|&i| i < n));
    idx.sort_unstable();
    idx.dedup();
    idx
}

/// Keeps a pixel only once it is at least `min_px` from the last kept one; keeps the last pixel.
pub(crate) fn thin_pixels(pts: impl Iterator<Item = (i32, i32)>, min_px: i32) -> Vec<(i32, i32)> {
    let mut out: Vec<(i32, i32)> = Vec::new();
    let mut pending = None;
    for q in pts {
        match out.last() {
            Some(l) if (q.0 - l.0).pow(2) + (q.1 - l.1).pow(2) < min_px * min_px => {
                pending = Some(q)
            }
            _ => {
                out.push(q);
                pending = None;
            }
        }
    }
    out.extend(pending);
    out
}

/// Like [`thin_pixels`] for data points, with `tol` the minimum distance in data units (equal scale
/// on both axes).
pub(crate) fn thin_points(pts: Vec<(f64, f64)>, tol: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
    let n = pts.len();
    for (k, q) in pts.into_iter().enumerate() {
        let keep = match out.last() {
            Some(l) => (q.0 - l.0).hypot(q.1 - l.1) >= tol || k + 1 == n,
            None => true,
        };
        if keep {
            out.push(q);
        }
    }
    out
}
