"""The API of the Python package: names, shapes, types, and errors as ValueError naming the
argument. Values are checked against independent computations (finite differences of the pose,
M q̈ + C q̇ + G = τ, the scenario's own numbers), not against numbers copied from a run."""

import json
import math

import numpy as np
import pytest

import safeteach
from conftest import EGG, REPO

FR3_REFERENCE = REPO / "crates" / "safeteach-dynamics" / "tests" / "data" / "reference" / "fr3.json"
Q6 = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2])


@pytest.fixture(scope="module")
def panda6():
    return safeteach.Model.builtin("panda6")


def egg_obstacle(m):
    p, _ = m.pose(Q6)
    return {"shape": "sphere", "center": (p + [-0.1, 0.2, 0.05]).tolist(), "radius": 0.05}


def test_builtin_models(panda6):
    assert panda6.dof == 6 and panda6.tool_frame == "panda_hand_tcp"
    assert "panda_joint7" not in panda6.joint_names
    p7 = safeteach.Model.builtin("panda7")
    assert p7.dof == 7 and p7.joint_names[-1] == "panda_joint7"
    # panda6 is panda7 with joint 7 held at -pi/2: same pose.
    q7 = np.append(Q6, -math.pi / 2)
    for a, b in zip(panda6.pose(Q6), p7.pose(q7)):
        np.testing.assert_allclose(a, b, atol=1e-15)
    with pytest.raises(ValueError, match="unknown robot"):
        safeteach.Model.builtin("ur5e")


def test_builtin_fr3_agrees_with_pinocchio_reference():
    """Model.builtin("fr3") is the FR3 with the hand: its terms equal Pinocchio 4.1's on the
    same URDF (the reference data tools/reference/generate.py wrote; the Rust tests compare the
    library with it at 1e-10 relative, here the bindings at 1e-10 times the term's size)."""
    m = safeteach.Model.builtin("fr3")
    ref = json.loads(FR3_REFERENCE.read_text())
    assert m.dof == 7 and m.tool_frame == "hand_tcp"
    assert m.joint_names == ref["provenance"]["joint_names"]
    np.testing.assert_array_equal(m.limits["lower"], ref["provenance"]["joint_limits"]["lower"])

    def close(ours, theirs, scale=1.0):
        theirs = np.asarray(theirs)
        tol = 1e-10 * scale * max(1.0, np.abs(theirs).max())
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=tol)

    for s in ref["states"]:
        q, dq, tau = (np.array(s[k]) for k in ("q", "qd", "tau"))
        pose = np.array(s["pose"])
        p, r = m.pose(q)
        close(p, pose[:3, 3])
        close(r, pose[:3, :3])
        close(m.jacobian(q), s["jacobian"])
        close(m.mass_matrix(q), s["mass"])
        close(m.gravity(q), s["gravity"])
        close(m.coriolis(q, dq), s["coriolis_qd"])
        # ABA's q̈ scales with M⁻¹ (cond(M) up to ~1e3 on these arms), as in the Rust test.
        close(m.forward_dynamics(q, dq, tau), s["qdd"], scale=np.linalg.cond(s["mass"]))


def test_shapes_types_and_lists(panda6):
    m = panda6
    for out, shape in [
        (m.mass_matrix(Q6), (6, 6)),
        (m.gravity(Q6), (6,)),
        (m.coriolis(Q6, np.ones(6)), (6,)),
        (m.jacobian(Q6), (6, 6)),
        (m.forward_dynamics(Q6, np.zeros(6), np.zeros(6)), (6,)),
    ]:
        assert isinstance(out, np.ndarray) and out.dtype == np.float64 and out.shape == shape
        assert out.flags["C_CONTIGUOUS"]
    p, r = m.pose(Q6.tolist())  # a list is accepted
    assert p.shape == (3,) and r.shape == (3, 3)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-14)
    # Integers and float32 arrays are converted.
    np.testing.assert_allclose(m.gravity(np.zeros(6, dtype=np.int64)), m.gravity(np.zeros(6)))
    lim = m.limits
    assert set(lim) == {"lower", "upper", "velocity", "effort"} and lim["effort"].shape == (6,)


