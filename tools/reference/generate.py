"""Peer reference data for safeteach-dynamics, computed by Pinocchio from OUR URDF files.

How to rerun (from the repository root; `.venv` is git-ignored):

    python3 -m venv .venv && .venv/bin/pip install pin example-robot-data mujoco
    .venv/bin/python tools/reference/generate.py

It writes one JSON file per case into crates/safeteach-dynamics/tests/data/reference/:

    panda7.json     models/panda/panda.urdf, tool frame panda_hand_tcp, 7 DoF
    panda6.json     the same URDF with panda_joint7 locked at -pi/2 (pin.buildReducedModel), 6 DoF
    ur5.json        models/ur5/ur5.urdf, tool frame tool0, 6 DoF
    fr3.json        models/fr3/fr3.urdf (FR3 with the Franka Hand), tool frame hand_tcp, 7 DoF
    planar_2r.json  crates/safeteach-dynamics/tests/data/planar_2r.urdf, tool frame tool, 2 DoF

Every state is drawn from numpy.random.default_rng(seed) with the seed written in the file, so the
states are reproducible; the numbers can differ in the last bits between Pinocchio/numpy builds, and
`provenance.date_utc` changes on every run.

Before anything is written, the script checks (and fails loudly, exit status 1, if any check fails):
  * the URDF link inertias were merged by Pinocchio into the moving bodies as expected (fixed joints
    become frames; e.g. the Franka Hand's inertia ends up in panda_joint7's body);
  * the DoF order is the URDF chain order;
  * the tool pose agrees with an independent kinematic model (Franka's modified DH table, the UR5's
    standard DH table, the 2R closed form) and, for the Panda and the UR5, with the upstream URDFs
    shipped by example-robot-data (franka_description panda.urdf, ur_description ur5_robot.urdf);
  * for the 2R arm, M, C, G agree with the textbook closed form;
  * for every state: M symmetric (against M built column by column from RNEA) and positive definite;
    coriolis @ qd == coriolis_qd; Mdot (central difference of CRBA along qd) == C + C^T;
    jdot @ qd == jdot_qd; jdot == central difference of the Jacobian along qd;
    rnea(q, qd, aba(q, qd, tau)) == tau.
The largest residual of each check is written into the file under `checks`.
"""

from __future__ import annotations

import datetime
import hashlib
import importlib.metadata
import json
import math
import platform
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

REPO = Path(__file__).resolve().parents[2]
OUT_DIR = REPO / "crates" / "safeteach-dynamics" / "tests" / "data" / "reference"
GENERATOR = "tools/reference/generate.py"
GRAVITY = (0.0, 0.0, -9.81)

# Points on links (link, offset in the link frame, m) whose position, Jacobian and classical
# acceleration are written per state: links merged by fixed joints (link8, hand), the link of the
# joint panda6 locks (link7), the elbow and forearm, and the base (fixed: zero Jacobian).
ARM_POINTS = [
    ("link0", (0.1, -0.05, 0.2)),
    ("link3", (0.04, 0.03, -0.06)),
    ("link4", (-0.05, 0.1, 0.02)),
    ("link5", (0.0, 0.05, -0.15)),
    ("link7", (0.02, -0.01, 0.08)),
    ("link8", (0.0, 0.0, 0.0)),
    ("hand", (0.0, 0.03, 0.06)),
]
PANDA_POINTS = [("panda_" + link, offset) for link, offset in ARM_POINTS]

# Seeds of numpy.random.default_rng, one per case (also written into each file).
CASES = [
    dict(
        name="panda7",
        urdf="models/panda/panda.urdf",
        tool="panda_hand_tcp",
        locked={},
        seed=20260701,
        points=PANDA_POINTS,
    ),
    dict(
        name="panda6",
        urdf="models/panda/panda.urdf",
        tool="panda_hand_tcp",
        locked={"panda_joint7": -math.pi / 2},
        seed=20260702,
        points=PANDA_POINTS,
    ),
    dict(name="ur5", urdf="models/ur5/ur5.urdf", tool="tool0", locked={}, seed=20260703),
    dict(
        name="planar_2r",
        urdf="crates/safeteach-dynamics/tests/data/planar_2r.urdf",
        tool="tool",
        locked={},
        seed=20260704,
    ),
    dict(name="fr3", urdf="models/fr3/fr3.urdf", tool="hand_tcp", locked={}, seed=20260705, points=ARM_POINTS),
]

