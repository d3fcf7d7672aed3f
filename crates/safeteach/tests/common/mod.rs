//! Shared fixtures of the controller tests: the paper's 6-DoF Panda at the paper's start pose,
//! an egg near the tool, a small RK4 plant on the model's own forward dynamics.
#![allow(dead_code)]

use nalgebra::{UnitQuaternion, Vector3};
use safeteach::*;
use safeteach_dynamics::*;

/// The paper's arm, loaded once per test binary (parsing the URDF takes milliseconds).
pub fn model() -> Model<6> {
    static MODEL: std::sync::OnceLock<Model<6>> = std::sync::OnceLock::new();
    MODEL
        .get_or_init(|| panda::panda6().expect("panda6"))
        .clone()
}

pub fn q0() -> JointVec<6> {
    use std::f64::consts::PI;
    JointVec::<6>::new(0.0, -PI / 4.0, 0.0, -3.0 * PI / 4.0, 0.0, PI / 2.0)
}

/// Tool pose at `q`.
pub fn tool_pose(m: &Model<6>, q: &JointVec<6>) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let mut d = Data::new(m);
    forward_kinematics(m, &mut d, q);
    (
        d.o_t_ee.translation.vector,
        UnitQuaternion::from_rotation_matrix(&d.o_t_ee.rotation),
    )
}

/// An egg `offset` from the start tool position, D_s = 0.05 m.
pub fn egg(offset: [f64; 3]) -> Obstacle {
    let (p, _) = tool_pose(&model(), &q0());
    Obstacle::Sphere(Sphere {
        center: (p + Vector3::from(offset)).into(),
        safety_distance: 0.05,
    })
}

/// Reference at the start pose.
pub fn hold_start() -> Reference {
    let (p, r) = tool_pose(&model(), &q0());
    Reference {
        position: p,
        orientation: r,
        twist: Vec6::zeros(),
    }
}

/// Advances `(q, q̇)` by `dt` under constant `tau` with RK4 on the model's forward dynamics
/// (`substeps` sub-steps).
pub fn rk4<const N: usize>(
    m: &Model<N>,
    d: &mut Data<N>,
    q: &mut JointVec<N>,
    qd: &mut JointVec<N>,
    tau: &JointVec<N>,
    dt: f64,
    substeps: usize,
) {
    let h = dt / substeps as f64;
    for _ in 0..substeps {
        let (q0, v0) = (*q, *qd);
        let mut f =
            |q: &JointVec<N>, v: &JointVec<N>| forward_dynamics(m, d, q, v, tau).expect("ABA");
        let a1 = f(&q0, &v0);
        let a2 = f(&(q0 + v0 * (h / 2.0)), &(v0 + a1 * (h / 2.0)));
        let v2 = v0 + a1 * (h / 2.0);
        let v3 = v0 + a2 * (h / 2.0);
        let a3 = f(&(q0 + v2 * (h / 2.0)), &v3);
        let v4 = v0 + a3 * h;
        let a4 = f(&(q0 + v3 * h), &v4);
        *q = q0 + (v0 + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
        *qd = v0 + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
    }
}

/// Whether a symmetric matrix is positive definite, by nalgebra's Cholesky factorisation (a
/// route independent of the controller's own test).
pub fn positive_definite(m: &Mat6) -> bool {
    m.cholesky().is_some()
}

/// A closed loop on the RK4 plant [`rk4`] (the controller's own model, a perfect torque sensor)
/// from `q_start` at rest, `steps` control periods of the controller's `dt`: `push(t, ρ, v)` is the operator's force on the tool (N); `check` sees every
/// command, and the plant state it was computed from; `glitch` may alter step `k`'s input.
/// Returns the final plant state.
#[allow(clippy::too_many_arguments)]
pub fn closed_loop<const N: usize>(
    ctrl: &mut Controller<N>,
    q_start: JointVec<N>,
    steps: usize,
    mut reference: impl FnMut(f64) -> Reference,
    mut push: impl FnMut(f64, &Vector3<f64>, &Vector3<f64>) -> Vector3<f64>,
    mut glitch: impl FnMut(usize, &mut StepInput<N>),
    mut check: impl FnMut(usize, &Command<N>, &Controller<N>),
) -> (JointVec<N>, JointVec<N>) {
    let m = ctrl.model().clone();
    let mut d = Data::new(&m);
    let (mut q, mut qd) = (q_start, JointVec::<N>::zeros());
    let dt = ctrl.settings().dt;
    for k in 0..steps {
        let t = k as f64 * dt;
        let tau_ext = operator_torque(&m, &mut d, &q, &qd, |rho, v| push(t, rho, v));
        let mut input = StepInput {
            time: t,
            q,
            qd,
            external: ExternalEstimate::JointTorque(tau_ext),
            reference: reference(t),
        };
        glitch(k, &mut input);
        let cmd = ctrl.step(&input);
        check(k, &cmd, ctrl);
        rk4(&m, &mut d, &mut q, &mut qd, &(cmd.tau + tau_ext), dt, 4);
        assert!(
            q.iter().chain(qd.iter()).all(|x| x.is_finite()),
            "plant diverged at t = {t}"
        );
    }
    (q, qd)
}

/// Tool position and linear velocity at `(q, q̇)` (m, m/s).
pub fn tool_state<const N: usize>(
    m: &Model<N>,
    d: &mut Data<N>,
    q: &JointVec<N>,
    qd: &JointVec<N>,
) -> (Vector3<f64>, Vector3<f64>) {
    forward_kinematics_velocity(m, d, q, qd);
    (
        d.o_t_ee.translation.vector,
        d.tool_velocity.fixed_rows::<3>(0).into_owned(),
    )
}

/// The joint torque `Jᵀ [f; 0]` of an operator's force `f = push(ρ, v)` (N) on the tool of the
/// arm at `(q, q̇)`, `ρ` and `v` the tool's position and linear velocity.
pub fn operator_torque<const N: usize>(
    m: &Model<N>,
    d: &mut Data<N>,
    q: &JointVec<N>,
    qd: &JointVec<N>,
    push: impl FnOnce(&Vector3<f64>, &Vector3<f64>) -> Vector3<f64>,
) -> JointVec<N> {
    let (rho, v) = tool_state(m, d, q, qd);
    tool_jacobian(m, d);
    let f = push(&rho, &v);
    d.jacobian.tr_mul(&Vec6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0))
}

