//! Protected spheres on the arm (`Controller::protect`): each sphere's barrier row predicts the
//! true `ḣ` of that sphere (a central difference of `h` along the arm's motion under the
//! command, integrated with the model's own forward dynamics), for the four obstacle shapes on
//! six and seven joints; in closed loop a protected elbow stays out of a wall that it crosses
//! unprotected; bad spheres are refused with the field named; a step with 4 obstacles × 4
//! bodies allocates nothing.

mod common;
use allocation_counter::measure;
use common::*;
use nalgebra::Vector3;
use safeteach::barrier::shape::shape_values;
use safeteach::*;
use safeteach_dynamics::*;

/// The elbow sphere of the recommended Panda set (`scenarios/protect/panda.toml`).
fn elbow() -> ProtectedSphere {
    ProtectedSphere {
        name: Some("elbow".into()),
        link: "panda_link4".into(),
        offset: [-0.045, 0.047, 0.030],
        radius: 0.129,
    }
}

fn wrist() -> ProtectedSphere {
    ProtectedSphere {
        name: None,
        link: "panda_link7".into(),
        offset: [0.0, 0.0, 0.001],
        radius: 0.139,
    }
}

/// Centre and linear velocity of sphere `s` at `(q, q̇)`.
fn sphere_state<const N: usize>(
    m: &Model<N>,
    d: &mut Data<N>,
    s: &ProtectedSphere,
    q: &JointVec<N>,
    qd: &JointVec<N>,
) -> (Vector3<f64>, Vector3<f64>) {
    forward_kinematics_velocity(m, d, q, qd);
    let f = m.frame(&s.link).unwrap();
    let pk = point_kinematics(m, d, &f, &Vector3::from(s.offset));
    (pk.position, pk.velocity.fixed_rows::<3>(0).into_owned())
}

/// An obstacle of `shape` (0 plane, 1 sphere, 2 capsule, 3 box) whose surface is `gap` (m)
/// from the sphere's surface in the direction `dir` (unit) from its centre `p`.
fn obstacle_ahead(
    shape: usize,
    p: &Vector3<f64>,
    dir: &Vector3<f64>,
    gap: f64,
    r: f64,
) -> Obstacle {
    let surface = p + dir * (r + gap);
    let arr = |v: Vector3<f64>| -> [f64; 3] { v.into() };
    // A vector perpendicular to dir, for the capsule's axis.
    let side = dir
        .cross(&Vector3::z())
        .try_normalize(1e-6)
        .unwrap_or(Vector3::x());
    match shape {
        0 => Obstacle::Plane(Plane {
            point: arr(surface),
            normal: arr(-dir),
        }),
        1 => Obstacle::Sphere(Sphere {
            center: arr(surface + dir * 0.06),
            safety_distance: 0.06,
        }),
        2 => Obstacle::Capsule(Capsule {
            a: arr(surface + dir * 0.04 - side * 0.2),
            b: arr(surface + dir * 0.04 + side * 0.2),
            radius: 0.04,
        }),
        _ => {
            // An axis-aligned box whose face meets dir's dominant axis (the gap is then to that
            // face or, off-axis, a little more).
            let k = dir.iamax();
            let mut axis = Vector3::zeros();
            axis[k] = dir[k].signum();
            Obstacle::Cuboid(Cuboid {
                center: arr(p + axis * (r + gap + 0.1)),
                half_extents: [0.1, 0.1, 0.1],
                rotation: [0.0, 0.0, 0.0],
            })
        }
    }
}

