"""Inverse kinematics of the pedestrian to posture targets: bounded Levenberg-Marquardt on Pinocchio.

Unknowns: the free-flyer pose, the 36 joint angles, and the segment-length scale factors of
:data:`~pedcert.posture.pedestrian.SCALE_GROUPS` (thigh, shank, trunk, neck, foot; bounded, by default 0.92
to 1.08; any group can be fixed). The foot length is a factor because with the model's feet, P and PR_x
of the table fix the thigh-to-shank ratio in the sagittal plane (P - 2 PR_x does not depend on the pelvis
position), and the model's heel lies about 6 mm closer to the ankle than the table's models' heels; without
it the thigh would have to shrink by 10 % and the shank grow by 8 %.

Two tiers of smooth residuals, with exact Jacobians:

1. **Constraints**, weighted ``1/sqrt(eps)`` (``eps`` = 1e-8) more than the stance tier: every target of the
   row (10 per mm, 10 per 0.25 deg), measured from landmarks with :mod:`pedcert.posture.conventions`; both
   heels on z = 0, both soles flat (sole normals vertical), AC midpoint at x = y = 0 (3 x target weight).
2. **Natural upright stance**, which only chooses among the postures that meet the constraints: pelvis
   level (no obliquity, no tilt; 10 per rad), lumbar, thoracic and cervical joints close to neutral (1 per
   rad, so the trunk leans only as much as HC_x asks, shared by the three), every other joint close to
   neutral (0.1 per rad), upper arms and forearms in parasagittal planes and ankle centres at the hip
   centres' y (feet at the model's hip width; 30 per m; measured as the change of those y-differences from
   the anatomical neutral, where the ulnar styloid lies 20 mm medial of the elbow), feet parallel to x
   (3 per rad), scale factors close to 1 (10 per unit).

Jacobians: from Pinocchio's world-frame joint Jacobians (``computeJointJacobians``, ``data.J``), restricted
to each frame's supporting joints: a landmark moves with ``v + w x p`` (the ``LOCAL_WORLD_ALIGNED`` frame
Jacobian, all landmarks in one vectorised step); sole normals and foot axes with ``d(R e) = -[R e]x J_w``.
Targets are sums of landmark coordinates and sagittal segment angles, so their gradients follow from
``d atan2(z, x) = (-z, 0, x) / (x^2 + z^2)``. A scale factor stretches translations in
its bodies' frames, so ``dp/ds = sum R_body[:, a] t0[a]`` over the stretched bodies on the landmark's path
(``a`` the stretched axis, ``t0`` the base offset of the next joint or of the landmark in that body).

Solver: Gauss-Newton steps of the weighted sum, solved in augmented form
``[[Jr'Jr + mu (1 + diag), Jc'], [Jc, -eps I]]`` (well conditioned despite the 1e8 weight ratio; a
least-squares compromise when the constraints are incompatible), with proximal damping ``mu`` = 0.1 of the
stance tier (limits how far one step moves along the targets' null space), a trust region of 0.5 (rad, m)
per variable, projection onto joint limits and scale bounds with an active set, and a backtracking line
search. It starts from a planar first guess (hip, knee, ankle, shoulder and elbow flexion from the angle
targets) or from a warm start, and stops once every constraint row is below 0.01 mm / 0.0025 deg and the
stance tier changes by less than 0.1 % per iteration. The working model copy and its data are created once
per pedestrian and reused; a step only rewrites the stretched translations.

Code: :func:`solve_posture` composes three parts, in this order in the file: input normalisation
(``_normalise_inputs``: checks, start point, residual structure), the bounded Levenberg-Marquardt loop
(``_levenberg_marquardt``: pure numerics on callables; ``_PostureVariables`` maps ``(q, scales)`` to its
bounded coordinates), and limit reporting (``_active_limits``, ``_shortfall_error``).
"""

from __future__ import annotations

import math
import numbers
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
import pinocchio as pin

from pedcert.posture.conventions import TARGET_DEFINITIONS
from pedcert.posture.errors import PostureInputError, PostureSolverError, TargetsNotMetError
from pedcert.posture.pedestrian import SCALE_AXES, SCALE_FACTOR_LIMITS, SCALE_GROUPS, Pedestrian
from pedcert.posture.result import PostureResult, shortfall_message
from pedcert.posture.targets import LENGTH_TARGETS, TARGET_COLUMNS, PostureTargets

__all__ = ["SolverOptions", "solve_posture"]

#: Relative weight of the stance tier against the constraint tier (targets and placement) [-].
_CONSTRAINT_EPS = 1e-8
#: Stop when every constraint row is below this (weighted: 0.01 mm, 0.0025 deg) [-] ...
_CONSTRAINT_DONE = 0.1
#: ... and the stance tier changed by less than this fraction in the last iteration [-].
_STANCE_DONE = 1e-3
#: Proximal damping of the stance tier: limits how far one step moves along the targets' null space [-].
_DAMPING = 0.1
#: Largest step of one iteration in any variable [rad, m, -].
_MAX_STEP = 0.5
_GROUPS = tuple(SCALE_GROUPS)
_AXES = tuple(SCALE_AXES[g] for g in _GROUPS)
#: Joints regularised harder towards neutral: the spine and neck share the trunk lean.
_SPINE_PREFIXES = ("middle_lumbar", "middle_thoracic", "middle_cervical")
#: A state of :func:`_levenberg_marquardt` (for the posture: ``(q, scales)``).
_State = TypeVar("_State")