def test_dynamics_are_consistent(panda6):
    m = panda6
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(m.limits["lower"], m.limits["upper"])
        dq, tau = rng.uniform(-1, 1, 6), rng.uniform(-5, 5, 6)
        mm = m.mass_matrix(q)
        np.testing.assert_allclose(mm, mm.T, atol=1e-15)
        qdd = m.forward_dynamics(q, dq, tau)
        # ABA against CRBA + RNEA: M q̈ + C q̇ + G = τ (round-off of O(10) Nm terms).
        np.testing.assert_allclose(mm @ qdd + m.coriolis(q, dq) + m.gravity(q), tau, atol=1e-10)
        # The Jacobian's linear rows are the derivative of the position (central differences:
        # error O(ε²) ≈ 1e-12 plus rounding 1e-16/ε ≈ 1e-10).
        eps = 1e-6
        jl = np.column_stack(
            [(m.pose(q + eps * e)[0] - m.pose(q - eps * e)[0]) / (2 * eps) for e in np.eye(6)]
        )
        np.testing.assert_allclose(m.jacobian(q)[:3], jl, atol=1e-8)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda m: m.mass_matrix(np.zeros(5)), "q: expected shape (6,), got (5,)"),
        (lambda m: m.gravity(np.zeros((2, 3))), "q: expected shape (6,), got (2, 3)"),
        (lambda m: m.coriolis(np.zeros(6), [0, 0, math.nan, 0, 0, 0]), "dq[2] = NaN"),
        (lambda m: m.jacobian(["a"] * 6), "q: not an array of numbers"),
        (lambda m: m.forward_dynamics(np.zeros(6), np.zeros(6), np.full(6, np.inf)), "tau[0] = inf"),
        (lambda m: m.pose(None), "q: expected shape (6,), got ()"),
    ],
)
def test_bad_arrays_raise_value_error_naming_the_argument(panda6, call, name):
    with pytest.raises(ValueError) as e:
        call(panda6)
    assert name in str(e.value)


def test_urdf_errors(tmp_path):
    with pytest.raises(ValueError, match="cannot read URDF file"):
        safeteach.Model.from_urdf(tmp_path / "missing.urdf", tool="tool")
    urdf = safeteach.__file__  # not a URDF
    with pytest.raises(ValueError, match="malformed URDF"):
        safeteach.Model.from_urdf(urdf, tool="tool")
    from conftest import REPO

    path = REPO / "models" / "panda" / "panda.urdf"
    with pytest.raises(ValueError, match="panda_joint9"):
        safeteach.Model.from_urdf(path, tool="panda_hand_tcp", lock={"panda_joint9": 0.0}, inertia="base-parameters")
    with pytest.raises(ValueError, match="inertia"):
        safeteach.Model.from_urdf(path, tool="panda_hand_tcp", inertia="exact")
    with pytest.raises(ValueError, match="nope"):
        safeteach.Model.from_urdf(path, tool="nope", inertia="base-parameters")
    # Locking: the URDF with joint 7 locked is the built-in panda6.
    m = safeteach.Model.from_urdf(
        path, tool="panda_hand_tcp", lock={"panda_joint7": -math.pi / 2}, inertia="base-parameters"
    )
    assert m.dof == 6
    np.testing.assert_array_equal(m.mass_matrix(Q6), safeteach.Model.builtin("panda6").mass_matrix(Q6))
    # Locking every joint leaves no degree of freedom.
    with pytest.raises(ValueError, match="0 degrees of freedom"):
        safeteach.Model.from_urdf(
            path, tool="panda_hand_tcp", lock={f"panda_joint{i}": v for i, v in enumerate([0, 0, 0, -1, 0, 1, 0], 1)}, inertia="base-parameters"
        )