/// `ḣ` of each protected sphere's barrier under the step's command, by a Richardson-extrapolated
/// central difference of `h` (31) along RK4 trajectories of the model's forward dynamics, against
/// the row: `ḣ ≥ −γ h^Z` always (the row holds) and `ḣ = −γ h^Z` where the QP made it active.
fn check_rows<const N: usize>(m: Model<N>, q_start: JointVec<N>, seed: u64) -> (usize, usize) {
    let mut g = Gen(seed);
    let mut d = Data::new(&m);
    let spheres = [elbow(), wrist()];
    let settings = Settings::default();
    let (gamma, z, a_br) = (settings.gamma, settings.z, settings.a_br);
    let (mut checked, mut active) = (0, 0);
    for trial in 0..120 {
        let q = q_start + JointVec::<N>::from_fn(|_, _| 0.3 * g.next());
        let qd = JointVec::<N>::from_fn(|_, _| 0.6 * g.next());
        let which = trial % 2;
        let s = &spheres[which];
        let (p, v) = sphere_state(&m, &mut d, s, &q, &qd);
        if v.norm() < 0.05 {
            continue;
        }
        // The obstacle ahead of the sphere's motion, at the braking distance of its speed
        // (h ≈ 0⁺): the nominal command alone would let the sphere in, so the row is tight.
        let dir = v.normalize();
        let gap = 1.05 * v.norm_squared() / (2.0 * a_br) + 0.002;
        let o = obstacle_ahead(trial / 2 % 4, &p, &dir, gap, s.radius);
        let mut ctrl = Controller::new(m.clone(), settings.clone(), &[o])
            .unwrap()
            .protect(std::slice::from_ref(s))
            .unwrap();
        let cmd = ctrl.step(&StepInput {
            time: 0.0,
            q,
            qd,
            external: ExternalEstimate::JointTorque(JointVec::<N>::zeros()),
            reference: hold(&m, &q),
        });
        let r = &cmd.record;
        if matches!(r.status, StepStatus::Fault(_))
            || r.flags.contains(StepFlag::QpInfeasible)
            || r.flags.contains(StepFlag::TorqueClamped)
        {
            continue;
        }
        // h of the protected sphere (`tool = false`) or of the tool point (radius 0).
        let h_at = |q: &JointVec<N>, qd: &JointVec<N>, d: &mut Data<N>, tool: bool| {
            if tool {
                let (p, v) = tool_state(&m, d, q, qd);
                shape_values(&o, 0.0, a_br, &p, &v).0
            } else {
                let (p, v) = sphere_state(&m, d, s, q, qd);
                shape_values(&o, s.radius, a_br, &p, &v).0
            }
        };
        let (h0, h_tool) = (h_at(&q, &qd, &mut d, false), h_at(&q, &qd, &mut d, true));
        if h0 <= 0.0 || h_tool <= 0.0 {
            continue;
        }
        // δ = 1e-4 s and δ/2, RK4 with 10 sub-steps (local error O(δ⁵)), Richardson: truncation
        // O(δ⁴ h⁽⁵⁾), rounding ε|h|/δ ≈ 1e-11 m/s². The box's and capsule's h are only C¹
        // across region borders, which a 0.1 ms trajectory of a point on a face does not reach.
        let central = |delta: f64, d: &mut Data<N>, tool: bool| {
            let (mut qa, mut va) = (q, qd);
            rk4(&m, d, &mut qa, &mut va, &cmd.tau, delta, 10);
            let (mut qb, mut vb) = (q, qd);
            rk4(&m, d, &mut qb, &mut vb, &cmd.tau, -delta, 10);
            (h_at(&qa, &va, d, tool) - h_at(&qb, &vb, d, tool)) / (2.0 * delta)
        };
        let mut hdot_of = |tool: bool| {
            let (f1, f2) = (central(1e-4, &mut d, tool), central(5e-5, &mut d, tool));
            (4.0 * f2 - f1) / 3.0
        };
        let (hdot, hdot_tool) = (hdot_of(false), hdot_of(true));
        let bound = -gamma * h0.powi(z as i32);
        let bound_tool = -gamma * h_tool.powi(z as i32);
        // 1e-6 relative to max(1, |ḣ|): the extrapolation's residual at these speeds (the
        // 6-DoF tool's ḣ matches to 1e-7 in barrier_derivative.rs; the wrist's h has the
        // larger curvature terms of a body far from the base).
        let tol = 1e-6 * hdot.abs().max(1.0);
        assert!(
            hdot >= bound - tol,
            "N={N} trial {trial} ({}) shape {}: ḣ {hdot} < −γh^Z {bound}",
            s.link,
            trial / 2 % 4
        );
        let tol_tool = 1e-6 * hdot_tool.abs().max(1.0);
        assert!(
            hdot_tool >= bound_tool - tol_tool,
            "N={N} trial {trial}: the tool's row"
        );
        checked += 1;
        // The record says that one of the obstacle's rows is active; the sphere's is when the
        // tool's ḣ is not at its bound.
        if r.row_active[0] && (hdot_tool - bound_tool).abs() >= tol_tool {
            active += 1;
            assert!(
                (hdot - bound).abs() < tol,
                "N={N} trial {trial} ({}) shape {}: active row, ḣ {hdot} ≠ −γh^Z {bound}",
                s.link,
                trial / 2 % 4
            );
        }
    }
    (checked, active)
}

#[test]
fn a_protected_spheres_row_predicts_its_true_hdot_on_six_joints() {
    let (checked, active) = check_rows(model(), q0(), 11);
    println!("6 joints: {checked} steps checked, {active} with the row active");
    assert!(
        checked >= 60 && active >= 30,
        "{checked} checked, {active} active"
    );
}

#[test]
fn a_protected_spheres_row_predicts_its_true_hdot_on_seven_joints() {
    let (checked, active) = check_rows(model7(), q0_7(), 12);
    println!("7 joints: {checked} steps checked, {active} with the row active");
    assert!(
        checked >= 60 && active >= 30,
        "{checked} checked, {active} active"
    );
}