@dataclass(frozen=True)
class SolverOptions:
    """Options of :func:`solve_posture`.

    Attributes
    ----------
    tolerance_mm : float
        Acceptance tolerance of length targets [mm].
    tolerance_deg : float
        Acceptance tolerance of angle targets [deg].
    scale_bounds : tuple[float, float]
        Bounds of the free segment-length factors [-].
    max_iterations : int
        Levenberg-Marquardt iterations (Jacobian evaluations).
    regularization : float
        Multiplier of the natural-stance weights [-] (1 = documented defaults).
    """

    tolerance_mm: float = 2.0
    tolerance_deg: float = 0.5
    scale_bounds: tuple[float, float] = (0.92, 1.08)
    max_iterations: int = 200
    regularization: float = 1.0

    def __post_init__(self) -> None:
        try:
            lo, hi = self.scale_bounds
        except (TypeError, ValueError):
            lo = hi = None
        if not (_is_finite_real(lo) and _is_finite_real(hi)):
            raise PostureInputError(
                f"scale_bounds {self.scale_bounds!r} must be a pair (low, high) of finite numbers, "
                "e.g. (0.92, 1.08) (the default)"
            )
        if not 0.5 < lo <= 1.0 <= hi < 1.5:
            raise PostureInputError(
                f"scale_bounds {self.scale_bounds} must satisfy 0.5 < low <= 1 <= high < 1.5"
            )
        tolerances = (self.tolerance_mm, self.tolerance_deg)
        if not all(_is_finite_real(t) and t > 0 for t in tolerances):
            raise PostureInputError(
                "tolerance_mm and tolerance_deg must be positive (finite numbers), got "
                f"tolerance_mm={self.tolerance_mm!r}, tolerance_deg={self.tolerance_deg!r}; "
                "the defaults are 2.0 mm and 0.5 deg"
            )
        if not isinstance(self.max_iterations, numbers.Integral) or isinstance(self.max_iterations, bool):
            raise PostureInputError(
                f"max_iterations={self.max_iterations!r} must be an integer, e.g. 200 (the default)"
            )
        if self.max_iterations < 1:
            raise PostureInputError(
                f"max_iterations={self.max_iterations} must be at least 1 (the default is 200)"
            )
        if not _is_finite_real(self.regularization) or self.regularization < 0:
            raise PostureInputError(
                f"regularization={self.regularization!r} must be a finite number >= 0 "
                "(a multiplier of the natural-stance weights; 1.0, the default, keeps the documented ones)"
            )


