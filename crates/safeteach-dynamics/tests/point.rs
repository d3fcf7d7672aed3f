//! Points on the links (`algorithm/point.rs`, `Model::frame`): link names resolve to the body
//! that carries them (fixed joints merged, joints locked, the base); the Jacobian against central
//! differences of the point's position and of the carrying frame's rotation, `J̇ q̇` against a
//! central difference of the Jacobian along `q̇`; the tool through the point functions equals the
//! tool functions to the bit; the 6-DoF arm's links equal the 7-DoF arm's with joint 7 at its lock.

use nalgebra::{Matrix3, Vector3};
use safeteach_dynamics::*;

/// Deterministic states within the limits (a Weyl sequence), velocities up to the limits.
fn states<const N: usize>(model: &Model<N>, count: usize) -> Vec<(JointVec<N>, JointVec<N>)> {
    let lim = model.limits();
    (1..=count)
        .map(|k| {
            let s = |i: usize, a: f64| ((k as f64) * (a + 0.1414 * i as f64)).fract();
            let q = JointVec::<N>::from_fn(|i, _| {
                let (lo, hi) = (lim.lower[i].max(-3.0), lim.upper[i].min(3.0));
                lo + (0.05 + 0.9 * s(i, 0.618_034)) * (hi - lo)
            });
            let qd = JointVec::<N>::from_fn(|i, _| lim.velocity[i] * (2.0 * s(i, 0.381_966) - 1.0));
            (q, qd)
        })
        .collect()
}

/// Links and offsets (m, link frame) that the tests look at.
const PANDA_POINTS: [(&str, [f64; 3]); 9] = [
    ("panda_link0", [0.1, -0.05, 0.2]),
    ("panda_link1", [0.0, -0.05, -0.1]),
    ("panda_link3", [0.04, 0.03, -0.06]),
    ("panda_link4", [-0.05, 0.1, 0.02]),
    ("panda_link5", [0.0, 0.05, -0.15]),
    ("panda_link7", [0.02, -0.01, 0.08]),
    ("panda_link8", [0.0, 0.0, 0.0]),
    ("panda_hand", [0.0, 0.03, 0.06]),
    ("panda_hand_tcp", [0.01, 0.0, -0.02]),
];

fn models() -> (Model<7>, Model<6>, Model<7>) {
    (
        panda::panda7().unwrap(),
        panda::panda6().unwrap(),
        fr3::fr3().unwrap(),
    )
}

#[test]
fn link_names_resolve_to_the_body_that_carries_them() {
    let (p7, p6, f3) = models();
    let body = |m: &Model<7>, l: &str| m.frame(l).unwrap().body();
    let body6 = |l: &str| p6.frame(l).unwrap().body();
    assert_eq!(body(&p7, "panda_link0"), None);
    for k in 1..=7 {
        assert_eq!(body(&p7, &format!("panda_link{k}")), Some(k - 1));
    }
    // Fixed joints: the flange, the hand and its TCP ride on joint 7's body.
    for l in ["panda_link8", "panda_hand", "panda_hand_tcp"] {
        assert_eq!(body(&p7, l), Some(6), "{l}");
    }
    // panda6 locks joint 7: link 7 and everything beyond it ride on joint 6's body.
    for l in [
        "panda_link6",
        "panda_link7",
        "panda_link8",
        "panda_hand",
        "panda_hand_tcp",
    ] {
        assert_eq!(body6(l), Some(5), "{l}");
    }
    // The FR3: `base` and `link0` before the first joint, the hand added to link 8.
    assert_eq!(body(&f3, "base"), None);
    assert_eq!(body(&f3, "link0"), None);
    assert_eq!(body(&f3, "link4"), Some(3));
    assert_eq!(body(&f3, "hand_tcp"), Some(6));
    // The placement of a link on its own joint's body is the identity; the TCP's is the tool's.
    let l4 = p7.frame("panda_link4").unwrap();
    assert_eq!(*l4.placement(), nalgebra::IsometryMatrix3::identity());
    assert_eq!(p7.frame("panda_hand_tcp").unwrap(), p7.tool_frame_ref());
    assert_eq!(p6.frame("panda_hand_tcp").unwrap(), p6.tool_frame_ref());
    let names: Vec<&str> = p7.link_names().collect();
    assert_eq!(names.first(), Some(&"panda_link0"));
    assert_eq!(names.last(), Some(&"panda_hand_tcp"));
    assert_eq!(names.len(), 11);
}