N_RANDOM = 40  # kind "random"
N_REST = 8  # kind "rest" (qd = 0)
N_SINGULAR = 10  # kind "near_singular" for the UR5 (12 for the Panda, 8 for the 2R)
NEAR = 1e-3  # "near" a limit / a singularity


class CheckFailed(RuntimeError):
    pass


def fail(msg: str) -> None:
    raise CheckFailed(msg)


# ----------------------------------------------------------------------------------------------
# URDF helpers (independent of Pinocchio)
# ----------------------------------------------------------------------------------------------


def parse_urdf(path: Path):
    root = ET.parse(path).getroot()
    joints = root.findall("joint")
    children = {j.find("child").get("link") for j in joints}
    links = [l.get("name") for l in root.findall("link")]
    roots = [l for l in links if l not in children]
    if len(roots) != 1:
        fail(f"{path}: expected one root link, found {roots}")
    by_parent: dict[str, list] = {}
    for j in joints:
        by_parent.setdefault(j.find("parent").get("link"), []).append(j)
    # depth-first chain order of the movable joints
    order = []
    stack = [roots[0]]
    while stack:
        link = stack.pop()
        for j in reversed(by_parent.get(link, [])):
            stack.append(j.find("child").get("link"))
        for j in by_parent.get(link, []):
            if j.get("type") != "fixed":
                order.append(j.get("name"))
    inertials = {}
    for l in root.findall("link"):
        ine = l.find("inertial")
        if ine is None:
            continue
        o = ine.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
        m = float(ine.find("mass").get("value"))
        t = ine.find("inertia")
        g = lambda k: float(t.get(k, "0"))  # noqa: E731
        inertia = np.array(
            [
                [g("ixx"), g("ixy"), g("ixz")],
                [g("ixy"), g("iyy"), g("iyz")],
                [g("ixz"), g("iyz"), g("izz")],
            ]
        )
        inertials[l.get("name")] = (m, np.array(xyz), np.array(rpy), inertia)
    return order, inertials


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x, y, z):
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def panda_fk(q7):
    """Franka's published modified (Craig) DH table + flange + hand (-pi/4 about z) + TCP (0.1034)."""
    a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
    d = [0.333, 0, 0.316, 0, 0.384, 0, 0]
    al = [0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2]
    t = np.eye(4)
    for i in range(7):
        t = t @ rot_x(al[i]) @ trans(a[i], 0, 0) @ rot_z(q7[i]) @ trans(0, 0, d[i])
    return t @ trans(0, 0, 0.107) @ rot_z(-math.pi / 4) @ trans(0, 0, 0.1034)


def ur5_fk(q):
    """Standard DH of the UR5; ROS base_link is the DH base turned by pi about z."""
    a = [0, -0.425, -0.39225, 0, 0, 0]
    d = [0.089159, 0, 0, 0.10915, 0.09465, 0.0823]
    al = [math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0]
    t = rot_z(math.pi)
    for i in range(6):
        t = t @ rot_z(q[i]) @ trans(0, 0, d[i]) @ trans(a[i], 0, 0) @ rot_x(al[i])
    return t


P2R = dict(l1=0.5, l2=0.4, m1=2.0, m2=1.5, lc1=0.25, lc2=0.2, I1=0.05, I2=0.03, g=9.81)


def planar_fk(q):
    p = P2R
    q1, q12 = q[0], q[0] + q[1]
    # rotation about -y by q12: x -> (cos, 0, sin), z -> (-sin, 0, cos)
    t = np.eye(4)
    c, s = math.cos(q12), math.sin(q12)
    t[:3, :3] = [[c, 0, -s], [0, 1, 0], [s, 0, c]]
    t[0, 3] = p["l1"] * math.cos(q1) + p["l2"] * c
    t[2, 3] = p["l1"] * math.sin(q1) + p["l2"] * s
    return t


def planar_closed_form(q, qd):
    p = P2R
    m1, m2, l1, lc1, lc2, I1, I2, g = (p[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"))
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    m11 = m1 * lc1**2 + I1 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I2
    m12 = m2 * (lc2**2 + l1 * lc2 * c2) + I2
    m22 = m2 * lc2**2 + I2
    h = m2 * l1 * lc2 * s2
    cmat = np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])
    gvec = np.array([(m1 * lc1 + m2 * l1) * g * c1 + m2 * lc2 * g * c12, m2 * lc2 * g * c12])
    return np.array([[m11, m12], [m12, m22]]), cmat, gvec


