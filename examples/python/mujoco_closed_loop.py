"""The paper's egg experiment with safeteach's controller on MuJoCo's plant.

The plant is the Panda compiled by MuJoCo from the project's URDF (models/panda/panda.urdf):
joint 7 held at -pi/2 (turned into a fixed joint, as safeteach's panda6 locks it), no contact
geometry (the URDF is mesh-free), no joint damping, armature or friction (the URDF has none).
MuJoCo's compiler only accepts physical per-link inertias, and the URDF carries Franka's
identified base-parameter set (some principal moments are negative, models/panda/README.md), so
the model is compiled with placeholder inertias and the URDF's masses, centres of mass and
inertias are then written into the compiled model (``panda6_mujoco``); MuJoCo's M(q), G(q) and
C(q, dq) dq then agree with safeteach's to ~1e-14 (tests/python/test_mujoco.py checks it).

The operator is a force at the tool centre point, as in safeteach-sim's egg scenario
(crates/safeteach-sim/src/operator.rs): a spring-damper toward the egg's centre with a force
limit, faded in and out; its joint torque J^T F (MuJoCo's Jacobian) is applied to the plant and
given to the controller as the external-torque estimate (exact sensing, as in egg.toml). The
controller's torque and the operator's are held over the control period (zero-order hold).

Run from the repository root (after ``pip install .`` and ``pip install mujoco matplotlib``):

    python examples/python/mujoco_closed_loop.py --out out/mujoco

It prints the closed-loop margins of MuJoCo's run and of ``safeteach.simulate`` of the same
scenario, and writes the quantities of the paper's Figs. 2-4 as PNG files into ``--out``.
"""

from __future__ import annotations

import argparse
import math
import sys
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

import safeteach

REPO = Path(__file__).resolve().parents[2]
URDF = REPO / "models" / "panda" / "panda.urdf"
EGG = REPO / "scenarios" / "egg.toml"
LOCKED_JOINT = "panda_joint7"
LOCKED_VALUE = -math.pi / 2
TCP = "panda_hand_tcp"


# --- rotations -------------------------------------------------------------------------------


def rpy_matrix(rpy) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_rpy(m: np.ndarray) -> tuple[float, float, float]:
    """The inverse of ``rpy_matrix`` (pitch in [-pi/2, pi/2])."""
    return (
        float(np.arctan2(m[2, 1], m[2, 2])),
        float(np.arcsin(np.clip(-m[2, 0], -1.0, 1.0))),
        float(np.arctan2(m[1, 0], m[0, 0])),
    )


def axis_angle_matrix(v) -> np.ndarray:
    """exp([v]x): the rotation by |v| about v (Rodrigues)."""
    v = np.asarray(v, dtype=float)
    t = np.linalg.norm(v)
    if t < 1e-300:
        return np.eye(3)
    k = v / t
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(t) * kx + (1 - np.cos(t)) * kx @ kx


def matrix_axis_angle(m: np.ndarray) -> np.ndarray:
    """log(R) as a rotation vector (angles below pi, as nalgebra's ``scaled_axis``)."""
    c = np.clip((np.trace(m) - 1) / 2, -1.0, 1.0)
    t = np.arccos(c)
    w = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    if t < 1e-12:
        return w / 2
    return w * t / (2 * np.sin(t))


# --- the plant -------------------------------------------------------------------------------