#[test]
fn an_unknown_link_is_an_error_that_lists_the_known_ones() {
    let (p7, _, f3) = models();
    let e = p7.frame("panda_leftfinger").unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, DynamicsError::UnknownLink { .. }), "{e:?}");
    for part in [
        "`panda_leftfinger`",
        "`panda`",
        "panda_link0",
        "panda_link4",
        "panda_hand_tcp",
    ] {
        assert!(msg.contains(part), "{part} not in: {msg}");
    }
    // A link of a side branch (the FR3's accelerometer links) is not on the chain either.
    let msg = f3.frame("link2_accelerometer_top").unwrap_err().to_string();
    assert!(
        msg.contains("link2_accelerometer_top") && msg.contains("hand_tcp"),
        "{msg}"
    );
}

#[test]
fn the_tool_through_the_point_functions_is_the_tool_to_the_bit() {
    fn check<const N: usize>(model: &Model<N>) {
        let mut d = Data::new(model);
        for frame in [
            model.tool_frame_ref(),
            model.frame(model.tool_frame()).unwrap(),
        ] {
            for (q, qd) in states(model, 20) {
                compute_control_terms(model, &mut d, &q, &qd);
                let k = point_kinematics(model, &d, &frame, &Vector3::zeros());
                assert_eq!(k.position, d.o_t_ee.translation.vector);
                assert_eq!(k.velocity, d.tool_velocity);
                assert_eq!(k.jacobian, d.jacobian);
                assert_eq!(k.jdot_qd, d.jdot_qd);
                let z = Vector3::zeros();
                assert_eq!(point_position(model, &d, &frame, &z), k.position);
                assert_eq!(point_velocity(model, &d, &frame, &z), k.velocity);
                assert_eq!(point_jacobian(model, &d, &frame, &z), k.jacobian);
                assert_eq!(point_jacobian_dot_qd(model, &d, &frame, &z), k.jdot_qd);
            }
        }
    }
    let (p7, p6, f3) = models();
    check(&p7);
    check(&p6);
    check(&f3);
}

