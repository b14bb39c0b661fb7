"""Execute a joint trajectory in MuJoCo at the control rate by joint-space tracking of the reference.

Control law, every physics step (the step equals the control period, 1/500 s):

* the arm's position actuators (PD: ``kp (ctrl - q) - kv qd``) get ``ctrl = q_ref + (kv / kp) qd_ref``,
  which turns their damping into velocity tracking: ``kp (q_ref - q) + kv (qd_ref - qd)``;
* feed-forward through ``qfrc_applied`` on the arm's dofs: MuJoCo's own bias forces (gravity, Coriolis,
  centrifugal: ``qfrc_bias`` of the current state), the joints' passive damping at ``qd_ref``, and the
  inertial term ``M qdd_ref`` (MuJoCo's mass matrix, armature included);
* the jaw actuator gets the jaw reference as is.

``mj_step1`` / ``mj_step2`` split the step so the feed-forward uses the bias of the state being
integrated. Tracking error is reported per segment: joint error (rad) and the cut_point position error
(m) between MuJoCo's site and Pinocchio's FK of the reference at the same instant.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from rosebot.control.frames import ARM_JOINTS, CUT_SITE, JAW_JOINT
from rosebot.control.robot import Robot
from rosebot.control.segments import Plan
from rosebot.sim.errors import SimError
from rosebot.sim.world.cable_branch import WoodBreak
from rosebot.sim.world.compliant_plant import WoodTable, wood_table
from rosebot.sim.world.scene import ARM_PREFIX, Scene

__all__ = ["WOOD_BREAK_EVERY", "WOOD_MAX_RATE_RAD_S", "ExecutionReport", "PhysicsWatch", "SegmentTracking", "StepHook",
           "TrackingController", "execute_plan"]

#: Called after every physics step with (scene, plan time s); may recompile the scene (cutting does).
StepHook = Callable[[Scene, float], None]
#: Compliant wood whose joints turn faster than this (rad/s) is unstable: 40 m/s at the end of a 4 cm segment,
#: where an arm moving under 1 m/s pushes it (a stable chain's fastest modes are damped within a step).
WOOD_MAX_RATE_RAD_S = 1000.0
#: The wood's bending strain is checked every this many steps (10 ms at 2 ms): bending changes far slower.
WOOD_BREAK_EVERY = 5


@dataclass(frozen=True)
class SegmentTracking:
    """Tracking of one segment: planned and wall time (s), joint error (rad) and cut_point error (m)."""

    name: str
    duration_s: float
    steps: int
    wall_s: float
    max_joint_error_rad: float
    rms_joint_error_rad: float
    max_position_error_m: float
    final_position_error_m: float

    def __post_init__(self) -> None:
        for name in ("duration_s", "steps", "wall_s", "max_joint_error_rad", "rms_joint_error_rad",
                     "max_position_error_m", "final_position_error_m"):
            if not getattr(self, name) >= 0:
                raise SimError(f"SegmentTracking.{name} must be >= 0, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        """Return the segment's tracking as a JSON-ready dict (s, rad, m)."""
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class ExecutionReport:
    """Per-segment tracking and the totals of one executed plan (s of simulated and wall time)."""

    segments: tuple[SegmentTracking, ...]
    sim_s: float
    wall_s: float
    q_final: np.ndarray
    #: The arm's joint angles (rad) after every step, (steps, 6).
    q_log: np.ndarray
    #: Why the physics could not carry the plan (MuJoCo's instability warning, time going back, a non-finite
    #: state), or None. Execution stops at the first such step: what follows it never ran.
    instability: str | None = None
    #: Compliant wood bent past its breaking strain during the plan, once per node (the most strain it saw).
    #: The model does not break the wood: it bends on, elastic, and the break is reported here.
    wood_breaks: tuple[WoodBreak, ...] = ()

    @property
    def completed(self) -> bool:
        """Return True when every step of the plan ran on a stable simulation."""
        return self.instability is None

    @property
    def max_joint_error_rad(self) -> float:
        """Return the largest joint tracking error over the plan (rad)."""
        return max(s.max_joint_error_rad for s in self.segments)

    @property
    def max_position_error_m(self) -> float:
        """Return the largest cut_point tracking error over the plan (m)."""
        return max(s.max_position_error_m for s in self.segments)


