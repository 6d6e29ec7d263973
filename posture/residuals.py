"""The inverse-kinematics problem of the posture solve: weighted residuals, exact Jacobians, the unknowns.

Unknowns: the free-flyer pose, the 36 joint angles, and the segment-length scale factors of
:data:`~pedcert.posture.pedestrian.SCALE_GROUPS` (thigh, shank, trunk, neck, foot; any group can be fixed).
:class:`PostureVariables` gives them to the generic loop of :mod:`~pedcert.posture.levenberg_marquardt` as
bounded coordinates ``x = (free-flyer twist [6], joint angles, free scale factors)``.

:class:`PostureProblem` holds two tiers of smooth residuals, with exact Jacobians:

1. **Constraints**, weighted ``1/sqrt(eps)`` (``eps`` = 1e-8,
   :data:`~pedcert.posture.levenberg_marquardt.CONSTRAINT_EPS`) more than the stance tier: every target of
   the row (10 per mm, 10 per 0.25 deg), measured from landmarks with :mod:`pedcert.posture.conventions`;
   both heels on z = 0, both soles flat (sole normals vertical), AC midpoint at x = y = 0 (3 x target
   weight).
2. **Natural upright stance**, which only chooses among the postures that meet the constraints: pelvis
   level (no obliquity, no tilt; 10 per rad), lumbar, thoracic and cervical joints close to neutral (1 per
   rad, so the trunk leans only as much as HC_x asks, shared by the three), every other joint close to
   neutral (0.1 per rad), upper arms and forearms in parasagittal planes and ankle centres at the hip
   centres' y (feet at the model's hip width; 30 per m; measured as the change of those y-differences from
   the anatomical neutral, where the ulnar styloid lies 20 mm medial of the elbow), feet parallel to x
   (3 per rad), scale factors close to 1 (10 per unit).

Jacobians: from Pinocchio's world-frame joint Jacobians (``computeJointJacobians``, ``data.J``; Carpentier
et al., "The Pinocchio C++ library", SII 2019), restricted to each frame's supporting joints: a landmark
moves with ``v + w x p`` (the ``LOCAL_WORLD_ALIGNED`` frame Jacobian, all landmarks in one vectorised
step); sole normals and foot axes with ``d(R e) = -[R e]x J_w``. Targets are sums of landmark coordinates
and sagittal segment angles, so their gradients follow from ``d atan2(z, x) = (-z, 0, x) / (x^2 + z^2)``.
A scale factor stretches translations in its bodies' frames, so ``dp/ds = sum R_body[:, a] t0[a]`` over
the stretched bodies on the landmark's path (``a`` the stretched axis, ``t0`` the base offset of the next
joint or of the landmark in that body).

The working model copy and its data are created once per pedestrian and reused, with one
:class:`PostureProblem` per set of target names, free groups and weights (:func:`problem_for`); an
evaluation only rewrites the stretched translations when the scale factors changed.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
import pinocchio as pin

from pedcert.posture.conventions import TARGET_DEFINITIONS
from pedcert.posture.pedestrian import SCALE_AXES, SCALE_GROUPS, Pedestrian
from pedcert.posture.targets import LENGTH_TARGETS, TARGET_COLUMNS, PostureTargets

__all__ = ["PostureProblem", "PostureVariables", "problem_for"]

_GROUPS = tuple(SCALE_GROUPS)
_AXES = tuple(SCALE_AXES[g] for g in _GROUPS)
#: Joints regularised harder towards neutral: the spine and neck share the trunk lean.
_SPINE_PREFIXES = ("middle_lumbar", "middle_thoracic", "middle_cervical")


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


def problem_for(
    pedestrian: Pedestrian, targets: PostureTargets, free: tuple[str, ...], reg: float
) -> PostureProblem:
    """Return the residual structure for these target names, free groups and weights, built once."""
    cache = _working_model(pedestrian)[3]
    key = (tuple(n for n in TARGET_COLUMNS if n in targets.values), free, reg)
    if key not in cache:
        cache[key] = PostureProblem(pedestrian, targets, free, reg)
    problem = cache[key]
    problem.targets = targets
    problem.goal = np.array([targets.values[n] for n in problem.names])
    return problem


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class PostureProblem:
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
        """Write the stretched translations of ``scales`` (factors of every group) into the working model."""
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


class PostureVariables:
    """The unknowns of a posture solve for :func:`~pedcert.posture.levenberg_marquardt.levenberg_marquardt`.

    A state is ``(q, scales)`` (configuration, factors of every group); its coordinates are
    ``x = (free-flyer twist [6], joint angles, free scale factors)``, the twist zero at the state itself
    (unbounded), the others bounded by the joint limits and ``scale_bounds``.
    """

    def __init__(
        self, problem: PostureProblem, free: tuple[str, ...], scale_bounds: tuple[float, float]
    ) -> None:
        self.problem = problem
        self.free_idx = np.array([_GROUPS.index(g) for g in free], dtype=int)
        self.scale_bounds = scale_bounds
        lo_s, hi_s = scale_bounds
        self.lower = np.concatenate([problem.lower, np.full(len(free), lo_s)])
        self.upper = np.concatenate([problem.upper, np.full(len(free), hi_s)])

    def residuals(
        self, state: tuple[np.ndarray, np.ndarray], jacobian: bool
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Return the weighted residual (and Jacobian) of :meth:`PostureProblem.evaluate` at ``state``."""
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
