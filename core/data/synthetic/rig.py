"""The synthetic body model: rest skeleton, per-clip bone lengths, two-bone IK and tracks.

A `_Track` holds one person's per-frame controls (torso angles, foot targets, arm angles,
IK targets, root motion); `_Person` solves it by forward kinematics into NTU-25 joints:
torso and legs first (legs by two-bone IK towards foot targets relative to the hip), the root
from the feet (grounded, ballistic while airborne, anchored to a planted foot), arms last
(free angles blended with IK towards a target point). Metres, Y up, rest pose facing +Z with
its left towards +X.
"""

from __future__ import annotations

import numpy as np

from core.data.synthetic.timing import FPS, _smooth_noise
from core.geometry import axis_rotation, rotate, swing_rotation
from core.skeleton import NTU25

_GRAVITY = 9.81
_DEG = np.pi / 180.0
_BASE_HEIGHT = 1.75  # standing height of the rest skeleton below (head joint + 0.1 m)

# Joint indices (NTU-25 / Kinect v2).
_ROOT, _SPINE_MID, _NECK, _HEAD, _SPINE_SHOULDER = 0, 1, 2, 3, 20
_LEFT, _RIGHT = 1, -1  # side signs: the left side lies towards +X in the rest pose
# shoulder, elbow, wrist, hand, hand tip, thumb
_ARM = {_LEFT: (4, 5, 6, 7, 21, 22), _RIGHT: (8, 9, 10, 11, 23, 24)}
# hip, knee, ankle, foot
_LEG = {_LEFT: (12, 13, 14, 15), _RIGHT: (16, 17, 18, 19)}
_PARENTS = NTU25.parents

# Rest offsets (child relative to parent) of a 1.75 m person, arms hanging, facing +Z.
_REST = np.zeros((25, 3))
_REST[_SPINE_MID] = (0.0, 0.25, 0.0)
_REST[_SPINE_SHOULDER] = (0.0, 0.25, 0.0)
_REST[_NECK] = (0.0, 0.08, 0.0)
_REST[_HEAD] = (0.0, 0.15, 0.01)
for _side in (_LEFT, _RIGHT):
    _sh, _el, _wr, _ha, _tip, _th = _ARM[_side]
    _REST[_sh] = (_side * 0.17, -0.03, 0.0)
    _REST[_el] = (0.0, -0.28, 0.0)
    _REST[_wr] = (0.0, -0.25, 0.0)
    _REST[_ha] = (0.0, -0.07, 0.0)
    _REST[_tip] = (0.0, -0.07, 0.0)
    _REST[_th] = (0.0, -0.05, 0.04)
    _hip, _knee, _ankle, _foot = _LEG[_side]
    _REST[_hip] = (_side * 0.085, -0.05, 0.0)
    _REST[_knee] = (0.0, -0.40, 0.0)
    _REST[_ankle] = (0.0, -0.40, 0.0)
    _REST[_foot] = (0.0, -0.07, 0.13)  # the foot joint sits on the sole, under the toes
_HEEL = np.array([0.0, -0.07, -0.05])  # virtual heel contact, relative to the ankle

# Bones that share one random length factor (left and right alike).
_BONE_GROUPS = (
    (1,), (20,), (2,), (3,), (4, 8), (5, 9), (6, 10), (7, 11), (21, 23), (22, 24),
    (12, 16), (13, 17), (14, 18), (15, 19),
)  # fmt: skip

# Arm angles (degrees): upper-arm flexion, abduction, forearm flexion, abduction (chest frame).
_HANG = (4.0, 7.0, 10.0, 4.0)
_GUARD = (32.0, 18.0, 148.0, -25.0)
_STAND_EXT = 0.985  # hip-to-ankle distance over leg length when standing

# --- torso angles and two-bone IK (rotation maths: core.geometry) ----------------------

_FLIP_BELOW = -0.9999  # a swing between directions this close to opposite is a half turn


