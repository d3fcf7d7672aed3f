//! The braking-distance SCBF (25)–(44) of a plane, a capsule and a box, built on the obstacle's
//! signed distance `φ(ρ)`, its gradient `n = ∇φ` (a unit vector) and its Hessian `H = ∇²φ`.
//!
//! With `s = φ(ρ) − r` (`r`: the radius of the protected body; 0 for the tool point) and
//! `v_rel = nᵀ v` (29), the barrier is the sphere's (31): `h = √(2 a_br s) + v_rel`, extended
//! inside by `sign(s) √(2 a_br |s|)` as in `sphere.rs`. Along the dynamics `ṅ = H v`, so
//! `ḣ = a_br v_rel / √(2 a_br |s|) + vᵀ H v + nᵀ v̇` (40), and `ḣ ≥ −γ h^Z` (41) is the row
//! `−nᵀ W u ≤ a_br v_rel / √(2 a_br |s|) + vᵀ H v + γ h^Z − nᵀ c` (42)–(44), with `W`, `c` of
//! the dynamics form (`form.rs`). Unlike `sphere.rs`, whose row is (41) multiplied by `‖Δρ‖` as
//! in the paper, these rows are (41) itself (m/s²).
//!
//! The curvature `H` of each shape, exact wherever `φ` is twice differentiable:
//!
//! - plane (`φ = n̂ᵀ(ρ − p)`): `H = 0`;
//! - sphere (`φ = ‖ρ − c‖ − r_o`): `H = (I − nnᵀ)/d`, `d = ‖ρ − c‖`;
//! - capsule (`φ = d − r_o`, `d` the distance to the segment): `H = (I − nnᵀ − uuᵀ)/d` beside
//!   the segment (`u` its direction), `(I − nnᵀ)/d` beyond either end;
//! - box, outside (`φ = d`, the distance to the box): by the region of the closest point, a face
//!   `H = 0`, an edge `(I − nnᵀ − eeᵀ)/d` (`e` the edge's direction), a corner `(I − nnᵀ)/d`;
//!   in the box's frame all three are `(P_out − nnᵀ)/d` with `P_out` the projection onto the
//!   axes on which the point lies outside the slab. Inside: `φ = −(distance to the nearest
//!   face)`, `n` that face's normal, `H = 0`.
//!
//! Every shape is convex, so `H ⪰ 0` and `vᵀ H v ≥ 0` adds to `ḣ`. The `d` in `H` is floored
//! at [`CURVATURE_FLOOR`]: near an edge or corner of a box that is touched (`d → 0`) the exact
//! term grows without bound; the floored one is smaller, i.e. the row is at most more cautious
//! than the exact barrier, never less.

use super::sphere::{D_FLOOR, S_FLOOR};
use super::{BarrierRow, BarrierState};
use crate::settings::{DynamicsForm, Obstacle};
use nalgebra::{Matrix3, Vector3};
use safeteach_dynamics::Vec6;

/// Floor of the distance in the curvature `H` (m): 1 mm. See the module documentation: the
/// floor only lowers `vᵀ H v ≥ 0`, so the row it gives is conservative.
pub const CURVATURE_FLOOR: f64 = 1e-3;

/// The signed distance of a point to an obstacle's surface and its first two derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignedDistance {
    /// `φ` (m): > 0 outside, < 0 inside.
    pub phi: f64,
    /// `n = ∇φ`, a unit vector pointing away from the obstacle.
    pub normal: Vector3<f64>,
    /// `H = ∇²φ` (1/m), with its distance floored at [`CURVATURE_FLOOR`].
    pub hessian: Matrix3<f64>,
    /// The distance that a record reports (m): to the centre of a sphere, to the axis of a
    /// capsule, `φ` for a plane and a box.
    pub distance: f64,
}

/// `φ`, `∇φ`, `∇²φ` of `o` at `p` (base frame).
pub fn signed_distance(o: &Obstacle, p: &Vector3<f64>) -> SignedDistance {
    PreparedShape::new(o).signed_distance(p)
}

