"""Forward dynamics at 1 kHz with joint-space PD tracking of the IK trajectory (gravity and floor contact on).

This is the per-step Python loop (option `tracker: python`); the default runs the same law inside MuJoCo, see
`tracking_engine.py`, which also reuses `Recording`, `contact_table` and `smooth_reference` from here.

Control law, every physics step (computed-torque form of a joint-space PD, so one pair of gains fits joints of
very different inertia):

    a* = q̈_ref + Kp·(q_ref ⊖ q) + Kd·(q̇_ref − q̇),   Kp = ω², Kd = 2ζω
    τ  = M(q)·a* + c(q, q̇) − τ_passive − τ_muscle        (applied as generalised forces)

with M from `mj_mulM`, gravity/Coriolis `c` = `qfrc_bias` and the passive and muscle forces of the previous step
compensated. MuJoCo then resolves contacts, joint limits and the coupling equalities. The free root gets the same
law as a *residual* wrench (`root_assist="residual"`, reported as a fraction of body weight), only its PD part
(`"pd"`: the floor must carry the weight), or nothing (`"none"`: pure physics; the body lies where it falls).
Muscles are present and produce their passive forces, but the PD torques are what move the body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from egosim.plugin import Progress, no_progress
from scipy.interpolate import CubicSpline

from egosim_emfant.model import InfantModel

ROOT_ASSIST = ("residual", "pd", "none")
#: Any generalised velocity above this (rad/s or m/s) means the simulation has blown up.
MAX_SPEED = 1e3


@dataclass
class Recording:
    """What the simulation logged: keypoints at the session's frames, streams at the output rate."""

    frame_keypoints: np.ndarray  # (T, 25, 3)
    frame_qpos: np.ndarray  # (T, nq)
    out_times: np.ndarray  # (N,) seconds since the first frame
    qpos: np.ndarray  # (N, nq)
    qvel: np.ndarray  # (N, nv)
    tendon_length: np.ndarray  # (N, 162)
    tendon_velocity: np.ndarray  # (N, 162)
    actuator_force: np.ndarray  # (N, nu)
    joint_torque: np.ndarray  # (N, nv) PD torques applied
    vestibular: np.ndarray  # (N, 6) accelerometer (m/s², head frame) + gyro (rad/s)
    contacts: list[np.ndarray] = field(default_factory=list)  # per sample: (n, 10) g1, g2, pos3, normal3, dist, fn
    steps: int = 0
    sim_seconds: float = 0.0
    tracking_rms_deg: float = float("nan")
    tracking_max_deg: float = float("nan")
    root_error_mm: float = float("nan")
    root_residual_body_weights: float = float("nan")
    max_speed: float = 0.0
    stable: bool = True
    # running sums of the tracking error over the sampled session frames (see `sample_frame`)
    _sq_err: float = field(default=0.0, repr=False)
    _max_err: float = field(default=0.0, repr=False)
    _root_err: float = field(default=0.0, repr=False)
    _n_err: int = field(default=0, repr=False)

    def sample_frame(self, fi: int, keypoints: np.ndarray, qpos: np.ndarray, error: np.ndarray, hinge_dofs) -> None:
        """Log session frame `fi`: its keypoints, qpos and tracking error (nv,: hinges by `hinge_dofs`, root first)."""
        self.frame_keypoints[fi] = keypoints
        self.frame_qpos[fi] = qpos
        err = error[hinge_dofs]
        self._sq_err += float(np.mean(err**2))
        self._max_err = max(self._max_err, float(np.max(np.abs(err))))
        self._root_err += float(np.linalg.norm(error[:3]))
        self._n_err += 1

    def finish(self, frames_done: int) -> None:
        """Tracking statistics; after a blow-up the frames not reached repeat the last state."""
        if frames_done < len(self.frame_keypoints):
            self.frame_keypoints[frames_done:] = self.frame_keypoints[max(frames_done - 1, 0)]
            self.frame_qpos[frames_done:] = self.frame_qpos[max(frames_done - 1, 0)]
        n = max(self._n_err, 1)
        self.tracking_rms_deg = float(np.degrees(np.sqrt(self._sq_err / n)))
        self.tracking_max_deg = float(np.degrees(self._max_err))
        self.root_error_mm = 1000.0 * self._root_err / n

    @classmethod
    def allocate(cls, n_frames: int, out_times: np.ndarray, nq: int, nv: int, nt: int, n_forces: int) -> Recording:
        """Zeroed buffers for `n_frames` session frames and one output sample per entry of `out_times`."""
        n = len(out_times)
        return cls(
            frame_keypoints=np.zeros((n_frames, 25, 3)),
            frame_qpos=np.zeros((n_frames, nq)),
            out_times=out_times,
            qpos=np.zeros((n, nq)),
            qvel=np.zeros((n, nv)),
            tendon_length=np.zeros((n, nt)),
            tendon_velocity=np.zeros((n, nt)),
            actuator_force=np.zeros((n, n_forces)),
            joint_torque=np.zeros((n, nv)),
            vestibular=np.zeros((n, 6)),
        )