# ----------------------------------------------------------------------------------------------
# residual bookkeeping
# ----------------------------------------------------------------------------------------------


class Checks:
    def __init__(self, case):
        self.case = case
        self.worst: dict[str, dict] = {}

    def close(self, name, a, b, rtol, atol=0.0, where=""):
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        err = float(np.max(np.abs(a - b))) if a.size else 0.0
        scale = float(max(np.max(np.abs(a)) if a.size else 0.0, np.max(np.abs(b)) if b.size else 0.0))
        bound = rtol * scale + atol
        rel = err / scale if scale > 0 else 0.0
        w = self.worst.setdefault(name, dict(max_abs=0.0, max_rel=0.0, rtol=rtol, atol=atol, count=0))
        w["count"] += 1
        w["atol"] = max(w["atol"], atol)  # the largest absolute floor used
        w["max_abs"] = max(w["max_abs"], err)
        w["max_rel"] = max(w["max_rel"], rel)
        if not err <= bound:
            fail(
                f"[{self.case}] check '{name}' failed {where}: max |a-b| = {err:.3e} > "
                f"{bound:.3e} (rtol {rtol:g} x scale {scale:.3e} + atol {atol:g})"
            )

    def value(self, name, v, key="min"):
        w = self.worst.setdefault(name, dict(count=0))
        w["count"] += 1
        if key == "min":
            w["min"] = min(w.get("min", math.inf), v)
        else:
            w["max"] = max(w.get("max", -math.inf), v)


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def spatial_inertia(m, com, i_com):
    """6x6 spatial inertia at the frame origin, Pinocchio's order (linear, angular)."""
    c = skew(com)
    out = np.zeros((6, 6))
    out[:3, :3] = m * np.eye(3)
    out[:3, 3:] = -m * c
    out[3:, :3] = m * c
    out[3:, 3:] = i_com - m * c @ c
    return out


def floats(a):
    """numpy -> nested lists of Python floats (json writes them with repr: full precision)."""
    return np.asarray(a, dtype=float).tolist()


# ----------------------------------------------------------------------------------------------
# one case
# ----------------------------------------------------------------------------------------------


def build_model(case):
    path = REPO / case["urdf"]
    full = pin.buildModelFromUrdf(str(path))
    full.gravity.linear = np.array(GRAVITY)
    if case["locked"]:
        qref = pin.neutral(full)
        ids = []
        for name, val in case["locked"].items():
            if not full.existJointName(name):
                fail(f"no joint {name}")
            jid = full.getJointId(name)
            qref[full.joints[jid].idx_q] = val
            ids.append(jid)
        model = pin.buildReducedModel(full, ids, qref)
        model.gravity.linear = np.array(GRAVITY)
    else:
        model = full
    return path, full, model


def check_model(case, path, model, checks):
    chain, inertials = parse_urdf(path)
    expected_names = [n for n in chain if n not in case["locked"]]
    names = list(model.names)[1:]
    if names != expected_names:
        fail(f"[{case['name']}] DoF order {names} != URDF chain order {expected_names}")
    if model.nq != model.nv or model.nv != len(names):
        fail(f"[{case['name']}] expected nq == nv == {len(names)}, got nq {model.nq}, nv {model.nv}")
    for j in model.joints[1:]:
        if not j.shortname().startswith("JointModelR"):
            fail(f"[{case['name']}] only revolute joints expected, got {j.shortname()}")

    # Merging of fixed-joint link inertias: rebuild every body's inertia from the URDF inertials and
    # the frame placements Pinocchio reports, and compare with what Pinocchio uses. Done in numpy:
    # pin.Inertia's Python constructor refuses the Panda's non-positive rotational inertias.
    expected = [np.zeros((6, 6)) for _ in range(model.njoints)]
    for link, (m, xyz, rpy, inertia) in inertials.items():
        fid = model.getFrameId(link, pin.BODY)
        if fid >= model.nframes:
            fail(f"[{case['name']}] no BODY frame for link {link}")
        frame = model.frames[fid]
        rot_f = np.array(frame.placement.rotation)
        p_f = np.array(frame.placement.translation)
        rot = pin.rpy.rpyToMatrix(*rpy)
        com = rot_f @ xyz + p_f  # in the joint frame
        i_com = rot_f @ rot @ inertia @ rot.T @ rot_f.T
        expected[frame.parentJoint] += spatial_inertia(m, com, i_com)
    for jid in range(1, model.njoints):
        checks.close(
            "body_inertia_vs_urdf_merge",
            model.inertias[jid].matrix(),
            expected[jid],
            rtol=1e-12,
            atol=1e-15,
            where=f"(joint {model.names[jid]})",
        )
    per_body = {
        model.names[jid]: dict(
            mass=float(model.inertias[jid].mass),
            com=floats(model.inertias[jid].lever),
            inertia_at_com=floats(model.inertias[jid].inertia),
        )
        for jid in range(1, model.njoints)
    }
    return per_body