/// One closed loop on the RK4 plant: the operator's constant `push` (N) on the tool, the
/// reference held at the start. Returns, per step, the elbow sphere's centre (from the plant's
/// own state, not from the record) and the tool's position, and checks every record with
/// `check`.
fn run_loop<const N: usize>(
    ctrl: &mut Controller<N>,
    q_start: JointVec<N>,
    push: Vector3<f64>,
    mut check: impl FnMut(usize, &StepRecord),
) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let m = ctrl.model().clone();
    let start = hold(&m, &q_start);
    let (mut d, mut dd) = (Data::new(&m), Data::new(&m));
    let (mut q, mut qd) = (q_start, JointVec::<N>::zeros());
    let mut out = Vec::new();
    for k in 0..3000 {
        let t = k as f64 * 1e-3;
        let tau_ext = operator_torque(&m, &mut dd, &q, &qd, |_, _| push);
        let cmd = ctrl.step(&StepInput {
            time: t,
            q,
            qd,
            external: ExternalEstimate::JointTorque(tau_ext),
            reference: start,
        });
        check(k, &cmd.record);
        let (p, _) = sphere_state(&m, &mut d, &elbow(), &q, &qd);
        let (rho, _) = tool_state(&m, &mut d, &q, &qd);
        out.push((p, rho));
        rk4(&m, &mut dd, &mut q, &mut qd, &(cmd.tau + tau_ext), 1e-3, 4);
    }
    out
}

/// The operator pushes the tool for 3 s (`push`, N) and the elbow moves with it (on seven
/// joints the null-space posture also swings it: `settings`). A wall is placed across the
/// elbow's path, where the unprotected elbow sphere crosses it by centimetres while the tool
/// stays 2 cm clear. Protected, the elbow's clearance, recomputed from the plant's state, never
/// goes below 0 (within the 1 ms sampling: 0.1 mm), its row is active, and no step faults.
fn elbow_against_a_wall<const N: usize>(
    m: Model<N>,
    q_start: JointVec<N>,
    settings: Settings,
    push: Vector3<f64>,
) {
    let s = elbow();
    let mut free = Controller::new(m.clone(), settings.clone(), &[]).unwrap();
    let path = run_loop(&mut free, q_start, push, |_, _| {});
    // The wall's normal: the elbow's largest displacement from its start.
    let p0 = path[0].0;
    let far = path
        .iter()
        .map(|(p, _)| p - p0)
        .max_by(|a, b| a.norm().total_cmp(&b.norm()))
        .unwrap();
    let e = far.normalize();
    let surface = |p: &Vector3<f64>| e.dot(p) + s.radius;
    let reach = path
        .iter()
        .map(|(p, _)| surface(p))
        .fold(f64::MIN, f64::max);
    let tool = path.iter().map(|(_, r)| e.dot(r)).fold(f64::MIN, f64::max);
    let wall = surface(&p0) + 0.5 * (reach - surface(&p0));
    assert!(
        reach - wall > 0.02 && tool < wall - 0.02,
        "N={N}: the setup does not test the elbow (elbow reaches {reach:.4}, tool {tool:.4}, wall {wall:.4} along {e:?})"
    );
    let plane = Obstacle::Plane(Plane {
        point: (e * wall).into(),
        normal: (-e).into(),
    });
    let mut ctrl = Controller::new(m.clone(), settings, &[plane])
        .unwrap()
        .protect(std::slice::from_ref(&s))
        .unwrap();
    let (mut active, mut named) = (0, 0);
    let path = run_loop(&mut ctrl, q_start, push, |k, r| {
        assert!(
            !matches!(r.status, StepStatus::Fault(_)),
            "N={N}: fault at step {k}"
        );
        active += r.row_active[0] as usize;
        named += (r.closest_point[0] == 1) as usize;
    });
    let worst = path
        .iter()
        .map(|(p, _)| wall - surface(p))
        .fold(f64::MAX, f64::min);
    println!(
        "N={N}: unprotected the elbow passes the wall by {:.1} mm; protected its clearance is ≥ {:.3} mm, the row active in {active} steps",
        (reach - wall) * 1e3,
        worst * 1e3
    );
    assert!(
        worst > -1e-4,
        "N={N}: the elbow entered the wall by {:.3} mm",
        -worst * 1e3
    );
    assert!(
        active > 100,
        "N={N}: the elbow's row was active in only {active} steps"
    );
    assert!(
        named > 1000,
        "N={N}: the record names the elbow in only {named} steps"
    );
}

#[test]
fn a_protected_elbow_stays_out_of_a_wall_on_six_joints() {
    elbow_against_a_wall(
        model(),
        q0(),
        Settings::default(),
        Vector3::new(0.0, 25.0, -15.0),
    );
}