def _euler(angles: np.ndarray) -> np.ndarray:
    """``(T, 3)`` (pitch forward, roll to the left, twist to the left) -> ``(T, 3, 3)``."""
    return (
        axis_rotation("Y", angles[:, 2])
        @ axis_rotation("X", angles[:, 0])
        @ axis_rotation("Z", -angles[:, 1])
    )


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _two_bone(root, target, l1: float, l2: float, pole):
    """Analytic two-bone IK: unit directions of the first and second bone.

    The chain bends towards ``pole``; out-of-reach targets give a (nearly) straight limb
    pointing at the target.
    """
    d = target - root
    dist = np.linalg.norm(d, axis=-1)
    u = d / np.maximum(dist, 1e-9)[:, None]
    dist = np.clip(dist, abs(l1 - l2) + 1e-4, (l1 + l2) * (1.0 - 1e-4))
    cos_a = np.clip((l1 * l1 + dist * dist - l2 * l2) / (2.0 * l1 * dist), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a * cos_a)
    pole = np.broadcast_to(np.asarray(pole, float), u.shape)
    v = pole - np.sum(pole * u, axis=-1, keepdims=True) * u
    weak = np.linalg.norm(v, axis=-1) < 1e-6
    if np.any(weak):
        v = v.copy()
        v[weak] = np.cross(u[weak], [1.0, 0.0, 0.0])
    v = _unit(v)
    mid = l1 * (cos_a[:, None] * u + sin_a[:, None] * v)
    return mid / l1, (dist[:, None] * u - mid) / l2


def _limb_dir(flex, abd, side: int) -> np.ndarray:
    """Direction of a limb hanging down, raised ``flex`` forwards and ``abd`` sideways."""
    flex, abd = np.asarray(flex, float), np.asarray(abd, float)
    return np.stack(
        [side * np.sin(abd), -np.cos(abd) * np.cos(flex), np.cos(abd) * np.sin(flex)], -1
    )


# --- bodies and motion tracks -------------------------------------------------------------


class _Body:
    """Per-clip bone lengths of one person."""

    def __init__(self, rng: np.random.Generator, height: float | None = None):
        self.height = float(rng.uniform(1.55, 1.90) if height is None else height)
        factors = np.ones(25)
        for group in _BONE_GROUPS:
            factors[list(group)] = 1.0 + np.clip(rng.normal(0.0, 0.035), -0.08, 0.08)
        self.scale = self.height / _BASE_HEIGHT
        self.off = _REST * (self.scale * factors)[:, None]
        self.heel = _HEEL * self.scale * factors[15]
        self.dir = _unit(self.off)
        lengths = np.linalg.norm(self.off, axis=1)
        self.thigh, self.shank = float(lengths[13]), float(lengths[14])
        self.leg = self.thigh + self.shank
        self.upper = float(lengths[5])
        self.fore = float(lengths[6] + lengths[7])  # forearm + hand (the IK end is the hand)


class _Foot:
    """One foot's target relative to its hip, in the heading frame (x left, z forward)."""

    def __init__(self, frames: int, side: int):
        self.x = np.zeros(frames)
        self.z = np.zeros(frames)
        self.ext = np.full(frames, _STAND_EXT)  # hip-to-ankle distance / leg length
        self.lift = np.zeros(frames)  # extra height of the ankle
        self.pitch = np.zeros(frames)  # toes down, radians
        self.yaw = np.full(frames, side * 7.0 * _DEG)  # toe-out, relative to the heading