def sample_states(case, model, rng):
    n = model.nv
    lo = np.array(model.lowerPositionLimit, dtype=float)
    hi = np.array(model.upperPositionLimit, dtype=float)
    vmax = np.array(model.velocityLimit, dtype=float)
    tmax = np.array(model.effortLimit, dtype=float)
    # joints that turn more than a full turn each way (the UR5's +-2 pi) are sampled in +-pi
    wide = (hi - lo) >= 4 * math.pi - 1e-9
    slo = np.where(wide, -math.pi, lo)
    shi = np.where(wide, math.pi, hi)
    names = list(model.names)[1:]

    def q_rand():
        return rng.uniform(slo, shi)

    def qd_rand():
        return rng.uniform(-vmax, vmax)

    def tau_rand():
        return rng.uniform(-tmax, tmax)

    states = []
    for _ in range(N_RANDOM):
        states.append(("random", q_rand(), qd_rand(), tau_rand(), "uniform q, qd, tau"))
    for _ in range(N_REST):
        states.append(("rest", q_rand(), np.zeros(n), tau_rand(), "qd = 0"))
    for j in range(n):
        for side in ("lower", "upper"):
            q = q_rand()
            u = rng.uniform(0.0, NEAR)
            q[j] = lo[j] + u if side == "lower" else hi[j] - u
            states.append(("near_limit", q, qd_rand(), tau_rand(), f"{names[j]} within 1e-3 of its {side} limit"))

    idx = {nm: i for i, nm in enumerate(names)}
    if case["name"].startswith("panda") or case["name"] == "fr3":
        # the same kinematics (Franka's DH table); the FR3's joints are named joint1..7
        pre = "panda_" if case["name"].startswith("panda") else ""
        j2, j4, j5, j6 = (idx[f"{pre}joint{k}"] for k in (2, 4, 5, 6))
        for k in range(12):
            q = q_rand()
            if k < 4:
                q[j4] = hi[j4] - rng.uniform(0.0, NEAR)
                note = f"{pre}joint4 within 1e-3 of its upper limit {hi[j4]:.4f} (arm almost stretched)"
            elif k < 8:
                q[j5] = 0.0
                # the FR3's joint 6 range (0.54, 4.52) rad excludes 0: its wrist states keep q6 random
                if lo[j6] < 0.0 < hi[j6]:
                    q[j6] = rng.uniform(-NEAR, NEAR)
                    note = f"{pre}joint5 = 0, |{pre}joint6| <= 1e-3 (wrist: axes 5 and 7 parallel)"
                else:
                    note = f"{pre}joint5 = 0 ({pre}joint6 cannot reach 0)"
            else:
                q[j2] = 0.0
                note = f"{pre}joint2 = 0 (axes 1 and 3 collinear; singular for the 6-DoF model)"
            states.append(("near_singular", q, qd_rand(), tau_rand(), note))
    elif case["name"] == "ur5":
        for k in range(N_SINGULAR):
            q = q_rand()
            if k < 6:
                q[idx["wrist_2_joint"]] = 0.0
                note = "wrist_2_joint = 0 (wrist singularity: axes 4 and 6 parallel)"
            else:
                q[idx["elbow_joint"]] = NEAR
                note = "elbow_joint = 1e-3 (elbow singularity: arm stretched)"
            states.append(("near_singular", q, qd_rand(), tau_rand(), note))
    elif case["name"] == "planar_2r":
        for _ in range(8):
            q = q_rand()
            q[1] = NEAR
            states.append(("near_singular", q, qd_rand(), tau_rand(), "q2 = 1e-3 (arm stretched)"))
    else:
        fail(f"no singular states defined for {case['name']}")

    for kind, q, qd, tau, _ in states:
        if np.any(q < lo) or np.any(q > hi):
            fail(f"[{case['name']}] sampled q outside the joint limits ({kind})")
    return states