#[test]
fn a_protected_elbow_stays_out_of_a_wall_on_seven_joints() {
    // The posture of joint 3 1 rad away and no push: the null-space impedance swings the elbow
    // while the tool holds.
    let mut posture = q0_7();
    posture[2] += 1.0;
    let settings = Settings {
        nullspace: NullspaceSettings {
            posture: Some(posture.iter().copied().collect()),
            ..NullspaceSettings::default()
        },
        ..Settings::default()
    };
    elbow_against_a_wall(model7(), q0_7(), settings, Vector3::zeros());
}

#[test]
fn bad_protected_spheres_are_refused_naming_the_field() {
    let egg = egg([-0.1, 0.2, 0.05]);
    let new = || Controller::new(model(), Settings::default(), &[egg]).unwrap();
    let err = |s: ProtectedSphere| new().protect(&[elbow(), s]).unwrap_err().to_string();
    let e = err(ProtectedSphere {
        link: "panda_link99".into(),
        ..elbow()
    });
    assert!(
        e.contains("robot.protect[1].link") && e.contains("panda_link99"),
        "{e}"
    );
    let e = err(ProtectedSphere {
        radius: -0.01,
        ..elbow()
    });
    assert!(e.contains("robot.protect[1].radius = -0.01"), "{e}");
    let e = err(ProtectedSphere {
        offset: [0.0, f64::NAN, 0.0],
        ..elbow()
    });
    assert!(e.contains("robot.protect[1].offset"), "{e}");
    let many = vec![elbow(); MAX_PROTECTED + 1];
    assert!(new().protect(&many).is_err());
    let paper = Settings {
        form: DynamicsForm::Paper,
        ..Settings::default()
    };
    let e = Controller::new(model(), paper, &[egg])
        .unwrap()
        .protect(&[elbow()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("exact"), "{e}");
    // No sphere is the tool alone: the same records as an unprotected controller.
    let mut a = new().protect(&[]).unwrap();
    let mut b = new();
    let input = StepInput {
        time: 0.0,
        q: q0(),
        qd: JointVec::<6>::from_fn(|i, _| 0.05 * i as f64),
        external: ExternalEstimate::JointTorque(JointVec::<6>::zeros()),
        reference: hold_start(),
    };
    assert_eq!(a.step(&input).tau, b.step(&input).tau);
}

/// The 7-DoF arm with 4 obstacles (plane, sphere, capsule, box) × 4 bodies (the tool and three
/// protected spheres) and the limit rows: a step allocates nothing.
#[test]
fn a_step_with_four_obstacles_and_four_bodies_allocates_nothing() {
    let m = model7();
    let start = hold(&m, &q0_7());
    let p = start.position;
    let obstacles = [
        Obstacle::Plane(Plane {
            point: [0.0, 0.0, 0.05],
            normal: [0.0, 0.0, 1.0],
        }),
        Obstacle::Sphere(Sphere {
            center: (p + Vector3::new(-0.1, 0.2, 0.05)).into(),
            safety_distance: 0.05,
        }),
        Obstacle::Capsule(Capsule {
            a: [0.5, -0.4, 0.0],
            b: [0.5, -0.4, 1.0],
            radius: 0.05,
        }),
        Obstacle::Cuboid(Cuboid {
            center: [0.3, 0.5, 0.3],
            half_extents: [0.1, 0.1, 0.1],
            rotation: [0.0, 0.0, 0.4],
        }),
    ];
    let mut ctrl = Controller::new(m.clone(), Settings::default(), &obstacles)
        .unwrap()
        .protect(&[
            elbow(),
            wrist(),
            ProtectedSphere {
                name: None,
                link: "panda_hand".into(),
                offset: [0.0, -0.002, 0.025],
                radius: 0.108,
            },
        ])
        .unwrap();
    assert_eq!(ctrl.protected_points(), 4);
    let mut input = StepInput {
        time: 0.0,
        q: q0_7(),
        qd: JointVec::<7>::zeros(),
        external: ExternalEstimate::JointTorque(JointVec::<7>::zeros()),
        reference: start,
    };
    ctrl.step(&input);
    let mut rows = 0;
    let allocations = measure(|| {
        for k in 1..200 {
            input.time = k as f64 * 1e-3;
            input.qd = JointVec::<7>::from_fn(|i, _| 0.2 * ((k + i) as f64 * 0.1).sin());
            let c = ctrl.step(&input);
            rows = rows.max(c.record.qp.rows);
        }
    });
    assert_eq!(allocations.count_total, 0);
    // 16 barrier rows at least (the limit rows come on top).
    assert!(rows >= 16, "only {rows} QP rows");
}