class TrackingController:
    """Joint-space tracking of (q, qd, qdd, jaw) references on a Scene's arm (see the module docstring).

    It owns ``data.qfrc_applied``: every step overwrites it (zero outside the arm's dofs).
    """

    def __init__(self, scene: Scene, feedforward: bool = True) -> None:
        self.scene = scene
        self.feedforward = feedforward
        self.model: mujoco.MjModel | None = None
        self.refresh()

    def refresh(self) -> None:
        """Return None; re-read addresses and gains from ``scene.model`` (after a recompile)."""
        m = self.scene.model
        self.model = m
        self.qadr = self.scene.arm_qpos_adr
        self.dadr = np.array([m.joint(ARM_PREFIX + j).dofadr[0] for j in ARM_JOINTS])
        self.act = np.array([m.actuator(ARM_PREFIX + j.removesuffix("_joint")).id for j in ARM_JOINTS])
        self.jaw_act = m.actuator(ARM_PREFIX + "jaw").id
        self.jaw_qadr = m.joint(ARM_PREFIX + JAW_JOINT).qposadr[0]
        kp = m.actuator_gainprm[self.act, 0]
        kv = -m.actuator_biasprm[self.act, 2]
        if np.any(kp <= 0):
            raise SimError(f"the arm's actuators must be position servos with kp > 0, got kp={kp}")
        self.kv_over_kp = kv / kp
        self.damping = m.dof_damping[self.dadr]
        self._acc = np.zeros(m.nv)
        self._Macc = np.zeros(m.nv)

    def apply(self, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray, jaw_ref: float) -> None:
        """Return None; set ctrl and qfrc_applied for one step (call between mj_step1 and mj_step2)."""
        if self.scene.model is not self.model:
            self.refresh()
        m, d = self.scene.model, self.scene.data
        d.ctrl[self.act] = q_ref + self.kv_over_kp * qd_ref
        d.ctrl[self.jaw_act] = jaw_ref
        d.qfrc_applied[:] = 0.0
        if self.feedforward:
            self._acc[:] = 0.0
            self._acc[self.dadr] = qdd_ref
            mujoco.mj_mulM(m, d, self._Macc, self._acc)
            d.qfrc_applied[self.dadr] = d.qfrc_bias[self.dadr] + self._Macc[self.dadr] + self.damping * qd_ref

    def q(self) -> np.ndarray:
        """Return the arm's current joint angles (rad)."""
        return self.scene.data.qpos[self.qadr].copy()


#: MuJoCo's warnings of a bad state (it resets the simulation after each), with what went bad.
_BAD_STATE_WARNINGS = ((mujoco.mjtWarning.mjWARN_BADQPOS, "position"), (mujoco.mjtWarning.mjWARN_BADQVEL, "velocity"),
                       (mujoco.mjtWarning.mjWARN_BADQACC, "acceleration"))