def _is_finite_real(value: object) -> bool:
    """Whether ``value`` is a finite real number (a bool is not)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


_WORKING: weakref.WeakKeyDictionary[Pedestrian, list] = weakref.WeakKeyDictionary()


def _working_model(pedestrian: Pedestrian) -> list:
    """Return the solver's copy of the unstretched model, its data and the scales applied to it.

    Built once per pedestrian and shared by its solves; the scales last written into the copy are kept with
    it, so a solve rewrites the stretched translations whenever another solve changed them.
    """
    if pedestrian not in _WORKING:
        model = pin.Model(pedestrian.base_model)
        _WORKING[pedestrian] = [model, model.createData(), None, {}]
    return _WORKING[pedestrian]


def _problem_for(
    pedestrian: Pedestrian, targets: PostureTargets, free: tuple[str, ...], reg: float
) -> _Problem:
    """Return the residual structure for these target names, free groups and weights, built once."""
    cache = _working_model(pedestrian)[3]
    key = (tuple(n for n in TARGET_COLUMNS if n in targets.values), free, reg)
    if key not in cache:
        cache[key] = _Problem(pedestrian, targets, free, reg)
    problem = cache[key]
    problem.targets = targets
    problem.goal = np.array([targets.values[n] for n in problem.names])
    return problem


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class _Problem:
    """The weighted residual of one solve, with its Jacobian (model copy and data built once)."""

    W_LENGTH = 10.0 / 0.001  # target tier: 10 per mm [1/m]
    W_ANGLE = 10.0 / math.radians(0.25)  # target tier: 10 per 0.25 deg [1/rad]

    def __init__(
        self, pedestrian: Pedestrian, targets: PostureTargets, free: tuple[str, ...], reg: float
    ) -> None:
        base = pedestrian.base_model
        self._shared = _working_model(pedestrian)
        self.model, self.data = self._shared[0], self._shared[1]
        self.nv = self.model.nv
        self.targets = targets
        self.names = tuple(name for name in TARGET_COLUMNS if name in targets.values)
        self.goal = np.array([targets.values[n] for n in self.names])
        self.w_targets = np.array(
            [self.W_LENGTH if n in LENGTH_TARGETS else self.W_ANGLE for n in self.names]
        )
        self.free_groups = tuple(_GROUPS.index(g) for g in free)
        self.keep = list(range(pedestrian.model.nv)) + [pedestrian.model.nv + g for g in self.free_groups]
        # Translations rewritten by the scale factors: (index, base translation, group index).
        body_group = {base.getJointId(j): gi for gi, g in enumerate(_GROUPS) for j in SCALE_GROUPS[g]}
        self.body_group = body_group
        self.joint_items = [
            (c, base.jointPlacements[c].translation.copy(), body_group[base.parents[c]])
            for c in range(2, base.njoints)
            if base.parents[c] in body_group
        ]
        self.fid = dict(pedestrian.landmark_frames)
        self.frame_items = [
            (fid, base.frames[fid].placement.translation.copy(), body_group[base.frames[fid].parentJoint])
            for fid in self.fid.values()
            if base.frames[fid].parentJoint in body_group
        ]
        self._base = base
        used = {"heel_R", "heel_L", "AC", "AC_R", "AC_L", "MR", "ML", "shoulder_R", "shoulder_L"}
        used |= {"elbow_R", "elbow_L", "styloid_R", "styloid_L"}
        for name in self.names:
            used |= set(TARGET_DEFINITIONS[name].landmarks)
        self.used = tuple(sorted(used))
        self.paths = {name: self._scale_path(self.fid[name]) for name in self.used}
        self.foot = {
            s: self.model.getFrameId(f"{side}_foot", pin.FrameType.BODY)
            for s, side in (("R", "right"), ("L", "left"))
        }
        self.pelvis = self.model.getFrameId("middle_pelvis", pin.FrameType.BODY)
        # Bounds in tangent space (the free-flyer's 6 are unbounded) and joint regularisation weights.
        lo = np.full(self.nv, -np.inf)
        hi = np.full(self.nv, np.inf)
        self.w_joint = np.zeros(self.nv)
        self.joint_names = [""] * self.nv
        for j in range(2, self.model.njoints):
            joint = self.model.joints[j]
            lo[joint.idx_v] = self.model.lowerPositionLimit[joint.idx_q]
            hi[joint.idx_v] = self.model.upperPositionLimit[joint.idx_q]
            spine = self.model.names[j].startswith(_SPINE_PREFIXES)
            self.w_joint[joint.idx_v] = reg * (1.0 if spine else 0.1)
            self.joint_names[joint.idx_v] = self.model.names[j]
        self.lower, self.upper = lo, hi
        self.reg = reg
        self.w_place = 3.0 * self.W_LENGTH
        self.w_flat = 3.0 * self.W_ANGLE
        #: Rows 0 .. n_constraints-1 of the residual are constraints (targets, heels, AC, flat soles).
        self.n_constraints = len(self.names) + 8
        self._precompute()

    def _precompute(self) -> None:
        """Index tables of the vectorised residual: landmark slots, scale terms, linear rows."""
        self.slot = {name: i for i, name in enumerate(self.used)}
        self.used_fids = [self.fid[name] for name in self.used]
        self.scale_terms = [
            (self.slot[name], body, float(t0[_AXES[g]]), g, _AXES[g])
            for name in self.used
            for body, t0, g in self.paths[name]
        ]
        n3 = 3 * len(self.used)
        self._target_tables(n3)
        self.scale_bodies = sorted({body for _, body, *_ in self.scale_terms})
        self.term_slot = np.array([t[0] for t in self.scale_terms], dtype=int)
        self.term_body = np.array([self.scale_bodies.index(t[1]) for t in self.scale_terms], dtype=int)
        self.term_offset = np.array([t[2] for t in self.scale_terms])
        self.term_group = np.array([t[3] for t in self.scale_terms], dtype=int)
        self.term_axis = np.array([t[4] for t in self.scale_terms], dtype=int)

        def linear(rows: list[tuple[float, list[tuple[str, int, float]]]]) -> np.ndarray:
            matrix = np.zeros((len(rows), n3))
            for k, (weight, terms) in enumerate(rows):
                for name, axis, coeff in terms:
                    matrix[k, 3 * self.slot[name] + axis] += weight * coeff
            return matrix

        wp = self.w_place
        self.a_place = linear(
            [
                (wp, [("heel_R", 2, 1.0)]),
                (wp, [("heel_L", 2, 1.0)]),
                (wp, [("AC", 0, 1.0)]),
                (wp, [("AC", 1, 1.0)]),
            ]
        )
        w_len = 30.0 * self.reg
        stance = []
        for s in "RL":
            stance.append((w_len, [(f"M{s}", 1, 1.0), (f"AC_{s}", 1, -1.0)]))
            stance.append((w_len, [(f"elbow_{s}", 1, 1.0), (f"shoulder_{s}", 1, -1.0)]))
            stance.append((w_len, [(f"styloid_{s}", 1, 1.0), (f"elbow_{s}", 1, -1.0)]))
        self.a_stance = linear(stance)
        # The stance rows measure departures from the anatomical neutral (the styloid lies medial of the
        # elbow there): evaluate them once at the neutral configuration of the unstretched model.
        self.set_scales(np.ones(len(_GROUPS)))
        neutral = pin.neutral(self.model)
        pin.framesForwardKinematics(self.model, self.data, neutral)
        flat = np.array([self.data.oMf[fid].translation for fid in self.used_fids]).reshape(-1)
        self.stance_offset = self.a_stance @ flat
        w_reg = self.reg
        # Axis rows: (frame, rotation column, component, weight); constraint rows first.
        self.axis_constraint = [(self.foot[s], 1, c, self.w_flat) for s in "RL" for c in (0, 1)]
        self.axis_stance = [(self.foot[s], 0, 1, 3.0 * w_reg) for s in "RL"]
        self.axis_stance += [(self.pelvis, 1, c, 10.0 * w_reg) for c in (0, 1)]
        self.axis_frames = sorted({fid for fid, *_ in self.axis_constraint + self.axis_stance})
        self.joint_weights = self.w_joint[6:]
        self.scale_weight = 10.0 * w_reg
        # Columns of the joints that move each frame (its parent joint and the joint's ancestors).
        base = self.model

        def support(fid: int) -> np.ndarray:
            mask = np.zeros(base.nv)
            for joint in base.supports[base.frames[fid].parentJoint]:
                if joint > 0:
                    mask[base.joints[joint].idx_v : base.joints[joint].idx_v + base.joints[joint].nv] = 1.0
            return mask

        self.support = {fid: support(fid) for fid in self.axis_frames}
        # Joint and scale rows of the stance tier have constant Jacobians.
        nv, ng = self.nv, len(_GROUPS)
        constant = np.zeros((nv - 6 + ng, nv + ng))
        constant[: nv - 6, 6:nv] = np.diag(self.joint_weights)
        constant[nv - 6 :, nv:] = self.scale_weight * np.eye(ng)
        self.constant_rows = constant[:, self.keep]
        self.point_support = np.array([support(fid) for fid in self.used_fids])

    def _target_tables(self, n3: int) -> None:
        """Write every target as ``const + linear . p + sum_s c_s angle_s`` (vectorised conventions).

        ``angle_s`` is the sagittal angle of segment ``s`` (from one landmark to another, atan2(z, x)); the
        tables restate :mod:`pedcert.posture.conventions` and are checked against it by
        :meth:`PostureResult.verify` after every solve and by the finite-difference tests.
        """
        segments: list[tuple[str, str]] = []

        def segment(start: str, end: str) -> int:
            if (start, end) not in segments:
                segments.append((start, end))
            return segments.index((start, end))

        nt = len(self.names)
        self.t_const = np.zeros(nt)
        self.t_linear = np.zeros((nt, n3))
        coefficients: list[tuple[int, int, float]] = []
        for k, name in enumerate(self.names):
            d = TARGET_DEFINITIONS[name]
            lm = d.landmarks
            if d.kind == "x_difference":
                self.t_linear[k, 3 * self.slot[lm[0]]] += 1.0
                self.t_linear[k, 3 * self.slot[lm[1]]] -= 1.0
            elif d.kind == "height":
                self.t_linear[k, 3 * self.slot[lm[0]] + 2] += 1.0
            elif d.kind == "limb_angle":
                coefficients.append((k, segment(lm[0], lm[1]), 1.0))
            else:  # knee: pi - (proximal - distal); elbow: pi - (distal - proximal)
                sign = 1.0 if d.kind == "knee" else -1.0
                self.t_const[k] = math.pi
                coefficients.append((k, segment(lm[1], lm[0]), -sign))
                coefficients.append((k, segment(lm[2], lm[1]), sign))
        self.t_angle = np.zeros((nt, len(segments)))
        for k, s, c in coefficients:
            self.t_angle[k, s] += c
        self.seg_from = np.array([self.slot[a] for a, _ in segments], dtype=int)
        self.seg_to = np.array([self.slot[b] for _, b in segments], dtype=int)

    def _scale_path(self, fid: int) -> list[tuple[int, float, int]]:
        """Stretched bodies between a frame and the root: (body joint id, base offset, group index)."""
        base = self._base
        frame = base.frames[fid]
        path = []
        if frame.parentJoint in self.body_group:
            path.append(
                (frame.parentJoint, frame.placement.translation.copy(), self.body_group[frame.parentJoint])
            )
        child = frame.parentJoint
        while child > 1:
            body = base.parents[child]
            if body in self.body_group:
                path.append((body, base.jointPlacements[child].translation.copy(), self.body_group[body]))
            child = body
        return path

    def set_scales(self, scales: np.ndarray) -> None:
        applied = self._shared[2]
        if applied is not None and np.array_equal(scales, applied):
            return
        model = self.model
        for c, t0, g in self.joint_items:
            t = t0.copy()
            t[_AXES[g]] *= scales[g]
            model.jointPlacements[c].translation = t
        for fid, t0, g in self.frame_items:
            t = t0.copy()
            t[_AXES[g]] *= scales[g]
            model.frames[fid].placement.translation = t
        self._shared[2] = scales.copy()

    def evaluate(
        self, q: np.ndarray, scales: np.ndarray, jacobian: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Weighted residual and its Jacobian with respect to (v [nv], free scale factors).

        Rows: targets, heels on z = 0, AC at x = y = 0, flat soles (the constraint tier, ``n_constraints``
        rows), then feet parallel to x, pelvis level, feet at hip width and arms parasagittal, joints near
        neutral, scale factors near 1 (the stance tier).
        """
        model, data = self.model, self.data
        self.set_scales(scales)
        if jacobian:
            pin.computeJointJacobians(model, data, q)
        else:
            pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        nv, ng = self.nv, len(_GROUPS)
        ncol = nv + ng
        oMf = data.oMf
        points = np.array([oMf[fid].translation for fid in self.used_fids])
        flat = points.reshape(-1)
        vectors = points[self.seg_to] - points[self.seg_from]  # sagittal segment vectors (segments, 3)
        angles = np.arctan2(vectors[:, 2], vectors[:, 0])
        target_values = self.t_const + self.t_linear @ flat + self.t_angle @ angles - self.goal
        axis_values = []
        axis_grads = []
        rotations = {fid: oMf[fid].rotation for fid in self.axis_frames}
        ang = {}
        if jacobian:
            jw = data.J[3:]
            ang = {fid: jw * self.support[fid] for fid in self.axis_frames}
        for fid, column, comp, weight in self.axis_constraint + self.axis_stance:
            vector = rotations[fid][:, column]
            axis_values.append(weight * vector[comp])
            if jacobian:
                axis_grads.append(weight * (-_skew(vector)[comp] @ ang[fid]))
        na_c = len(self.axis_constraint)
        r = np.concatenate(
            [
                self.w_targets * target_values,
                self.a_place @ flat,
                axis_values[:na_c],
                axis_values[na_c:],
                self.a_stance @ flat - self.stance_offset,
                self.joint_weights * q[7:],
                self.scale_weight * (scales - 1.0),
            ]
        )
        if not jacobian:
            return r, None
        # Point Jacobians from the world-frame joint Jacobians: v_p = v + w x p over the supporting joints.
        jv, jw = data.J[:3].T, data.J[3:].T  # (nv, 3)
        point = jv[None, :, :] + np.cross(jw[None, :, :], points[:, None, :])  # (landmarks, nv, 3)
        point *= self.point_support[:, :, None]
        jl = np.zeros((3 * len(self.used), ncol))
        jl[:, :nv] = point.transpose(0, 2, 1).reshape(3 * len(self.used), nv)
        axes = np.array([data.oMi[body].rotation for body in self.scale_bodies])  # (bodies, 3, 3)
        contributions = axes[self.term_body, :, self.term_axis] * self.term_offset[:, None]  # (terms, 3)
        block = np.zeros((len(self.used), ng, 3))
        np.add.at(block, (self.term_slot, self.term_group), contributions)
        jl[:, nv:] = block.transpose(0, 2, 1).reshape(3 * len(self.used), ng)
        n2 = vectors[:, 0] ** 2 + vectors[:, 2] ** 2
        d_angle = np.zeros((len(angles), len(self.used), 3))
        rows = np.arange(len(angles))
        grad_v = np.stack([-vectors[:, 2] / n2, np.zeros(len(angles)), vectors[:, 0] / n2], axis=1)
        d_angle[rows, self.seg_to] += grad_v
        d_angle[rows, self.seg_from] -= grad_v
        gradients = self.t_linear + self.t_angle @ d_angle.reshape(len(angles), -1)
        axis_rows = np.zeros((len(axis_grads), ncol))
        axis_rows[:, :nv] = np.array(axis_grads)
        jl = jl[:, self.keep]
        full = np.vstack(
            [
                (self.w_targets[:, None] * gradients) @ jl,
                self.a_place @ jl,
                axis_rows[:na_c, self.keep],
                axis_rows[na_c:, self.keep],
                self.a_stance @ jl,
                self.constant_rows,
            ]
        )
        return r, full


