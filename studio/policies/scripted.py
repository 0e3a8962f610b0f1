"""Scripted grasp-and-lift: a design-aware, open-loop controller (the graspability check).

For each object instance the planner (`grasp_plan.candidate_grasps`) offers a two-finger
scissor, thumb-opposed power wraps and thumb-index-middle pinches; `choose_grasps` runs each
candidate once in simulation (`grasp_trials`: grasp, lift, then a sweep of growing external
forces) and keeps the ones that hold best, cached per design; `ScriptedGrasp.plan` makes
the controller's table of them. At run time `ScriptedGrasp.targets` only moves the chosen
pose to the object's position and yaw (modulo the object's symmetry) and follows a fixed
timeline: approach above the object, descend, close, lift, hold. Given a goal in the palm
frame, `ScriptedGrasp.pick` takes, among the grasps that held as well as the best, the one
whose hold position is nearest to it. It is stateless and vectorized over a batch, so the
task can run it as a policy on its observations. Targets are in joint space: mount targets
relative to the home pose (`model.hand.MOUNT_JOINTS` order, [m] and [rad]) and 16 finger
joint targets (FINGERS x abd, mcp, pip, dip, [rad]); `finger_ctrl` maps them to the `tendon`
actuators.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from studio.atomic import write_bytes_atomic
from studio.design import FINGERS, HandDesign
from studio.errors import SimError
from studio.model.grasp_plan import GraspPose, candidate_grasps, pose_candidates
from studio.model.hand import HOME, Actuation, actuator_names, check_actuation
from studio.model.objects import INSTANCES, ObjectInstance
from studio.task.definition import FORCE_MAX_N

__all__ = [
    "CACHE_ENV",
    "FORCE_SWEEP",
    "LIFT_THRESHOLD",
    "PLANNER_VERSION",
    "TIE",
    "TIMELINE",
    "GraspChoice",
    "GraspResult",
    "ScriptedGrasp",
    "Timeline",
    "TrialResult",
    "choose_grasps",
    "finger_ctrl",
    "grasp_trials",
    "lift_rates",
    "liftable",
    "pose_errors",
    "pose_grasps",
    "run_grasp",
    "smoothstep",
    "timed_targets",
    "thumb_off",
]


@dataclass(frozen=True)
class Timeline:
    """Phase end times of the scripted grasp [s]."""

    approach: float = 0.6
    """Move above the object, fingers open."""
    descend: float = 1.1
    """Lower the hand to the grasp height."""
    close: float = 1.7
    """Close the jaws onto the object and squeeze."""
    lift: float = 2.5
    """Raise the hand by `lift_height`."""
    end: float = 3.0
    """Hold; the lift is judged here."""
    lift_height: float = 0.12
    """How far the hand rises [m]."""


TIMELINE = Timeline()
LIFT_THRESHOLD = 0.05
"""Lift height that counts as lifted [m]: only a held object is that far off the table."""
PLANNER_VERSION = 4
"""Revision of the candidates and the trial, part of every cache key: raise it whenever
`candidate_grasps` or the trial changes (the cache stores candidate indices). 4: force
stages over the benchmark v3 range."""
_STAGE_N = (1.0, 2.0, 4.0, 8.0, 15.0, 22.0, 30.0)  # at FORCE_MAX_N = 30 N
FORCE_SWEEP: tuple[tuple[tuple[float, float, float], float], ...] = tuple(
    (direction, magnitude * FORCE_MAX_N / 30.0) for direction, magnitude in zip(
        ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0),
         (0.0, -1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)), _STAGE_N, strict=True))
"""The trial's force stages after the hold: (world direction, magnitude [N]), each
`STAGE_S` long, in the grasp frame (hand yaw 0): a roughly geometric ramp over the metric's
force range (`studio.task.definition.FORCE_MAX_N`), so that the stages held in a row rank
precision grasps (which give way at a few newtons) and wraps (tens) alike."""
STAGE_S = 0.2
"""Length of one force stage of the trial [s]."""
START_SETTLE_S = 0.4
"""Hand and object settle at the home pose before a trial starts, as in the task [s]."""
SETTLE_S = 1.0
"""Quiet hold after the timeline's end before the force stages [s]: a held object can still
creep deeper into the hand for a second (the barbell by 4 cm), and its hold position is
taken after it."""
HOLD_TOL = 0.02
"""How far the object may move from its hold position (palm frame) and still count as held
through a force stage [m]: the task's position tolerance."""
TIE = 1.0 / (len(FORCE_SWEEP) + 1)
"""Grasps that score within TIE of the best are all kept; `pick` chooses among them [1]."""
CACHE_ENV = "STUDIO_GRASP_CACHE"
"""Environment variable naming a folder for the on-disk trial cache (unset: memory only)."""


