"""The model against Pinocchio on robots the repository does not contain: the xArm 7 (7 DoF) and
the Kinova Jaco 2 (6 DoF, continuous joints, fixed fingers merged into the last body), URDFs of
example-robot-data, each loaded by both libraries from the same file.

Tolerance 1e-8: both compute in double precision from the same inertial parameters; the terms
are O(1–100) and the algorithms (CRBA, RNEA, the frame Jacobian) differ only in the order of the
operations, so they agree to ~1e-13 (crates/safeteach-dynamics/tests agree with Pinocchio's
reference data to that); 1e-8 is the acceptance bound of the bindings."""

import importlib.metadata
from pathlib import Path

import numpy as np
import pytest

import safeteach

pin = pytest.importorskip("pinocchio")

ROBOTS = [
    ("xarm_description/urdf/xarm7.urdf", "link_eef", 7),
    ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", 6),
]


def robots_dir() -> Path:
    """Where the example-robot-data wheel (a cmeel package, data only) puts its robots."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install example-robot-data)")
    d = Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    if not d.is_dir():
        pytest.fail(f"example-robot-data's robots not found at {d}")
    return d


def pin_configuration(model, q):
    """Pinocchio's q: a continuous joint (nq = 2) is (cos θ, sin θ)."""
    out = []
    for j, qi in zip(model.joints[1:], q):
        out += [np.cos(qi), np.sin(qi)] if j.nq == 2 else [qi]
    return np.array(out)


@pytest.mark.parametrize("path, tool, dof", ROBOTS)
def test_mass_gravity_jacobian_agree_with_pinocchio(path, tool, dof):
    urdf = robots_dir() / path
    ours = safeteach.Model.from_urdf(urdf, tool=tool)
    assert ours.dof == dof
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    assert [model.names[i] for i in range(1, model.njoints)] == ours.joint_names
    frame = model.getFrameId(tool)
    lo, hi = ours.limits["lower"], ours.limits["upper"]
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    rng = np.random.default_rng(20261225)
    for _ in range(20):
        q = rng.uniform(lo, hi)
        dq = rng.uniform(-1.0, 1.0, dof)
        qp = pin_configuration(model, q)
        m = pin.crba(model, data, qp)
        m = np.triu(m) + np.triu(m, 1).T
        np.testing.assert_allclose(ours.mass_matrix(q), m, rtol=0, atol=1e-8)
        g = pin.computeGeneralizedGravity(model, data, qp)
        np.testing.assert_allclose(ours.gravity(q), g, rtol=0, atol=1e-8)
        c = pin.rnea(model, data, qp, dq, np.zeros(dof)) - g
        np.testing.assert_allclose(ours.coriolis(q, dq), c, rtol=0, atol=1e-8)
        j = pin.computeFrameJacobian(model, data, qp, frame, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(ours.jacobian(q), j, rtol=0, atol=1e-8)
        pin.framesForwardKinematics(model, data, qp)
        p, r = ours.pose(q)
        np.testing.assert_allclose(p, data.oMf[frame].translation, rtol=0, atol=1e-8)
        np.testing.assert_allclose(r, data.oMf[frame].rotation, rtol=0, atol=1e-8)