/// An obstacle with what its signed distance needs at every point computed once: the unit
/// normal of a plane, the segment of a capsule, the rotation matrix of a box (three sines and
/// cosines). The controller keeps one per obstacle, so that a step evaluates each (body,
/// obstacle) pair without them; the results are those of [`signed_distance`] bit for bit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PreparedShape {
    /// Centre and radius.
    Sphere {
        /// Centre (m).
        center: Vector3<f64>,
        /// Radius `D_s` (m).
        radius: f64,
    },
    /// A point on the plane and its unit normal (towards the free side).
    Plane {
        /// A point on the plane (m).
        point: Vector3<f64>,
        /// Unit normal.
        normal: Vector3<f64>,
    },
    /// The segment `a + t (b − a)` and the radius.
    Capsule {
        /// End `a` (m).
        a: Vector3<f64>,
        /// `b − a` (m).
        ab: Vector3<f64>,
        /// `‖b − a‖²` (m²).
        l2: f64,
        /// Radius (m).
        radius: f64,
    },
    /// Centre, half extents and rotation (box frame to base frame).
    Cuboid {
        /// Centre (m).
        center: Vector3<f64>,
        /// Half extents (m).
        half_extents: Vector3<f64>,
        /// `R = Rz(yaw) Ry(pitch) Rx(roll)`.
        rotation: Matrix3<f64>,
    },
}

impl PreparedShape {
    /// The prepared form of `o`.
    pub fn new(o: &Obstacle) -> Self {
        match o {
            Obstacle::Sphere(s) => PreparedShape::Sphere {
                center: Vector3::from(s.center),
                radius: s.safety_distance,
            },
            Obstacle::Plane(pl) => PreparedShape::Plane {
                point: Vector3::from(pl.point),
                normal: Vector3::from(pl.normal).normalize(),
            },
            Obstacle::Capsule(c) => {
                let a = Vector3::from(c.a);
                let ab = Vector3::from(c.b) - a;
                PreparedShape::Capsule {
                    a,
                    ab,
                    l2: ab.norm_squared(),
                    radius: c.radius,
                }
            }
            Obstacle::Cuboid(b) => PreparedShape::Cuboid {
                center: Vector3::from(b.center),
                half_extents: Vector3::from(b.half_extents),
                rotation: b.rotation_matrix(),
            },
        }
    }

    /// `φ`, `∇φ`, `∇²φ` at `p` (base frame).
    pub fn signed_distance(&self, p: &Vector3<f64>) -> SignedDistance {
        self.evaluate(p, None).0
    }

    /// `φ`, `∇φ` and, without forming `H`, the curvature term `vᵀ H v` of the barrier's
    /// derivative (40) for the velocity `v` (the returned `hessian` is left zero). The same
    /// `H` as [`Self::signed_distance`]'s, to rounding.
    pub fn along(&self, p: &Vector3<f64>, v: &Vector3<f64>) -> (SignedDistance, f64) {
        self.evaluate(p, Some(v))
    }

    /// With `v`: `vᵀ H v` instead of `H`; without: `H` (and 0).
    fn evaluate(&self, p: &Vector3<f64>, v: Option<&Vector3<f64>>) -> (SignedDistance, f64) {
        match self {
            PreparedShape::Sphere { center, radius } => point_distance(center, p, *radius, v),
            PreparedShape::Plane { point, normal } => {
                let phi = normal.dot(&(p - point));
                let sd = SignedDistance {
                    phi,
                    normal: *normal,
                    hessian: Matrix3::zeros(),
                    distance: phi,
                };
                (sd, 0.0)
            }
            PreparedShape::Capsule { a, ab, l2, radius } => {
                let t = ((p - a).dot(ab) / l2).clamp(0.0, 1.0);
                let (mut sd, mut vhv) = point_distance(&(a + ab * t), p, *radius, v);
                if t > 0.0 && t < 1.0 {
                    // Beside the segment: the distance does not change along it.
                    let u = ab / l2.sqrt();
                    let d = sd.distance.max(CURVATURE_FLOOR);
                    match v {
                        Some(v) => vhv -= u.dot(v).powi(2) / d,
                        None => sd.hessian -= u * u.transpose() / d,
                    }
                }
                (sd, vhv)
            }
            PreparedShape::Cuboid {
                center,
                half_extents,
                rotation,
            } => box_distance(center, half_extents, rotation, p, v),
        }
    }
}