def reference_fk(case, model, q):
    if case["name"] in ("panda7", "fr3"):
        # the FR3 has the Panda's DH table, flange and hand
        return panda_fk(q)
    if case["name"] == "panda6":
        return panda_fk(np.concatenate([q, [case["locked"]["panda_joint7"]]]))
    if case["name"] == "ur5":
        return ur5_fk(q)
    if case["name"] == "planar_2r":
        return planar_fk(q)
    fail(f"no reference FK for {case['name']}")


def erd_robots_dir() -> Path:
    dist = importlib.metadata.distribution("example-robot-data")
    path = Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    if not path.is_dir():
        fail(f"example-robot-data robots not found at {path}")
    return path


# Independent kinematic cross-check against the URDFs shipped by example-robot-data (they carry the
# upstream franka_description / ur_description kinematics; their inertias are NOT compared).
ERD = {
    "panda7": ("panda_description/urdf/panda.urdf", ["panda_link8", "panda_hand", "panda_hand_tcp"], 1e-12),
    "panda6": ("panda_description/urdf/panda.urdf", ["panda_link8", "panda_hand", "panda_hand_tcp"], 1e-12),
    # ur5_robot.urdf writes pi as 3.14159265 and pi/2 as 1.570796325, hence the looser bound
    "ur5": ("ur_description/urdf/ur5_robot.urdf", ["tool0"], 1e-8),
}


def erd_cross_check(case, model, states, checks):
    if case["name"] not in ERD:
        return None
    rel, frames, atol = ERD[case["name"]]
    path = erd_robots_dir() / rel
    other = pin.buildModelFromUrdf(str(path))
    odata = other.createData()
    data = model.createData()
    names = list(model.names)[1:]
    for st in states:
        q = np.array(st["q"])
        qo = pin.neutral(other)
        for jid in range(1, other.njoints):
            nm = other.names[jid]
            if nm in names:
                qo[other.joints[jid].idx_q] = q[names.index(nm)]
            elif nm in case["locked"]:
                qo[other.joints[jid].idx_q] = case["locked"][nm]
        pin.framesForwardKinematics(model, data, q)
        pin.framesForwardKinematics(other, odata, qo)
        for fr in frames:
            a = data.oMf[model.getFrameId(fr, pin.BODY)].homogeneous
            b = odata.oMf[other.getFrameId(fr, pin.BODY)].homogeneous
            checks.close("pose_vs_example_robot_data", a, b, rtol=0.0, atol=atol, where=f"(frame {fr})")
    return f"example-robot-data {importlib.metadata.version('example-robot-data')}: {rel}, frames {frames}"


def add_point_frames(case, model):
    """One operational frame per point of the case, at the offset in its link's frame."""
    ids = []
    for link, offset in case.get("points", []):
        if not model.existFrame(link):
            fail(f"[{case['name']}] no frame {link} for a point")
        parent_id = model.getFrameId(link)
        parent = model.frames[parent_id]
        placement = parent.placement * pin.SE3(np.eye(3), np.array(offset, dtype=float))
        name = f"point_{len(ids)}_{link}"
        frame = pin.Frame(name, parent.parentJoint, parent_id, placement, pin.FrameType.OP_FRAME)
        ids.append(model.addFrame(frame, False))
    return ids