def smoothstep(x: np.ndarray) -> np.ndarray:
    """0 below 0, 1 above 1, the cubic 3x^2 - 2x^3 between: the timeline's ease in and out."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class TrialResult:
    """One candidate's simulated trial (object at the origin, hand yaw 0)."""

    label: str
    """The candidate (`GraspPose.label`)."""
    kind: str
    """Its grasp kind."""
    lifted: bool
    """Object at least `LIFT_THRESHOLD` above its rest height at the timeline's end and
    after the quiet hold (`SETTLE_S`)."""
    stages: int
    """Force stages of `FORCE_SWEEP` held in a row (object within `HOLD_TOL`)."""
    score: float
    """lifted x (1 + stages) / (1 + len(FORCE_SWEEP)) [0, 1]."""
    hold: tuple[float, float, float]
    """Object centre in the palm frame (`palm_center` site) after the quiet hold [m]."""
    thumb: bool
    """The thumb touches the object after the quiet hold."""
    hold_quat: tuple[float, float, float, float] | None = None
    """Object orientation in the palm frame after the quiet hold (w, x, y, z, w >= 0); None
    in trial caches written before it was recorded."""


@dataclass(frozen=True)
class GraspChoice:
    """The trials of one instance and the grasps kept."""

    instance: str
    """Instance key."""
    trials: tuple[TrialResult, ...]
    """Every candidate's trial, `candidate_grasps` order."""
    kept: tuple[int, ...]
    """Candidates within `TIE` of the best score, best first (thumb-opposed first on a
    tie); the first is the default grasp."""


