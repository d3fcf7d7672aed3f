//! The obstacle shapes' signed distance and normal (`barrier/shape.rs`) against an independent
//! implementation: parry3d-f64's point projection (`PointQuery::project_point` with
//! `solid = false`, which projects inside points onto the boundary too). parry builds on its
//! own nalgebra version; values cross as arrays. The box's pose is built here from the three
//! elementary rotations, `Rz(yaw)·Ry(pitch)·Rx(roll)`, not from `Cuboid::rotation_matrix`.

use nalgebra::Vector3;
use parry3d_f64::na as pna;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape as ps;
use safeteach::barrier::shape::signed_distance;
use safeteach::{Capsule, Cuboid, Obstacle, Plane, Sphere};

mod common;
use common::Gen;

fn p3(v: [f64; 3]) -> pna::Point3<f64> {
    pna::Point3::new(v[0], v[1], v[2])
}

/// parry's signed distance and outward normal of `shape` at `iso` for the point `x`.
fn oracle(shape: &dyn PointQuery, iso: &pna::Isometry3<f64>, x: [f64; 3]) -> (f64, [f64; 3]) {
    let p = p3(x);
    let proj = shape.project_point(iso, &p, false);
    let d = (p - proj.point).norm();
    let n = if proj.is_inside {
        (proj.point - p) / d
    } else {
        (p - proj.point) / d
    };
    (if proj.is_inside { -d } else { d }, [n.x, n.y, n.z])
}

fn rpy(r: f64, p: f64, y: f64) -> pna::UnitQuaternion<f64> {
    pna::UnitQuaternion::from_axis_angle(&pna::Vector3::z_axis(), y)
        * pna::UnitQuaternion::from_axis_angle(&pna::Vector3::y_axis(), p)
        * pna::UnitQuaternion::from_axis_angle(&pna::Vector3::x_axis(), r)
}

/// Random shapes of each kind, random points around them (inside and outside): φ and n agree
/// with parry. φ to 1e-12 m (both are a few flops from the same inputs); n to 1e-9 where the
/// point is at least 1 mm from the surface (n is a difference divided by the distance, so its
/// round-off grows as 1e-16/d) and the nearest feature is unique (two faces of a box within
/// 1 µm of each other inside it are skipped: there n may be either).
#[test]
fn signed_distance_and_normal_agree_with_parry() {
    let mut g = Gen(2026);
    let mut checked = [0usize; 4];
    for case in 0..400 {
        let c = [g.next() * 0.5, g.next() * 0.5, g.next() * 0.5];
        let (ours, theirs, iso): (Obstacle, Box<dyn PointQuery>, pna::Isometry3<f64>) =
            match case % 4 {
                0 => {
                    let r = 0.02 + 0.1 * (g.next() + 1.0);
                    (
                        Obstacle::Sphere(Sphere {
                            center: c,
                            safety_distance: r,
                        }),
                        Box::new(ps::Ball::new(r)),
                        pna::Isometry3::translation(c[0], c[1], c[2]),
                    )
                }
                1 => {
                    let a = [c[0] + g.next() * 0.2, c[1] + g.next() * 0.2, c[2]];
                    let b = [c[0] - g.next() * 0.2, c[1], c[2] + g.next() * 0.2];
                    let r = 0.02 + 0.05 * (g.next() + 1.0);
                    (
                        Obstacle::Capsule(Capsule { a, b, radius: r }),
                        Box::new(ps::Capsule::new(p3(a), p3(b), r)),
                        pna::Isometry3::identity(),
                    )
                }
                2 => {
                    let e = [
                        0.02 + 0.1 * (g.next() + 1.0),
                        0.02 + 0.1 * (g.next() + 1.0),
                        0.02 + 0.1 * (g.next() + 1.0),
                    ];
                    let rot = [g.next() * 3.0, g.next() * 1.5, g.next() * 3.0];
                    (
                        Obstacle::Cuboid(Cuboid {
                            center: c,
                            half_extents: e,
                            rotation: rot,
                        }),
                        Box::new(ps::Cuboid::new(pna::Vector3::new(e[0], e[1], e[2]))),
                        pna::Isometry3::from_parts(
                            pna::Translation3::new(c[0], c[1], c[2]),
                            rpy(rot[0], rot[1], rot[2]),
                        ),
                    )
                }
                _ => {
                    let n = [g.next(), g.next(), g.next() + 1.5];
                    let nn = pna::Vector3::new(n[0], n[1], n[2]);
                    (
                        Obstacle::Plane(Plane {
                            point: c,
                            normal: n,
                        }),
                        Box::new(ps::HalfSpace::new(pna::Unit::new_normalize(nn))),
                        pna::Isometry3::translation(c[0], c[1], c[2]),
                    )
                }
            };
        for _ in 0..50 {
            let x = [
                c[0] + g.next() * 0.5,
                c[1] + g.next() * 0.5,
                c[2] + g.next() * 0.5,
            ];
            let sd = signed_distance(&ours, &Vector3::from(x));
            let (phi, n) = oracle(theirs.as_ref(), &iso, x);
            assert!(
                (sd.phi - phi).abs() < 1e-12,
                "{ours:?} at {x:?}: φ {} vs parry {phi}",
                sd.phi
            );
            if phi.abs() < 1e-3 {
                continue;
            }
            if let Obstacle::Cuboid(b) = ours {
                if phi < 0.0 {
                    // The nearest face must be unique.
                    let local = b.rotation_matrix().transpose()
                        * (Vector3::from(x) - Vector3::from(b.center));
                    let mut gaps: Vec<f64> =
                        (0..3).map(|i| b.half_extents[i] - local[i].abs()).collect();
                    gaps.sort_by(f64::total_cmp);
                    if gaps[1] - gaps[0] < 1e-6 {
                        continue;
                    }
                }
            }
            let err = (sd.normal - Vector3::from(n)).amax();
            assert!(
                err < 1e-9,
                "{ours:?} at {x:?}: n {} vs parry {n:?}",
                sd.normal
            );
            checked[case % 4] += 1;
        }
    }
    // Each kind was compared on most of its 5000 points.
    assert!(checked.iter().all(|&k| k > 4000), "{checked:?}");
}