def compute_points(model, data, point_ids, q, qd, checks, where):
    """Position, LOCAL_WORLD_ALIGNED Jacobian and classical acceleration at qdd = 0 of each point."""
    lwa = pin.LOCAL_WORLD_ALIGNED
    pin.forwardKinematics(model, data, q, qd, 0 * qd)
    pin.updateFramePlacements(model, data)
    out = []
    for fid in point_ids:
        acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa)
        out.append(
            dict(
                position=np.array(data.oMf[fid].translation),
                jdot_qd=np.concatenate([np.array(acc.linear), np.array(acc.angular)]),
            )
        )
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    for fid, p in zip(point_ids, out):
        p["jacobian"] = np.array(pin.getFrameJacobian(model, data, fid, lwa))
    pin.computeJointJacobiansTimeVariation(model, data, q, qd)
    pin.updateFramePlacements(model, data)
    for fid, p in zip(point_ids, out):
        jdot = np.array(pin.getFrameJacobianTimeVariation(model, data, fid, lwa))
        checks.close("point_jdot_qd_vs_jdot_times_qd", p["jdot_qd"], jdot @ qd, rtol=0.0, atol=1e-12, where=where)
    # linear rows against a central difference of the position along each joint (h = 1e-6, as for
    # Jdot: truncation ~1e-12, rounding ~1e-10 relative)
    h = 1e-6
    for i in range(model.nv):
        e = np.zeros(model.nv)
        e[i] = h
        pos = []
        for qq in (pin.integrate(model, q, e), pin.integrate(model, q, -e)):
            pin.framesForwardKinematics(model, data, qq)
            pos.append([np.array(data.oMf[fid].translation) for fid in point_ids])
        for k, p in enumerate(out):
            fd = (pos[0][k] - pos[1][k]) / (2 * h)
            checks.close("point_jacobian_vs_central_difference", p["jacobian"][:3, i], fd, rtol=1e-6, atol=1e-9, where=where)
    return [{k: floats(v) for k, v in p.items()} for p in out]