/// The centre of a sphere (m); these tests only build spheres.
pub fn center(o: &Obstacle) -> Vector3<f64> {
    match o {
        Obstacle::Sphere(s) => Vector3::from(s.center),
        other => panic!("a test helper for spheres, given {other:?}"),
    }
}

/// A tiny deterministic generator for test inputs (SplitMix64 → uniform in [-1, 1)).
pub struct Gen(pub u64);
impl Gen {
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    pub fn vec6(&mut self, scale: f64) -> Vec6 {
        Vec6::from_fn(|_, _| self.next() * scale)
    }
}

/// The step with every limit row of the default settings at work (the `step/panda6/all_limits`
/// benchmarks and the allocation test): panda6, exact form, one egg 2 cm beyond the safety
/// distance from the tool with a 60 N push toward it (the obstacle row active), joint 4
/// 0.05 rad below its upper limit moving toward it at 0.5 rad/s (its position row active), and
/// a previous command, so that the rows of every joint are effort ∩ torque rate. Returns the
/// controller after that first step and two inputs: `steady`, the same state again (the rate
/// rows present, not binding), and `jump`, the push grown by 20 N within the step, which the
/// rate limit cannot follow (the rate rows binding).
pub fn all_limits_case() -> (Controller<6>, StepInput<6>, StepInput<6>) {
    let m = model();
    let mut q = q0();
    q[3] = m.limits().upper[3] - 0.05;
    let (p, r) = tool_pose(&m, &q);
    let egg = Obstacle::Sphere(Sphere {
        center: (p + Vector3::new(0.0, 0.07, 0.0)).into(),
        safety_distance: 0.05,
    });
    let mut ctrl = Controller::new(m, Settings::default(), &[egg]).expect("controller");
    let steady = StepInput {
        time: 0.0,
        q,
        qd: JointVec::<6>::new(0.1, -0.2, 0.15, 0.5, -0.1, 0.2),
        external: ExternalEstimate::Wrench(Vec6::new(0.0, 60.0, 0.0, 0.0, 0.0, 0.0)),
        reference: Reference {
            position: p,
            orientation: r,
            twist: Vec6::zeros(),
        },
    };
    let jump = StepInput {
        external: ExternalEstimate::Wrench(Vec6::new(0.0, 80.0, 0.0, 0.0, 0.0, 0.0)),
        ..steady
    };
    ctrl.step(&steady);
    (ctrl, steady, jump)
}