/// The rotation vector `θ` of `b aᵀ = exp([θ]×)` for a small rotation, from the skew part of
/// `b aᵀ` (`sin |θ| / |θ| · θ`: off by `|θ|³/6` ≈ 1e-18 for the 2e-6 rad of a difference step;
/// the angle from the trace would lose eight digits to `acos` near 1).
fn rotation_vector(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Vector3<f64> {
    let r = b * a.transpose();
    Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5
}

/// Step of the central differences. The truncation error is `h²/6 |f'''|` (about 1e-12 for
/// positions of ~1 m and unit rates), the rounding error about `ε |f| / h` = 2e-10; the tests
/// allow 1e-8, 50 times the rounding error, which no real error (O(1)) passes.
const H: f64 = 1e-6;
const FD_TOL: f64 = 1e-8;

fn finite_differences<const N: usize>(model: &Model<N>, points: &[(&str, [f64; 3])]) {
    let mut d = Data::new(model);
    let mut worst = [0.0f64; 3];
    for (link, offset) in points {
        let frame = model.frame(link).unwrap();
        let offset = Vector3::from(*offset);
        for (q, qd) in states(model, 12) {
            forward_kinematics_velocity(model, &mut d, &q, &qd);
            let k = point_kinematics(model, &d, &frame, &offset);
            // The same terms summed in another order (the body velocity's recursion against
            // the columns): terms up to |J| |q̇| ≈ 5 m/s, so round-off of a few 1e-15.
            let e = (k.velocity - k.jacobian * qd).amax();
            assert!(e <= 1e-13, "{link}: the twist is J q̇ but for {e:e}");
            // Column i: the point's velocity and the carrying frame's angular velocity for q̇ = eᵢ.
            let rot = |d: &Data<N>| {
                frame
                    .body()
                    .map_or(Matrix3::identity(), |b| d.joint_rotation[b])
            };
            for i in 0..N {
                let mut at = |s: f64| {
                    let mut qs = q;
                    qs[i] += s * H;
                    forward_kinematics(model, &mut d, &qs);
                    (point_position(model, &d, &frame, &offset), rot(&d))
                };
                let ((pp, rp), (pm, rm)) = (at(1.0), at(-1.0));
                let lin = (pp - pm) / (2.0 * H);
                let ang = rotation_vector(&rm, &rp) / (2.0 * H);
                let col = k.jacobian.column(i);
                let e_lin = (col.fixed_rows::<3>(0) - lin).amax();
                let e_ang = (col.fixed_rows::<3>(3) - ang).amax();
                assert!(
                    e_lin <= FD_TOL,
                    "{link} column {i}: linear rows off by {e_lin:e}"
                );
                assert!(
                    e_ang <= FD_TOL,
                    "{link} column {i}: angular rows off by {e_ang:e}"
                );
                worst[0] = worst[0].max(e_lin);
                worst[1] = worst[1].max(e_ang);
            }
            // J̇ q̇ = (J(q + h q̇) − J(q − h q̇)) / 2h · q̇: the rounding error of each entry of the
            // difference is ε |J| / h ≈ 2e-10 (|J| ≤ 1), summed over ‖q̇‖₁ ≤ 18 rad/s, and the
            // truncation error h² |q̇|³ |J'''| / 6 ≤ 1e-9: 1e-7 is 25 times their sum.
            let mut jac_at = |s: f64| {
                forward_kinematics(model, &mut d, &(q + qd * (s * H)));
                point_jacobian(model, &d, &frame, &offset)
            };
            let jdot = (jac_at(1.0) - jac_at(-1.0)) / (2.0 * H);
            let e = (jdot * qd - k.jdot_qd).amax();
            assert!(e <= 1e-7, "{link}: J̇ q̇ off by {e:e}");
            worst[2] = worst[2].max(e);
        }
    }
    println!(
        "{}: largest differences: J linear {:.1e}, J angular {:.1e}, J̇ q̇ {:.1e}",
        model.name(),
        worst[0],
        worst[1],
        worst[2]
    );
}

#[test]
fn point_jacobians_match_finite_differences() {
    let (p7, p6, f3) = models();
    finite_differences(&p7, &PANDA_POINTS);
    finite_differences(&p6, &PANDA_POINTS);
    let fr3_points: Vec<(&str, [f64; 3])> = PANDA_POINTS
        .iter()
        .map(|(l, o)| (l.strip_prefix("panda_").unwrap(), *o))
        .collect();
    finite_differences(&f3, &fr3_points);
}

#[test]
fn a_point_on_the_base_is_fixed() {
    let (p7, _, f3) = models();
    let mut d = Data::new(&p7);
    let offset = Vector3::new(0.1, -0.2, 0.3);
    let frame = p7.frame("panda_link0").unwrap();
    for (q, qd) in states(&p7, 5) {
        forward_kinematics_velocity(&p7, &mut d, &q, &qd);
        let k = point_kinematics(&p7, &d, &frame, &offset);
        assert_eq!(k.position, offset);
        assert_eq!(k.velocity, Vec6::zeros());
        assert_eq!(k.jacobian, Jacobian::<7>::zeros());
        assert_eq!(k.jdot_qd, Vec6::zeros());
    }
    // The FR3's base is `base`, and `link0` sits on it at the identity.
    assert_eq!(f3.frame("link0").unwrap(), f3.frame("base").unwrap());
}

/// The 6-DoF arm is the 7-DoF arm with joint 7 at −π/2: every link's point, its first six
/// Jacobian columns and its `J̇ q̇` (q̇₇ = 0) agree. Different products of the same transforms,
/// so they agree to round-off: 1e-13 m (positions of ~1 m, a few hundred ulps).
#[test]
fn locked_links_ride_on_the_parent_body() {
    let (p7, p6, _) = models();
    let (mut d7, mut d6) = (Data::new(&p7), Data::new(&p6));
    for (q6, qd6) in states(&p6, 10) {
        let q7 = JointVec::<7>::from_fn(|i, _| if i < 6 { q6[i] } else { panda::LOCKED_VALUE });
        let qd7 = JointVec::<7>::from_fn(|i, _| if i < 6 { qd6[i] } else { 0.0 });
        forward_kinematics_velocity(&p7, &mut d7, &q7, &qd7);
        forward_kinematics_velocity(&p6, &mut d6, &q6, &qd6);
        for (link, offset) in PANDA_POINTS {
            let offset = Vector3::from(offset);
            let a = point_kinematics(&p7, &d7, &p7.frame(link).unwrap(), &offset);
            let b = point_kinematics(&p6, &d6, &p6.frame(link).unwrap(), &offset);
            assert!((a.position - b.position).amax() < 1e-13, "{link}");
            assert!((a.velocity - b.velocity).amax() < 1e-13, "{link}");
            assert!(
                (a.jacobian.fixed_columns::<6>(0) - b.jacobian).amax() < 1e-13,
                "{link}"
            );
            assert!((a.jdot_qd - b.jdot_qd).amax() < 1e-12, "{link}");
        }
    }
}

/// The recommended protected spheres name links that the built-in models resolve.
#[test]
fn the_recommended_spheres_name_links_of_the_models() {
    let (p7, p6, f3) = models();
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/protect/");
    let links = |file: &str| -> Vec<String> {
        let text = std::fs::read_to_string(format!("{root}{file}")).unwrap();
        text.lines()
            .filter_map(|l| l.strip_prefix("link = \""))
            .map(|l| l.trim_end_matches('"').to_string())
            .collect()
    };
    let (panda, fr3) = (links("panda.toml"), links("fr3.toml"));
    assert_eq!((panda.len(), fr3.len()), (5, 5));
    for l in &panda {
        p7.frame(l).unwrap();
        p6.frame(l).unwrap();
    }
    for l in &fr3 {
        f3.frame(l).unwrap();
    }
}