# --- 1. Input normalisation -------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Inputs:
    """The validated inputs of one solve and its starting point.

    Attributes
    ----------
    targets : PostureTargets
        The row to meet.
    pedestrian : Pedestrian
        The model to position.
    options : SolverOptions
        Tolerances, bounds, iterations.
    fixed : dict[str, float]
        The fixed scale factors as the caller gave them (the shortfall message repeats them).
    free : tuple[str, ...]
        The free scale groups, in the order of :data:`~pedcert.posture.pedestrian.SCALE_GROUPS`.
    problem : _Problem
        The residual structure of these targets, free groups and weights.
    q : np.ndarray
        Start configuration, joints within their limits, shape (nq,).
    scales : np.ndarray
        Start factors of every group (fixed ones set, free ones within ``options.scale_bounds``).
    """

    targets: PostureTargets
    pedestrian: Pedestrian
    options: SolverOptions
    fixed: dict[str, float]
    free: tuple[str, ...]
    problem: _Problem
    q: np.ndarray
    scales: np.ndarray


def _check_targets(targets: PostureTargets) -> None:
    """Raise :class:`PostureInputError` unless ``targets`` is a :class:`PostureTargets`."""
    if not isinstance(targets, PostureTargets):
        raise PostureInputError(
            "targets must be a PostureTargets (from posture_targets() or read_targets_csv()), "
            f"got {type(targets).__name__}"
        )