/// The Panda with all seven joints and the reflected rotor inertia of its joints, 0.1 kg m²
/// each (MuJoCo Menagerie's Panda carries the same armature). Without it the URDF's links
/// alone give joint 7 0.003 kg m², and the paper's rotational damping 2√10 N m s/rad acting
/// on it through the tool's z axis exceeds the 1 ms explicit-damping bound `D dt < 2 I`: the
/// arm at rest oscillates with a period of two steps (`docs/math.md`, "Seven joints").
pub fn model7() -> Model<7> {
    static MODEL: std::sync::OnceLock<Model<7>> = std::sync::OnceLock::new();
    MODEL
        .get_or_init(|| {
            panda::panda7()
                .expect("panda7")
                .with_armature(JointVec::<7>::repeat(0.1))
                .expect("armature")
        })
        .clone()
}

/// The paper's start pose with joint 7 at the angle the 6-DoF model locks it at (−π/2): the
/// tool starts where the paper's does.
pub fn q0_7() -> JointVec<7> {
    let q = q0();
    JointVec::<7>::from_fn(|i, _| {
        if i < 6 {
            q[i]
        } else {
            -std::f64::consts::FRAC_PI_2
        }
    })
}

/// A reference that holds the tool pose of `q`.
pub fn hold<const N: usize>(m: &Model<N>, q: &JointVec<N>) -> Reference {
    let mut d = Data::new(m);
    forward_kinematics(m, &mut d, q);
    Reference {
        position: d.o_t_ee.translation.vector,
        orientation: nalgebra::UnitQuaternion::from_rotation_matrix(&d.o_t_ee.rotation),
        twist: Vec6::zeros(),
    }
}

/// The elbow, wrist and hand spheres of the recommended Panda set
/// (`scenarios/protect/panda.toml`), as the benchmark's four-by-four case protects them.
pub fn elbow_wrist_hand() -> [ProtectedSphere; 3] {
    let s = |name: &str, link: &str, offset: [f64; 3], radius: f64| ProtectedSphere {
        name: Some(name.into()),
        link: link.into(),
        offset,
        radius,
    };
    [
        s("elbow", "panda_link4", [-0.045, 0.047, 0.030], 0.129),
        s("wrist", "panda_link7", [0.0, 0.0, 0.001], 0.139),
        s("hand", "panda_hand", [0.0, -0.002, 0.025], 0.108),
    ]
}

/// The four shapes of the benchmark's `four_shapes` and `four_by_four` cases around the tool
/// position `p`: a sphere 7 cm along +y (`D_s` = 5 cm, the one a push toward +y reaches), a
/// table 15 cm below, a pole 15 cm along −y and a box 20 cm along +x, turned by 0.3 rad.
pub fn four_shapes(p: &Vector3<f64>) -> [Obstacle; 4] {
    [
        Obstacle::Sphere(Sphere {
            center: (p + Vector3::new(0.0, 0.07, 0.0)).into(),
            safety_distance: 0.05,
        }),
        Obstacle::Plane(Plane {
            point: (p - Vector3::new(0.0, 0.0, 0.15)).into(),
            normal: [0.0, 0.0, 1.0],
        }),
        Obstacle::Capsule(Capsule {
            a: (p + Vector3::new(0.0, -0.15, -0.2)).into(),
            b: (p + Vector3::new(0.0, -0.15, 0.2)).into(),
            radius: 0.03,
        }),
        Obstacle::Cuboid(Cuboid {
            center: (p + Vector3::new(0.2, 0.0, 0.0)).into(),
            half_extents: [0.05, 0.1, 0.1],
            rotation: [0.0, 0.0, 0.3],
        }),
    ]
}