def _inertial(inertial: ET.Element) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and rotational inertia about it, in the link frame."""
    o = inertial.find("origin")
    com = np.array([float(x) for x in o.get("xyz", "0 0 0").split()]) if o is not None else np.zeros(3)
    rot = rpy_matrix([float(x) for x in o.get("rpy", "0 0 0").split()]) if o is not None else np.eye(3)
    a = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
    i = np.array(
        [
            [a["ixx"], a["ixy"], a["ixz"]],
            [a["ixy"], a["iyy"], a["iyz"]],
            [a["ixz"], a["iyz"], a["izz"]],
        ]
    )
    return float(inertial.find("mass").get("value")), com, rot @ i @ rot.T


def panda6_mujoco(urdf: Path = URDF) -> mujoco.MjModel:
    """MuJoCo's model of the paper's arm, compiled from the project's URDF.

    panda_joint7 becomes a fixed joint whose origin carries the rotation by -pi/2 about its
    axis (what safeteach's ``Chain::lock`` does); the links' inertials are those of the URDF
    (see the module's docstring).
    """
    root = ET.fromstring(urdf.read_text())
    joint = next(j for j in root.findall("joint") if j.get("name") == LOCKED_JOINT)
    axis = np.array([float(x) for x in joint.find("axis").get("xyz").split()])
    origin = joint.find("origin")
    turned = rpy_matrix([float(x) for x in origin.get("rpy").split()]) @ axis_angle_matrix(
        axis * LOCKED_VALUE
    )
    origin.set("rpy", " ".join(repr(x) for x in matrix_rpy(turned)))
    joint.set("type", "fixed")
    for tag in ("axis", "limit"):
        for e in joint.findall(tag):
            joint.remove(e)
    inertials = {}
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is not None:
            inertials[link.get("name")] = _inertial(inertial)
            inertial.find("inertia").attrib.update(
                ixx="1e-3", iyy="1e-3", izz="1e-3", ixy="0", ixz="0", iyz="0"
            )
    ext = ET.SubElement(root, "mujoco")
    # Keep every link as a body (the TCP is one); drop visuals (there are none).
    ET.SubElement(ext, "compiler", fusestatic="false", discardvisual="true")
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    for name, (mass, com, inertia) in inertials.items():
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        w, q = np.linalg.eigh(inertia)  # principal moments (some negative) and axes
        if np.linalg.det(q) < 0:
            q[:, 0] *= -1
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, q.flatten())
        model.body_mass[b] = mass
        model.body_ipos[b] = com
        model.body_iquat[b] = quat
        model.body_inertia[b] = w
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


# --- the scenario ----------------------------------------------------------------------------


@dataclass
class Egg:
    """What the loop needs of scenarios/egg.toml."""

    duration: float
    q0: np.ndarray
    settings: dict
    center: np.ndarray
    radius: float
    start_p: np.ndarray
    start_r: np.ndarray
    waypoints: list  # (time, position, rotation matrix)
    hand: dict

    def reference(self, t: float):
        """Minimum-jerk segments, orientation along the same time scaling
        (crates/safeteach-sim/src/trajectory.rs): ((p, R), (v, w))."""
        w = self.waypoints
        zero = np.zeros(3)
        if t <= w[0][0] or len(w) == 1:
            return (w[0][1], w[0][2]), (zero, zero)
        if t >= w[-1][0]:
            return (w[-1][1], w[-1][2]), (zero, zero)
        i = max(k for k in range(len(w) - 1) if w[k][0] <= t)
        (ta, pa, ra), (tb, pb, rb) = w[i], w[i + 1]
        dur = tb - ta
        s = min(max((t - ta) / dur, 0.0), 1.0)
        pos = s**3 * (10 - 15 * s + 6 * s * s)
        vel = 30 * s * s * (1 - 2 * s + s * s) / dur
        aa = matrix_axis_angle(rb @ ra.T)
        return (pa + (pb - pa) * pos, axis_angle_matrix(aa * pos) @ ra), ((pb - pa) * vel, aa * vel)

    def hand_force(self, t: float, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The operator's hand (crates/safeteach-sim/src/operator.rs), target the egg's centre."""
        h = self.hand
        if t < h["grasp"] or t >= h["release"]:
            return np.zeros(3)
        e = 1.0
        if h["ramp"] > 0:
            a = min(max((t - h["grasp"]) / h["ramp"], 0.0), 1.0)
            b = min(max((h["release"] - t) / h["ramp"], 0.0), 1.0)
            s = min(a, b)
            e = s * s * (3 - 2 * s)
        f = (self.center - p) * h["stiffness"] - v * h["damping"]
        n = np.linalg.norm(f)
        if n > h["force_limit"]:
            f = f * (h["force_limit"] / n)
        return f * e


def load_egg(path: Path = EGG) -> Egg:
    """The egg scenario: the start pose from safeteach's model, the egg at its absolute position."""
    sc = tomllib.loads(path.read_text())
    robot = sc.get("robot", {})
    if robot.get("model", "panda6") != "panda6" or robot.get("lock") or sc.get("plant") or sc.get("sensors"):
        raise ValueError(f"{path}: this example runs the panda6 arm with an exact plant and sensors")
    (obstacle,) = sc["obstacles"]
    if obstacle["shape"] != "sphere":
        raise ValueError(f"{path}: this example draws one sphere")
    hand = sc["operator"]["hand"]
    target = hand.get("target", {"obstacle": 0})
    if target != {"obstacle": 0}:
        raise ValueError(f"{path}: the hand must pull toward the obstacle's centre")
    q0 = np.array(robot["q0"], dtype=float)
    p0, r0 = safeteach.Model.builtin("panda6").pose(q0)
    center = np.asarray(obstacle["center"], float) if "center" in obstacle else p0 + obstacle["center_from_start"]
    waypoints = [(0.0, p0, r0)] if sc["trajectory"]["waypoints"][0]["time"] > 0 else []
    for w in sc["trajectory"]["waypoints"]:
        waypoints.append(
            (
                float(w["time"]),
                p0 + np.asarray(w.get("offset", [0, 0, 0]), float),
                axis_angle_matrix(w.get("rotation", [0, 0, 0])) @ r0,
            )
        )
    return Egg(
        duration=float(sc.get("duration", 6.0)),
        q0=q0,
        settings=sc.get("controller", {}),
        center=center,
        radius=float(obstacle.get("radius", obstacle.get("safety_distance"))),
        start_p=p0,
        start_r=r0,
        waypoints=waypoints,
        hand=hand,
    )


# --- the loop --------------------------------------------------------------------------------


@dataclass
class Run:
    """One closed-loop run, one row per control period (the state before the step)."""

    t: list = field(default_factory=list)
    p: list = field(default_factory=list)
    margin: list = field(default_factory=list)
    h: list = field(default_factory=list)
    force: list = field(default_factory=list)
    k: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    status: list = field(default_factory=list)
    tank: list = field(default_factory=list)

    def arrays(self) -> "Run":
        return Run(**{k: np.asarray(v) for k, v in self.__dict__.items()})


INTEGRATORS = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "rk4": mujoco.mjtIntegrator.mjINT_RK4}


def run(
    egg: Egg, integrator: str = "euler", substeps: int = 1, operator: bool = True, model=None, safety: bool = True
) -> Run:
    """The controller on MuJoCo's plant for the scenario's duration; MuJoCo integrates each
    control period in ``substeps`` steps with ``integrator``. ``safety=False`` gives the
    controller no obstacle (the nominal impedance; margins still measured to the egg)."""
    m = model if model is not None else panda6_mujoco()
    dt = float(egg.settings.get("dt", 1e-3))
    m.opt.timestep = dt / substeps
    m.opt.integrator = INTEGRATORS[integrator]
    d = mujoco.MjData(m)
    d.qpos[:] = egg.q0
    mujoco.mj_forward(m, d)
    tcp = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, TCP)
    ctrl = safeteach.Controller(
        safeteach.Model.builtin("panda6"),
        egg.settings,
        obstacles=[{"shape": "sphere", "center": egg.center.tolist(), "radius": egg.radius}] if safety else [],
    )
    jacp = np.zeros((3, m.nv))
    log = Run()
    for k in range(int(round(egg.duration / dt))):
        t = k * dt
        q, dq = d.qpos.copy(), d.qvel.copy()
        p = d.xpos[tcp].copy()
        mujoco.mj_jacBody(m, d, jacp, None, tcp)
        v = jacp @ dq
        f = egg.hand_force(t, p, v) if operator else np.zeros(3)
        tau_ext = jacp.T @ f
        ref, ref_vel = egg.reference(t)
        out = ctrl.step(t, q, dq, tau_ext, reference=ref, reference_velocity=ref_vel)
        log.t.append(t)
        log.p.append(p)
        log.margin.append(np.linalg.norm(p - egg.center) - egg.radius)
        log.h.append(out["h"][0] if safety else np.nan)
        log.force.append(f)
        log.k.append(np.diag(out["k"])[:3])
        log.tau.append(out["tau"])
        log.status.append(out["status"])
        log.tank.append(out["tank_energy"])
        d.qfrc_applied[:] = out["tau"] + tau_ext
        for _ in range(substeps):
            mujoco.mj_step(m, d)
        if not np.all(np.isfinite(d.qpos)):
            raise RuntimeError(f"MuJoCo's state is not finite after t = {t} s")
    return log.arrays()