def timeline(frame_times: np.ndarray, frame_qpos: np.ndarray, dt: float, output_rate_hz: float):
    """Steps and references of one tracking run: (t_frames, n_steps, t_ref, q_ref, frame_step, out_steps).

    A single frame is held for one second so the spline reference is defined."""
    t_frames = np.asarray(frame_times, dtype=np.float64) - float(frame_times[0])
    n_steps = int(round(t_frames[-1] / dt))
    t_ref, q_ref = t_frames, np.asarray(frame_qpos)
    if len(t_ref) == 1:
        t_ref, q_ref = np.array([0.0, 1.0]), np.repeat(q_ref, 2, axis=0)
    frame_step = np.round(t_frames / dt).astype(int)
    every = max(1, int(round(1.0 / (output_rate_hz * dt))))
    out_steps = np.arange(0, n_steps + 1, every)
    return t_frames, n_steps, t_ref, q_ref, frame_step, out_steps


class PDTracker:
    def __init__(
        self,
        im: InfantModel,
        frequency_hz: float = 12.0,
        damping_ratio: float = 1.0,
        root_assist: str = "residual",
        log_contacts: bool = True,
    ) -> None:
        if root_assist not in ROOT_ASSIST:
            from egosim.errors import InputError

            raise InputError(f"root_assist must be one of {ROOT_ASSIST}, got {root_assist!r}; fix the job options")
        self.im = im
        self.m = im.model
        self.d = mujoco.MjData(self.m)
        omega = 2 * np.pi * frequency_hz
        self.kp, self.kd = omega**2, 2 * damping_ratio * omega
        self.root_assist = root_assist
        self.log_contacts = log_contacts
        self.weight = float(self.m.body_mass.sum() * np.linalg.norm(self.m.opt.gravity))

    # -- reference -------------------------------------------------------------------------------------
    def _reference(self, frame_times: np.ndarray, frame_qpos: np.ndarray):
        """Splines of the root position and hinges; root orientation by slerp between frames."""
        cols = np.r_[0:3, self.im.qpos_adr]
        spline = CubicSpline(frame_times, frame_qpos[:, cols], axis=0)
        quats = frame_qpos[:, 3:7].copy()
        for i in range(1, len(quats)):  # keep the quaternion sign continuous for slerp
            if np.dot(quats[i], quats[i - 1]) < 0:
                quats[i] = -quats[i]
        return spline, cols, quats

    def _qref(self, t: np.ndarray, spline, cols, quats, frame_times) -> np.ndarray:
        q = np.tile(self.m.qpos0, (len(t), 1))
        q[:, cols] = spline(t)
        idx = np.clip(np.searchsorted(frame_times, t, side="right") - 1, 0, len(frame_times) - 2)
        span = frame_times[idx + 1] - frame_times[idx]
        u = np.clip((t - frame_times[idx]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
        nxt = np.minimum(idx + 1, len(quats) - 1)
        for k in range(len(t)):
            q[k, 3:7] = _slerp(quats[idx[k]], quats[nxt[k]], u[k])
        hinges = np.clip(q[:, self.im.qpos_adr], self.m.jnt_range[self._hinge_ids, 0],
                         self.m.jnt_range[self._hinge_ids, 1])  # fmt: skip
        q[:, self.im.qpos_adr] = self.im.coupled_hinges(hinges)
        return q

    @property
    def _hinge_ids(self) -> np.ndarray:
        return np.array([self.m.joint(n).id for n in self.im.joint_names])

    # -- simulation ------------------------------------------------------------------------------------
    def run(
        self,
        frame_times: np.ndarray,
        frame_qpos: np.ndarray,
        output_rate_hz: float,
        progress: Progress = no_progress,
    ) -> Recording:
        m, d = self.m, self.d
        dt = m.opt.timestep
        t_frames, n_steps, t_ref, q_ref, frame_step, out_steps = timeline(frame_times, frame_qpos, dt, output_rate_hz)
        spline, cols, quats = self._reference(t_ref, q_ref)
        nq, nv, nu, nt = m.nq, m.nv, m.nu, m.ntendon
        rec = Recording.allocate(len(t_frames), out_steps * dt, nq, nv, nt, nu)
        mujoco.mj_resetData(m, d)
        chunk = 200  # reference computed in blocks of steps
        q_blk = self._qref(np.arange(0, chunk + 2) * dt, spline, cols, quats, t_ref)
        d.qpos[:] = q_blk[0]
        mujoco.mj_differentiatePos(m, d.qvel, dt, q_blk[0], q_blk[1])
        kp, kd = self.kp, self.kd
        e = np.zeros(nv)
        v_prev = np.zeros(nv)
        v_next = np.zeros(nv)
        a_des = np.zeros(nv)
        tau = np.zeros(nv)
        a_fb = np.zeros(nv)
        root_fb = np.zeros(nv)
        residual = 0.0
        fi = oi = 0
        hinge_dofs = self.im.dof_adr
        # MjData arrays are fixed buffers: bind the views and functions once (this loop runs 1,000 times a second)
        qpos, qvel, applied = d.qpos, d.qvel, d.qfrc_applied
        bias, passive, actuator = d.qfrc_bias, d.qfrc_passive, d.qfrc_actuator
        step1, step2, diff_pos, mul_m = mujoco.mj_step1, mujoco.mj_step2, mujoco.mj_differentiatePos, mujoco.mj_mulM
        tmp = np.zeros(nv)
        inv_dt = 1.0 / dt
        assist = self.root_assist
        for k in range(n_steps + 1):
            j = k % chunk
            if j == 0 and k > 0:
                q_blk = self._qref((k - 1 + np.arange(0, chunk + 3)) * dt, spline, cols, quats, t_ref)[1:]
            qr, qr_next = q_blk[j], q_blk[j + 1]
            step1(m, d)
            # reference velocity (forward difference) and acceleration (difference of velocities)
            diff_pos(m, v_next, dt, qr, qr_next)
            if k == 0:
                v_prev[:] = v_next
            diff_pos(m, e, 1.0, qpos, qr)
            # a* = (v_next - v_prev)/dt + kp e + kd (v_next - qvel), without temporaries
            np.subtract(v_next, v_prev, out=a_des)
            a_des *= inv_dt
            np.multiply(e, kp, out=tmp)
            a_des += tmp
            np.subtract(v_next, qvel, out=tmp)
            tmp *= kd
            a_des += tmp
            v_prev[:] = v_next
            if assist == "none":
                a_des[:6] = 0.0  # no wish for the root: an unsupported root error must not feed the hinges
            mul_m(m, d, tau, a_des)
            tau += bias
            tau -= passive
            tau -= actuator
            if assist == "pd":  # feedback only on the root: the floor has to carry the weight
                a_fb[:6] = kp * e[:6] + kd * (v_next[:6] - qvel[:6])
                mul_m(m, d, root_fb, a_fb)
                tau[:6] = root_fb[:6]
            elif assist == "none":
                tau[:6] = 0.0
            applied[:] = tau
            residual += math.sqrt(tau[0] * tau[0] + tau[1] * tau[1] + tau[2] * tau[2])
            step2(m, d)
            if fi < len(frame_step) and k == frame_step[fi]:
                while fi < len(frame_step) and frame_step[fi] == k:
                    mujoco.mj_kinematics(m, d)
                    rec.sample_frame(fi, d.site_xpos[self.im.keypoint_site], d.qpos, e, hinge_dofs)
                    fi += 1
                if fi % 30 == 0:
                    progress(k / max(n_steps, 1), "1 kHz forward dynamics")
            if oi < len(out_steps) and k == out_steps[oi]:
                self._record(rec, oi, tau)
                oi += 1
            if k % 10 == 0:  # blow-up check (cheap enough every 10 ms)
                speed = float(np.abs(d.qvel).max())
                if not math.isfinite(speed) or speed > MAX_SPEED:
                    rec.stable = False
                    break
                rec.max_speed = max(rec.max_speed, speed)
        rec.steps = k + 1
        rec.sim_seconds = rec.steps * dt
        rec.finish(fi)
        rec.root_residual_body_weights = residual / max(rec.steps, 1) / self.weight
        return rec

    def _record(self, rec: Recording, i: int, tau: np.ndarray) -> None:
        d = self.d
        rec.qpos[i] = d.qpos
        rec.qvel[i] = d.qvel
        rec.tendon_length[i] = d.ten_length
        rec.tendon_velocity[i] = d.ten_velocity
        rec.actuator_force[i] = d.actuator_force
        rec.joint_torque[i] = tau
        rec.vestibular[i] = d.sensordata[:6]
        if self.log_contacts:
            rec.contacts.append(contact_table(self.m, d))


def smooth_reference(qpos: np.ndarray, fps: float, cutoff_hz: float | None) -> np.ndarray:
    """Zero-phase low-pass of an IK trajectory (root position, root quaternion components, hinges).

    Keypoint noise makes IK poses jitter from frame to frame; the PD law's feed-forward acceleration would turn
    that jitter into large, unphysical torques. Infant limb movement lies mostly below ~3 Hz."""
    if cutoff_hz is None or cutoff_hz <= 0 or len(qpos) < 16 or cutoff_hz >= 0.45 * fps:
        return qpos
    from scipy.signal import butter, sosfiltfilt

    out = qpos.copy()
    quat = out[:, 3:7]
    for i in range(1, len(quat)):  # sign continuity before filtering the components
        if np.dot(quat[i], quat[i - 1]) < 0:
            quat[i] = -quat[i]
    sos = butter(2, cutoff_hz, fs=fps, output="sos")
    out = sosfiltfilt(sos, out, axis=0)
    out[:, 3:7] /= np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    return out


def contact_table(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """(ncon, 10): geom1, geom2, position (3), normal from geom1 to geom2 (3), distance, normal force."""
    out = np.zeros((d.ncon, 10))
    force = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, force)
        out[i, 0], out[i, 1] = c.geom1, c.geom2
        out[i, 2:5] = c.pos
        out[i, 5:8] = c.frame[:3]
        out[i, 8] = c.dist
        out[i, 9] = force[0]
    return out


def _slerp(a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    dot = float(np.clip(np.dot(a, b), -1.0, 1.0))
    if dot > 0.9995:
        q = a + u * (b - a)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    q = (np.sin((1 - u) * theta) * a + np.sin(u * theta) * b) / np.sin(theta)
    return q / np.linalg.norm(q)