def _check_options(options: SolverOptions | None) -> SolverOptions:
    """Return the options (the defaults for None); their values are checked by :class:`SolverOptions`.

    Raises
    ------
    PostureInputError
        For anything but a :class:`SolverOptions` or None.
    """
    if options is None:
        return SolverOptions()
    if not isinstance(options, SolverOptions):
        raise PostureInputError(
            f"options must be a SolverOptions, got {type(options).__name__}; "
            "build one with e.g. SolverOptions(tolerance_mm=2.0, max_iterations=200)"
        )
    return options


def _check_pedestrian(pedestrian: Pedestrian | None) -> Pedestrian:
    """Return the pedestrian (``Pedestrian.load()`` for None).

    Raises
    ------
    PostureInputError
        For anything but a :class:`Pedestrian` or None.
    """
    if pedestrian is None:
        return Pedestrian.load()
    if not isinstance(pedestrian, Pedestrian):
        raise PostureInputError(
            f"pedestrian must be a Pedestrian, got {type(pedestrian).__name__}; "
            "use Pedestrian.load() (optionally .with_scale_factors(...)), or pass None for the default"
        )
    return pedestrian


def _check_fixed(fixed_scale_factors: Mapping[str, float] | None) -> dict[str, float]:
    """Return the fixed scale factors as a dict, every group known and every factor a valid length ratio.

    Raises
    ------
    PostureInputError
        For something that is not a mapping, an unknown group (the message lists the groups), or a factor
        that is not a number within :data:`~pedcert.posture.pedestrian.SCALE_FACTOR_LIMITS`.
    """
    try:
        fixed = dict(fixed_scale_factors or {})
    except (TypeError, ValueError):
        raise PostureInputError(
            f"fixed_scale_factors must be a mapping of scale group to factor, got "
            f"{type(fixed_scale_factors).__name__}; e.g. {{'thigh': 1.0}}"
        ) from None
    unknown = sorted(set(fixed) - set(_GROUPS))
    if unknown:
        raise PostureInputError(
            f"unknown scale group(s) {unknown} in fixed_scale_factors; groups are {list(_GROUPS)}"
        )
    lo, hi = SCALE_FACTOR_LIMITS
    for group, value in fixed.items():
        try:
            factor = float(value)
        except (TypeError, ValueError):
            factor = math.nan
        if not (math.isfinite(factor) and lo <= factor <= hi):
            raise PostureInputError(
                f"fixed scale factor {group}={value!r} must be a number within {lo} <= factor <= {hi}; "
                "factors are ratios to the loaded model's segment lengths (1.0 = unscaled)"
            )
    return fixed


