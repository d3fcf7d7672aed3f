//! What all figures draw from: the time range, the active intervals clipped to it, the closest
//! approaches and the steps drawn for the paths, computed once from the [`FigureData`].

use super::outline::outline;
use super::{FigureData, MAX_LINE_POINTS, MAX_PATH_POINTS};
use crate::plot::axes::padded_if_flat;
use crate::plot::decimate::{minmax_decimate, path_indices};
use nalgebra::Vector3;
use safeteach::barrier::shape::signed_distance;
use safeteach::Obstacle;

/// Closest approach of a path to one obstacle's D_s sphere.
#[derive(Debug, Clone, Copy)]
pub(super) struct Closest {
    /// Step index.
    pub(super) index: usize,
    /// ‖ρ − ρ_o‖ − D_s at that step (m); negative inside the sphere.
    pub(super) gap: f64,
}

/// The figure data with what every figure needs of it.
pub(super) struct Prepared<'a> {
    /// The data.
    pub(super) d: &'a FigureData,
    /// Time range drawn (s), never empty.
    pub(super) t_range: (f64, f64),
    /// Active intervals clipped to `t_range`.
    pub(super) intervals: Vec<(f64, f64)>,
    /// Closest approach of ρ, per obstacle.
    pub(super) closest: Vec<Closest>,
    /// Closest approach of ρ_un, per obstacle.
    pub(super) closest_un: Vec<Closest>,
    /// Indices of the steps drawn for the 3D paths.
    pub(super) path_idx: Vec<usize>,
    /// Every obstacle is a sphere (the paper's wording, "the D_s sphere", applies).
    pub(super) spheres_only: bool,
}

/// The signed distance of a point to an obstacle (m): `‖p − ρ_o‖ − D_s` for a sphere.
pub(super) fn gap(p: &[f64; 3], o: &Obstacle) -> f64 {
    match o {
        // As before, to the bit: the sphere's margin from its centre.
        Obstacle::Sphere(s) => {
            let d2: f64 = (0..3).map(|k| (p[k] - s.center[k]).powi(2)).sum();
            d2.sqrt() - s.safety_distance
        }
        other => signed_distance(other, &Vector3::from(*p)).phi,
    }
}

/// Obstacle `k` at step `i`: moved by its velocity times `t[i]`.
pub(super) fn obstacle_at(d: &FigureData, k: usize, i: usize) -> Obstacle {
    let v = d.obstacle_velocities.get(k).copied().unwrap_or([0.0; 3]);
    d.obstacles[k].translated(&(Vector3::from(v) * d.t[i]))
}

/// The obstacles as drawn: each where it starts, and a moving one also where it ends.
pub(super) fn drawn(d: &FigureData) -> Vec<Obstacle> {
    let last = d.t.len().saturating_sub(1);
    let mut v = d.obstacles.clone();
    for k in 0..d.obstacles.len() {
        if d.obstacle_velocities.get(k).is_some_and(|v| *v != [0.0; 3]) {
            v.push(obstacle_at(d, k, last));
        }
    }
    v
}

fn closest_approach(d: &FigureData, path: &[[f64; 3]], k: usize) -> Closest {
    let mut best = Closest {
        index: 0,
        gap: f64::INFINITY,
    };
    for (i, p) in path.iter().enumerate() {
        let g = gap(p, &obstacle_at(d, k, i));
        if g < best.gap {
            best = Closest { index: i, gap: g };
        }
    }
    best
}

impl<'a> Prepared<'a> {
    pub(super) fn new(d: &'a FigureData) -> Self {
        let n = d.t.len();
        let (t0, t1) = padded_if_flat(d.t[0], d.t[n - 1]);
        let intervals = d
            .active_intervals
            .iter()
            .map(|&[a, b]| (a.max(t0), b.min(t1)))
            .filter(|(a, b)| a <= b)
            .collect();
        let closest: Vec<_> = d
            .obstacles
            .iter()
            .enumerate()
            .map(|(k, _)| closest_approach(d, &d.rho, k))
            .collect();
        let closest_un: Vec<_> = d
            .obstacles
            .iter()
            .enumerate()
            .map(|(k, _)| closest_approach(d, &d.rho_un, k))
            .collect();
        let must: Vec<usize> = closest.iter().chain(&closest_un).map(|c| c.index).collect();
        let extent = bounding_span(d);
        let path_idx = path_indices(&d.rho, &d.rho_un, extent / 1000.0, MAX_PATH_POINTS, &must);
        Prepared {
            d,
            t_range: (t0, t1),
            intervals,
            closest,
            closest_un,
            path_idx,
            spheres_only: d.obstacles.iter().all(|o| matches!(o, Obstacle::Sphere(_))),
        }
    }

    /// The step where ρ is closest to any obstacle, and its obstacle.
    pub(super) fn overall_closest(&self) -> (usize, Closest) {
        let mut best = (0, self.closest[0]);
        for (i, c) in self.closest.iter().enumerate() {
            if c.gap < best.1.gap {
                best = (i, *c);
            }
        }
        best
    }

    pub(super) fn series(&self, y: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
        minmax_decimate(&self.d.t, y, MAX_LINE_POINTS)
    }
}

/// Largest side of the bounding box of both paths and all obstacles (m), at least 1 mm.
fn bounding_span(d: &FigureData) -> f64 {
    let (lo, hi) = bounds(d.rho.iter().chain(&d.rho_un).chain(&obstacle_points(d)));
    (0..3).map(|k| hi[k] - lo[k]).fold(1e-3, f64::max)
}

/// The smallest and largest coordinates of `points`, per axis.
fn bounds<'p>(points: impl IntoIterator<Item = &'p [f64; 3]>) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for c in points {
        for k in 0..3 {
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
    }
    (lo, hi)
}

/// The centre of the guided path's bounding box and half its largest side (at least 0.15 m):
/// where a plane's patch is drawn, and how large.
pub(super) fn path_frame(d: &FigureData) -> ([f64; 3], f64) {
    let (lo, hi) = bounds(&d.rho);
    let mid = std::array::from_fn(|k| 0.5 * (lo[k] + hi[k]));
    let half = (0..3).map(|k| 0.5 * (hi[k] - lo[k])).fold(0.15, f64::max);
    (mid, half)
}

/// Points that bound every obstacle as drawn: its outline (a sphere's three great circles reach
/// `c ± r` on every axis exactly).
pub(super) fn obstacle_points(d: &FigureData) -> Vec<[f64; 3]> {
    let (mid, half) = path_frame(d);
    drawn(d)
        .iter()
        .flat_map(|o| outline(o, &mid, half).into_iter().flatten())
        .collect()
}