def plot(egg: Egg, guided: Run, unguided: Run, out: Path) -> list[Path]:
    """Figs. 2-4 of the paper from MuJoCo's runs: the path with the D_s sphere, h(t), the
    operator's force and the varied stiffness K'."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = []
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, (i, j, name) in zip(axes, [(0, 1, "x–y"), (1, 2, "y–z")]):
        ax.plot(guided.p[:, i], guided.p[:, j], label="ρ(t), guided")
        ax.plot(unguided.p[:, i], unguided.p[:, j], "--", label="ρ_un(t), unguided")
        ax.add_patch(plt.Circle((egg.center[i], egg.center[j]), egg.radius, color="tab:red", alpha=0.3, label="D_s sphere"))
        ax.set_aspect("equal")
        ax.set_xlabel("xyz"[i] + " (m)")
        ax.set_ylabel("xyz"[j] + " (m)")
        ax.set_title(f"Fig. 2: tool path ({name}), MuJoCo plant")
    axes[0].legend(loc="best", fontsize=8)
    files.append(out / "fig2_path.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(guided.t, guided.h, label="h (31), guided")
    ax.plot(unguided.t, unguided.h, "--", label="h, unguided")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("h (m/s)")
    ax.set_title("Fig. 3: barrier function, MuJoCo plant")
    ax.legend()
    files.append(out / "fig3_barrier.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.plot(guided.t, guided.force)
    a1.legend(["F_x", "F_y", "F_z"])
    a1.set_ylabel("operator force (N)")
    a1.set_title("Fig. 4: external force and varied stiffness, MuJoCo plant")
    a2.plot(guided.t, guided.k)
    a2.legend(["K'_xx", "K'_yy", "K'_zz"])
    a2.set_ylabel("K' (N/m)")
    a2.set_xlabel("t (s)")
    files.append(out / "fig4_force_stiffness.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    return files


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=EGG)
    ap.add_argument("--out", type=Path, default=REPO / "out" / "mujoco")
    ap.add_argument("--integrator", choices=sorted(INTEGRATORS), default="euler")
    ap.add_argument("--substeps", type=int, default=1)
    args = ap.parse_args(argv)
    egg = load_egg(args.scenario)
    model = panda6_mujoco()
    guided = run(egg, args.integrator, args.substeps, model=model)
    unguided = run(egg, args.integrator, args.substeps, operator=False, model=model)
    ours = safeteach.simulate(args.scenario)
    i = int(np.argmin(guided.margin))
    print(f"MuJoCo ({args.integrator}, {args.substeps} substep(s)): min margin {guided.margin[i] * 1e3:+.3f} mm at t = {guided.t[i]:.3f} s; unguided {unguided.margin.min() * 1e3:+.3f} mm")
    print(f"safeteach.simulate (RK4):           min margin {ours['min_margin_m'] * 1e3:+.3f} mm at t = {ours['min_margin_time_s']:.3f} s; unguided {ours['unguided']['min_margin_m'] * 1e3:+.3f} mm")
    for f in plot(egg, guided, unguided, args.out):
        print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
