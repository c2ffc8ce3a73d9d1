"""Small MJCF grippers the tests write themselves, and helpers shared by the MJCF-gripper tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

# A Panda-hand-shaped model (same bodies, joints, classes, pad boxes, tendon, equality and actuator as the
# Menagerie franka_emika_panda/hand.xml; its meshes replaced by boxes). Its actuator is 255 = OPEN.
PANDA_LIKE_HAND = """
<mujoco model="panda hand (test copy, boxes for meshes)">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast"/>
  <default>
    <default class="panda">
      <joint armature="0.1" damping="1" axis="0 0 1" range="-2.8973 2.8973"/>
      <general dyntype="none" biastype="affine" ctrlrange="-2.8973 2.8973" forcerange="-87 87"/>
      <default class="finger">
        <joint axis="0 1 0" type="slide" range="0 0.04"/>
      </default>
      <default class="visual">
        <geom type="box" contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="collision">
        <geom type="box" group="3"/>
        <default class="fingertip_pad_collision_1">
          <geom type="box" size="0.0085 0.004 0.0085" pos="0 0.0055 0.0445"/>
        </default>
        <default class="fingertip_pad_collision_2">
          <geom type="box" size="0.003 0.002 0.003" pos="0.0055 0.002 0.05"/>
        </default>
        <default class="fingertip_pad_collision_3">
          <geom type="box" size="0.003 0.002 0.003" pos="-0.0055 0.002 0.05"/>
        </default>
        <default class="fingertip_pad_collision_4">
          <geom type="box" size="0.003 0.002 0.0035" pos="0.0055 0.002 0.0395"/>
        </default>
        <default class="fingertip_pad_collision_5">
          <geom type="box" size="0.003 0.002 0.0035" pos="-0.0055 0.002 0.0395"/>
        </default>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="hand" childclass="panda" quat="0 0 0 1">
      <inertial mass="0.73" pos="-0.01 0 0.03" diaginertia="0.001 0.0025 0.0017"/>
      <geom class="visual" size="0.03 0.1 0.03" pos="0 0 0.028"/>
      <geom class="collision" size="0.03 0.1 0.028" pos="0 0 0.028"/>
      <body name="left_finger" pos="0 0 0.0584">
        <inertial mass="0.015" pos="0 0 0" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>
        <joint name="finger_joint1" class="finger"/>
        <geom class="visual" size="0.01 0.006 0.025" pos="0 0.0135 0.025"/>
        <geom class="collision" size="0.01 0.006 0.02" pos="0 0.0135 0.02"/>
        <geom class="fingertip_pad_collision_1"/>
        <geom class="fingertip_pad_collision_2"/>
        <geom class="fingertip_pad_collision_3"/>
        <geom class="fingertip_pad_collision_4"/>
        <geom class="fingertip_pad_collision_5"/>
      </body>
      <body name="right_finger" pos="0 0 0.0584" quat="0 0 0 1">
        <inertial mass="0.015" pos="0 0 0" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>
        <joint name="finger_joint2" class="finger"/>
        <geom class="visual" size="0.01 0.006 0.025" pos="0 0.0135 0.025"/>
        <geom class="collision" size="0.01 0.006 0.02" pos="0 0.0135 0.02"/>
        <geom class="fingertip_pad_collision_1"/>
        <geom class="fingertip_pad_collision_2"/>
        <geom class="fingertip_pad_collision_3"/>
        <geom class="fingertip_pad_collision_4"/>
        <geom class="fingertip_pad_collision_5"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="hand" body2="left_finger"/>
    <exclude body1="hand" body2="right_finger"/>
  </contact>
  <tendon>
    <fixed name="split">
      <joint joint="finger_joint1" coef="0.5"/>
      <joint joint="finger_joint2" coef="0.5"/>
    </fixed>
  </tendon>
  <equality>
    <joint joint1="finger_joint1" joint2="finger_joint2" solimp="0.95 0.99 0.001" solref="0.005 1"/>
  </equality>
  <actuator>
    <general class="panda" name="actuator8" tendon="split" forcerange="-100 100" ctrlrange="0 255"
      gainprm="0.01568627451 0 0" biasprm="0 -100 -10"/>
  </actuator>
</mujoco>
"""


PANDA_PADS = tuple(f"fingertip_pad_collision_{i}" for i in range(1, 6))


def write_panda_like_hand(folder: Path) -> Path:
    """`folder/franka_emika_panda/hand.xml` (a Menagerie-shaped folder, usable as MENAGERIE_ROOT)."""
    path = folder / "franka_emika_panda" / "hand.xml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(PANDA_LIKE_HAND)
    return path


def write_toml_hand(folder: Path, **overrides) -> Path:
    """A type = "mjcf" description of the test hand; overrides replace (None removes) keys."""
    write_panda_like_hand(folder)
    keys = {
        "type": '"mjcf"',
        "name": '"my_hand"',
        "mjcf": '"franka_emika_panda/hand.xml"',
        "actuator": '"actuator8"',
        "ctrl_open": "255",
        "ctrl_closed": "0",
        "left_pads": "[" + ", ".join(f'"left_finger/{p}"' for p in PANDA_PADS) + "]",
        "right_pads": "[" + ", ".join(f'"right_finger/{p}"' for p in PANDA_PADS) + "]",
        "base_body": '"hand"',
        "servo_kp": "2000",
    }
    keys.update(overrides)
    lines = [f"{k} = {v}" for k, v in keys.items() if v is not None and not k.startswith("[")]
    tables = [f"{k}\n{v}" for k, v in keys.items() if v is not None and k.startswith("[")]
    path = folder / "hand.toml"
    path.write_text("\n".join(lines + tables) + "\n")
    return path


def pad_corners_in_gref(model, data, geom_names: list[str]) -> np.ndarray:
    """Corners of the named box geoms in the g_ref frame (from the current kinematics)."""
    gref = data.body("g_ref")
    rotation = gref.xmat.reshape(3, 3)
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    out = []
    for name in geom_names:
        geom = model.geom(name).id
        corners = data.geom_xpos[geom] + (signs * model.geom_size[geom]) @ data.geom_xmat[geom].reshape(3, 3).T
        out.append((corners - gref.xpos) @ rotation)
    return np.concatenate(out)