def timed_targets(pose: GraspPose, timeline: Timeline, t: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Mount (T, 6) and finger (T, 16) targets of one pose on an object at the origin, as
    the task applies them: sampled once per control step one step ahead and held, the
    mount's moves limited to the task's mount speed and turn rate."""
    from studio.task.definition import TaskConfig

    cfg = TaskConfig()
    one = ScriptedGrasp.fixed((pose,), timeline)
    dt = float(t[1] - t[0]) if len(t) > 1 else cfg.control_dt
    per = max(1, int(round(cfg.control_dt / dt)))
    tk = t[::per]
    mount, fingers = one.targets(np.zeros(len(tk), dtype=int), np.zeros((len(tk), 3)),
                                 np.zeros(len(tk)), tk + cfg.control_dt)
    rate = np.array([cfg.mount_speed] * 3 + [cfg.mount_turn_rate] * 3) * cfg.control_dt
    held = np.zeros_like(mount)
    cur = np.zeros(6)
    for k in range(len(tk)):
        cur = cur + np.clip(mount[k] - cur, -rate, rate)
        held[k] = cur
    idx = np.minimum(np.arange(len(t)) // per, len(tk) - 1)
    return held[idx], fingers[idx]


def grasp_trials(design: HandDesign, instance: ObjectInstance,
                 poses: Sequence[GraspPose], timeline: Timeline = TIMELINE
                 ) -> tuple[TrialResult, ...]:
    """Run each pose once on `instance` (joint actuation): the timeline, then the force
    stages of `FORCE_SWEEP`; all poses in one serial `mujoco.rollout` call on the calling
    thread (`choose_grasps` runs instances side by side)."""
    from studio.model.scene import scene_spec

    model = scene_spec(design, instance).compile()
    data = mujoco.MjData(model)
    dt = model.opt.timestep
    n_script = int(round(timeline.end / dt))
    n_stage = int(round(STAGE_S / dt))
    n_settle = int(round(SETTLE_S / dt))
    n = n_script + n_settle + n_stage * len(FORCE_SWEEP)
    t = np.arange(n) * dt
    body = model.body("object").id
    nu, nbody = model.nu, model.nbody
    control = np.zeros((len(poses), n, nu + 6 * nbody))
    for i, pose in enumerate(poses):
        mount, fingers = timed_targets(pose, timeline, t)
        control[i, :, :nu] = np.concatenate([mount, fingers], axis=1)
        for k, (direction, magnitude) in enumerate(FORCE_SWEEP):
            sl = slice(n_script + n_settle + k * n_stage,
                       n_script + n_settle + (k + 1) * n_stage)
            control[i, sl, nu + 6 * body: nu + 6 * body + 3] = magnitude * np.array(direction)
    mujoco.mj_resetData(model, data)
    adr = model.joint("object_free").qposadr[0]
    data.qpos[adr + 2] = instance.rest_height
    # Start as the task does: hand and object settle for START_SETTLE_S at the home pose.
    mujoco.mj_forward(model, data)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    data.ctrl[:] = np.clip(data.actuator_length, lo, hi)
    for _ in range(int(round(START_SETTLE_S / dt))):
        mujoco.mj_step(model, data)
    data.qvel[:] = 0.0
    data.time = 0.0
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    cspec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
    with rollout.Rollout(nthread=0) as pool:
        states, _ = pool.rollout([model] * len(poses), [mujoco.MjData(model)],
                                 np.tile(state0, (len(poses), 1)),
                                 control, control_spec=cspec, nstep=n)
    site = model.site("palm_center").id
    thumb = {model.body(f"thumb_{k}").id for k in ("proximal", "middle", "distal")}
    at = [n_script + n_settle - 1] + [n_script + n_settle + (k + 1) * n_stage - 1
                                      for k in range(len(FORCE_SWEEP))]
    out = []
    for i, pose in enumerate(poses):
        rel, touched, quat = [], False, np.array([1.0, 0.0, 0.0, 0.0])
        for j, step in enumerate(at):
            mujoco.mj_setState(model, data, states[i, step], spec)
            mujoco.mj_kinematics(model, data)
            rot = data.site_xmat[site].reshape(3, 3)
            rel.append(rot.T @ (data.xpos[body] - data.site_xpos[site]))
            if j == 0:
                mujoco.mju_mat2Quat(quat, (rot.T @ data.xmat[body].reshape(3, 3)).ravel())
                quat *= -1.0 if quat[0] < 0 else 1.0
                mujoco.mj_forward(model, data)
                touched = any(
                    {int(model.geom_bodyid[c.geom1]), int(model.geom_bodyid[c.geom2])}
                    & thumb and body in (model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2])
                    for c in data.contact[:data.ncon])
        lift = float(min(states[i, n_script - 1, 1 + adr + 2],
                         states[i, n_script + n_settle - 1, 1 + adr + 2]) - instance.rest_height)
        lifted = bool(np.isfinite(lift) and lift > LIFT_THRESHOLD)
        held = 0
        if lifted:
            for r in rel[1:]:
                if not np.linalg.norm(r - rel[0]) < HOLD_TOL:
                    break
                held += 1
        score = (1 + held) / (1 + len(FORCE_SWEEP)) if lifted else 0.0
        out.append(TrialResult(pose.label, pose.kind, lifted, held, score,
                               (float(rel[0][0]), float(rel[0][1]), float(rel[0][2])),
                               bool(touched),
                               (float(quat[0]), float(quat[1]), float(quat[2]),
                                float(quat[3]))))
    return tuple(out)


def _cache_key(design: HandDesign, timeline: Timeline,
               instances: Sequence[ObjectInstance], candidates: str = "grasp") -> str:
    """Hash of everything a trial depends on: the design's parameters, the objects, the
    timeline, the physics step, the planner revision and the candidate set."""
    from studio.model.hand import TIMESTEP

    doc: dict = {"planner": PLANNER_VERSION, "design": design.parameters(), "timestep": TIMESTEP,
           "timeline": asdict(timeline), "sweep": FORCE_SWEEP, "stage": STAGE_S,
           "settle": SETTLE_S, "start": START_SETTLE_S,
           "objects": [(i.key, i.mass, i.friction, i.dimensions) for i in instances]}
    if candidates != "grasp":  # the grasp set keeps the keys of the caches written before
        doc["candidates"] = candidates
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:20]


_MEMORY: dict[str, tuple[GraspChoice, ...]] = {}


def _trial_fields(t: dict) -> dict:
    """A cached trial's JSON fields with the tuples JSON turned into lists restored."""
    out = {**t, "hold": tuple(t["hold"])}
    if out.get("hold_quat") is not None:
        out["hold_quat"] = tuple(out["hold_quat"])
    return out


def _keep(trials: Sequence[TrialResult]) -> tuple[int, ...]:
    best = max(t.score for t in trials)
    if best <= 0.0:
        return (0,)  # nothing lifts: the scissor, as before
    ok = [i for i, t in enumerate(trials) if t.score >= best - TIE + 1e-9]
    return tuple(sorted(ok, key=lambda i: (-trials[i].score, trials[i].kind == "scissor", i)))


CANDIDATE_SETS = {"grasp": candidate_grasps, "poses": pose_candidates}
"""Candidate grasp sets by name: the benchmark's, and the goal-pose planner's superset."""


def choose_grasps(design: HandDesign, timeline: Timeline = TIMELINE,
                  instances: Sequence[ObjectInstance] = INSTANCES, nthread: int | None = None,
                  cache_dir: str | os.PathLike[str] | None = None,
                  candidates: str = "grasp") -> tuple[GraspChoice, ...]:
    """Trials of every candidate grasp (`CANDIDATE_SETS[candidates]`) of `design` on
    `instances`, cached in memory and, with `cache_dir` (default: the `STUDIO_GRASP_CACHE`
    folder if set), on disk as `<key>.json`, the key hashing design, objects, timeline,
    planner revision and candidate set. The instances' trials run on `nthread` threads
    (default: one per core), one instance per thread at a time; each instance's trials are
    one serial rollout, so the results do not depend on the thread count."""
    make = CANDIDATE_SETS[candidates]
    key = _cache_key(design, timeline, instances, candidates)
    if key in _MEMORY:
        return _MEMORY[key]
    folder = cache_dir if cache_dir is not None else os.environ.get(CACHE_ENV) or None
    path = Path(folder) / f"{key}.json" if folder else None
    choices: tuple[GraspChoice, ...] | None = None
    if path is not None and path.is_file():
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            choices = tuple(
                GraspChoice(c["instance"], tuple(TrialResult(**_trial_fields(t))
                                                 for t in c["trials"]), tuple(c["kept"]))
                for c in doc["choices"])
        except (OSError, ValueError, KeyError, TypeError):
            choices = None  # unreadable: run the trials again and rewrite it
    if choices is None:
        def one(inst: ObjectInstance) -> GraspChoice:
            trials = grasp_trials(design, inst, make(design, inst), timeline)
            return GraspChoice(inst.key, trials, _keep(trials))

        workers = max(1, min(len(instances), nthread or os.cpu_count() or 1))
        if workers == 1:
            choices = tuple(one(inst) for inst in instances)
        else:  # rollout and compile release the GIL: the instances run side by side
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=workers) as pool:
                choices = tuple(pool.map(one, instances))
        if path is not None:
            doc = {"planner": PLANNER_VERSION, "design": design.parameters(),
                   "choices": [asdict(c) for c in choices]}
            write_bytes_atomic(path, json.dumps(doc, indent=1).encode())
    if len(_MEMORY) > 64:
        _MEMORY.clear()
    _MEMORY[key] = choices
    return choices