def _start(
    pedestrian: Pedestrian, targets: PostureTargets, warm_start: PostureResult | np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Return the start configuration and scale factors (every group): warm start or planar first guess.

    Raises
    ------
    PostureInputError
        For a warm start of another model's size, non-finite values, or neither a result nor an array.
    """
    scales = np.array([pedestrian.scale_factors[g] for g in _GROUPS], dtype=float)
    nq = pedestrian.model.nq
    if isinstance(warm_start, PostureResult):
        q = np.array(warm_start.q, dtype=float)
        scales = np.array([warm_start.scale_factors[g] for g in _GROUPS], dtype=float)
        if q.shape != (nq,):
            raise PostureInputError(
                f"warm start q has shape {q.shape}, expected ({nq},); warm-start from a result solved on "
                "this pedestrian's model"
            )
    elif warm_start is not None:
        try:
            array = np.asarray(warm_start, dtype=float)
        except (TypeError, ValueError):
            raise PostureInputError(
                f"warm_start must be a PostureResult or a configuration of shape ({nq},), got "
                f"{type(warm_start).__name__}; pass a previous result, pedestrian.neutral(), or None"
            ) from None
        q = np.array(pedestrian.check_configuration(array), dtype=float)
    else:
        q = _initial_guess(pedestrian, targets, pedestrian.neutral())
    return q, scales


def _initial_guess(pedestrian: Pedestrian, targets: PostureTargets, q: np.ndarray) -> np.ndarray:
    """Planar first guess from the angle targets: hip, knee and ankle flexion, shoulder and elbow flexion.

    In the model all ``*_hip_Z``, ``*_shoulder_Z`` and ``*_elbow_Z`` joints flex forward about the body's
    lateral axis, ``*_knee_Z`` flexes the shank backwards, and ``*_ankle_Z = knee - hip`` keeps the sole
    level. The free-flyer then puts the soles on z = 0 and AC at x = y = 0.
    """
    model = pedestrian.model
    values = {name: math.degrees(v) for name, v in targets.values.items() if name not in LENGTH_TARGETS}
    q = q.copy()

    def put(joint: str, angle_deg: float) -> None:
        j = model.getJointId(joint)
        idx = model.joints[j].idx_q
        q[idx] = np.clip(
            math.radians(angle_deg), model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
        )

    for side, thigh, knee, arm, elbow in (("right", "K", "G", "T", "V"), ("left", "M", "H", "U", "W")):
        hip = values.get(thigh, 90.0) - 90.0
        flexion = 180.0 - values.get(knee, 180.0)
        put(f"{side}_hip_Z", hip)
        put(f"{side}_knee_Z", flexion)
        put(f"{side}_ankle_Z", flexion - hip)
        put(f"{side}_shoulder_Z", values.get(arm, 90.0) - 90.0)
        put(f"{side}_elbow_Z", 180.0 - values.get(elbow, 180.0))
    marks = pedestrian.landmarks(q)
    shift = -np.array([marks["AC"][0], marks["AC"][1], 0.5 * (marks["heel_R"][2] + marks["heel_L"][2])])
    q[:3] += model.jointPlacements[1].rotation.T @ shift
    return q


def _normalise_inputs(
    targets: PostureTargets,
    pedestrian: Pedestrian | None,
    fixed_scale_factors: Mapping[str, float] | None,
    warm_start: PostureResult | np.ndarray | None,
    options: SolverOptions | None,
) -> _Inputs:
    """Validate the arguments of :func:`solve_posture` and set up its start point and residual structure.

    Parameters
    ----------
    targets, pedestrian, fixed_scale_factors, warm_start, options
        As for :func:`solve_posture`.

    Returns
    -------
    _Inputs
        The checked inputs; the start has the fixed factors set, the free factors clamped to
        ``options.scale_bounds`` and the joints clipped to their limits.

    Raises
    ------
    PostureInputError
        For invalid targets, options, pedestrian, factors or warm start (the message says what was wrong,
        the value, and what to pass instead).
    """
    _check_targets(targets)
    options = _check_options(options)
    fixed = _check_fixed(fixed_scale_factors)
    pedestrian = _check_pedestrian(pedestrian)
    q, scales = _start(pedestrian, targets, warm_start)
    for group, value in fixed.items():
        scales[_GROUPS.index(group)] = float(value)
    lo_s, hi_s = options.scale_bounds
    free = tuple(g for g in _GROUPS if g not in fixed)
    for group in free:
        i = _GROUPS.index(group)
        scales[i] = min(max(scales[i], lo_s), hi_s)
    problem = _problem_for(pedestrian, targets, free, options.regularization)
    q = np.clip(
        q, np.r_[np.full(7, -np.inf), problem.lower[6:]], np.r_[np.full(7, np.inf), problem.upper[6:]]
    )
    return _Inputs(targets, pedestrian, options, fixed, free, problem, q, scales)


# --- 2. Bounded Levenberg-Marquardt ----------------------------------------------------------------------


def _penalty_step(
    jc: np.ndarray,
    jr: np.ndarray,
    c: np.ndarray,
    rho: np.ndarray,
    mu: float,
    eps: float,
    at_lo: np.ndarray,
    at_hi: np.ndarray,
) -> np.ndarray:
    """Levenberg-Marquardt step of ``|rho|^2 + |c|^2 / eps`` on the variables free of their bounds.

    The normal equations are solved in their augmented form
    ``[[Jr'Jr + mu (1 + diag), Jc'], [Jc, -eps I]] [d; y] = -[Jr' rho; c]``, which is well conditioned
    although the constraint tier weighs ``1/eps`` times more than the stance tier: the constraints are met to
    machine precision when they can be, and in the least-squares sense when they cannot (unreachable
    targets). Variables on a bound that the step would push through it are frozen and the step recomputed.
    """
    nc = len(c)
    mask = np.ones(jc.shape[1], dtype=bool)
    delta = np.zeros(jc.shape[1])
    for _pass in range(8):
        n = int(mask.sum())
        hess = jr[:, mask].T @ jr[:, mask]
        hess[np.diag_indices(n)] += mu * (1.0 + np.diag(hess))
        kkt = np.block([[hess, jc[:, mask].T], [jc[:, mask], -eps * np.eye(nc)]])
        rhs = -np.concatenate([jr[:, mask].T @ rho, c])
        sol = np.linalg.solve(kkt, rhs)
        delta[:] = 0.0
        delta[mask] = sol[:n]
        outward = mask & ((at_lo & (delta < 0)) | (at_hi & (delta > 0)))
        if not outward.any():
            break
        mask &= ~outward
    return delta


@dataclass(frozen=True)
class _Run(Generic[_State]):
    """Outcome of :func:`_levenberg_marquardt`.

    Attributes
    ----------
    state : _State
        The last accepted state (the start if no step was accepted).
    residual : np.ndarray
        The weighted residual at ``state`` (constraint rows first).
    iterations : int
        Iterations run (the last one may have found no descent).
    merits : tuple[float, ...]
        The merit ``|rho|^2 / 2 + |c|^2 / (2 eps)`` at the start and after every accepted step (decreasing).
    stop : str
        Why the loop ended: "converged" (constraints met, stance tier settled), "stalled" (negligible
        decrease or step), "no_descent" (the line search found no decrease) or "max_iterations".
    """

    state: _State
    residual: np.ndarray
    iterations: int
    merits: tuple[float, ...]
    stop: str


def _levenberg_marquardt(
    residuals: Callable[[_State, bool], tuple[np.ndarray, np.ndarray | None]],
    coordinates: Callable[[_State], np.ndarray],
    retract: Callable[[_State, np.ndarray], _State],
    start: _State,
    lower: np.ndarray,
    upper: np.ndarray,
    n_constraints: int,
    *,
    max_iterations: int,
    eps: float = _CONSTRAINT_EPS,
    damping: float = _DAMPING,
    max_step: float = _MAX_STEP,
    constraint_done: float = _CONSTRAINT_DONE,
    stance_done: float = _STANCE_DONE,
) -> _Run[_State]:
    """Minimise ``|rho|^2 / 2 + |c|^2 / (2 eps)`` within bounds: damped Gauss-Newton steps, line search.

    Each iteration takes a :func:`_penalty_step` (variables on a bound it would cross frozen), shortens it to
    at most ``max_step`` in any variable, clips it to the bounds and halves it until the merit decreases
    (:func:`_line_search`).

    Parameters
    ----------
    residuals : callable
        ``residuals(state, jacobian)``: the weighted residual ``r = [c; rho]`` (constraint rows first) and,
        if ``jacobian``, its Jacobian with respect to the coordinates (else None).
    coordinates : callable
        ``coordinates(state)``: the bounded coordinates ``x`` of a state, shape (n,).
    retract : callable
        ``retract(state, delta)``: the state at ``x + delta``, projected onto the bounds.
    start : _State
        Start state.
    lower, upper : np.ndarray
        Bounds of ``x``, shape (n,); +-inf for none.
    n_constraints : int
        Number of constraint rows ``c`` at the head of the residual.
    max_iterations : int
        Largest number of iterations (at least 1).
    eps, damping, max_step : float
        Weight of the stance tier relative to the constraints, proximal damping of the stance tier, and
        largest change of any variable in one iteration.
    constraint_done, stance_done : float
        Converged when every constraint row is below ``constraint_done`` and ``|rho|^2`` changed by at
        most ``stance_done`` times itself in the last iteration.

    Returns
    -------
    _Run
        Final state and residual, iterations, merit history and the reason for stopping.

    Raises
    ------
    PostureSolverError
        If the residual at the start of an iteration is not finite.
    """
    nc = n_constraints

    def merit(r: np.ndarray) -> float:
        return 0.5 * float(r[nc:] @ r[nc:]) + 0.5 / eps * float(r[:nc] @ r[:nc])

    state = start
    r, jac = residuals(state, True)
    current = merit(r)
    merits = [current]
    stance = 0.5 * float(r[nc:] @ r[nc:])
    iterations, stop = 0, "max_iterations"
    for iterations in range(1, max_iterations + 1):
        if not np.isfinite(current):
            raise PostureSolverError(f"non-finite residual at iteration {iterations}")
        assert jac is not None
        x = coordinates(state)
        at_lo = x - lower <= 1e-12
        at_hi = upper - x <= 1e-12
        delta = _penalty_step(jac[:nc], jac[nc:], r[:nc], r[nc:], damping, eps, at_lo, at_hi)
        # Trust region (largest change per variable), then projection onto the bounds.
        delta *= min(1.0, max_step / max(float(np.max(np.abs(delta))), 1e-300))
        delta = np.clip(x + delta, lower, upper) - x
        found = _line_search(residuals, retract, merit, state, delta, current)
        if found is None:
            stop = "no_descent"
            break
        trial, new_merit, alpha = found
        decrease = current - new_merit
        state, current = trial, new_merit
        merits.append(current)
        r, jac = residuals(state, True)
        if decrease <= 1e-12 * current or alpha * np.max(np.abs(delta)) < 1e-10:
            stop = "stalled"
            break
        # Converged enough: constraints far inside tolerance, the stance tier no longer changing.
        stance_new = 0.5 * float(r[nc:] @ r[nc:])
        settled = abs(stance - stance_new) <= stance_done * stance_new
        if np.max(np.abs(r[:nc])) < constraint_done and settled:
            stop = "converged"
            break
        stance = stance_new
    return _Run(state, r, iterations, tuple(merits), stop)


def _line_search(
    residuals: Callable[[_State, bool], tuple[np.ndarray, np.ndarray | None]],
    retract: Callable[[_State, np.ndarray], _State],
    merit: Callable[[np.ndarray], float],
    state: _State,
    delta: np.ndarray,
    current: float,
) -> tuple[_State, float, float] | None:
    """Backtrack along ``delta``: halve it (up to 10 times) until the merit drops below ``current``.

    Parameters
    ----------
    residuals, retract : callable
        As for :func:`_levenberg_marquardt`.
    merit : callable
        Merit of a residual vector.
    state : _State
        Current state.
    delta : np.ndarray
        Full step in the coordinates.
    current : float
        Merit at ``state``.

    Returns
    -------
    tuple or None
        ``(new state, its merit, step fraction)``, or None if no fraction decreases the merit.
    """
    alpha = 1.0
    for _ in range(10):
        trial = retract(state, alpha * delta)
        r_new, _ = residuals(trial, False)
        new_merit = merit(r_new)
        if np.isfinite(new_merit) and new_merit < current:
            return trial, new_merit, alpha
        alpha *= 0.5
    return None


class _PostureVariables:
    """The unknowns of a posture solve for :func:`_levenberg_marquardt`.

    A state is ``(q, scales)`` (configuration, factors of every group); its coordinates are
    ``x = (free-flyer twist [6], joint angles, free scale factors)``, the twist zero at the state itself
    (unbounded), the others bounded by the joint limits and ``scale_bounds``.
    """

    def __init__(self, problem: _Problem, free: tuple[str, ...], scale_bounds: tuple[float, float]) -> None:
        self.problem = problem
        self.free_idx = np.array([_GROUPS.index(g) for g in free], dtype=int)
        self.scale_bounds = scale_bounds
        lo_s, hi_s = scale_bounds
        self.lower = np.concatenate([problem.lower, np.full(len(free), lo_s)])
        self.upper = np.concatenate([problem.upper, np.full(len(free), hi_s)])

    def residuals(
        self, state: tuple[np.ndarray, np.ndarray], jacobian: bool
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Return the weighted residual (and Jacobian) of :meth:`_Problem.evaluate` at ``state``."""
        q, scales = state
        return self.problem.evaluate(q, scales, jacobian=jacobian)

    def coordinates(self, state: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Return the bounded coordinates of ``state``, shape (nv + free groups,)."""
        q, scales = state
        nv = self.problem.nv
        x = np.zeros(nv + len(self.free_idx))
        x[6:nv] = q[7:]
        x[nv:] = scales[self.free_idx]
        return x

    def retract(
        self, state: tuple[np.ndarray, np.ndarray], delta: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return the state moved by ``delta`` (``pin.integrate`` for q), joints and factors clipped."""
        q, scales = state
        problem, nv = self.problem, self.problem.nv
        q_new = pin.integrate(problem.model, q, delta[:nv])
        q_new[7:] = np.clip(q_new[7:], problem.lower[6:], problem.upper[6:])
        s_new = scales.copy()
        s_new[self.free_idx] = np.clip(scales[self.free_idx] + delta[nv:], *self.scale_bounds)
        return q_new, s_new


# --- 3. Limit reporting ----------------------------------------------------------------------------------


def _active_limits(
    joint_names: Sequence[str],
    angles: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    free_scales: Mapping[str, float],
    scale_bounds: tuple[float, float],
) -> tuple[str, ...]:
    """Return the joint limits and scale bounds a solution lies on (within 1e-9), by name.

    Parameters
    ----------
    joint_names : Sequence[str]
        Joint names, one per angle.
    angles, lower, upper : np.ndarray
        Joint angles and their limits [rad], shape (joints,).
    free_scales : Mapping[str, float]
        The free scale factors by group (fixed ones are not bounds).
    scale_bounds : tuple[float, float]
        Bounds of the free scale factors [-].

    Returns
    -------
    tuple[str, ...]
        ``"<joint> at lower|upper limit <deg> deg"`` for each joint on a limit, in joint order, then
        ``"scale <group> at bound <factor>"`` for each factor on a bound.
    """
    limits = [
        f"{name} at {'lower' if angle - lo <= 1e-9 else 'upper'} limit "
        f"{math.degrees(lo if angle - lo <= 1e-9 else hi):.0f} deg"
        for name, angle, lo, hi in zip(joint_names, angles, lower, upper, strict=True)
        if angle - lo <= 1e-9 or hi - angle <= 1e-9
    ]
    lo_s, hi_s = scale_bounds
    limits += [
        f"scale {group} at bound {value:.3f}"
        for group, value in free_scales.items()
        if not lo_s + 1e-9 < value < hi_s - 1e-9
    ]
    return tuple(limits)


def _shortfall_error(
    result: PostureResult, limits: Sequence[str], fixed: Mapping[str, float]
) -> TargetsNotMetError | None:
    """Return the error for a result with targets out of tolerance, or None if every target is met.

    Parameters
    ----------
    result : PostureResult
        The best posture found.
    limits : Sequence[str]
        The active limits (:func:`_active_limits`), named in the message as the ones that bind.
    fixed : Mapping[str, float]
        The fixed scale factors, named in the message (they may be why a target is out of reach).

    Returns
    -------
    TargetsNotMetError or None
        Message: each missed target (worst first) with requested, reachable and shortfall, then the limits
        and fixed factors; ``shortfalls`` by target, and ``result`` kept for inspection.
    """
    missed = tuple(res for res in result.residuals if not res.ok)
    if not missed:
        return None
    extra = f"; limits reached: {', '.join(limits)}" if limits else ""
    if fixed:
        extra += f"; fixed scale factors {fixed}"
    return TargetsNotMetError(
        shortfall_message(result.targets, missed, extra),
        result.targets,
        {res.name: (res.requested, res.achieved, res.residual) for res in missed},
        result,
    )


def solve_posture(
    targets: PostureTargets,
    pedestrian: Pedestrian | None = None,
    *,
    fixed_scale_factors: Mapping[str, float] | None = None,
    warm_start: PostureResult | np.ndarray | None = None,
    options: SolverOptions | None = None,
) -> PostureResult:
    """Position the pedestrian to the targets by inverse kinematics.

    Parameters
    ----------
    targets : PostureTargets
        A row of the posture table (:func:`~pedcert.posture.targets.posture_targets`) or a user's row.
    pedestrian : Pedestrian, optional
        The model to position; ``Pedestrian.load()`` by default. Its scale factors are the starting values.
    fixed_scale_factors : Mapping[str, float], optional
        Segment-length factors to hold fixed, by group (e.g. ``{"thigh": 1.0}``); pass every group of
        :data:`~pedcert.posture.pedestrian.SCALE_GROUPS` to solve without scaling. The other groups are free
        within ``options.scale_bounds``.
    warm_start : PostureResult or np.ndarray, optional
        Start from a previous result (its q and scale factors) or from a configuration of ``pedestrian``.
        By default the solve starts from the neutral standing posture.
    options : SolverOptions, optional
        Tolerances, bounds, iterations.

    Returns
    -------
    PostureResult
        Every target within tolerance, on the rescaled pedestrian.

    Raises
    ------
    TargetsNotMetError
        If the solve ends with some target out of tolerance (message: each target, requested, reachable,
        shortfall, and the joint limits or scale bounds that bind); ``.result`` keeps the best posture.
    PostureSolverError
        If the residuals become non-finite.
    PostureInputError
        For invalid targets, factors, warm start or options.
    """
    start = time.perf_counter()
    inputs = _normalise_inputs(targets, pedestrian, fixed_scale_factors, warm_start, options)
    problem, options = inputs.problem, inputs.options
    variables = _PostureVariables(problem, inputs.free, options.scale_bounds)
    try:
        run = _levenberg_marquardt(
            variables.residuals,
            variables.coordinates,
            variables.retract,
            (inputs.q, inputs.scales),
            variables.lower,
            variables.upper,
            problem.n_constraints,
            max_iterations=options.max_iterations,
        )
    except PostureSolverError as error:
        raise PostureSolverError(f"{targets.label}: {error}") from None
    q, scales = run.state
    free_scales = {group: scales[_GROUPS.index(group)] for group in inputs.free}
    limits = _active_limits(
        problem.joint_names[6:],
        q[7:],
        problem.lower[6:],
        problem.upper[6:],
        free_scales,
        options.scale_bounds,
    )
    result = PostureResult.build(
        targets,
        inputs.pedestrian.with_scale_factors(dict(zip(_GROUPS, scales.tolist(), strict=True))),
        q,
        tolerance_mm=options.tolerance_mm,
        tolerance_deg=options.tolerance_deg,
        iterations=run.iterations,
        wall_time_s=time.perf_counter() - start,
        cost=0.5 * float(run.residual @ run.residual),
        active_limits=limits,
    )
    error = _shortfall_error(result, limits, inputs.fixed)
    if error is not None:
        raise error
    return result