class PhysicsWatch:
    """Watches a Scene's simulation step by step for what MuJoCo reports or hides: instability.

    MuJoCo warns (``data.warning[mjWARN_BADQACC]``, and ``BADQPOS``/``BADQVEL``) when a state is NaN, infinite
    or huge, then resets it: the arm jumps home and time goes back to 0. ``check_step`` returns why a step went wrong:
    a new instability warning, time not advancing by exactly one timestep, or a non-finite state.
    A recompiled scene (a cut) brings new data: the watch follows it.

    Compliant wood is watched too: a wood joint turning faster than ``WOOD_MAX_RATE_RAD_S`` is an instability
    (every step), and wood bent past its breaking strain (checked every ``WOOD_BREAK_EVERY`` steps) is collected
    in ``wood_breaks`` (not an instability: the model's wood bends on; the caller reports it).
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._data = None
        self._tables: tuple[mujoco.MjModel, list[WoodTable]] | None = None
        self._breaks: dict[tuple[str, int], WoodBreak] = {}
        self._steps = 0
        self._sync()

    @property
    def wood_breaks(self) -> list[WoodBreak]:
        """Return every wood node seen bent past its breaking strain, once each, at the most strain seen."""
        return list(self._breaks.values())

    def _sync(self) -> None:
        d = self.scene.data
        self._data = d
        self._warnings = [int(d.warning[w].number) for w, _ in _BAD_STATE_WARNINGS]
        self._time = float(d.time)

    def check_step(self) -> str | None:
        """Return None when the step just taken was sound, else one line saying what went wrong (sim time in s)."""
        d, dt = self.scene.data, float(self.scene.model.opt.timestep)
        if d is not self._data:
            self._sync()
        for k, (w, what) in enumerate(_BAD_STATE_WARNINGS):
            n = int(d.warning[w].number)
            if n > self._warnings[k]:
                dof = int(d.warning[w].lastinfo)
                self._warnings[k] = n
                return (f"MuJoCo: NaN, Inf or huge {what} at DOF {dof} ({_dof_owner(self.scene.model, dof)}) at "
                        f"t = {self._time + dt:.4f} s; the simulation was unstable and MuJoCo reset its state")
        if not abs(float(d.time) - (self._time + dt)) <= 1e-9 + 1e-12 * abs(self._time):
            return f"sim time went from {self._time:.4f} s to {float(d.time):.4f} s in one step of {dt} s"
        self._time = float(d.time)
        return self._finite(d) or self._wood(d)

    def _wood(self, d: mujoco.MjData) -> str | None:
        """Return why the compliant wood is unsound now (too fast), or None; collect wood bent past breaking."""
        if not self.scene.compliant:
            return None
        m = self.scene.model
        if self._tables is None or self._tables[0] is not m:
            self._tables = (m, [wood_table(m, cp) for cp in self.scene.compliant])
        for table in self._tables[1]:
            if not table.awake(d):  # asleep: frozen, as sound as when it fell asleep
                continue
            rate = np.abs(d.qvel[table.dofs])
            k = int(np.argmax(rate)) if len(rate) else 0
            if len(rate) and rate[k] > WOOD_MAX_RATE_RAD_S:
                dof = int(table.dofs[k])
                return (f"compliant wood unstable: DOF {dof} ({_dof_owner(m, dof)}) turning at {rate[k]:.0f} rad/s "
                        f"(> {WOOD_MAX_RATE_RAD_S:.0f}) at t = {float(d.time):.4f} s")
        self._steps += 1
        if self._steps % WOOD_BREAK_EVERY:
            return None
        for table in self._tables[1]:
            if not table.awake(d):
                continue
            for b in table.breaks(d):
                key = (b.cable, b.node)
                if key not in self._breaks or b.strain > self._breaks[key].strain:
                    self._breaks[key] = b
        return None

    def check_hooks(self) -> str | None:
        """Return None when the step hooks left a sound state (a recompile keeps time and state), else why not."""
        d = self.scene.data
        if d is self._data:
            return None
        previous = self._time
        self._sync()
        if abs(self._time - previous) > 1e-9:
            return f"sim time jumped from {previous:.4f} s to {self._time:.4f} s over a recompile of the scene"
        return self._finite(d)

    @staticmethod
    def _finite(d: mujoco.MjData) -> str | None:
        for name in ("qpos", "qvel", "qacc"):
            bad = np.flatnonzero(~np.isfinite(getattr(d, name)))
            if bad.size:
                return f"non-finite {name} at index {int(bad[0])} at t = {float(d.time):.4f} s"
        return None


def _dof_owner(model: mujoco.MjModel, dof: int) -> str:
    """Return the name of the body that owns degree of freedom ``dof``."""
    if not 0 <= dof < model.nv:
        return "unknown body"
    return model.body(int(model.dof_bodyid[dof])).name or f"body {int(model.dof_bodyid[dof])}"


def execute_plan(scene: Scene, plan: Plan, robot: Robot, hooks: Sequence[StepHook] = (),
                 feedforward: bool = True, settle_s: float = 0.0) -> ExecutionReport:
    """Return the ExecutionReport of tracking ``plan`` in ``scene`` step by step (one step per control period).

    ``hooks`` run after every step (cutting, video). ``settle_s`` (s) holds the final reference afterwards.
    Every step is watched (:class:`PhysicsWatch`): at the first unsound step execution stops and the report's
    ``instability`` says why.
    """
    if not isinstance(plan, Plan):
        raise SimError(f"plan must be a Plan, got {type(plan).__name__}")
    if settle_s < 0:
        raise SimError(f"settle_s must be >= 0 (s), got {settle_s}")
    dt = float(scene.model.opt.timestep)
    rate_dt = robot.limits.dt
    if abs(dt - rate_dt) > 1e-9:
        raise SimError(f"the scene's timestep {dt} s must equal the control period {rate_dt} s")
    ctl = TrackingController(scene, feedforward)
    T_wb = scene.T_world_base
    site = ARM_PREFIX + CUT_SITE
    n_steps = int(np.ceil(plan.duration / dt - 1e-9)) + int(round(settle_s / dt))
    starts = plan.starts
    seg_of_step = []
    errs_q, errs_p, q_log = [], [], []
    wall_seg = np.zeros(len(plan.segments))
    t0_all = time.perf_counter()
    ref = plan.state(0.0)
    watch = PhysicsWatch(scene)
    instability = None
    for k in range(1, n_steps + 1):
        t_wall = time.perf_counter()
        # Step k runs from t_(k-1) to t_k: it is driven by the reference at t_(k-1) and judged at t_k.
        t = min(k * dt, plan.duration)
        seg = plan.segment_index(t - 0.5 * dt) if k * dt <= plan.duration + 1e-12 else len(plan.segments) - 1
        m, d = scene.model, scene.data
        mujoco.mj_step1(m, d)
        ctl.apply(*ref)
        mujoco.mj_step2(m, d)
        instability = watch.check_step()
        if instability is not None:
            break
        for hook in hooks:
            hook(scene, k * dt)
        instability = watch.check_hooks()
        if instability is not None:
            break
        if scene.model is not ctl.model:  # a hook recompiled the scene (a cut)
            ctl.refresh()
        # After mj_step2, qpos is at t_k but site positions are still those of t_(k-1) (computed in step 1).
        p_ref = T_wb[:3, :3] @ robot.fk(ref[0])[:3, 3] + T_wb[:3, 3]
        errs_p.append(float(np.linalg.norm(scene.data.site(site).xpos - p_ref)))
        ref = plan.state(t)
        q = scene.data.qpos[ctl.qadr]
        q_log.append(q.copy())
        errs_q.append(float(np.max(np.abs(q - ref[0]))))
        seg_of_step.append(seg)
        wall_seg[seg] += time.perf_counter() - t_wall
    seg_arr = np.array(seg_of_step)
    eq, ep = np.array(errs_q), np.array(errs_p)
    reports = []
    for i, s in enumerate(plan.segments):
        mask = seg_arr == i
        if not np.any(mask):
            reports.append(SegmentTracking(s.name, s.duration, 0, 0.0, 0.0, 0.0, 0.0, 0.0))
            continue
        reports.append(SegmentTracking(
            name=s.name, duration_s=float(starts[i + 1] - starts[i]), steps=int(mask.sum()),
            wall_s=float(wall_seg[i]), max_joint_error_rad=float(eq[mask].max()),
            rms_joint_error_rad=float(np.sqrt(np.mean(eq[mask] ** 2))),
            max_position_error_m=float(ep[mask].max()), final_position_error_m=float(ep[mask][-1])))
    return ExecutionReport(tuple(reports), sim_s=len(q_log) * dt, wall_s=time.perf_counter() - t0_all,
                           q_final=ctl.q(), q_log=np.array(q_log).reshape(-1, 6), instability=instability,
                           wood_breaks=tuple(watch.wood_breaks))