POSE_ROT_TOL = 0.4
"""A trial holds a goal pose when its hold orientation is within this angle of it [rad]:
the task's default rotation tolerance (`TaskConfig.rot_tol`)."""


def pose_errors(instance: ObjectInstance, trials: Sequence[TrialResult]) -> np.ndarray:
    """Angle from each trial's hold orientation to each goal pose of `instance` modulo its
    pose symmetry (`studio.task.poses`) [rad], [n_trials, n_poses]; inf where a trial has
    no recorded orientation."""
    from studio.model.objects import symmetry_quats
    from studio.task.poses import POSES, pose_quat, pose_symmetry
    from studio.task.rotations import symmetric_rotation_error

    out = np.full((len(trials), len(POSES)), np.inf)
    sym = pose_symmetry(instance.name, symmetry_quats(instance))
    have = [i for i, t in enumerate(trials) if t.hold_quat is not None]
    if not have:
        return out
    q = np.array([trials[i].hold_quat for i in have], dtype=float)
    for p, name in enumerate(POSES):
        if sym.free:
            out[have, p] = 0.0
            continue
        goal = np.tile(pose_quat(instance.name, name), (len(have), 1))
        out[have, p] = symmetric_rotation_error(q, goal, sym.symmetries, sym.axis)
    return out