def test_step_output(panda6):
    c = safeteach.Controller(panda6, {}, obstacles=[egg_obstacle(panda6)])
    assert c.dof == 6
    p, r = panda6.pose(Q6)
    out = c.step(0.0, Q6, np.zeros(6), np.zeros(6), reference=(p, r))
    assert set(out) == {"tau", "tau_without_gravity", "status", "flags", "h", "u", "k", "d", "tank_energy"}
    # At rest at the reference, the command is gravity compensation.
    np.testing.assert_allclose(out["tau"], panda6.gravity(Q6), atol=1e-12)
    np.testing.assert_allclose(out["tau"] - out["tau_without_gravity"], panda6.gravity(Q6), atol=1e-12)
    assert out["status"] == "nominal" and out["flags"] == []
    assert out["h"].shape == (1,) and out["h"][0] > 0
    assert out["k"].shape == (6, 6) and out["d"].shape == (6, 6)
    # The nominal K and D of the defaults (the paper's: K = 250 N/m, D = 2 sqrt(K)).
    np.testing.assert_allclose(np.diag(out["k"])[:3], 250.0)
    np.testing.assert_allclose(np.diag(out["d"])[:3], 2 * math.sqrt(250.0))
    assert out["tank_energy"] == c.tank_energy == c.settings["tank"]["initial_energy"]
    # A reference 1 cm away along x pulls with K Δx: u = K e (plus no damping at rest).
    out = c.step(0.001, Q6, np.zeros(6), np.zeros(6), reference=(p + [0.01, 0, 0], r), reference_velocity=([0, 0, 0], [0, 0, 0]))
    np.testing.assert_allclose(out["u"][:3], [2.5, 0, 0], atol=1e-9)


def test_settings_dict_is_the_controller_table(panda6):
    import tomllib

    table = tomllib.loads(EGG.read_text())["controller"]
    full = safeteach.Controller(panda6, table).settings
    defaults = safeteach.Controller(panda6).settings
    # Missing keys take the defaults; egg.toml's values are the paper's defaults.
    for k, v in table.items():
        assert full[k] == pytest.approx(v) if not isinstance(v, str) else full[k] == v
    assert full == defaults
    changed = safeteach.Controller(panda6, {"tank": {"initial_energy": 3.0}, "form": "paper"}).settings
    assert changed["tank"]["initial_energy"] == 3.0 and changed["tank"]["lower_bound"] == defaults["tank"]["lower_bound"]
    assert changed["form"] == "paper"


@pytest.mark.parametrize(
    "settings, obstacles, message",
    [
        ({"stifness": [1] * 6}, None, "unknown field `stifness`"),
        ({"tank": {"lower": 1}}, None, "unknown field `lower`"),
        ({"gamma": -1.0}, None, "setting `gamma` = -1.0"),
        ({"gamma": math.nan}, None, "settings.gamma = NaN"),
        ({"stiffness": [250.0] * 5}, None, "settings"),
        ({"form": "exact7"}, None, "exact7"),
        ([1, 2], None, "settings: expected a dict"),
        ({}, [{"shape": "cube", "center": [0, 0, 0]}], "obstacles[0]"),
        ({}, [{"shape": "sphere", "center": [0, 0, 0], "radius": -1}], "obstacle 0: field `safety_distance`"),
        ({}, [{"shape": "sphere", "center_from_start": [0, 0, 0], "radius": 1}], "obstacles[0].center_from_start"),
        ({}, [{"shape": "sphere", "center": [0, 0, 0], "radius": 1, "velocity": [0, 0, 1]}], "set_obstacle"),
        ({}, [{"shape": "sphere", "center": [0, 0], "radius": 1}], "obstacles[0]"),
        ({}, {"shape": "sphere"}, "obstacles: expected a list"),
        ({}, [{"shape": "sphere", "center": [9, 9, 9], "radius": 0.1}] * 9, "9 obstacles given, at most 8"),
    ],
)
def test_controller_errors(panda6, settings, obstacles, message):
    with pytest.raises(ValueError) as e:
        safeteach.Controller(panda6, settings, obstacles=obstacles)
    assert message in str(e.value)