def compute_state(case, model, data, fid, point_ids, kind, q, qd, tau, note, checks):
    n = model.nv
    lwa = pin.LOCAL_WORLD_ALIGNED
    where = f"(kind {kind}, q {q.tolist()})"

    # pose
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    pose = np.array(data.oMf[fid].homogeneous)
    checks.close("pose_vs_independent_fk", pose, reference_fk(case, model, q), rtol=0.0, atol=1e-12, where=where)

    # Jacobian, LOCAL_WORLD_ALIGNED: tool-frame origin velocity and angular velocity, world axes
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    jac = np.array(pin.getFrameJacobian(model, data, fid, lwa))

    # its time derivative
    pin.computeJointJacobiansTimeVariation(model, data, q, qd)
    pin.updateFramePlacements(model, data)
    jdot = np.array(pin.getFrameJacobianTimeVariation(model, data, fid, lwa))

    # classical acceleration of the tool frame at qdd = 0 (gravity not involved in kinematics)
    pin.forwardKinematics(model, data, q, qd, 0 * qd)
    acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa)
    jdot_qd = np.concatenate([np.array(acc.linear), np.array(acc.angular)])
    checks.close("jdot_qd_vs_jdot_times_qd", jdot_qd, jdot @ qd, rtol=0.0, atol=1e-12, where=where)
    sv = np.linalg.svd(jac, compute_uv=False)
    sv_lin = np.linalg.svd(jac[:3], compute_uv=False)
    checks.value(f"jacobian_min_singular_value[{kind}]", float(sv[-1]))
    checks.value(f"jacobian_linear_min_singular_value[{kind}]", float(sv_lin[-1]))

    # mass matrix (CRBA fills the upper triangle)
    pin.crba(model, data, q)
    mass = np.triu(np.array(data.M))
    mass = mass + np.triu(mass, 1).T
    gravity = np.array(pin.computeGeneralizedGravity(model, data, q))
    # independent full matrix: column i = rnea(q, 0, e_i) - g
    m_cols = np.column_stack([np.array(pin.rnea(model, data, q, np.zeros(n), e)) - gravity for e in np.eye(n)])
    checks.close("mass_vs_rnea_columns (symmetry)", mass, m_cols, rtol=1e-10, where=where)
    eig = np.linalg.eigvalsh(mass)
    if not eig[0] > 0.0:
        fail(f"[{case['name']}] mass matrix not positive definite {where}: eigenvalues {eig}")
    checks.value("mass_min_eigenvalue", float(eig[0]))
    checks.value("mass_condition_number", float(eig[-1] / eig[0]), key="max")

    coriolis = np.array(pin.computeCoriolisMatrix(model, data, q, qd))
    coriolis_qd = np.array(pin.rnea(model, data, q, qd, np.zeros(n))) - gravity
    # absolute slack: rnea(q, 0, 0) - g is a difference of two O(|g|) numbers
    g_floor = 1e-13 * max(1.0, float(np.max(np.abs(gravity))))
    checks.close("coriolis_times_qd_vs_coriolis_qd", coriolis @ qd, coriolis_qd, rtol=1e-10, atol=g_floor, where=where)

    nle = np.array(pin.nonLinearEffects(model, data, q, qd))
    checks.close("nle_vs_coriolis_qd_plus_gravity", nle, coriolis_qd + gravity, rtol=1e-12, atol=g_floor, where=where)

    # Mdot by a central difference of CRBA along qd, against C + C^T (Pinocchio's C is the
    # Christoffel-consistent one, so Mdot - 2C is skew). h = 1e-6: the truncation error is
    # O(h^2 |M'''| |qd|^3) ~ 1e-12 relative and the rounding error O(eps |M| / h) ~ 1e-10 relative,
    # so 1e-6 relative is loose enough for both and still catches any real error (which is O(1)).
    # The absolute floor 1e-9 |M| (about 5 eps |M| / h) covers the rounding error when Mdot itself
    # is small (slow joints).
    h = 1e-6

    def crba_sym(qq):
        pin.crba(model, data, qq)
        mm = np.triu(np.array(data.M))
        return mm + np.triu(mm, 1).T

    mdot = (crba_sym(pin.integrate(model, q, h * qd)) - crba_sym(pin.integrate(model, q, -h * qd))) / (2 * h)
    m_floor = 1e-9 * float(np.max(np.abs(mass)))
    checks.close("mdot_fd_vs_c_plus_ct", mdot, coriolis + coriolis.T, rtol=1e-6, atol=m_floor, where=where)

    # Jdot by a central difference of the Jacobian along qd (same step and reasoning)
    def jac_at(qq):
        pin.computeJointJacobians(model, data, qq)
        pin.updateFramePlacements(model, data)
        return np.array(pin.getFrameJacobian(model, data, fid, lwa))

    jdot_fd = (jac_at(pin.integrate(model, q, h * qd)) - jac_at(pin.integrate(model, q, -h * qd))) / (2 * h)
    j_floor = 1e-9 * float(np.max(np.abs(jac)))
    checks.close("jdot_vs_central_difference", jdot, jdot_fd, rtol=1e-6, atol=j_floor, where=where)

    qdd = np.array(pin.aba(model, data, q, qd, tau))
    tau_back = np.array(pin.rnea(model, data, q, qd, qdd))
    # rounding in ABA/RNEA scales with |M| |qdd| as well as with |tau|
    t_floor = 1e-14 * float(np.max(np.abs(mass)) * np.max(np.abs(qdd)))
    checks.close("rnea_of_aba_vs_tau", tau_back, tau, rtol=1e-10, atol=t_floor, where=where)

    points = compute_points(model, data, point_ids, q, qd, checks, where)

    if case["name"] == "planar_2r":
        m_cf, c_cf, g_cf = planar_closed_form(q, qd)
        checks.close("planar_mass_vs_closed_form", mass, m_cf, rtol=1e-12, where=where)
        checks.close("planar_coriolis_vs_closed_form", coriolis, c_cf, rtol=1e-12, atol=1e-15, where=where)
        checks.close("planar_gravity_vs_closed_form", gravity, g_cf, rtol=1e-12, where=where)

    return {
        "kind": kind,
        "note": note,
        "q": floats(q),
        "qd": floats(qd),
        "tau": floats(tau),
        "pose": floats(pose),
        "jacobian": floats(jac),
        "jdot": floats(jdot),
        "jdot_qd": floats(jdot_qd),
        "mass": floats(mass),
        "coriolis": floats(coriolis),
        "coriolis_qd": floats(coriolis_qd),
        "gravity": floats(gravity),
        "nle": floats(nle),
        "qdd": floats(qdd),
        "jacobian_singular_values": floats(sv),
        "jacobian_linear_singular_values": floats(sv_lin),
        **({"points": points} if point_ids else {}),
    }