class _Track:
    """Per-frame controls of one person (angles in radians, distances in metres)."""

    def __init__(self, body: _Body, frames: int):
        self.body, self.frames = body, frames
        self.yaw = np.zeros(frames)  # heading, relative to the person's base yaw
        self.pelvis = np.zeros((frames, 3))  # pitch (forward), roll, twist
        self.spine = np.zeros((frames, 3))
        self.chest = np.zeros((frames, 3))
        self.neck = np.zeros((frames, 3))
        self.foot = {s: _Foot(frames, s) for s in (_LEFT, _RIGHT)}
        self.arm = {s: np.tile(np.array(_HANG) * _DEG, (frames, 1)) for s in (_LEFT, _RIGHT)}
        # per side: (weight (T,), world target of the hand (T, 3), elbow pole in chest frame)
        self.ik: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray] | None] = {
            _LEFT: None,
            _RIGHT: None,
        }
        self.vel = np.zeros((frames, 3))  # explicit root velocity, heading frame, m/s
        self.anchor = np.ones(frames)  # 1: the lowest planted foot drives the root
        self.air = np.zeros(frames, bool)  # ballistic frames
        self.path: np.ndarray | None = None  # explicit root (x, z) path, overrides the above

    def set_arm(self, side: int, degrees: np.ndarray) -> None:
        self.arm[side] = np.asarray(degrees, float) * _DEG


def _stage_torso_legs(tr: _Track):
    """FK of torso and legs with the root at the origin: positions, rotations, contacts."""
    b, frames = tr.body, tr.frames
    heading = axis_rotation("Y", tr.yaw)
    g = np.zeros((frames, 25, 3, 3))
    p = np.zeros((frames, 25, 3))
    g[:, _ROOT] = heading @ _euler(tr.pelvis)
    g[:, _SPINE_MID] = g[:, _ROOT] @ _euler(tr.spine)
    g[:, _SPINE_SHOULDER] = g[:, _SPINE_MID] @ _euler(tr.chest)
    g[:, _NECK] = g[:, _SPINE_SHOULDER] @ _euler(tr.neck)
    g[:, _HEAD] = g[:, _NECK]

    def place(j: int) -> None:
        p[:, j] = p[:, _PARENTS[j]] + rotate(g[:, _PARENTS[j]], b.off[j])

    for j in (_SPINE_MID, _SPINE_SHOULDER, _NECK, _HEAD, 4, 8, 12, 16):
        place(j)
    contacts = []
    for side, (hip, knee, ankle, foot) in _LEG.items():
        f = tr.foot[side]
        reach = np.maximum((f.ext * b.leg) ** 2 - f.x**2 - f.z**2, 1e-8)
        rel = np.stack([f.x, -np.sqrt(reach) + f.lift, f.z], -1)
        target = p[:, hip] + rotate(heading, rel)
        pole = rotate(heading, [side * 0.12, 0.0, 1.0])
        d1, d2 = _two_bone(p[:, hip], target, b.thigh, b.shank, pole)
        g[:, hip] = swing_rotation(rotate(g[:, _ROOT], b.dir[knee]), d1, _FLIP_BELOW) @ g[:, _ROOT]
        place(knee)
        g[:, knee] = swing_rotation(rotate(g[:, hip], b.dir[ankle]), d2, _FLIP_BELOW) @ g[:, hip]
        place(ankle)
        g[:, ankle] = axis_rotation("Y", tr.yaw + f.yaw) @ axis_rotation("X", f.pitch)
        g[:, foot] = g[:, ankle]
        place(foot)
        contacts += [p[:, foot], p[:, ankle] + rotate(g[:, ankle], b.heel)]
    return p, g, np.stack(contacts, 1)


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _root_path(tr: _Track, contacts: np.ndarray) -> np.ndarray:
    """Root translation ``(T, 3)`` from the feet: grounded, ballistic, anchored or explicit."""
    frames = tr.frames
    cy = contacts[..., 1]
    ground = -cy.min(1)
    y = ground.copy()
    for a, b in _segments(tr.air):
        y0 = ground[a - 1] if a > 0 else (ground[b] if b < frames else ground[a])
        y1 = ground[b] if b < frames else y0
        tau_total = (b - a + 1) / FPS
        tau = (np.arange(a, b) - a + 1) / FPS
        arc = y0 + (y1 - y0) * tau / tau_total + 0.5 * _GRAVITY * tau * (tau_total - tau)
        y[a:b] = np.maximum(arc, ground[a:b])
    if tr.path is not None:
        return np.stack([tr.path[:, 0], y, tr.path[:, 1]], -1)
    lowest = cy.argmin(1)
    now = np.arange(1, frames)
    anchored = -(contacts[now, lowest[1:]] - contacts[now - 1, lowest[1:]])
    explicit = rotate(axis_rotation("Y", tr.yaw), tr.vel)[1:] / FPS
    w = (tr.anchor * ~tr.air)[1:, None]
    step = w * anchored + (1.0 - w) * explicit
    xz = np.concatenate([np.zeros((1, 3)), np.cumsum(step, axis=0)])
    return np.stack([xz[:, 0], y, xz[:, 2]], -1)


