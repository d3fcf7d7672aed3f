"""The controller on MuJoCo's plant (examples/python/mujoco_closed_loop.py) against
safeteach.simulate of the same scenario.

MuJoCo's default integrator is semi-implicit Euler, first order: run at h (the 1 ms control
period), h/2 and h/4, its margin converges as m(h) = m* + c h + O(h²), so
ê = 2 (m(h) − m(h/2)) estimates its error at h (Richardson). safeteach's plant is RK4 at h, whose
error (measured with MuJoCo's RK4 at h and h/2: ~1e-10 m) is negligible next to it. So the two
margins must differ by ê, up to the O(h²) remainder that Richardson extrapolation leaves, which is
smaller than the error of Euler at h/2 (2 (m(h/2) − m(h/4))) once the steps are in the
asymptotic range (checked by the convergence ratio ≈ 2 of a first-order method).

With MuJoCo's RK4 the two plants integrate the same dynamics (M, G, C q̇ agree to 1e-14) by the
same scheme; they differ by at most the sum of their truncation errors, each estimated by
(m(h) − m(h/2)) · 16/15."""

import dataclasses

import numpy as np
import pytest

import safeteach
from conftest import EGG

mujoco = pytest.importorskip("mujoco")
mcl = pytest.importorskip("mujoco_closed_loop")

SAFE_TOLERANCE_M = 1e-3  # crates/safeteach-sim/src/truth.rs: unsafe below D_s − 1 mm


@pytest.fixture(scope="module")
def plant():
    return mcl.panda6_mujoco()


@pytest.fixture(scope="module")
def egg():
    return mcl.load_egg(EGG)


def test_mujoco_model_is_safeteachs(plant):
    """MuJoCo's compiled arm has safeteach's panda6 dynamics: pose, M, G and C q̇ (round-off of
    O(1–20) terms in two different algorithms: 1e-12)."""
    ours = safeteach.Model.builtin("panda6")
    d = mujoco.MjData(plant)
    tcp = mujoco.mj_name2id(plant, mujoco.mjtObj.mjOBJ_BODY, mcl.TCP)
    assert plant.nv == 6 and not plant.dof_damping.any() and not plant.dof_armature.any()
    assert plant.ngeom == 0  # mesh-free URDF: no contact
    rng = np.random.default_rng(11)
    full = np.zeros((6, 6))
    for _ in range(20):
        q = rng.uniform(plant.jnt_range[:, 0], plant.jnt_range[:, 1])
        dq = rng.uniform(-1, 1, 6)
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_forward(plant, d)
        mujoco.mj_fullM(plant, d, full)
        np.testing.assert_allclose(full, ours.mass_matrix(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(d.qfrc_bias, ours.gravity(q), rtol=0, atol=1e-12)
        p, r = ours.pose(q)
        np.testing.assert_allclose(d.xpos[tcp], p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(d.xmat[tcp].reshape(3, 3), r, rtol=0, atol=1e-12)
        d.qvel[:] = dq
        mujoco.mj_forward(plant, d)
        np.testing.assert_allclose(d.qfrc_bias - ours.gravity(q), ours.coriolis(q, dq), rtol=0, atol=1e-12)


def test_egg_closed_loop_agrees_with_simulate(plant, egg):
    ours = safeteach.simulate(EGG)
    m_ours = ours["min_margin_m"]
    runs = {(i, s): mcl.run(egg, i, s, model=plant) for i, s in [("euler", 1), ("euler", 2), ("euler", 4), ("rk4", 1), ("rk4", 2)]}
    m = {k: r.margin.min() for k, r in runs.items()}
    # Both hold, with the constraint active.
    assert ours["safe"]["value"] and m_ours > -SAFE_TOLERANCE_M
    for k, r in runs.items():
        assert m[k] > -SAFE_TOLERANCE_M, k
        assert (r.status == "constrained").sum() > 500, k
        assert not any(s.startswith("fault") for s in r.status), k
    # Euler: first order, and its Richardson estimate explains the difference to safeteach's RK4.
    e1, e2, e4 = m[("euler", 1)], m[("euler", 2)], m[("euler", 4)]
    ratio = (e1 - e2) / (e2 - e4)
    assert 1.5 < ratio < 2.5, ratio
    estimate = 2 * (e1 - e2)
    remainder_bound = 2 * abs(e2 - e4)
    assert abs((e1 - m_ours) - estimate) <= remainder_bound, (e1 - m_ours, estimate, remainder_bound)
    # RK4: the same scheme on the same dynamics.
    rk4_error = abs(m[("rk4", 1)] - m[("rk4", 2)]) * 16 / 15
    assert abs(m[("rk4", 1)] - m_ours) <= 2 * rk4_error + 1e-12, (m[("rk4", 1)] - m_ours, rk4_error)
    # The unguided twin too (nothing pushes it; the constraint is inactive).
    un = mcl.run(egg, "rk4", 1, operator=False, model=plant)
    assert abs(un.margin.min() - ours["unguided"]["min_margin_m"]) <= 2 * rk4_error + 1e-9


def test_reference_through_a_sphere_on_mujoco(plant, egg):
    """The reference runs straight through a sphere (no operator): without the filter the tool
    goes through it; with it, the tool stays out on MuJoCo's plant (default Euler integrator),
    with the constraint active."""
    (t0, p0, _), (t1, p1, _) = egg.waypoints[0], egg.waypoints[-1]
    through = dataclasses.replace(egg, center=(p0 + p1) / 2, radius=0.05)
    free = mcl.run(through, "euler", 1, operator=False, model=plant, safety=False)
    assert free.margin.min() < -0.04  # through the centre
    r = mcl.run(through, "euler", 1, operator=False, model=plant)
    assert r.margin.min() > -SAFE_TOLERANCE_M
    assert (r.status == "constrained").sum() > 100
    assert not any(s.startswith("fault") for s in r.status)


def test_example_writes_the_figures(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    assert mcl.main(["--out", str(tmp_path)]) == 0
    for name in ("fig2_path.png", "fig3_barrier.png", "fig4_force_stiffness.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert "min margin" in capsys.readouterr().out