def run_case(case, date_utc):
    path, full, model = build_model(case)
    checks = Checks(case["name"])
    per_body = check_model(case, path, model, checks)
    if not model.existFrame(case["tool"], pin.BODY):
        fail(f"[{case['name']}] no tool frame {case['tool']}")
    fid = model.getFrameId(case["tool"], pin.BODY)
    point_ids = add_point_frames(case, model)
    data = model.createData()
    rng = np.random.default_rng(case["seed"])
    states = [compute_state(case, model, data, fid, point_ids, *s, checks) for s in sample_states(case, model, rng)]
    erd_note = erd_cross_check(case, model, states, checks)
    if len(states) < 60:
        fail(f"[{case['name']}] only {len(states)} states")

    names = list(model.names)[1:]
    provenance = {
        "generator": GENERATOR,
        "pinocchio_version": pin.__version__,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "urdf": case["urdf"],
        "urdf_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "tool_frame": case["tool"],
        "locked_joints": [{"name": k, "value": v} for k, v in case["locked"].items()],
        "gravity": list(GRAVITY),
        "seed": case["seed"],
        "rng": "numpy.random.default_rng(seed), draws in the order of the states",
        "date_utc": date_utc,
        "dof": model.nv,
        "joint_names": names,
        "joint_limits": {
            "lower": floats(model.lowerPositionLimit),
            "upper": floats(model.upperPositionLimit),
            "velocity": floats(model.velocityLimit),
            "effort": floats(model.effortLimit),
        },
        "kinematics_cross_checked_with": erd_note,
        "points": [{"link": link, "offset": list(offset)} for link, offset in case.get("points", [])],
        "loader": "pin.buildModelFromUrdf (fixed base); locked joints: pin.buildReducedModel",
        "conventions": {
            "matrices": "lists of rows (row-major)",
            "pose": "4x4 homogeneous transform of the tool frame in the base (world) frame, data.oMf",
            "jacobian": "6xN, rows [vx, vy, vz, wx, wy, wz], pin.LOCAL_WORLD_ALIGNED (velocity of the tool "
            "frame origin and angular velocity, both in world axes)",
            "jdot": "6xN, d/dt of 'jacobian', pin.getFrameJacobianTimeVariation(LOCAL_WORLD_ALIGNED)",
            "jdot_qd": "6, classical acceleration of the tool frame at qdd = 0 without gravity, linear first",
            "mass": "NxN, pin.crba, lower triangle filled from the upper",
            "coriolis": "NxN, pin.computeCoriolisMatrix (Christoffel-consistent: Mdot = C + C^T)",
            "coriolis_qd": "N, pin.rnea(q, qd, 0) - pin.computeGeneralizedGravity(q)",
            "gravity": "N, pin.computeGeneralizedGravity(q)",
            "nle": "N, pin.nonLinearEffects(q, qd) = coriolis_qd + gravity",
            "qdd": "N, pin.aba(q, qd, tau)",
            "jacobian_singular_values": "min(6, N) singular values of 'jacobian', descending (numpy.linalg.svd)",
            "jacobian_linear_singular_values": "singular values of the first three rows of 'jacobian'",
            "points": "per state, one entry per provenance.points (link, offset in the link frame, m): "
            "'position' (3, data.oMf of an OP_FRAME at the offset), 'jacobian' (6xN, getFrameJacobian "
            "LOCAL_WORLD_ALIGNED of that frame), 'jdot_qd' (6, getFrameClassicalAcceleration "
            "LOCAL_WORLD_ALIGNED after forwardKinematics(q, qd, 0), linear first)",
        },
        "bodies": per_body,
    }
    counts = {}
    for s in states:
        counts[s["kind"]] = counts.get(s["kind"], 0) + 1
    return provenance, checks.worst, states, counts


def write_json(path: Path, provenance, checks, states):
    # header pretty-printed, one state per line (valid JSON, readable diffs)
    with path.open("w", encoding="utf-8") as f:
        f.write("{\n")
        f.write('"provenance": ' + json.dumps(provenance, indent=2, allow_nan=False) + ",\n")
        f.write('"checks": ' + json.dumps(checks, indent=2, allow_nan=False) + ",\n")
        f.write('"states": [\n')
        for i, s in enumerate(states):
            f.write(json.dumps(s, allow_nan=False) + (",\n" if i + 1 < len(states) else "\n"))
        f.write("]\n}\n")
    json.loads(path.read_text(encoding="utf-8"))  # round-trip sanity


def main() -> int:
    date_utc = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()
    results = []
    try:
        for case in CASES:
            results.append((case, *run_case(case, date_utc)))
    except CheckFailed as e:
        print(f"REFERENCE CHECK FAILED: {e}", file=sys.stderr)
        print("nothing was written", file=sys.stderr)
        return 1
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    for case, provenance, checks, states, counts in results:
        out = OUT_DIR / f"{case['name']}.json"
        write_json(out, provenance, checks, states)
        print(f"{out.relative_to(REPO)}: {len(states)} states {counts}, pinocchio {pin.__version__}")
        for name, w in checks.items():
            print(f"    {name}: {w}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