def pose_grasps(instance: ObjectInstance, trials: Sequence[TrialResult]) -> tuple[int, ...]:
    """For each goal pose (`POSES` order), the candidate the scripted controller runs:
    among the trials that lifted with their hold within `POSE_ROT_TOL` of the pose, the
    best score (then the smaller angle); if none, the lifted trial nearest the pose; if
    nothing lifted, candidate 0."""
    err = pose_errors(instance, trials)
    lifted = np.array([t.lifted for t in trials])
    score = np.array([t.score for t in trials])
    out = []
    for p in range(err.shape[1]):
        ok = np.flatnonzero(lifted & (err[:, p] < POSE_ROT_TOL))
        if ok.size:
            out.append(int(min(ok.tolist(), key=lambda i: (-score[i], err[i, p]))))
        elif lifted.any():
            cand = np.flatnonzero(lifted)
            out.append(int(cand[np.argmin(err[cand, p])]))
        else:
            out.append(0)
    return tuple(out)


def candidate_index(candidates: Sequence[GraspPose], label: str, cell: str) -> int:
    """Position of the candidate labelled `label` among `candidates` (of cell `cell`: an
    instance, or instance/pose); SimError naming the labels allowed."""
    labels = [c.label for c in candidates]
    if label not in labels:
        raise SimError(f"grasp choice {cell}: {label!r} is not one of its candidate grasps; "
                       f"allowed: {', '.join(labels)}")
    return labels.index(label)