def _add_noise(tr: _Track, rng: np.random.Generator, degrees: float) -> None:
    std = degrees * _DEG
    frames = tr.frames
    tr.pelvis += _smooth_noise(rng, frames, 3, 0.5 * std)
    tr.spine += _smooth_noise(rng, frames, 3, 0.6 * std)
    tr.chest += _smooth_noise(rng, frames, 3, 0.6 * std)
    tr.neck += _smooth_noise(rng, frames, 3, std)
    for side in (_LEFT, _RIGHT):
        tr.arm[side] = tr.arm[side] + _smooth_noise(rng, frames, 4, 1.5 * std)


class _Person:
    """A track solved into joint positions: torso and legs first, arms once placed."""

    def __init__(self, tr: _Track):
        self.tr = tr
        self.p_local, self.g_local, contacts = _stage_torso_legs(tr)
        self.root = _root_path(tr, contacts)
        self.p = self.g = self.fwd = self.left = None

    def displacement(self, frame: int, base_yaw: float) -> np.ndarray:
        """Horizontal root displacement (x, z) at ``frame`` for a given base yaw."""
        d = rotate(axis_rotation("Y", base_yaw), self.root[frame] * [1.0, 0.0, 1.0])
        return d[[0, 2]]

    def place(self, base_yaw: float, start_xz) -> None:
        r = axis_rotation("Y", base_yaw)
        offset = np.array([start_xz[0], 0.0, start_xz[1]])
        self.p = rotate(r, self.p_local + self.root[:, None]) + offset
        self.g = r @ self.g_local
        yaw = self.tr.yaw + base_yaw
        self.fwd = np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], -1)
        self.left = np.stack([np.cos(yaw), np.zeros_like(yaw), -np.sin(yaw)], -1)

    def joint(self, j: int) -> np.ndarray:
        return self.p[:, j]

    def finish(self) -> np.ndarray:
        """Pose the arms (free angles blended with IK) and return ``(T, 25, 3)``."""
        tr, b, p, g = self.tr, self.tr.body, self.p, self.g
        chest = g[:, _SPINE_SHOULDER]

        def place(j: int) -> None:
            p[:, j] = p[:, _PARENTS[j]] + rotate(g[:, _PARENTS[j]], b.off[j])

        for side, (sh, el, wr, ha, tip, th) in _ARM.items():
            ang = tr.arm[side]
            upper = rotate(chest, _limb_dir(ang[:, 0], ang[:, 1], side))
            fore = rotate(chest, _limb_dir(ang[:, 2], ang[:, 3], side))
            if tr.ik[side] is not None:
                w, target, pole = tr.ik[side]
                du, df = _two_bone(p[:, sh], target, b.upper, b.fore, rotate(chest, pole))
                w = np.clip(w, 0.0, 1.0)[:, None]
                upper = _unit((1.0 - w) * upper + w * du)
                fore = _unit((1.0 - w) * fore + w * df)
            g[:, sh] = swing_rotation(rotate(chest, b.dir[el]), upper, _FLIP_BELOW) @ chest
            place(el)
            g[:, el] = swing_rotation(rotate(g[:, sh], b.dir[wr]), fore, _FLIP_BELOW) @ g[:, sh]
            place(wr)
            g[:, wr] = g[:, ha] = g[:, el]
            for j in (ha, tip, th):
                place(j)
        return p
