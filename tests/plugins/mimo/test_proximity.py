"""A limb's gaps to other body parts are distance queries: exact on hand-made geometry, continuous as it turns."""

from __future__ import annotations

import mujoco
import numpy as np
from egosim_mimo.proximity import LimbGaps
from egosim_mimo.replay import contacts_message

XML = """
<mujoco>
  <worldbody>
    <body name="sole" pos="0 0 0"><geom name="sole" type="box" size="0.03 0.02 0.005"/></body>
    <body name="mitten" pos="0 0 0.1">
      <joint name="slide" type="slide" axis="0 0 1"/><joint name="turn" type="hinge" axis="0 0 1"/>
      <geom name="mitten" type="box" size="0.02 0.015 0.006"/>
    </body>
    <body name="far" pos="0.5 0 0"><geom type="sphere" size="0.01"/></body>
  </worldbody>
</mujoco>
"""


def test_box_gaps_are_exact_at_every_turn_and_only_within_reach():
    m = mujoco.MjModel.from_xml_string(XML)
    d = mujoco.MjData(m)
    m.geom_margin[:] = 0.01
    gaps = LimbGaps(m, [m.body("mitten").id], reach=0.01)
    assert gaps.covers(m.body("mitten").id, m.body("sole").id) and gaps.covers(m.body("sole").id, m.body("mitten").id)
    base = 0.1 - 0.005 - 0.006  # the mitten's underside above the sole's top at slide = 0
    for turn in np.radians(np.arange(0, 180, 7.5)):
        for gap_mm in (0.5, 2.2, 6.0):
            d.qpos[:] = [gap_mm / 1000 - base, turn]
            mujoco.mj_kinematics(m, d)
            found = gaps.gaps(m, d)
            assert len(found) == 1 and abs(found[0].distance * 1000 - gap_mm) < 1e-3, (np.degrees(turn), gap_mm)
            message = contacts_message(m, d, None, gaps)["contacts"]
            assert [c["bodies"] for c in message] == [["sole", "mitten"]]
            assert abs(message[0]["distance"] * 1000 - gap_mm) < 1e-3 and message[0]["force"] == 0.0
    d.qpos[:] = [0.012 - base, 0.3]  # 12 mm: beyond the reach
    mujoco.mj_kinematics(m, d)
    assert gaps.gaps(m, d) == []


def test_the_pairs_are_the_ones_mujoco_collides(body6):
    """Every limb contact MuJoCo's own pair filter lets through (a wide margin, random poses) is one LimbGaps
    measures: none of a limb's gaps is left to the margin contacts."""
    from egosim_mimo.bodymap import limb_body_ids

    m = mujoco.MjModel.from_xml_string(body6[0].xml)
    limbs = set(limb_body_ids(m))
    gaps = LimbGaps(m, limbs, reach=0.05)
    m.geom_margin[:] = 0.05
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    lo, hi = m.jnt_range[1:].T
    seen = set()
    for _ in range(20):
        d.qpos[7:] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        for c in d.contact[: d.ncon]:
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if (b1 in limbs or b2 in limbs) and b1 != b2 and 0 not in (b1, b2):
                assert gaps.covers(b1, b2), (m.body(b1).name, m.body(b2).name)
                seen.add((min(b1, b2), max(b1, b2)))
    measured = {(min(a, b), max(a, b)) for a, b in gaps.body_pairs}
    assert seen and seen <= measured