/// Distance to a point `center`, less `radius`; with `v`, `vᵀ H v` in place of `H`.
fn point_distance(
    center: &Vector3<f64>,
    p: &Vector3<f64>,
    radius: f64,
    v: Option<&Vector3<f64>>,
) -> (SignedDistance, f64) {
    let dr = p - center;
    let d_raw = dr.norm();
    let (d, n) = if d_raw > D_FLOOR {
        (d_raw, dr / d_raw)
    } else {
        (D_FLOOR, Vector3::z())
    };
    let d = d.max(CURVATURE_FLOOR);
    let (hessian, vhv) = match v {
        // vᵀ (I − nnᵀ) v / d.
        Some(v) => (Matrix3::zeros(), (v.norm_squared() - n.dot(v).powi(2)) / d),
        None => ((Matrix3::identity() - n * n.transpose()) / d, 0.0),
    };
    let sd = SignedDistance {
        phi: d_raw - radius,
        normal: n,
        hessian,
        distance: d_raw,
    };
    (sd, vhv)
}

fn box_distance(
    center: &Vector3<f64>,
    e: &Vector3<f64>,
    r: &Matrix3<f64>,
    p: &Vector3<f64>,
    v: Option<&Vector3<f64>>,
) -> (SignedDistance, f64) {
    let (r, e) = (*r, *e);
    let x = r.transpose() * (p - center);
    let q = Vector3::from_fn(|i, _| x[i].clamp(-e[i], e[i]));
    let delta = x - q;
    let d = delta.norm();
    if d > 0.0 {
        let n = delta / d;
        let df = d.max(CURVATURE_FLOOR);
        let (hessian, vhv) = match v {
            // In the box frame, w = Rᵀv: wᵀ (P_out − nnᵀ) w / d.
            Some(v) => {
                let w = r.transpose() * v;
                let out: f64 = (0..3)
                    .filter(|&i| delta[i] != 0.0)
                    .map(|i| w[i] * w[i])
                    .sum();
                (Matrix3::zeros(), (out - n.dot(&w).powi(2)) / df)
            }
            None => {
                let p_out =
                    Matrix3::from_diagonal(&delta.map(|c| if c != 0.0 { 1.0 } else { 0.0 }));
                let h = (p_out - n * n.transpose()) / df;
                (r * h * r.transpose(), 0.0)
            }
        };
        let sd = SignedDistance {
            phi: d,
            normal: r * n,
            hessian,
            distance: d,
        };
        (sd, vhv)
    } else {
        // Inside: the nearest face (the first of equals).
        let mut k = 0;
        for i in 1..3 {
            if e[i] - x[i].abs() < e[k] - x[k].abs() {
                k = i;
            }
        }
        let gap = e[k] - x[k].abs();
        let mut n = Vector3::zeros();
        n[k] = if x[k] >= 0.0 { 1.0 } else { -1.0 };
        let sd = SignedDistance {
            phi: -gap,
            normal: r * n,
            hessian: Matrix3::zeros(),
            distance: -gap,
        };
        (sd, 0.0)
    }
}

/// The barrier's geometry for a body of radius `body_radius` at `rho` moving with `v`.
struct Geometry {
    sd: SignedDistance,
    s: f64,
    h: f64,
    /// `a_br v_rel / √(2 a_br |s|) + vᵀ H v`.
    drift: f64,
}

fn geometry(
    o: &PreparedShape,
    body_radius: f64,
    a_br: f64,
    rho: &Vector3<f64>,
    v: &Vector3<f64>,
) -> Geometry {
    let (sd, vhv) = o.along(rho, v);
    let s = sd.phi - body_radius;
    let v_rel = sd.normal.dot(v);
    let h = s.signum() * (2.0 * a_br * s.abs()).sqrt() + v_rel;
    let root_floor = (2.0 * a_br * s.abs().max(S_FLOOR)).sqrt();
    let drift = a_br * v_rel / root_floor + vhv;
    Geometry { sd, s, h, drift }
}