def test_controller_of_seven_joints():
    """The 7-DoF Panda: at rest on the reference the command is gravity compensation; a 1-DoF
    arm gets the controller's own message."""
    m = safeteach.Model.builtin("panda7")
    q = np.append(Q6, math.pi / 4)
    p, r = m.pose(q)
    c = safeteach.Controller(m, {}, obstacles=[egg_obstacle(safeteach.Model.builtin("panda6"))])
    assert c.dof == 7
    out = c.step(0.0, q, np.zeros(7), np.zeros(7), reference=(p, r))
    assert out["tau"].shape == (7,) and out["status"] == "nominal"
    np.testing.assert_allclose(out["tau"], m.gravity(q), atol=1e-12)
    with pytest.raises(ValueError, match="q: expected shape \\(7,\\)"):
        c.step(0.0, Q6, np.zeros(7), np.zeros(7), reference=(p, r))
    from conftest import REPO

    one = safeteach.Model.from_urdf(
        REPO / "crates" / "safeteach-dynamics" / "tests" / "data" / "planar_2r.urdf", tool="tool", lock={"joint2": 0.0}
    )
    assert one.dof == 1
    with pytest.raises(ValueError, match="degrees of freedom"):
        safeteach.Controller(one, {})


def test_step_errors(panda6):
    c = safeteach.Controller(panda6, {}, obstacles=[egg_obstacle(panda6)])
    p, r = panda6.pose(Q6)
    z = np.zeros(6)
    cases = [
        (dict(t=0.0, q=Q6[:5], dq=z, tau_ext=z, reference=(p, r)), "q: expected shape (6,)"),
        (dict(t=0.0, q=Q6, dq=z, tau_ext=[math.nan] + [0] * 5, reference=(p, r)), "tau_ext[0] = NaN"),
        (dict(t=math.nan, q=Q6, dq=z, tau_ext=z, reference=(p, r)), "t = NaN"),
        (dict(t=0.0, q=Q6, dq=z, tau_ext=z, reference=p), "reference: expected a pair"),
        (dict(t=0.0, q=Q6, dq=z, tau_ext=z, reference=(p, 2 * r)), "reference[1] (R): not a rotation"),
        (dict(t=0.0, q=Q6, dq=z, tau_ext=z, reference=(p, -r)), "not a rotation"),
        (dict(t=0.0, q=Q6, dq=z, tau_ext=z, reference=(p[:2], r)), "reference[0] (p): expected shape (3,)"),
        (dict(t=0.0, q=Q6, dq=z, tau_ext=z, reference=(p, r), reference_velocity=([0, 0, 0],)), "reference_velocity"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValueError) as e:
            c.step(**kwargs)
        assert message in str(e.value), kwargs
    # A refused call leaves the controller usable.
    assert c.step(0.0, Q6, z, z, reference=(p, r))["status"] == "nominal"
    with pytest.raises(ValueError, match="no such obstacle"):
        c.set_obstacle(3, egg_obstacle(panda6))
    c.set_obstacle(0, egg_obstacle(panda6), velocity=[0.0, 0.0, 0.1])


def test_simulate_and_sweep(tmp_path):
    s = safeteach.simulate(EGG, out=tmp_path / "egg")
    assert s["safe"]["value"] and s["passive"]["value"] and s["steps"] == 6000
    assert (tmp_path / "egg" / "summary.json").is_file() and (tmp_path / "egg" / "log.csv").is_file()
    import json

    # The dict is summary.json.
    assert json.loads((tmp_path / "egg" / "summary.json").read_text())["min_margin_m"] == s["min_margin_m"]
    assert safeteach.simulate(None)["min_margin_m"] == s["min_margin_m"]  # the built-in egg
    with pytest.raises(ValueError, match="cannot read scenario"):
        safeteach.simulate(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\ngama = 1.0\n')
    with pytest.raises(ValueError, match="gama"):
        safeteach.simulate(bad)
    r = safeteach.sweep(EGG, runs=2, seed=7, forms=["exact", "paper"], duration=0.5)
    assert [f["form"] for f in r["forms"]] == ["exact", "paper"] and all(f["runs"] == 2 for f in r["forms"])
    assert r["base_seed"] == 7
    with pytest.raises(ValueError, match="exact7"):
        safeteach.sweep(EGG, runs=1, seed=1, forms=["exact7"])
    with pytest.raises(ValueError, match="runs = 0"):
        safeteach.sweep(EGG, runs=0, seed=1)
