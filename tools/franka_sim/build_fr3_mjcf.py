"""Build the FR3 MuJoCo model that franka-sim loads (through FR3_MJCF) from an FR3 URDF.

Used by the loopback tests of crates/safeteach-franka (tests/loopback.rs) and by hand:

    python3 -m venv .venv-franka-sim && .venv-franka-sim/bin/pip install franka-sim
    .venv-franka-sim/bin/python tools/franka_sim/build_fr3_mjcf.py FR3_URDF OUT.xml

FR3_URDF is the FR3 without the hand: models/fr3/fr3.urdf up to the flange
(`safeteach_dynamics::fr3::urdf_without_hand()`), which is the URDF that franka-rs bundles
(`franka::model::FR3_URDF`, the crate's tests/data/fr3.urdf); the tests write it to a temporary
file. franka-sim's own default model comes
from a downloader that needs the network; this script needs none.

What it does (MuJoCo compiles URDF directly):
  * drops every <visual> and <collision> element (their meshes are package:// paths that do not
    resolve here, and the loopback tests need no contacts) and adds
    <mujoco><compiler discardvisual="true"/></mujoco>;
  * gives every joint an armature of 0.1 kg m^2 and a viscous damping of 1.0 Nm s/rad. Without
    them franka-sim's idle position hold oscillates and the first torque command trips
    `joint_velocity_violation` (the real FR3 has rotor inertia and friction of this order: its
    motors' reflected inertia is of the order of 0.1 kg m^2 per joint);
  * saves the compiled model with mujoco.mj_saveLastXML. MuJoCo names the joints as the URDF
    does (joint1 .. joint7), which is what franka-sim looks for.

Prints one line `fr3 mjcf: OUT (njnt N, nbody B)` and exits 0; exit status 1 with a message when
the URDF cannot be read or compiled, or the model has not 7 hinge joints named joint1..joint7.
"""

from __future__ import annotations

import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

ARMATURE = 0.1  # kg m^2, every joint
DAMPING = 1.0  # Nm s/rad, every joint


def strip_urdf(text: str) -> str:
    root = ET.fromstring(text)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in list(link.findall(tag)):
                link.remove(element)
    mujoco_tag = ET.SubElement(root, "mujoco")
    ET.SubElement(mujoco_tag, "compiler", {"discardvisual": "true"})
    return ET.tostring(root, encoding="unicode")


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print("usage: build_fr3_mjcf.py FR3_URDF OUT.xml", file=sys.stderr)
        return 1
    urdf, out = Path(argv[1]), Path(argv[2])
    try:
        import mujoco
    except ImportError as e:
        print(f"build_fr3_mjcf: mujoco is not installed ({e})", file=sys.stderr)
        return 1
    try:
        text = strip_urdf(urdf.read_text(encoding="utf-8"))
    except (OSError, ET.ParseError) as e:
        print(f"build_fr3_mjcf: cannot read {urdf}: {e}", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        stripped = Path(tmp) / "fr3.urdf"
        stripped.write_text(text, encoding="utf-8")
        try:
            model = mujoco.MjModel.from_xml_path(str(stripped))
        except Exception as e:  # mujoco raises ValueError with the compiler's message
            print(f"build_fr3_mjcf: MuJoCo cannot compile {urdf}: {e}", file=sys.stderr)
            return 1
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    expected = [f"joint{i}" for i in range(1, 8)]
    hinge = all(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in range(model.njnt))
    if names != expected or not hinge:
        print(
            f"build_fr3_mjcf: {urdf}: expected 7 hinge joints {expected}, got {names}",
            file=sys.stderr,
        )
        return 1
    model.dof_armature[:] = ARMATURE
    model.dof_damping[:] = DAMPING
    out.parent.mkdir(parents=True, exist_ok=True)
    mujoco.mj_saveLastXML(str(out), model)
    print(f"fr3 mjcf: {out} (njnt {model.njnt}, nbody {model.nbody})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
