"""Compile the infant model for a calibration and expose the indices everything else needs.

Muscle `lengthrange`s are sampled over the joint ranges here (MuJoCo's own lengthrange computation simulates
every actuator and takes seconds); the samples also give each unit's physiological length bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from egosim.calibration import BodyCalibration
from egosim.keypoints import BODY_25

from egosim_emfant.anatomy import all_joints, couplings, segment_names
from egosim_emfant.geometry import Layout, body_mass, build_layout
from egosim_emfant.mjcf import MattressGeom, build_mjcf
from egosim_emfant.muscles import all_muscles

#: Random joint-space samples used to find each tendon's length range (plus per-joint extremes).
LENGTH_SAMPLES = 4000


@dataclass
class InfantModel:
    model: mujoco.MjModel
    layout: Layout
    xml: str
    joint_names: list[str]  # the 41 hinges, model order
    segment_names: list[str]  # the 17 bodies
    tendon_names: list[str]
    qpos_adr: np.ndarray  # (41,) qpos address of each hinge
    dof_adr: np.ndarray  # (41,) dof address
    keypoint_site: np.ndarray  # (25,) site id per BODY_25 name
    master_of: dict[int, tuple[int, float]]  # hinge index -> (master hinge index, coefficient)
    lengthranges: dict[str, tuple[float, float]]
    has_muscles: bool
    pd_actuator: np.ndarray | None = None  # (41,) actuator id of each hinge's engine PD, None when built without
    root_actuator: np.ndarray | None = None  # (6,) root PD actuators (x, y, z, rx, ry, rz in the reference frame)

    @property
    def n_muscles(self) -> int:
        """Muscle actuators come first (ids 0..n_muscles-1); engine PD actuators, if any, follow."""
        return len(self.tendon_names) if self.has_muscles else 0

    @property
    def independent(self) -> list[int]:
        return [i for i in range(len(self.joint_names)) if i not in self.master_of]

    def coupled_hinges(self, q_hinges: np.ndarray) -> np.ndarray:
        """Fill the dependent hinges from their masters (arrays of shape (..., 41))."""
        q = np.array(q_hinges, dtype=np.float64)
        for dep, (master, coef) in self.master_of.items():
            q[..., dep] = coef * q[..., master]
        return q

    def hinge_ranges(self) -> np.ndarray:
        return self.model.jnt_range[[self.model.joint(n).id for n in self.joint_names]].copy()


def build_model(
    cal: BodyCalibration,
    *,
    muscles: bool = True,
    tendons: bool = True,
    floor_z: float = -10.0,
    lengthranges: dict[str, tuple[float, float]] | None = None,
    shoulder_drop: float = 0.0,
    pd_actuators: bool = False,
    rhythms: bool = True,
    mattress: MattressGeom | None = None,
    world: tuple[str, str] | None = None,
) -> InfantModel:
    """Compile the infant. The floor is static geometry (MuJoCo does not move world geoms at run time), so a
    model for a session is compiled with its floor height; pass the `lengthranges` of an earlier build to skip
    resampling them. `mattress`: a static mattress (its top, size and contact) above the floor; `world`: the eyes'
    scene (`mjcf.build_mjcf`). `rhythms`: couple the thorax to the lumbar spine and each girdle to its shoulder
    (`anatomy.couplings`)."""
    layout = build_layout(cal, body_mass(cal), shoulder_drop)
    ranges = lengthranges
    if ranges is None:
        bare = mujoco.MjModel.from_xml_string(build_mjcf(layout, cal.age_months, muscles=False, rhythms=rhythms))
        ranges = sample_lengthranges(bare)
    xml = build_mjcf(layout, cal.age_months, muscles=muscles, tendons=tendons, lengthranges=ranges, floor_z=floor_z,
                     pd_actuators=pd_actuators, rhythms=rhythms, mattress=mattress, world=world)  # fmt: skip
    model = mujoco.MjModel.from_xml_string(xml)
    names = [j.name for j in all_joints(cal.age_months)]
    # model order of hinges is body order; keep that so arrays line up with qpos
    order = sorted(names, key=lambda n: model.joint(n).id)
    qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in order])
    dadr = np.array([model.jnt_dofadr[model.joint(n).id] for n in order])
    sites = np.array([model.site(f"kp_{n}").id for n in BODY_25])
    idx = {n: i for i, n in enumerate(order)}
    master_of = {idx[c.dependent]: (idx[c.master], c.coef) for c in couplings(rhythms)}
    tendon_names = [f"{side}_{spec.name}" for side, spec in all_muscles()] if tendons else []
    pd = np.array([model.actuator(f"pd_{n}").id for n in order]) if pd_actuators else None
    root = (
        np.array([model.actuator(f"pd_root_{a}").id for a in ("tx", "ty", "tz", "rx", "ry", "rz")])
        if pd_actuators
        else None
    )
    return InfantModel(model, layout, xml, order, segment_names(), tendon_names, qadr, dadr, sites, master_of, ranges,
                       muscles and tendons, pd, root)  # fmt: skip


def sample_lengthranges(
    model: mujoco.MjModel, n: int = LENGTH_SAMPLES, seed: int = 0
) -> dict[str, tuple[float, float]]:
    """Min/max length of every tendon over random poses within the joint ranges (couplings respected)."""
    lengths = tendon_lengths_over_ranges(model, n, seed)
    out = {}
    for t in range(model.ntendon):
        lo, hi = float(lengths[:, t].min()), float(lengths[:, t].max())
        pad = max(0.05 * (hi - lo), 1e-4)
        out[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, t)] = (lo - pad, hi + pad)
    return out


def random_hinge_poses(model: mujoco.MjModel, n: int, seed: int) -> np.ndarray:
    """(n, nq) poses: hinges uniform in range, dependents from couplings, root at the reference pose."""
    rng = np.random.default_rng(seed)
    hinge_ids = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    q = np.tile(model.qpos0, (n, 1))
    lo, hi = model.jnt_range[hinge_ids, 0], model.jnt_range[hinge_ids, 1]
    adr = model.jnt_qposadr[hinge_ids]
    q[:, adr] = rng.uniform(lo, hi, size=(n, len(hinge_ids)))
    # a quarter of the samples push single joints to their extremes (one-joint muscles need those)
    k = n // 4
    for i in range(k):
        j = i % len(hinge_ids)
        q[i, adr] = 0.0
        q[i, adr[j]] = lo[j] if (i // len(hinge_ids)) % 2 == 0 else hi[j]
    for e in range(model.neq):
        if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT:
            dep, master = model.eq_obj1id[e], model.eq_obj2id[e]
            q[:, model.jnt_qposadr[dep]] = model.eq_data[e, 1] * q[:, model.jnt_qposadr[master]]
    return q


def tendon_lengths_over_ranges(model: mujoco.MjModel, n: int, seed: int) -> np.ndarray:
    data = mujoco.MjData(model)
    poses = random_hinge_poses(model, n, seed)
    out = np.empty((n, model.ntendon))
    for i, q in enumerate(poses):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        out[i] = data.ten_length
    return out