/// `h` (31) (m/s), the distance of [`SignedDistance::distance`] (m) and the margin
/// `φ − r` (m): what a record keeps of an obstacle when no row is built (a fault).
pub fn shape_values(
    o: &Obstacle,
    body_radius: f64,
    a_br: f64,
    rho: &Vector3<f64>,
    v: &Vector3<f64>,
) -> (f64, f64, f64) {
    let g = geometry(&PreparedShape::new(o), body_radius, a_br, rho, v);
    (g.h, g.sd.distance, g.s)
}

/// `ḣ` (40) predicted by `form` for the control `u` (m/s²).
pub fn shape_derivative(
    o: &Obstacle,
    body_radius: f64,
    a_br: f64,
    form: DynamicsForm,
    st: &BarrierState,
    u: &Vec6,
) -> f64 {
    let g = geometry(&PreparedShape::new(o), body_radius, a_br, &st.rho, &st.v);
    g.drift + g.sd.normal.dot(&st.vdot(form, u))
}

/// The QP row (42)–(44) of any obstacle shape for a body of radius `body_radius` at the tool,
/// with `κ(h) = γ h^Z`: `a = −nᵀ W` (paper: `−nᵀ Γ [I₃, 0]`), `b = drift + γ h^Z − nᵀ c`
/// (paper: `nᵀ Φ v`), of the obstacle's [`PreparedShape`]. The controller uses
/// [`super::sphere::sphere_row`] for the tool against a sphere (the paper's row, multiplied by
/// `‖Δρ‖`) and this for every other pair.
pub fn shape_row(
    o: &PreparedShape,
    body_radius: f64,
    a_br: f64,
    gamma: f64,
    z: u32,
    form: DynamicsForm,
    st: &BarrierState,
) -> BarrierRow {
    let g = geometry(o, body_radius, a_br, &st.rho, &st.v);
    let n = g.sd.normal;
    let base = g.drift + gamma * g.h.powi(z as i32);
    let a_full = -(n.transpose() * st.w);
    let (a, b) = match form {
        DynamicsForm::Exact | DynamicsForm::Exact6 | DynamicsForm::Kinematic => {
            (a_full.transpose(), base - n.dot(&st.c))
        }
        DynamicsForm::Paper => (
            Vec6::new(a_full[0], a_full[1], a_full[2], 0.0, 0.0, 0.0),
            base - n.dot(&st.phi_v),
        ),
    };
    BarrierRow {
        h: g.h,
        distance: g.sd.distance,
        margin: g.s,
        a,
        b,
        at_boundary: g.s <= 0.0,
        vdot_coefficient: n,
        robust_margin: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::{Capsule, Cuboid, Plane, Sphere};

    fn shapes() -> Vec<Obstacle> {
        vec![
            Obstacle::Sphere(Sphere {
                center: [0.1, -0.2, 0.3],
                safety_distance: 0.07,
            }),
            Obstacle::Plane(Plane {
                point: [0.0, 0.0, 0.1],
                normal: [0.1, -0.2, 2.0],
            }),
            Obstacle::Capsule(Capsule {
                a: [0.0, 0.0, 0.0],
                b: [0.3, 0.1, -0.2],
                radius: 0.05,
            }),
            Obstacle::Cuboid(Cuboid {
                center: [0.2, 0.1, 0.3],
                half_extents: [0.1, 0.05, 0.2],
                rotation: [0.3, -0.5, 1.1],
            }),
        ]
    }

    /// Deterministic points around each shape, in a region 2–3 times its size, so that every
    /// region of the box (26 outside, 6 inside) and of the capsule (2 caps, the side) is hit.
    fn points(o: &Obstacle) -> Vec<Vector3<f64>> {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            // xorshift64*: a fixed, portable sequence in [-1, 1).
            state ^= state >> 12;
            state ^= state << 25;
            state ^= state >> 27;
            (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        (0..3000)
            .map(|_| {
                let u = Vector3::new(next(), next(), next());
                match o {
                    Obstacle::Sphere(s) => Vector3::from(s.center) + u * 0.3,
                    Obstacle::Plane(p) => Vector3::from(p.point) + u * 0.3,
                    Obstacle::Capsule(c) => {
                        (Vector3::from(c.a) + Vector3::from(c.b)) * 0.5 + u * 0.35
                    }
                    Obstacle::Cuboid(b) => {
                        let e = Vector3::from(b.half_extents);
                        let local = u.component_mul(&(e * 2.0 + Vector3::repeat(0.06)));
                        Vector3::from(b.center) + b.rotation_matrix() * local
                    }
                }
            })
            .collect()
    }

    fn phi(o: &Obstacle, p: &Vector3<f64>) -> f64 {
        signed_distance(o, p).phi
    }

    /// A point is away from every crease of φ (where the gradient or curvature jumps) when the
    /// region does not change within `r` of it: checked by the region's signature.
    fn region(o: &Obstacle, p: &Vector3<f64>) -> (bool, [i8; 3]) {
        match o {
            Obstacle::Cuboid(b) => {
                let r = b.rotation_matrix();
                let x = r.transpose() * (p - Vector3::from(b.center));
                let e = b.half_extents;
                let inside = (0..3).all(|i| x[i].abs() <= e[i]);
                let sig = [0, 1, 2].map(|i| {
                    if x[i] > e[i] {
                        1
                    } else if x[i] < -e[i] {
                        -1
                    } else {
                        0
                    }
                });
                if inside {
                    let sd = signed_distance(o, p);
                    let nl = r.transpose() * sd.normal;
                    (true, [0, 1, 2].map(|i| nl[i].round() as i8))
                } else {
                    (false, sig)
                }
            }
            Obstacle::Capsule(c) => {
                let a = Vector3::from(c.a);
                let ab = Vector3::from(c.b) - a;
                let t = (p - a).dot(&ab) / ab.norm_squared();
                (
                    false,
                    [
                        if t < 0.0 {
                            -1
                        } else if t > 1.0 {
                            1
                        } else {
                            0
                        },
                        0,
                        0,
                    ],
                )
            }
            _ => (false, [0; 3]),
        }
    }

    fn smooth_at(o: &Obstacle, p: &Vector3<f64>, r: f64) -> bool {
        let r0 = region(o, p);
        (0..3).all(|i| {
            [-r, r].iter().all(|&dx| {
                let mut q = *p;
                q[i] += dx;
                region(o, &q) == r0
            })
        }) && signed_distance(o, p).distance.abs() > 0.02
    }

    /// ∇φ and ∇²φ against central differences of φ and of the exact ∇φ, in every region.
    /// Step ε = 1e-6 m, points at least 2 cm from the features (axis, edges, corners) and 2 mm
    /// from a change of region: truncation ε²·|φ'''| ≤ 1e-12 · 2/d² ≈ 5e-9 for the gradient and
    /// ε²·|∇φ'''| ≤ 1e-12 · 6/d³ ≈ 1e-6 for the Hessian; round-off 1e-16/ε = 1e-10 for both.
    /// Tolerances: 1e-6 and 1e-5.
    #[test]
    fn gradient_and_curvature_match_finite_differences() {
        let eps = 1e-6;
        for o in shapes() {
            let mut checked = std::collections::BTreeSet::new();
            for p in points(&o) {
                if !smooth_at(&o, &p, 2e-3) {
                    continue;
                }
                checked.insert(region(&o, &p));
                let sd = signed_distance(&o, &p);
                for i in 0..3 {
                    let mut dp = Vector3::zeros();
                    dp[i] = eps;
                    let g = (phi(&o, &(p + dp)) - phi(&o, &(p - dp))) / (2.0 * eps);
                    assert!((g - sd.normal[i]).abs() < 1e-6, "{o:?} at {p}: ∂φ/∂x{i}");
                    let dn = (signed_distance(&o, &(p + dp)).normal
                        - signed_distance(&o, &(p - dp)).normal)
                        / (2.0 * eps);
                    for j in 0..3 {
                        assert!(
                            (dn[j] - sd.hessian[(j, i)]).abs() < 1e-5,
                            "{o:?} at {p}: H[{j},{i}] {} vs {}",
                            sd.hessian[(j, i)],
                            dn[j]
                        );
                    }
                }
                assert!((sd.normal.norm() - 1.0).abs() < 1e-12);
            }
            // Every region of the shape was reached: the box's 26 outside regions and 6
            // inside faces, the capsule's two caps and its side, one for sphere and plane.
            let want = match o {
                Obstacle::Cuboid(_) => 32,
                Obstacle::Capsule(_) => 3,
                _ => 1,
            };
            assert_eq!(checked.len(), want, "{o:?}: regions {checked:?}");
        }
    }

    /// The rows' curvature term `vᵀ H v`, formed without `H` (`PreparedShape::along`), is
    /// `vᵀ (H v)` of the Hessian that `signed_distance` gives (itself checked against finite
    /// differences above), at every point of every shape and region, inside and outside, for
    /// velocities of either sign and the floors (a point on a sphere's centre, on a capsule's
    /// axis, on a box's corner): equal to 1e-12 relative to `|v|² / max(d, 1 mm)`, rounding of
    /// a few products. Otherwise `φ`, `n` and the distance are the same bits.
    #[test]
    fn the_curvature_along_v_is_that_of_the_hessian() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for o in shapes() {
            let prepared = PreparedShape::new(&o);
            let mut pts = points(&o);
            match o {
                Obstacle::Sphere(sp) => pts.push(Vector3::from(sp.center)),
                Obstacle::Capsule(c) => pts.push((Vector3::from(c.a) + Vector3::from(c.b)) * 0.5),
                Obstacle::Cuboid(b) => pts.push(
                    Vector3::from(b.center) + b.rotation_matrix() * Vector3::from(b.half_extents),
                ),
                Obstacle::Plane(_) => {}
            }
            for p in pts {
                let v = Vector3::new(next(), next(), next()) * 0.8;
                let full = prepared.signed_distance(&p);
                let (fast, vhv) = prepared.along(&p, &v);
                let want = v.dot(&(full.hessian * v));
                let scale = v.norm_squared() / full.distance.abs().max(CURVATURE_FLOOR);
                assert!(
                    (vhv - want).abs() <= 1e-12 * scale.max(1e-300),
                    "{o:?} at {p}: vᵀHv {vhv} against {want}"
                );
                assert_eq!(
                    (fast.phi, fast.normal, fast.distance),
                    (full.phi, full.normal, full.distance)
                );
            }
        }
    }

    #[test]
    fn the_box_rotation_is_rz_ry_rx() {
        let b = Cuboid {
            center: [0.0; 3],
            half_extents: [1.0; 3],
            rotation: [0.3, -0.5, 1.1],
        };
        let rx = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3);
        let ry = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), -0.5);
        let rz = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 1.1);
        let want = *(rz * ry * rx).matrix();
        assert!((b.rotation_matrix() - want).amax() < 1e-15);
    }

    use super::super::test_state as state;

    /// `ḣ` of (40) against the time derivative of `h` along a path with constant acceleration,
    /// `ρ(t) = ρ + v t + ½ a t²`: central difference with dt = 1e-6 s (truncation O(dt²)·h''',
    /// round-off 1e-16/1e-6 = 1e-10 m/s²; tolerance 1e-6 m/s² relative to 1 + |ḣ|).
    #[test]
    fn barrier_derivative_is_the_time_derivative_of_h() {
        let dt = 1e-6;
        let a_br = 10.0;
        let mut n = 0;
        for o in shapes() {
            for (k, p) in points(&o).into_iter().enumerate() {
                if !smooth_at(&o, &p, 1e-3) || signed_distance(&o, &p).phi < 0.01 {
                    continue;
                }
                let v = Vector3::new(0.3, -0.2, 0.1) * (1.0 + (k % 3) as f64);
                let acc = Vector3::new(-1.0, 2.0, 0.5);
                let h_at = |t: f64| {
                    let rho = p + v * t + acc * (0.5 * t * t);
                    shape_values(&o, 0.0, a_br, &rho, &(v + acc * t)).0
                };
                let fd = (h_at(dt) - h_at(-dt)) / (2.0 * dt);
                let g = geometry(&PreparedShape::new(&o), 0.0, a_br, &p, &v);
                let pred = g.drift + g.sd.normal.dot(&acc);
                assert!(
                    (fd - pred).abs() < 1e-6 * (1.0 + pred.abs()),
                    "{o:?} at {p}: {fd} vs {pred}"
                );
                n += 1;
            }
        }
        assert!(n > 200, "only {n} points checked");
    }

    /// The row encodes exactly ḣ + γ hᶻ ≥ 0: `b − a u = ḣ(u) + γ hᶻ` for every form.
    #[test]
    fn row_is_the_barrier_condition() {
        for o in shapes() {
            let st = state(Vector3::new(0.45, 0.3, 0.65), Vector3::new(-0.2, 0.05, 0.1));
            for form in DynamicsForm::ALL {
                let row = shape_row(&PreparedShape::new(&o), 0.02, 10.0, 1.0, 3, form, &st);
                for k in 0..10 {
                    let mut u = Vec6::from_fn(|i, _| ((i * 7 + k * 13) % 11) as f64 - 5.0);
                    if form != DynamicsForm::Exact6 {
                        for i in 3..6 {
                            u[i] = st.kd[i];
                        }
                    }
                    let hdot = shape_derivative(&o, 0.02, 10.0, form, &st, &u);
                    let lhs = hdot + row.h.powi(3);
                    let slack = row.b - row.a.dot(&u);
                    assert!(
                        (lhs - slack).abs() < 1e-12 * (1.0 + lhs.abs()),
                        "{o:?} {form:?}: {lhs} vs {slack}"
                    );
                }
            }
        }
    }

    /// On the sphere the shape row is the paper's sphere row divided by `‖Δρ‖` (the same
    /// constraint), up to round-off.
    #[test]
    fn the_sphere_as_a_shape_is_the_sphere_row_divided_by_the_distance() {
        let sp = Sphere {
            center: [0.0, 0.0, 0.35],
            safety_distance: 0.05,
        };
        let st = state(Vector3::new(0.3, 0.1, 0.4), Vector3::new(-0.2, 0.05, 0.1));
        for form in DynamicsForm::ALL {
            let a = super::super::sphere::sphere_row(&sp, 10.0, 1.0, 3, form, &st);
            let b = shape_row(
                &PreparedShape::new(&Obstacle::Sphere(sp)),
                0.0,
                10.0,
                1.0,
                3,
                form,
                &st,
            );
            assert!((a.h - b.h).abs() < 1e-14);
            assert!((a.b / a.distance - b.b).abs() < 1e-12 * (1.0 + b.b.abs()));
            assert!((a.a / a.distance - b.a).amax() < 1e-12);
        }
    }

    #[test]
    fn inside_every_shape_the_row_pushes_out_and_stays_finite() {
        for o in shapes() {
            let sd_c = match o {
                Obstacle::Sphere(s) => Vector3::from(s.center) + Vector3::new(0.01, 0.0, 0.0),
                Obstacle::Plane(p) => Vector3::from(p.point) - Vector3::from(p.normal) * 0.01,
                Obstacle::Capsule(c) => (Vector3::from(c.a) + Vector3::from(c.b)) * 0.5,
                Obstacle::Cuboid(b) => Vector3::from(b.center) + Vector3::new(0.0, 0.0, 0.01),
            };
            let st = state(sd_c, Vector3::zeros());
            let row = shape_row(
                &PreparedShape::new(&o),
                0.0,
                10.0,
                1.0,
                3,
                DynamicsForm::Exact,
                &st,
            );
            assert!(row.at_boundary && row.h < 0.0, "{o:?}");
            assert!(row.b.is_finite() && row.a.iter().all(|x| x.is_finite()));
            // Any u on the row (here k^d projected onto it) gives nᵀv̇ ≥ γ|h|³ > 0 (v = 0, so
            // the drift is 0): the row accelerates the tool out of the obstacle.
            let viol = row.a.dot(&st.kd) - row.b;
            let u = if viol > 0.0 {
                st.kd - row.a * (viol / row.a.norm_squared())
            } else {
                st.kd
            };
            let n = signed_distance(&o, &st.rho).normal;
            let out = n.dot(&st.vdot(DynamicsForm::Exact6, &u));
            assert!(
                out >= row.h.abs().powi(3) * (1.0 - 1e-9) && out > 0.0,
                "{o:?}: {out}"
            );
        }
    }
}