class ScriptedGrasp:
    """The scripted controller of one design, for all 18 instances: a table of grasps.

    Building one is cheap: the table comes planned. `ScriptedGrasp.plan(design, ...)` runs
    the planner's trials (`choose_grasps`, cached) and keeps every kept grasp; row
    `default[k]` is instance k's best. `ScriptedGrasp.fixed(poses)` is a table of given
    poses, one per instance and no trials (e.g. to run a single candidate).
    """

    def __init__(self, poses: Sequence[GraspPose], rows_of: Sequence[Sequence[int]], *,
                 design: HandDesign | None = None, timeline: Timeline = TIMELINE,
                 level: str = "grasp", row_trials: Sequence[TrialResult | None] | None = None,
                 pose_rows: Sequence[tuple[int, ...]] = (),
                 choices: tuple[GraspChoice, ...] = ()) -> None:
        """The table from planned data, without simulating: `poses` (R rows), `rows_of` (the
        rows of each instance, best first), `row_trials` (the planner's trial of each row,
        None for a fixed pose; default none), `pose_rows` (level `poses`: the row of each
        instance's grasp for each goal pose), `choices` (the planner's trials)."""
        rows = list(poses)
        trials = list(row_trials) if row_trials is not None else [None] * len(rows)
        if len(trials) != len(rows) or sorted(r for rs in rows_of for r in rs) != \
                list(range(len(rows))) or not all(rows_of):
            raise ValueError("a ScriptedGrasp table needs one trial per row and every row in "
                             "exactly one instance's rows (each instance at least one)")
        self.design = design
        self.timeline = timeline
        self.level = level
        self.choices: tuple[GraspChoice, ...] = tuple(choices)
        self.rows_of: list[list[int]] = [list(r) for r in rows_of]
        self.pose_rows: list[tuple[int, ...]] = [tuple(r) for r in pose_rows]
        """Level `poses`: the table row of each instance's grasp for each goal pose
        (`studio.task.poses.POSES` order, `pose_grasps`); empty otherwise."""
        self.poses: tuple[GraspPose, ...] = tuple(rows)
        """Every kept grasp, instance by instance."""
        self.row_trials: tuple[TrialResult | None, ...] = tuple(trials)
        """The planner's trial of each row's grasp (None for fixed `poses`)."""
        self.default = np.array([r[0] for r in self.rows_of], dtype=int)
        """Row of each instance's best grasp, (18,)."""
        self.row_instance = np.array([k for k, r in enumerate(self.rows_of) for _ in r],
                                     dtype=int)
        self.holds = np.array([(0.0, 0.0, 0.0) if tr is None else tr.hold
                               for tr in trials]).reshape(-1, 3)
        """Hold position of each row in the palm frame, measured in its trial [m], (R, 3)."""
        self._mount = np.array([p.mount for p in rows])  # (R, 4): x, y, z, pitch
        self._open = np.array([p.open for p in rows])  # (R, 16)
        self._closed = np.array([p.closed for p in rows])  # (R, 16)
        self._yaw_period = np.array([p.yaw_period for p in rows])  # (R,)
        self._yaw_offset = np.array([p.yaw_offset for p in rows])  # (R,)
        self._hover = np.array([p.hover for p in rows])  # (R,)

    @classmethod
    def fixed(cls, poses: Sequence[GraspPose], timeline: Timeline = TIMELINE,
              design: HandDesign | None = None) -> ScriptedGrasp:
        """A table of the given poses, row k instance k's only grasp; no trials."""
        return cls(poses, [[k] for k in range(len(poses))], design=design, timeline=timeline)

    @classmethod
    def plan(cls, design: HandDesign, timeline: Timeline = TIMELINE, *,
             nthread: int | None = None, level: str = "grasp",
             chosen: Mapping[str, str] | None = None) -> ScriptedGrasp:
        """Plan `design`'s table: the candidates' trials (`choose_grasps` on `nthread`
        threads, cached), kept within `TIE` of the best at level grasp, one per goal pose at
        level `poses` (`pose_grasps`). `chosen` overrides the planner's pick by candidate
        label: {instance: label} at level grasp (that grasp alone), {"instance/pose": label}
        at level poses (the grasp of that goal pose); `studio.learn.grasp_choice` chooses it
        from episodes."""
        from studio.task.poses import POSES

        if level not in ("grasp", "poses"):
            raise SimError(f"the grasp planner plans level grasp or poses; got level {level!r}")
        if chosen:
            cells = ({f"{i.key}/{p}" for i in INSTANCES for p in POSES} if level == "poses"
                     else {i.key for i in INSTANCES})
            bad = sorted(set(chosen) - cells)
            if bad:
                form = "instance/pose" if level == "poses" else "instance"
                raise SimError(f"grasp choice names {bad[0]!r}; at level {level!r} it maps "
                               f"{form} names (e.g. {sorted(cells)[0]!r}) to candidate labels")
        chosen = chosen or {}
        rows: list[GraspPose] = []
        trials: list[TrialResult | None] = []
        rows_of: list[list[int]] = []
        pose_rows: list[tuple[int, ...]] = []
        poses_level = level == "poses"
        choices = choose_grasps(design, timeline, nthread=nthread,
                                candidates="poses" if poses_level else "grasp")
        for inst, choice in zip(INSTANCES, choices, strict=True):
            if poses_level:
                cands = pose_candidates(design, inst)
                picks = list(pose_grasps(inst, choice.trials))
                for p, pose in enumerate(POSES):
                    label = chosen.get(f"{inst.key}/{pose}")
                    if label is not None:
                        picks[p] = candidate_index(cands, label, f"{inst.key}/{pose}")
                used = list(dict.fromkeys(picks))
                pose_rows.append(tuple(len(rows) + used.index(c) for c in picks))
            else:
                cands = candidate_grasps(design, inst)
                label = chosen.get(inst.key)
                used = list(choice.kept) if label is None else \
                    [candidate_index(cands, label, inst.key)]
            rows_of.append(list(range(len(rows), len(rows) + len(used))))
            rows += [cands[c] for c in used]
            trials += [choice.trials[c] for c in used]
        return cls(rows, rows_of, design=design, timeline=timeline, level=level,
                   row_trials=trials, pose_rows=pose_rows, choices=choices)

    def pick(self, index: np.ndarray, goal: np.ndarray | None = None,
             pose: np.ndarray | None = None) -> np.ndarray:
        """Table rows for objects of `index` (B,): with `pose` (B,) (level `poses`), the
        grasp chosen for that goal pose; else the kept grasp whose hold position is
        nearest to `goal` (B, 3) in the palm frame [m], or each instance's best."""
        index = np.asarray(index, dtype=int)
        if pose is not None:
            if not self.pose_rows:
                raise ValueError("this ScriptedGrasp has no goal-pose table (level 'poses')")
            return np.array([self.pose_rows[k][p] for k, p in
                             zip(index.tolist(), np.asarray(pose, dtype=int).tolist(),
                                 strict=True)], dtype=int)
        if goal is None:
            return self.default[index]
        goal = np.asarray(goal, dtype=float)
        out = np.empty(len(index), dtype=int)
        for b, k in enumerate(index.tolist()):
            rows = self.rows_of[k]
            dist = np.linalg.norm(self.holds[rows] - goal[b], axis=1)
            out[b] = rows[int(np.argmin(dist))]
        return out

    def hand_yaw(self, row: np.ndarray, obj_yaw: np.ndarray) -> np.ndarray:
        """Hand yaw for table rows `row` on objects at `obj_yaw`: the grasp axis modulo the
        object's symmetry, chosen nearest to 0 [rad], shape (B,)."""
        period = self._yaw_period[row]
        raw = obj_yaw + self._yaw_offset[row]
        wrapped = raw - period * np.round(raw / np.where(period > 0, period, 1.0))
        return np.where(period > 0, wrapped, 0.0)

    def targets(self, index: np.ndarray, obj_pos: np.ndarray, obj_yaw: np.ndarray,
                t: np.ndarray, rows: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Mount targets (B, 6) and finger joint targets (B, 16) at time `t` (B,) [s].

        Args:
          index: object instance index into `INSTANCES`, (B,).
          obj_pos: object centre in the world [m], (B, 3); only x, y are used.
          obj_yaw: object yaw about world z [rad], (B,).
          t: time since the start of the grasp [s], (B,).
          rows: table rows (`pick`) to run, (B,); default each instance's best grasp.
        """
        row = self.pick(index) if rows is None else np.asarray(rows, dtype=int)
        obj_pos = np.asarray(obj_pos, dtype=float)
        t = np.asarray(t, dtype=float)
        tl = self.timeline
        yaw = self.hand_yaw(row, np.asarray(obj_yaw, dtype=float))
        rel = self._mount[row]  # (B, 4)
        c, s = np.cos(yaw), np.sin(yaw)
        px = obj_pos[:, 0] + c * rel[:, 0] - s * rel[:, 1] - HOME[0]
        py = obj_pos[:, 1] + s * rel[:, 0] + c * rel[:, 1] - HOME[1]
        pz = rel[:, 2] - HOME[2]
        go = smoothstep(t / tl.approach)
        down = smoothstep((t - tl.approach) / (tl.descend - tl.approach))
        up = smoothstep((t - tl.close) / (tl.lift - tl.close))
        hover = self._hover[row] - HOME[2]
        z = (1.0 - down) * hover + down * pz + tl.lift_height * up
        mount = np.zeros((len(t), 6))
        mount[:, 0], mount[:, 1] = go * px, go * py
        mount[:, 2] = go * z
        mount[:, 3], mount[:, 4] = go * yaw, go * rel[:, 3]
        shut = smoothstep((t - tl.descend) / (tl.close - tl.descend))[:, None]
        fingers = go[:, None] * ((1.0 - shut) * self._open[row] + shut * self._closed[row])
        return mount, fingers


@dataclass(frozen=True)
class GraspResult:
    """Outcome of one scripted grasp."""

    lifted: bool
    """Object centre at least `LIFT_THRESHOLD` above its rest height at the end."""
    height: float
    """Object centre height above its rest height at the end [m]."""
    warnings: int
    """MuJoCo warnings raised during the run."""


def finger_ctrl(fingers: np.ndarray, actuation: Actuation = "joint") -> np.ndarray:
    """Map 16 finger joint targets (B, 16) to the hand's actuator controls: unchanged for
    `joint`, (B, 12) per finger (abd, mcp, pip + dip) for `tendon`."""
    check_actuation(actuation)
    if actuation == "joint":
        return fingers
    q = fingers.reshape(len(fingers), len(FINGERS), 4)
    return np.stack([q[..., 0], q[..., 1], q[..., 2] + q[..., 3]], axis=-1).reshape(
        len(fingers), -1)


def run_grasp(controller: ScriptedGrasp, instance: ObjectInstance, model: mujoco.MjModel,
              data: mujoco.MjData, obj_xy: tuple[float, float] = (0.0, 0.0),
              obj_yaw: float = 0.0, seen: tuple[float, float, float] | None = None,
              actuation: Actuation = "joint", row: int | None = None) -> GraspResult:
    """Run the script on a `scene_spec(design, instance, actuation)` model.

    The object starts at rest at `obj_xy`, `obj_yaw`; the controller is told `seen`
    = (x, y, yaw), the true pose unless given (to test perception errors). `row` picks one
    of the controller's kept grasps (default: the instance's best).
    """
    mujoco.mj_resetData(model, data)
    adr = model.joint("object_free").qposadr[0]
    data.qpos[adr:adr + 3] = [obj_xy[0], obj_xy[1], instance.rest_height]
    data.qpos[adr + 3:adr + 7] = [np.cos(0.5 * obj_yaw), 0.0, 0.0, np.sin(0.5 * obj_yaw)]
    names = actuator_names(actuation)
    act = np.array([model.actuator(n).id for n in names])
    sx, sy, syaw = seen if seen is not None else (obj_xy[0], obj_xy[1], obj_yaw)
    idx, pos, yaw = np.array([instance.index]), np.array([[sx, sy, 0.0]]), np.array([syaw])
    rows = None if row is None else np.array([row])
    steps = int(round(controller.timeline.end / model.opt.timestep))
    for _ in range(steps):
        mount, fingers = controller.targets(idx, pos, yaw, np.array([data.time]), rows)
        data.ctrl[act] = np.concatenate([mount[0], finger_ctrl(fingers, actuation)[0]])
        mujoco.mj_step(model, data)
    height = float(data.body("object").xpos[2] - instance.rest_height)
    warnings = int(sum(w.number for w in data.warning))
    return GraspResult(bool(height > LIFT_THRESHOLD), height, warnings)


def lift_rates(design: HandDesign, tries: int = 8, seed: int = 0,
               instances: Sequence[ObjectInstance] = INSTANCES, radius: float = 0.03,
               position_noise: float = 0.003, yaw_noise: float = 0.05,
               actuation: Actuation = "joint") -> dict[str, float]:
    """Fraction of `tries` scripted grasps that lift each instance [0, 1], by instance key.

    Each try puts the object at a random position within `radius` [m] of the origin and a
    random yaw, and tells the controller that pose with Gaussian errors of `position_noise`
    [m] and `yaw_noise` [rad] (so a rate says how forgiving the grasp is, not only whether
    it exists). Deterministic for a given seed.
    """
    from studio.model.scene import scene_spec

    rng = np.random.default_rng(seed)
    controller = ScriptedGrasp.plan(design)
    out: dict[str, float] = {}
    for inst in instances:
        model = scene_spec(design, inst, actuation).compile()
        data = mujoco.MjData(model)
        wins = 0
        for _ in range(tries):
            r, a = radius * np.sqrt(rng.random()), 2 * np.pi * rng.random()
            x, y, yaw = r * np.cos(a), r * np.sin(a), 2 * np.pi * rng.random()
            seen = (x + position_noise * rng.standard_normal(),
                    y + position_noise * rng.standard_normal(),
                    yaw + yaw_noise * rng.standard_normal())
            wins += run_grasp(controller, inst, model, data, (x, y), yaw, seen,
                              actuation).lifted
        out[inst.key] = wins / tries
    return out


def liftable(design: HandDesign, instances: Sequence[ObjectInstance] = INSTANCES
             ) -> dict[str, tuple[str, ...]]:
    """The grasp kinds whose trial (`choose_grasps`) lifted each instance, by instance key."""
    choices = choose_grasps(design, instances=instances)
    return {c.instance: tuple(dict.fromkeys(t.kind for t in c.trials if t.lifted))
            for c in choices}


def thumb_off(model: mujoco.MjModel) -> mujoco.MjModel:
    """`model` with the thumb's collisions switched off (contype = conaffinity = 0 on every
    geom of the thumb's bodies), in place; returns it. The thumb ablation."""
    for g in range(model.ngeom):
        if model.body(int(model.geom_bodyid[g])).name.startswith("thumb_"):
            model.geom_contype[g] = 0
            model.geom_conaffinity[g] = 0
    return model
