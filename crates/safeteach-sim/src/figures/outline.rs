//! What fig. 2 draws of an obstacle: its outline as 3-D polylines (for the axes' ranges of every
//! shape, and the wireframe of all but spheres, which keep theirs and their circles in
//! `fig2_path.rs`) and the convex hull of their projection onto a plane of the figure.

use nalgebra::Vector3;
use safeteach::Obstacle;

/// Points per circle of a capsule's outline.
const SEG: usize = 32;

/// A unit vector perpendicular to `u` (unit).
fn perpendicular(u: &Vector3<f64>) -> Vector3<f64> {
    let t = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    u.cross(&t).normalize()
}

fn circle(
    c: &Vector3<f64>,
    e1: &Vector3<f64>,
    e2: &Vector3<f64>,
    r: f64,
    from: f64,
    to: f64,
) -> Vec<[f64; 3]> {
    (0..=SEG)
        .map(|k| {
            let a = from + (to - from) * k as f64 / SEG as f64;
            (c + (e1 * a.cos() + e2 * a.sin()) * r).into()
        })
        .collect()
}

/// The outline of `o` as polylines (m, base frame). A plane is drawn as a square patch of side
/// `2 half_size` around the foot of `around` on it, with a grid.
pub(super) fn outline(o: &Obstacle, around: &[f64; 3], half_size: f64) -> Vec<Vec<[f64; 3]>> {
    use std::f64::consts::{FRAC_PI_2, PI, TAU};
    match o {
        Obstacle::Sphere(s) => {
            let c = Vector3::from(s.center);
            let r = s.safety_distance;
            let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
            vec![
                circle(&c, &x, &y, r, 0.0, TAU),
                circle(&c, &y, &z, r, 0.0, TAU),
                circle(&c, &z, &x, r, 0.0, TAU),
            ]
        }
        Obstacle::Capsule(cap) => {
            let (a, b) = (Vector3::from(cap.a), Vector3::from(cap.b));
            let u = (b - a).normalize();
            let e1 = perpendicular(&u);
            let e2 = u.cross(&e1);
            let r = cap.radius;
            let mut lines = vec![
                circle(&a, &e1, &e2, r, 0.0, TAU),
                circle(&b, &e1, &e2, r, 0.0, TAU),
            ];
            for k in 0..4 {
                let a_k = FRAC_PI_2 * k as f64;
                let off = (e1 * a_k.cos() + e2 * a_k.sin()) * r;
                lines.push(vec![(a + off).into(), (b + off).into()]);
            }
            for (end, dir) in [(a, -u), (b, u)] {
                // Half circles over each cap, in two planes through the axis.
                for e in [e1, e2] {
                    lines.push(circle(&end, &e, &dir, r, 0.0, PI));
                }
            }
            lines
        }
        Obstacle::Cuboid(bx) => {
            let r = bx.rotation_matrix();
            let c = Vector3::from(bx.center);
            let e = Vector3::from(bx.half_extents);
            let corner = |s: [f64; 3]| -> [f64; 3] {
                (c + r * Vector3::new(s[0] * e.x, s[1] * e.y, s[2] * e.z)).into()
            };
            let mut lines = Vec::new();
            // The 12 edges: for each axis, the 4 edges along it.
            for axis in 0..3 {
                let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
                for (si, sj) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
                    let mut p = [0.0; 3];
                    let mut q = [0.0; 3];
                    p[i] = si;
                    p[j] = sj;
                    q[i] = si;
                    q[j] = sj;
                    p[axis] = -1.0;
                    q[axis] = 1.0;
                    lines.push(vec![corner(p), corner(q)]);
                }
            }
            lines
        }
        Obstacle::Plane(pl) => {
            let n = Vector3::from(pl.normal).normalize();
            let p0 = Vector3::from(pl.point);
            let x = Vector3::from(*around);
            let foot = x - n * n.dot(&(x - p0));
            let e1 = perpendicular(&n);
            let e2 = n.cross(&e1);
            let mut lines = Vec::new();
            for k in 0..=4 {
                let s = -1.0 + 0.5 * k as f64;
                let p =
                    |a: f64, b: f64| -> [f64; 3] { (foot + (e1 * a + e2 * b) * half_size).into() };
                lines.push(vec![p(s, -1.0), p(s, 1.0)]);
                lines.push(vec![p(-1.0, s), p(1.0, s)]);
            }
            lines
        }
    }
}

/// The convex hull (counter-clockwise, closed) of 2-D points (Andrew's monotone chain).
pub(super) fn hull(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.retain(|p| p.0.is_finite() && p.1.is_finite());
    pts.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut h: Vec<(f64, f64)> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(p);
        }
        h.pop();
    }
    if let Some(&first) = h.first() {
        h.push(first);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use safeteach::barrier::shape::signed_distance;
    use safeteach::{Capsule, Cuboid, Plane};

    /// Every outline point lies on the obstacle's surface (φ = 0 to round-off; 1e-12 m).
    #[test]
    fn outlines_lie_on_the_surface() {
        let shapes = [
            Obstacle::Capsule(Capsule {
                a: [0.0, 0.1, 0.2],
                b: [0.3, -0.1, 0.4],
                radius: 0.05,
            }),
            Obstacle::Cuboid(Cuboid {
                center: [0.4, 0.0, 0.3],
                half_extents: [0.1, 0.2, 0.05],
                rotation: [0.2, 0.3, -0.4],
            }),
            Obstacle::Plane(Plane {
                point: [0.0, 0.0, 0.1],
                normal: [0.0, 0.0, 1.0],
            }),
        ];
        for o in shapes {
            let lines = outline(&o, &[0.3, 0.1, 0.5], 0.2);
            assert!(!lines.is_empty());
            for p in lines.iter().flatten() {
                let phi = signed_distance(&o, &Vector3::from(*p)).phi;
                assert!(phi.abs() < 1e-12, "{o:?}: {p:?} has φ = {phi}");
            }
        }
    }

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let pts = vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.5, 0.5),
            (0.2, 0.7),
        ];
        let h = hull(pts);
        assert_eq!(h.len(), 5, "{h:?}");
        assert_eq!(h.first(), h.last());
        for p in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
            assert!(h.contains(&p));
        }
    }
}
