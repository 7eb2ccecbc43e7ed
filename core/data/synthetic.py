"""Procedural, labelled synthetic motion on the NTU-25 skeleton (the default dataset).

Every clip is built by forward kinematics: a rest skeleton with per-clip bone lengths (a
random total height of about 1.55-1.90 m plus small per-bone variation, mirrored left and
right) is posed by per-joint rotations. Torso joints are driven by Euler angles, arms by
swing rotations towards target directions or by two-bone IK towards a target point (a
partner's hand, chest or back), legs by two-bone IK towards foot targets given relative to
the hip. The root then follows the feet: its height puts the lowest foot contact (toe or
virtual heel) on the ground plane ``y = 0`` (ballistic while airborne) and, where a foot is
planted, its horizontal motion keeps that foot still, so feet do not slide.

Conventions: metres, Y up, ground ``y = 0``; a person's rest pose faces +Z with its left
towards +X. Clips are deterministic given the ``np.random.Generator`` they are drawn from.

Person order in multi-person clips: person 0 is the actor (the pusher, kicker, pointer,
leader), person 1 the partner.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.ndimage import gaussian_filter1d

from core.motion import Motion
from core.skeleton import NTU25

FPS = 30.0

SINGLE_PERSON_ACTIONS: tuple[str, ...] = (
    "walk", "run", "jump", "squat", "wave", "punch", "kick", "bow", "turn", "sit_down",
)  # fmt: skip
TWO_PERSON_ACTIONS: tuple[str, ...] = (
    "handshake", "high_five", "push", "hug", "follow", "point_at", "kick_partner",
    "bow_to_each_other",
)  # fmt: skip
GROUP_ACTIONS: tuple[str, ...] = ("brawl", "gather")  # valid for 3..5 persons

MIN_GROUP_PERSONS = 3
MAX_GROUP_PERSONS = 5
MIN_FRAMES = 10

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


# --- rotations ----------------------------------------------------------------------------


def _rx(a) -> np.ndarray:
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    r[..., 0, 0] = 1.0
    r[..., 1, 1], r[..., 1, 2], r[..., 2, 1], r[..., 2, 2] = c, -s, s, c
    return r


def _ry(a) -> np.ndarray:
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    r[..., 1, 1] = 1.0
    r[..., 0, 0], r[..., 0, 2], r[..., 2, 0], r[..., 2, 2] = c, s, -s, c
    return r


def _rz(a) -> np.ndarray:
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    r[..., 2, 2] = 1.0
    r[..., 0, 0], r[..., 0, 1], r[..., 1, 0], r[..., 1, 1] = c, -s, s, c
    return r


def _euler(angles: np.ndarray) -> np.ndarray:
    """``(T, 3)`` (pitch forward, roll to the left, twist to the left) -> ``(T, 3, 3)``."""
    return _ry(angles[:, 2]) @ _rx(angles[:, 0]) @ _rz(-angles[:, 1])


def _apply(r: np.ndarray, v) -> np.ndarray:
    """Rotate vectors: ``r (..., 3, 3)`` times ``v (..., 3)`` (either may broadcast)."""
    return np.einsum("...ij,...j->...i", r, np.asarray(v, float))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vectors ``a`` to ``b`` (``(T, 3)`` -> ``(T, 3, 3)``)."""
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    k = np.zeros(v.shape + (3,))
    k[..., 0, 1], k[..., 0, 2] = -v[..., 2], v[..., 1]
    k[..., 1, 0], k[..., 1, 2] = v[..., 2], -v[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -v[..., 1], v[..., 0]
    flipped = c < -0.9999
    denom = np.where(flipped, 1.0, 1.0 + c)
    r = np.eye(3) + k + (k @ k) / denom[..., None, None]
    if np.any(flipped):  # half turn about any axis perpendicular to a
        ax = np.cross(a[flipped], [1.0, 0.0, 0.0])
        weak = np.linalg.norm(ax, axis=-1) < 1e-6
        ax[weak] = np.cross(a[flipped][weak], [0.0, 0.0, 1.0])
        ax = _unit(ax)
        r[flipped] = 2.0 * ax[:, :, None] * ax[:, None, :] - np.eye(3)
    return r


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


# --- timing helpers -----------------------------------------------------------------------


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Smoothstep from 0 (before t0) to 1 (after t1)."""
    if t1 <= t0:
        return (t >= t0).astype(float)
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _bump(t, t0, t1, t2, t3) -> np.ndarray:
    """0 -> 1 over [t0, t1], 1 until t2, back to 0 over [t2, t3]."""
    return _ramp(t, t0, t1) * (1.0 - _ramp(t, t2, t3))


def _keys(t: np.ndarray, times, values) -> np.ndarray:
    """Smoothstep interpolation through keyframes ``values (K, ...)`` at ``times (K,)``."""
    times = np.asarray(times, float)
    values = np.asarray(values, float)
    if len(times) == 1:
        return np.broadcast_to(values[0], t.shape + values.shape[1:]).copy()
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    t0, t1 = times[idx], times[idx + 1]
    u = np.clip((t - t0) / np.maximum(t1 - t0, 1e-9), 0.0, 1.0)
    s = (u * u * (3.0 - 2.0 * u)).reshape(t.shape + (1,) * (values.ndim - 1))
    return values[idx] + (values[idx + 1] - values[idx]) * s


def _fit(start: float, durations, available: float) -> tuple[float, list[float]]:
    """Scale ``durations`` (and pull ``start`` in) so that they end by ``available``."""
    total = float(sum(durations))
    if start + total <= available:
        return start, list(durations)
    start = min(start, 0.1 * available)
    k = max(available - start, 1e-3) / total
    return start, [d * k for d in durations]


def _smooth_noise(rng: np.random.Generator, frames: int, dims: int, std: float) -> np.ndarray:
    """Low-pass filtered Gaussian noise, ``(frames, dims)``, std about ``std``."""
    sigma = 0.25 * FPS
    white = rng.standard_normal((frames, dims))
    smooth = gaussian_filter1d(white, sigma, axis=0, mode="reflect")
    return smooth * std * np.sqrt(2.0 * np.sqrt(np.pi) * sigma)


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
    heading = _ry(tr.yaw)
    g = np.zeros((frames, 25, 3, 3))
    p = np.zeros((frames, 25, 3))
    g[:, _ROOT] = heading @ _euler(tr.pelvis)
    g[:, _SPINE_MID] = g[:, _ROOT] @ _euler(tr.spine)
    g[:, _SPINE_SHOULDER] = g[:, _SPINE_MID] @ _euler(tr.chest)
    g[:, _NECK] = g[:, _SPINE_SHOULDER] @ _euler(tr.neck)
    g[:, _HEAD] = g[:, _NECK]

    def place(j: int) -> None:
        p[:, j] = p[:, _PARENTS[j]] + _apply(g[:, _PARENTS[j]], b.off[j])

    for j in (_SPINE_MID, _SPINE_SHOULDER, _NECK, _HEAD, 4, 8, 12, 16):
        place(j)
    contacts = []
    for side, (hip, knee, ankle, foot) in _LEG.items():
        f = tr.foot[side]
        reach = np.maximum((f.ext * b.leg) ** 2 - f.x**2 - f.z**2, 1e-8)
        rel = np.stack([f.x, -np.sqrt(reach) + f.lift, f.z], -1)
        target = p[:, hip] + _apply(heading, rel)
        pole = _apply(heading, [side * 0.12, 0.0, 1.0])
        d1, d2 = _two_bone(p[:, hip], target, b.thigh, b.shank, pole)
        g[:, hip] = _swing(_apply(g[:, _ROOT], b.dir[knee]), d1) @ g[:, _ROOT]
        place(knee)
        g[:, knee] = _swing(_apply(g[:, hip], b.dir[ankle]), d2) @ g[:, hip]
        place(ankle)
        g[:, ankle] = _ry(tr.yaw + f.yaw) @ _rx(f.pitch)
        g[:, foot] = g[:, ankle]
        place(foot)
        contacts += [p[:, foot], p[:, ankle] + _apply(g[:, ankle], b.heel)]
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
    explicit = _apply(_ry(tr.yaw), tr.vel)[1:] / FPS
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
        d = _apply(_ry(base_yaw), self.root[frame] * [1.0, 0.0, 1.0])
        return d[[0, 2]]

    def place(self, base_yaw: float, start_xz) -> None:
        r = _ry(base_yaw)
        offset = np.array([start_xz[0], 0.0, start_xz[1]])
        self.p = _apply(r, self.p_local + self.root[:, None]) + offset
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
            p[:, j] = p[:, _PARENTS[j]] + _apply(g[:, _PARENTS[j]], b.off[j])

        for side, (sh, el, wr, ha, tip, th) in _ARM.items():
            ang = tr.arm[side]
            upper = _apply(chest, _limb_dir(ang[:, 0], ang[:, 1], side))
            fore = _apply(chest, _limb_dir(ang[:, 2], ang[:, 3], side))
            if tr.ik[side] is not None:
                w, target, pole = tr.ik[side]
                du, df = _two_bone(p[:, sh], target, b.upper, b.fore, _apply(chest, pole))
                w = np.clip(w, 0.0, 1.0)[:, None]
                upper = _unit((1.0 - w) * upper + w * du)
                fore = _unit((1.0 - w) * fore + w * df)
            g[:, sh] = _swing(_apply(chest, b.dir[el]), upper) @ chest
            place(el)
            g[:, el] = _swing(_apply(g[:, sh], b.dir[wr]), fore) @ g[:, sh]
            place(wr)
            g[:, wr] = g[:, ha] = g[:, el]
            for j in (ha, tip, th):
                place(j)
        return p


# --- movement primitives ------------------------------------------------------------------


def _gait(
    tr: _Track,
    freq,
    half_stride: float,
    *,
    stance: float = 0.6,
    lift: float = 0.09,
    direction=0.0,
    env=1.0,
    phase: float = 0.0,
    lift_peak: float = 1.0,
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Cyclic stepping added to the foot targets; returns per side (phase, fore-aft signal).

    Each foot moves back linearly in stance (carrying the body forwards through the
    anchoring) and swings forwards, lifted, for the rest of the cycle.
    """
    frames = tr.frames
    freq = np.broadcast_to(np.asarray(freq, float), (frames,))
    env = np.broadcast_to(np.asarray(env, float), (frames,))
    direction = np.broadcast_to(np.asarray(direction, float), (frames,))
    cycles = phase + np.concatenate([[0.0], np.cumsum(freq[:-1]) / FPS])
    out = {}
    for side, offset in ((_LEFT, 0.0), (_RIGHT, 0.5)):
        ph = (cycles + offset) % 1.0
        swing = ph >= stance
        q = np.clip((ph - stance) / (1.0 - stance), 0.0, 1.0)
        s = np.where(swing, -np.cos(np.pi * q), 1.0 - 2.0 * ph / stance)
        h = np.where(swing, np.sin(np.pi * q**lift_peak), 0.0)
        f = tr.foot[side]
        f.x += env * half_stride * s * np.sin(direction)
        f.z += env * half_stride * s * np.cos(direction)
        f.lift += env * lift * h
        out[side] = (ph, s)
    return out


def _step(tr: _Track, t, side: int, t0: float, t1: float, dx: float, dz: float, lift: float):
    """One step: the ``side`` foot moves (dx, dz) in the heading frame, the body half that."""
    r = _ramp(t, t0, t1)
    u = np.clip((t - t0) / max(t1 - t0, 1e-6), 0.0, 1.0)
    swing, planted = tr.foot[side], tr.foot[-side]
    swing.x += 0.5 * dx * r
    swing.z += 0.5 * dz * r
    swing.lift += lift * np.sin(np.pi * u)
    planted.x -= 0.5 * dx * r
    planted.z -= 0.5 * dz * r


def _steps(tr, t, t0, step_time, sizes, lead, direction=0.0, lift=0.07) -> float:
    """Walk ``sizes`` (body displacement per step) from feet together to feet together."""
    swings = [sizes[0]] + [sizes[k] + sizes[k + 1] for k in range(len(sizes) - 1)] + [sizes[-1]]
    side = lead
    for k, length in enumerate(swings):
        a = t0 + k * step_time
        _step(tr, t, side, a, a + step_time, length * np.sin(direction),
              length * np.cos(direction), lift)  # fmt: skip
        side = -side
    return t0 + len(swings) * step_time


def _smooth_signal(x: np.ndarray, seconds: float) -> np.ndarray:
    return gaussian_filter1d(x, max(seconds * FPS, 1e-3), mode="nearest")


def _walk_arms(tr: _Track, gait, amp_deg: float, elbow_deg: float, base_deg: float = 0.0):
    for side in (_LEFT, _RIGHT):
        s = _smooth_signal(gait[side][1], 0.06)
        flex = base_deg - amp_deg * s
        ang = np.stack(
            [flex, np.full_like(flex, 8.0), flex + elbow_deg, np.full_like(flex, 4.0)], -1
        )
        tr.set_arm(side, ang)


def _arm_keys(tr: _Track, side: int, t, times, poses) -> None:
    tr.set_arm(side, _keys(t, times, poses))


# --- clip context -------------------------------------------------------------------------


class _Ctx:
    def __init__(self, rng: np.random.Generator, frames: int, persons: int):
        self.rng, self.frames, self.persons = rng, frames, persons
        self.t = np.arange(frames) / FPS
        self.dur = frames / FPS
        self.tempo = float(rng.uniform(0.8, 1.25))
        self.amp = float(rng.uniform(0.8, 1.2))
        self.noise_deg = float(rng.uniform(1.5, 4.0))
        self.style: dict = {
            "tempo": round(self.tempo, 4),
            "amplitude": round(self.amp, 4),
            "noise_deg": round(self.noise_deg, 4),
        }
        self.heights: list[float] = []

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def sign(self, p_left: float = 0.5) -> int:
        return _LEFT if self.rng.random() < p_left else _RIGHT

    def track(self) -> _Track:
        body = _Body(self.rng)
        self.heights.append(round(body.height, 4))
        return _Track(body, self.frames)

    def solve(self, tracks: list[_Track]) -> list[_Person]:
        for tr in tracks:
            _add_noise(tr, self.rng, self.noise_deg)
        return [_Person(tr) for tr in tracks]


def _facing_pair(people: list[_Person], distance: float) -> None:
    """Person 0 at -x facing +x, person 1 at +x facing -x."""
    people[0].place(np.pi / 2, (-distance / 2, 0.0))
    people[1].place(-np.pi / 2, (distance / 2, 0.0))


# --- single-person actions ----------------------------------------------------------------


def _walk(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    leg = tr.body.leg / 0.8
    freq = ctx.tempo * ctx.u(0.85, 1.0)
    half = ctx.amp * ctx.u(0.26, 0.32) * leg
    gait = _gait(tr, freq, half, lift=ctx.u(0.07, 0.11) * leg, phase=ctx.u(0, 1))
    tr.yaw = ctx.u(-0.25, 0.25) * ctx.t
    tr.pelvis[:, 0] = 4 * _DEG
    tr.pelvis[:, 2] = -5 * _DEG * _smooth_signal(gait[_LEFT][1], 0.06)
    tr.chest[:, 2] = -tr.pelvis[:, 2]
    _walk_arms(tr, gait, ctx.amp * ctx.u(14, 24), 14.0)
    ctx.style["speed_mps"] = round(2 * half * freq / 0.6, 3)
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


def _run(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    leg = tr.body.leg / 0.8
    stance = 0.36
    freq = ctx.tempo * ctx.u(1.3, 1.5)
    half = ctx.amp * ctx.u(0.29, 0.36) * leg
    gait = _gait(tr, freq, half, stance=stance, lift=ctx.u(0.22, 0.3) * leg,
                 phase=ctx.u(0, 1), lift_peak=0.65)  # fmt: skip
    for f in tr.foot.values():
        f.ext[:] = 0.975
    tr.air = (gait[_LEFT][0] >= stance) & (gait[_RIGHT][0] >= stance)
    speed = 2 * half * freq / stance
    tr.vel[:, 2] = speed
    tr.yaw = ctx.u(-0.15, 0.15) * ctx.t
    tr.pelvis[:, 0] = ctx.u(8, 14) * _DEG
    tr.chest[:, 0] = 4 * _DEG
    tr.pelvis[:, 2] = -8 * _DEG * _smooth_signal(gait[_LEFT][1], 0.04)
    tr.chest[:, 2] = -tr.pelvis[:, 2]
    _walk_arms(tr, gait, ctx.amp * ctx.u(30, 42), ctx.u(75, 95), base_deg=12.0)
    ctx.style["speed_mps"] = round(speed, 3)
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


def _jump_track(ctx: _Ctx, tr: _Track) -> None:
    t, leg = ctx.t, tr.body.leg / 0.8
    height = ctx.amp * ctx.u(0.14, 0.30)
    flight = 2.0 * np.sqrt(2.0 * height / _GRAVITY)
    parts = [0.35, 0.14, 0.25, 0.45]  # crouch, push off, land, recover (scaled by tempo)
    parts = [d / ctx.tempo for d in parts]
    cycle = sum(parts) + flight
    lead = ctx.u(0.1, 0.4)
    most = int(max(1, (ctx.dur - lead) // (cycle + 0.15)))
    count = int(ctx.rng.integers(1, min(most, 3) + 1))
    start, parts = _fit(lead, parts, (ctx.dur - 0.1) / count - flight)
    forward = ctx.u(0.0, 1.0) * ctx.amp
    times, rows = [0.0], []
    # rows: ext, foot z, foot pitch, pelvis pitch, arm uf, ua, ff, fa
    stand = (_STAND_EXT, 0.02, 0, 3, *_HANG)
    rows.append(stand)
    clock = start
    for _ in range(count):
        crouch, push, land, recover = parts
        k = [clock, clock + crouch, clock + crouch + push]
        takeoff = k[-1]
        touch = takeoff + flight
        times += [k[0], k[1], takeoff, takeoff + 0.5 * flight, touch, touch + land,
                  touch + land + recover]  # fmt: skip
        rows += [
            stand,
            (0.62, 0.14 * leg, 0, 35, -45, 12, -35, 6),
            (0.99, 0.02, 32, 6, 150, 16, 160, 10),
            (0.86, 0.10 * leg, 18, 10, 158, 20, 165, 12),
            (0.96, 0.05, 12, 6, 95, 14, 105, 8),
            (0.66, 0.13 * leg, 0, 30, 40, 12, 55, 6),
            stand,
        ]
        air = (t >= takeoff) & (t < touch)
        tr.air |= air
        tr.vel[air, 2] = forward
        clock = touch + land + recover + 0.1
    vals = _keys(t, times, rows)
    for f in tr.foot.values():
        f.ext[:], f.z[:], f.pitch[:] = vals[:, 0], vals[:, 1], vals[:, 2] * _DEG
    tr.pelvis[:, 0] = vals[:, 3] * _DEG
    tr.neck[:, 0] = -0.3 * vals[:, 3] * _DEG
    for side in (_LEFT, _RIGHT):
        tr.set_arm(side, vals[:, 4:])
    ctx.style.update(jump_height_m=round(height, 3), jumps=count)


def _jump(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    _jump_track(ctx, tr)
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


def _squat(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    t, leg = ctx.t, tr.body.leg / 0.8
    period = ctx.u(1.8, 2.6) / ctx.tempo
    lead = ctx.u(0.1, 0.4)
    count = int(np.clip((ctx.dur - lead - 0.1) // period, 1, 4))
    period = min(period, (ctx.dur - lead - 0.1) / count)
    depth = np.clip(_STAND_EXT - ctx.amp * ctx.u(0.36, 0.46), 0.5, 0.7)
    arms_forward = ctx.rng.random() < 0.7
    bottom_arm = (85, 10, 90, 6) if arms_forward else (20, 35, 120, -60)  # or hands on hips
    stand = (_STAND_EXT, 0.02, 3, *_HANG)
    low = (depth, 0.17 * leg, 38, *bottom_arm)
    times, rows = [0.0], [stand]
    for k in range(count):
        a = lead + k * period
        times += [a, a + 0.45 * period, a + 0.58 * period, a + period]
        rows += [stand, low, low, stand]
    vals = _keys(t, times, rows)
    for f in tr.foot.values():
        f.ext[:], f.z[:] = vals[:, 0], vals[:, 1]
    tr.pelvis[:, 0] = vals[:, 2] * _DEG
    tr.chest[:, 0] = -0.2 * vals[:, 2] * _DEG
    tr.neck[:, 0] = -0.3 * vals[:, 2] * _DEG
    for side in (_LEFT, _RIGHT):
        tr.set_arm(side, vals[:, 3:])
    ctx.style.update(squats=count, arms_forward=bool(arms_forward))
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


def _wave_arm(ctx: _Ctx, tr: _Track, side: int, t0: float, t1: float | None) -> None:
    """Raise the arm at t0, wave the forearm side to side, lower it at t1 (or keep it up)."""
    t = ctx.t
    raise_s = 0.45 / ctx.tempo
    freq = ctx.tempo * ctx.u(1.6, 2.6)
    swing = ctx.amp * ctx.u(18, 30)
    up = (ctx.u(5, 25), ctx.u(100, 125), 0.0, 0.0)
    centre = 180.0 - ctx.u(0, 15)
    w = _ramp(t, t0, t0 + raise_s)
    if t1 is not None:
        w = w * (1.0 - _ramp(t, t1, t1 + raise_s))
    osc = centre + swing * np.sin(2 * np.pi * freq * (t - t0)) * _ramp(
        t, t0 + 0.6 * raise_s, t0 + raise_s
    )
    pose = np.tile(np.array(up), (ctx.frames, 1))
    pose[:, 2] = -10.0
    pose[:, 3] = osc
    hang = np.array(_HANG)
    tr.set_arm(side, hang + (pose - hang) * w[:, None])
    tr.chest[:, 1] += -side * 4 * _DEG * w
    tr.neck[:, 1] += side * 3 * _DEG * w


def _wave(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    side = ctx.sign(0.3)
    t0 = ctx.u(0.05, 0.2) * ctx.dur
    t1 = ctx.dur - ctx.u(0.1, 0.2) * ctx.dur - 0.45 / ctx.tempo if ctx.rng.random() < 0.6 else None
    if t1 is not None and t1 < t0 + 1.0:
        t1 = None
    _wave_arm(ctx, tr, side, t0, t1)
    ctx.style["side"] = "left" if side == _LEFT else "right"
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


def _fight_stance(tr: _Track, lead: int, leg: float, ext: float = 0.955) -> None:
    tr.foot[lead].z += 0.12 * leg
    tr.foot[lead].x += lead * 0.03
    tr.foot[-lead].z -= 0.14 * leg
    tr.foot[-lead].x -= lead * 0.04
    tr.foot[-lead].yaw += lead * 20 * _DEG
    for f in tr.foot.values():
        f.ext[:] = ext


def _punch_schedule(ctx: _Ctx, start: float, end: float) -> list[tuple[float, int]]:
    """(peak time, side) of alternating punches between start and end."""
    gap = ctx.u(0.45, 0.75) / ctx.tempo
    side = ctx.sign()
    out, tp = [], start + 0.15 / ctx.tempo
    while tp + 0.25 / ctx.tempo <= end or not out:
        out.append((tp, side))
        side = -side if ctx.rng.random() < 0.8 else side
        tp += gap * ctx.u(0.85, 1.2)
    return out


def _punch(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    t, leg = ctx.t, tr.body.leg / 0.8
    _fight_stance(tr, _LEFT, leg)
    guard_in = ctx.u(0.0, 0.15) * ctx.dur
    guard = _ramp(t, guard_in, guard_in + 0.3)
    hang, guard_pose = np.array(_HANG), np.array(_GUARD)
    punch_pose = np.array((88.0, -6.0, 88.0, -8.0))
    ext = {s: np.zeros(ctx.frames) for s in (_LEFT, _RIGHT)}
    punches = _punch_schedule(ctx, guard_in + 0.35, ctx.dur - 0.2)
    for tp, side in punches:
        ext[side] = np.maximum(ext[side], _bump(t, tp - 0.13 / ctx.tempo, tp, tp + 0.05,
                                                 tp + 0.27 / ctx.tempo))  # fmt: skip
        tr.chest[:, 2] += -side * 14 * _DEG * ctx.amp * _bump(t, tp - 0.15, tp, tp + 0.05, tp + 0.3)
    for side in (_LEFT, _RIGHT):
        base = hang + (guard_pose - hang) * guard[:, None]
        tr.set_arm(side, base + (punch_pose - base) * ext[side][:, None])
    tr.pelvis[:, 0] = 6 * _DEG * guard
    tr.pelvis[:, 2] = -12 * _DEG * guard
    tr.chest[:, 2] += 10 * _DEG * guard
    ctx.style["punches"] = len(punches)
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


def _kick_leg(ctx: _Ctx, tr: _Track, side: int, t0: float, reach: float = 0.85,
              height: float = -0.42, toes: float = -15.0) -> float:  # fmt: skip
    """A front kick with the ``side`` leg starting at t0; returns the time of full extension."""
    t, leg = ctx.t, tr.body.leg
    k = 1.0 / ctx.tempo
    times = np.array([0.0, 0.22, 0.34, 0.42, 0.58, 0.82]) * k + t0
    z_ext = reach * leg
    ext_ext = np.hypot(z_ext, height * leg) / leg
    z_ch, ext_ch = 0.30 * leg, np.hypot(0.30, 0.45)
    f = tr.foot[side]
    z = _keys(t, times, [0, z_ch, z_ext, z_ext, z_ch, 0])
    ext = _keys(t, times, [_STAND_EXT, ext_ch, ext_ext, ext_ext, ext_ch, _STAND_EXT])
    w = _bump(t, times[0], times[1], times[4], times[5])
    f.z = f.z * (1 - w) + z
    f.ext = f.ext * (1 - w) + ext * w
    f.pitch += _keys(t, times, [0, 18, toes, toes, 18, 0]) * _DEG
    lean = _keys(t, times, [0, -6, -14, -14, -6, 0]) * _DEG
    tr.pelvis[:, 0] += lean
    tr.neck[:, 0] -= 0.5 * lean
    tr.foot[-side].ext = np.minimum(tr.foot[-side].ext, _STAND_EXT - 0.03 * w)
    return float(times[2])


def _kick(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    t = ctx.t
    side = ctx.sign(0.3)
    guard_in = ctx.u(0.0, 0.15) * ctx.dur
    g = _ramp(t, guard_in, guard_in + 0.3)
    hang, guard = np.array(_HANG), np.array((25.0, 22.0, 120.0, -20.0))
    for s in (_LEFT, _RIGHT):
        tr.set_arm(s, hang + (guard - hang) * g[:, None])
    length = 0.82 / ctx.tempo
    t0 = guard_in + ctx.u(0.2, 0.5)
    count = 0
    while t0 + length <= ctx.dur - 0.05 or count == 0:
        _kick_leg(ctx, tr, side, t0, reach=ctx.amp * ctx.u(0.72, 0.84) / 1.05,
                  height=-ctx.u(0.2, 0.45))  # fmt: skip
        count += 1
        t0 += length + ctx.u(0.3, 0.9)
        if count == 2 or ctx.rng.random() < 0.4:
            break
    ctx.style.update(side="left" if side == _LEFT else "right", kicks=count)
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


def _bow_track(ctx: _Ctx, tr: _Track, t0: float, depth_deg: float, hold: float) -> None:
    t = ctx.t
    down, up = 0.7 / ctx.tempo, 0.8 / ctx.tempo
    t0, (down, hold, up) = _fit(t0, [down, hold, up], ctx.dur - 0.1)
    w = _bump(t, t0, t0 + down, t0 + down + hold, t0 + down + hold + up)
    tr.pelvis[:, 0] += 0.75 * depth_deg * _DEG * w
    tr.spine[:, 0] += 0.25 * depth_deg * _DEG * w
    tr.neck[:, 0] += 12 * _DEG * w
    for f in tr.foot.values():
        f.z += 0.07 * w
    for side in (_LEFT, _RIGHT):
        ang = tr.arm[side].copy()
        ang[:, 0] += 0.75 * depth_deg * _DEG * w
        ang[:, 2] += 0.8 * depth_deg * _DEG * w
        tr.arm[side] = ang


def _bow(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    depth = ctx.amp * ctx.u(35, 62)
    _bow_track(ctx, tr, ctx.u(0.1, 0.25) * ctx.dur, depth, ctx.u(0.3, 0.9))
    ctx.style["depth_deg"] = round(depth, 2)
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


def _turn(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    t = ctx.t
    angle = ctx.sign() * ctx.u(90, 180)
    t0 = ctx.u(0.05, 0.2) * ctx.dur
    t1 = ctx.dur - ctx.u(0.08, 0.2) * ctx.dur
    tr.yaw = angle * _DEG * _ramp(t, t0, t1)
    env = _bump(t, t0 - 0.15, t0 + 0.25, t1 - 0.25, t1 + 0.1)
    gait = _gait(tr, ctx.tempo * ctx.u(1.1, 1.4), 0.035, lift=0.07, env=env,
                 direction=np.sign(angle) * 0.5 * np.pi, phase=ctx.u(0, 1))  # fmt: skip
    _walk_arms(tr, gait, 6.0, 12.0)
    tr.neck[:, 2] = 0.12 * angle * _DEG * _bump(t, t0 - 0.2, t0 + 0.3, t1 - 0.4, t1)
    ctx.style["turn_deg"] = round(angle, 2)
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


def _sit_down(ctx: _Ctx) -> list[np.ndarray]:
    tr = ctx.track()
    t, b = ctx.t, tr.body
    descent = ctx.u(1.0, 1.4) / ctx.tempo
    t0, (descent, settle) = _fit(ctx.u(0.1, 0.3) * ctx.dur, [descent, 0.5], ctx.dur - 0.1)
    z_seat = 0.95 * b.thigh + 0.04
    ext_seat = np.hypot(z_seat, b.shank) / b.leg
    times = [t0, t0 + 0.5 * descent, t0 + descent, t0 + descent + settle]
    rows = [
        (0.02, _STAND_EXT, 2, *_HANG),
        (0.5 * z_seat, 0.5 * (_STAND_EXT + ext_seat), 36, 30, 12, 55, 6),
        (z_seat, ext_seat, 18, 28, 10, 68, 4),
        (z_seat, ext_seat, 6, 25, 10, 70, 4),
    ]
    vals = _keys(t, times, rows)
    for f in tr.foot.values():
        f.z[:], f.ext[:] = vals[:, 0], vals[:, 1]
    tr.pelvis[:, 0] = vals[:, 2] * _DEG
    tr.neck[:, 0] = -0.3 * vals[:, 2] * _DEG
    for side in (_LEFT, _RIGHT):
        tr.set_arm(side, vals[:, 3:])
    (p,) = ctx.solve([tr])
    p.place(0.0, (0.0, 0.0))
    return [p.finish()]


# --- two-person interactions --------------------------------------------------------------


def _ik_weight(t, t0: float, reach: float, t_release: float | None, release: float = 0.5):
    w = _ramp(t, t0, t0 + reach)
    if t_release is not None:
        w = w * (1.0 - _ramp(t, t_release, t_release + release))
    return w


def _squeeze(end: float, limit: float) -> float:
    """Time factor (<= 1) that makes a timeline ending at ``end`` end by ``limit``."""
    return min(1.0, max(limit, 1e-3) / max(end, 1e-6))


def _handshake(ctx: _Ctx) -> list[np.ndarray]:
    t = ctx.t
    a, b = ctx.track(), ctx.track()
    scale = 0.5 * (a.body.scale + b.body.scale)
    distance = ctx.u(0.74, 0.88) * scale
    reach, shake, letgo = 0.55 / ctx.tempo, ctx.u(0.8, 1.4) / ctx.tempo, 0.5
    ta = ctx.u(0.1, 0.25) * ctx.dur
    offset = ctx.u(-0.3, 0.3)
    tb = max(0.05, ta + offset)
    holds_on = ctx.rng.random() < 0.25  # still shaking when the clip ends
    end = max(ta, tb) + reach + shake + (0.0 if holds_on else letgo)
    k = _squeeze(end, ctx.dur - 0.1)
    ta, tb, reach, shake, letgo = ta * k, tb * k, reach * k, shake * k, letgo * k
    meet = max(ta, tb) + reach
    release = None if holds_on else meet + shake
    for tr in (a, b):
        w = _ik_weight(t, ta if tr is a else tb, reach, release, letgo)
        tr.pelvis[:, 0] += 6 * _DEG * w
        tr.neck[:, 0] += 8 * _DEG * w
    people = ctx.solve([a, b])
    _facing_pair(people, distance)
    pa, pb = people
    shoulders = 0.5 * (pa.joint(_ARM[_RIGHT][0]) + pb.joint(_ARM[_RIGHT][0]))
    pump = 0.045 * np.sin(2 * np.pi * ctx.u(2.0, 3.0) * ctx.tempo * (t - meet))
    pump *= _bump(t, meet, meet + 0.15, meet + shake - 0.15, meet + shake)
    centre = 0.5 * (pa.joint(_ROOT) + pb.joint(_ROOT))
    centre[:, 1] = shoulders[:, 1] - 0.36 * scale + pump
    for person, t0 in ((pa, ta), (pb, tb)):
        target = centre - 0.025 * person.left + 0.02 * person.fwd
        w = _ik_weight(t, t0, reach, release, letgo)
        person.tr.ik[_RIGHT] = (w, target, np.array([-0.5, -1.0, -0.4]))
    ctx.style.update(distance_m=round(distance, 3), offset_s=round(offset, 3))
    return [pa.finish(), pb.finish()]


def _high_five(ctx: _Ctx) -> list[np.ndarray]:
    t = ctx.t
    a, b = ctx.track(), ctx.track()
    scale = 0.5 * (a.body.scale + b.body.scale)
    distance = ctx.u(0.78, 0.92) * scale
    raise_s, wait = 0.45 / ctx.tempo, ctx.u(0.15, 0.45)
    slap_in, slap_out, lower_s = 0.16 / ctx.tempo, 0.32 / ctx.tempo, 0.5
    ta = ctx.u(0.05, 0.25) * ctx.dur
    offset = ctx.u(-0.25, 0.25)
    tb = max(0.05, ta + offset)
    end = max(ta, tb) + raise_s + wait + slap_out + 0.1 + lower_s
    k = _squeeze(end, ctx.dur - 0.05)
    ta, tb, raise_s, wait = ta * k, tb * k, raise_s * k, wait * k
    slap_in, slap_out, lower_s = slap_in * k, slap_out * k, lower_s * k
    hit = max(ta, tb) + raise_s + wait
    lower = hit + slap_out + 0.1 * k
    for tr in (a, b):
        tr.pelvis[:, 0] += 4 * _DEG * _bump(t, hit - 0.25, hit, hit + 0.05, hit + 0.4)
    people = ctx.solve([a, b])
    _facing_pair(people, distance)
    pa, pb = people
    top = np.minimum(pa.joint(_HEAD)[:, 1], pb.joint(_HEAD)[:, 1]) + 0.12 * scale
    centre = 0.5 * (pa.joint(_ROOT) + pb.joint(_ROOT))
    centre[:, 1] = top
    slap = _bump(t, hit - slap_in, hit, hit + 0.08 * k, hit + slap_out)
    for person, t0 in ((pa, ta), (pb, tb)):
        shoulder = person.joint(_ARM[_RIGHT][0])
        ready = shoulder + 0.34 * scale * np.array([0, 1, 0]) + 0.12 * person.fwd
        ready -= 0.12 * person.left
        meet = centre - 0.02 * person.left + 0.02 * person.fwd
        target = ready + (meet - ready) * slap[:, None]
        w = _ik_weight(t, t0, raise_s, lower, lower_s)
        person.tr.ik[_RIGHT] = (w, target, np.array([-1.0, -0.6, -0.2]))
    ctx.style.update(distance_m=round(distance, 3), offset_s=round(offset, 3))
    return [pa.finish(), pb.finish()]


def _push(ctx: _Ctx) -> list[np.ndarray]:
    t = ctx.t
    a, b = ctx.track(), ctx.track()
    step_len = ctx.u(0.32, 0.46) * a.body.scale
    step_time = 0.42 / ctx.tempo
    ts, _ = _fit(ctx.u(0.1, 0.3) * ctx.dur, [step_time + 1.5], ctx.dur)
    tc = ts + step_time
    lead = ctx.sign()
    _step(a, t, lead, ts, tc, 0.0, step_len, 0.08)
    a.pelvis[:, 0] += 14 * _DEG * _bump(t, ts, tc, tc + 0.25, tc + 0.9)
    for side in (_LEFT, _RIGHT):
        _arm_keys(a, side, t, [ts, tc - 0.1, tc + 0.5, tc + 1.1],
                  [_HANG, (60, 12, 75, -5), (45, 12, 65, -5), _HANG])  # fmt: skip
    # the partner staggers back
    sizes = [s * ctx.amp * b.body.scale for s in (ctx.u(0.28, 0.36), ctx.u(0.2, 0.28))]
    if ctx.rng.random() < 0.5:
        sizes.append(ctx.u(0.06, 0.12) * b.body.scale)
    hit = tc + 0.04
    _steps(b, t, hit, 0.26 / ctx.tempo, sizes, ctx.sign(), direction=np.pi, lift=0.07)
    b.pelvis[:, 0] += _keys(t, [hit, hit + 0.12, hit + 0.5, hit + 1.3], [0, -10, 14, 3]) * _DEG
    b.neck[:, 0] += _keys(t, [hit, hit + 0.1, hit + 0.5, hit + 1.2], [0, -15, 5, 0]) * _DEG
    fling = np.array((55.0, 35.0, 85.0, 20.0))
    for side in (_LEFT, _RIGHT):
        w = _bump(t, hit, hit + 0.2, hit + 0.6, hit + 1.2)[:, None]
        b.set_arm(side, np.array(_HANG) + (fling - np.array(_HANG)) * w)
    people = ctx.solve([a, b])
    pa, pb = people
    contact = int(min(round(tc * FPS), ctx.frames - 1))
    gap = ctx.u(0.55, 0.62) * 0.5 * (a.body.scale + b.body.scale)
    start_a = -(gap + pa.displacement(contact, np.pi / 2)[0])
    pa.place(np.pi / 2, (start_a, 0.0))
    pb.place(-np.pi / 2, (0.0, 0.0))
    chest = 0.6 * pb.joint(_SPINE_SHOULDER) + 0.4 * pb.joint(_SPINE_MID)
    w = _bump(t, ts + 0.1, tc, tc + 0.12, tc + 0.55)
    for side in (_LEFT, _RIGHT):
        target = chest + 0.11 * pb.fwd + side * 0.13 * pa.left
        pa.tr.ik[side] = (w, target, np.array([side * 0.6, -1.0, -0.3]))
    ctx.style.update(step_m=round(step_len, 3), stagger_m=round(sum(sizes), 3))
    return [pa.finish(), pb.finish()]


def _hug(ctx: _Ctx) -> list[np.ndarray]:
    t = ctx.t
    a, b = ctx.track(), ctx.track()
    scale = 0.5 * (a.body.scale + b.body.scale)
    step_time = 0.42 / ctx.tempo
    ends = []
    offset = ctx.u(-0.3, 0.3)
    for k, tr in enumerate((a, b)):
        n = int(ctx.rng.integers(1, 3))
        sizes = [ctx.u(0.28, 0.4) * tr.body.scale for _ in range(n)]
        t0 = ctx.u(0.05, 0.2) * ctx.dur + (max(offset, 0) if k == 1 else max(-offset, 0))
        t0, _ = _fit(t0, [(n + 1) * step_time + 1.2], ctx.dur)
        st = min(step_time, (ctx.dur - 1.2 - t0) / (n + 1))
        ends.append(_steps(tr, t, t0, max(st, 0.15), sizes, ctx.sign()))
    contact = max(ends)
    hold = ctx.u(1.0, 2.0) / ctx.tempo
    release = contact + hold if contact + hold + 0.6 < ctx.dur else None
    for tr in (a, b):
        w = _ik_weight(t, contact - 0.7 * step_time, 0.7 * step_time + 0.2, release, 0.6)
        tr.pelvis[:, 0] += 7 * _DEG * w
        tr.neck[:, 1] += 10 * _DEG * w
        tr.neck[:, 0] += 5 * _DEG * w
    people = ctx.solve([a, b])
    pa, pb = people
    final = ctx.frames - 1
    gap = ctx.u(0.42, 0.48) * scale
    da, db = pa.displacement(final, np.pi / 2), pb.displacement(final, -np.pi / 2)
    pa.place(np.pi / 2, (-gap / 2 - da[0], -da[1]))
    pb.place(-np.pi / 2, (gap / 2 - db[0], -db[1]))
    pat = 0.03 * np.sin(2 * np.pi * 2.2 * ctx.tempo * t)
    for person, other in ((pa, pb), (pb, pa)):
        w = _ik_weight(t, contact - 0.7 * step_time, 0.7 * step_time + 0.2, release, 0.6)
        back = -other.fwd
        high = other.joint(_SPINE_SHOULDER) + 0.09 * back - 0.1 * person.left
        high[:, 1] += pat * (person is pa)
        low = other.joint(_SPINE_MID) + 0.09 * back + 0.1 * person.left
        person.tr.ik[_RIGHT] = (w, high, np.array([-1.0, -0.1, 0.0]))
        person.tr.ik[_LEFT] = (w, low, np.array([1.0, -0.4, 0.0]))
    ctx.style.update(final_gap_m=round(gap, 3), offset_s=round(offset, 3))
    return [pa.finish(), pb.finish()]


def _follow(ctx: _Ctx) -> list[np.ndarray]:
    t = ctx.t
    a, b = ctx.track(), ctx.track()
    freq = ctx.tempo * ctx.u(0.85, 1.0)
    half = ctx.amp * ctx.u(0.26, 0.32)
    from_standing = ctx.rng.random() < 0.5
    ta = ctx.u(0.05, 0.3) if from_standing else -10.0
    offset = ctx.u(0.2, 0.8) if from_standing else 0.0
    for tr, t0 in ((a, ta), (b, ta + offset)):
        leg = tr.body.leg / 0.8
        env = _ramp(t, t0, t0 + 0.6 / ctx.tempo)
        gait = _gait(tr, freq * ctx.u(0.97, 1.03), half * leg, lift=0.09 * leg, env=env,
                     phase=ctx.u(0, 1))  # fmt: skip
        tr.pelvis[:, 0] = 4 * _DEG
        _walk_arms(tr, gait, ctx.amp * ctx.u(14, 22), 14.0)
    gap = ctx.u(1.0, 2.0)
    people = ctx.solve([a, b])
    pa, pb = people
    pa.place(np.pi / 2, (gap / 2, ctx.u(-0.1, 0.1)))
    pb.place(np.pi / 2, (-gap / 2, 0.0))
    ctx.style.update(gap_m=round(gap, 3), offset_s=round(offset, 3))
    return [pa.finish(), pb.finish()]


def _point_at(ctx: _Ctx) -> list[np.ndarray]:
    t = ctx.t
    a, b = ctx.track(), ctx.track()
    distance = ctx.u(1.5, 2.5)
    side = ctx.sign(0.2)
    raise_s = 0.45 / ctx.tempo
    tp = ctx.u(0.1, 0.3) * ctx.dur
    hold = ctx.u(1.0, 2.0) / ctx.tempo
    tp, (raise_s, hold) = _fit(tp, [raise_s, hold], ctx.dur - 0.1)
    lower = tp + raise_s + hold if tp + raise_s + hold + 0.5 < ctx.dur else None
    w = _ik_weight(t, tp, raise_s, lower)
    a.chest[:, 2] += -side * 10 * _DEG * w
    # the partner reacts: hands up in front of the chest, maybe a step back
    tr_ = tp + ctx.u(0.3, 0.7)
    guard = np.array((22.0, 18.0, 115.0, -15.0))
    react = _ramp(t, tr_, tr_ + 0.4)
    for s in (_LEFT, _RIGHT):
        b.set_arm(s, np.array(_HANG) + (guard - np.array(_HANG)) * react[:, None])
    b.pelvis[:, 0] -= 5 * _DEG * react
    if ctx.rng.random() < 0.5 and tr_ + 1.0 < ctx.dur:
        _steps(b, t, tr_, 0.3 / ctx.tempo, [ctx.u(0.15, 0.25)], ctx.sign(), direction=np.pi)
    people = ctx.solve([a, b])
    _facing_pair(people, distance)
    pa, pb = people
    target = pb.joint(_HEAD) * 0.5 + pb.joint(_SPINE_SHOULDER) * 0.5
    pa.tr.ik[side] = (w, target, np.array([side * 0.3, -1.0, 0.0]))
    ctx.style.update(distance_m=round(distance, 3), side="left" if side == _LEFT else "right")
    return [pa.finish(), pb.finish()]


def _kick_partner(ctx: _Ctx) -> list[np.ndarray]:
    t = ctx.t
    a, b = ctx.track(), ctx.track()
    side = ctx.sign(0.3)
    guard_in = ctx.u(0.0, 0.15) * ctx.dur
    g = _ramp(t, guard_in, guard_in + 0.3)
    hang, guard = np.array(_HANG), np.array((25.0, 22.0, 120.0, -20.0))
    for s in (_LEFT, _RIGHT):
        a.set_arm(s, hang + (guard - hang) * g[:, None])
    t0 = guard_in + ctx.u(0.2, 0.5)
    t0, _ = _fit(t0, [0.82 / ctx.tempo + 1.0], ctx.dur)
    distance = ctx.u(0.76, 0.86) * 0.5 * (a.body.scale + b.body.scale)
    reach = np.clip((distance - 0.2 * a.body.scale) / a.body.leg, 0.55, 0.85)
    hit = _kick_leg(ctx, a, side, t0, reach=reach, height=-0.06, toes=-25.0)
    # the partner doubles over and staggers back
    bend = _keys(t, [hit, hit + 0.15, hit + 0.7, hit + 1.6], [0, 1, 0.8, 0.2])
    b.pelvis[:, 0] += 24 * _DEG * bend
    b.spine[:, 0] += 14 * _DEG * bend
    b.neck[:, 0] += 10 * _DEG * bend
    clutch = np.array((18.0, 8.0, 100.0, -40.0))
    for s in (_LEFT, _RIGHT):
        b.set_arm(s, hang + (clutch - hang) * np.clip(bend, 0, 1)[:, None])
    sizes = [ctx.u(0.15, 0.25) * b.body.scale]
    if ctx.rng.random() < 0.5:
        sizes.append(ctx.u(0.08, 0.15) * b.body.scale)
    _steps(b, t, hit + 0.03, 0.28 / ctx.tempo, sizes, ctx.sign(), direction=np.pi)
    people = ctx.solve([a, b])
    _facing_pair(people, distance)
    ctx.style.update(distance_m=round(distance, 3), side="left" if side == _LEFT else "right")
    return [p.finish() for p in people]


def _bow_to_each_other(ctx: _Ctx) -> list[np.ndarray]:
    a, b = ctx.track(), ctx.track()
    t0 = ctx.u(0.1, 0.25) * ctx.dur
    offset = ctx.u(-0.4, 0.4)
    for tr, start in ((a, t0), (b, max(0.05, t0 + offset))):
        _bow_track(ctx, tr, start, ctx.amp * ctx.u(30, 55), ctx.u(0.3, 0.8))
    distance = ctx.u(1.2, 1.8)
    people = ctx.solve([a, b])
    _facing_pair(people, distance)
    ctx.style.update(distance_m=round(distance, 3), offset_s=round(offset, 3))
    return [p.finish() for p in people]


# --- group actions ------------------------------------------------------------------------


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _brawl(ctx: _Ctx) -> list[np.ndarray]:
    t, n, rng = ctx.t, ctx.persons, ctx.rng
    tracks = [ctx.track() for _ in range(n)]
    radius = ctx.u(0.7, 0.95) * (n / 4) ** 0.35
    omega = ctx.sign() * ctx.u(0.25, 0.45) * ctx.tempo
    theta0 = 2 * np.pi * np.arange(n) / n + rng.uniform(-0.25, 0.25, n) + ctx.u(0, 2 * np.pi)
    # attack schedule: (attacker, target, kind, start, peak, end, side)
    events = []
    for i in range(n):
        clock = ctx.u(0.1, 0.8)
        while True:
            kind = "punch" if rng.random() < 0.65 else "kick"
            length = (0.55 if kind == "punch" else 0.9) / ctx.tempo
            if clock + length > ctx.dur - 0.05:
                break
            j = int(rng.choice([k for k in range(n) if k != i]))
            side = ctx.sign()
            peak = clock + (0.25 if kind == "punch" else 0.34) / ctx.tempo
            events.append((i, j, kind, clock, peak, clock + length, side))
            clock += length + ctx.u(0.25, 0.9) / ctx.tempo
    busy = np.zeros((n, ctx.frames))
    for i, _, _, start, _, end, _ in events:
        busy[i] = np.maximum(busy[i], _bump(t, start, start + 0.15, end - 0.15, end))
    theta = theta0[:, None] + omega * np.cumsum(1.0 - busy, axis=1) / FPS
    base = radius * np.stack([np.sin(theta), np.cos(theta)], -1)  # (n, T, 2)
    centre_yaw = np.arctan2(-base[..., 0], -base[..., 1])
    yaw = centre_yaw.copy()
    lunge = np.zeros((n, ctx.frames, 2))
    for i, j, _, start, _, end, _ in events:
        d = base[j] - base[i]
        aim = np.arctan2(d[:, 0], d[:, 1])
        w = _bump(t, start, start + 0.15, end - 0.15, end)
        yaw[i] += _wrap(aim - centre_yaw[i]) * w
        lunge[i] += 0.18 * w[:, None] * d / np.maximum(np.linalg.norm(d, axis=1), 1e-6)[:, None]
    path = base + lunge
    for i, tr in enumerate(tracks):
        leg = tr.body.leg / 0.8
        tr.yaw = np.unwrap(yaw[i])
        tr.path = path[i]
        tr.anchor[:] = 0.0
        _fight_stance(tr, _LEFT, leg, ext=0.95)
        freq = 1.3 * ctx.tempo
        half = radius * abs(omega) * 0.6 / (2 * freq)
        _gait(tr, freq, half, lift=0.06, direction=-np.sign(omega) * np.pi / 2,
              env=1.0 - busy[i], phase=ctx.u(0, 1))  # fmt: skip
        for s in (_LEFT, _RIGHT):
            tr.set_arm(s, np.tile(_GUARD, (ctx.frames, 1)))
        tr.pelvis[:, 0] += 8 * _DEG
    punch_w = {(i, s): np.zeros(ctx.frames) for i in range(n) for s in (_LEFT, _RIGHT)}
    punch_at = {(i, s): np.full(ctx.frames, -1) for i in range(n) for s in (_LEFT, _RIGHT)}
    for i, j, kind, start, peak, _, side in events:
        tr = tracks[i]
        if kind == "punch":
            w = _bump(t, peak - 0.12 / ctx.tempo, peak, peak + 0.05, peak + 0.25 / ctx.tempo)
            punch_w[i, side] = np.maximum(punch_w[i, side], w)
            punch_at[i, side][w > 0] = j
            tr.chest[:, 2] += -side * 15 * _DEG * w
            snap = _bump(t, peak, peak + 0.08, peak + 0.15, peak + 0.5)
            tracks[j].neck[:, 0] -= 18 * _DEG * snap
            tracks[j].pelvis[:, 0] -= 6 * _DEG * snap
        else:
            _kick_leg(ctx, tr, side, start + 0.05, reach=0.8, height=-0.4)
            fold = _bump(t, peak, peak + 0.12, peak + 0.3, peak + 0.8)
            tracks[j].pelvis[:, 0] += 18 * _DEG * fold
            tracks[j].neck[:, 0] += 10 * _DEG * fold
    people = ctx.solve(tracks)
    for p in people:
        p.place(0.0, (0.0, 0.0))
    for (i, side), w in punch_w.items():
        if not np.any(w > 0):
            continue
        owner = people[i]
        target = owner.joint(_SPINE_SHOULDER) + 0.5 * owner.fwd  # unused where w == 0
        for j in range(n):
            sel = punch_at[i, side] == j
            target[sel] = 0.5 * (people[j].joint(_HEAD)[sel] + people[j].joint(_NECK)[sel])
        owner.tr.ik[side] = (w, target, np.array([side * 0.6, -1.0, -0.2]))
    ctx.style.update(radius_m=round(radius, 3), attacks=len(events))
    return [p.finish() for p in people]


def _gather(ctx: _Ctx) -> list[np.ndarray]:
    t, n, rng = ctx.t, ctx.persons, ctx.rng
    tracks = [ctx.track() for _ in range(n)]
    radius = ctx.u(0.55, 0.8) * (n / 4) ** 0.4
    theta = 2 * np.pi * np.arange(n) / n + rng.uniform(-0.3, 0.3, n) + ctx.u(0, 2 * np.pi)
    freq = ctx.tempo * ctx.u(0.85, 1.0)
    stops = []
    for tr in tracks:
        leg = tr.body.leg / 0.8
        stop = ctx.u(0.45, 0.7) * ctx.dur
        stops.append(stop)
        env = 1.0 - _ramp(t, stop, stop + 0.9 / ctx.tempo)
        gait = _gait(tr, freq * ctx.u(0.95, 1.05), ctx.amp * ctx.u(0.25, 0.31) * leg,
                     lift=0.09 * leg, env=env, phase=ctx.u(0, 1))  # fmt: skip
        tr.pelvis[:, 0] = 4 * _DEG * env
        _walk_arms(tr, gait, ctx.amp * ctx.u(14, 22) * env, 14.0)
        if rng.random() < 0.5 and stop + 1.6 < ctx.dur:
            _wave_arm(ctx, tr, ctx.sign(0.3), stop + ctx.u(0.4, 0.8), None)
    people = ctx.solve(tracks)
    final = ctx.frames - 1
    for p, th in zip(people, theta, strict=True):
        yaw = th + np.pi  # face the centre
        d = p.displacement(final, yaw)
        p.place(yaw, (radius * np.sin(th) - d[0], radius * np.cos(th) - d[1]))
    ctx.style.update(radius_m=round(radius, 3))
    return [p.finish() for p in people]


# --- public API -------------------------------------------------------------------------

_Builder = Callable[[_Ctx], list[np.ndarray]]
_BUILDERS: dict[str, tuple[_Builder, tuple[int, int]]] = {
    "walk": (_walk, (60, 120)),
    "run": (_run, (50, 100)),
    "jump": (_jump, (50, 100)),
    "squat": (_squat, (60, 120)),
    "wave": (_wave, (50, 110)),
    "punch": (_punch, (50, 110)),
    "kick": (_kick, (50, 110)),
    "bow": (_bow, (60, 120)),
    "turn": (_turn, (60, 120)),
    "sit_down": (_sit_down, (70, 120)),
    "handshake": (_handshake, (70, 120)),
    "high_five": (_high_five, (50, 100)),
    "push": (_push, (60, 110)),
    "hug": (_hug, (80, 120)),
    "follow": (_follow, (60, 120)),
    "point_at": (_point_at, (60, 120)),
    "kick_partner": (_kick_partner, (60, 110)),
    "bow_to_each_other": (_bow_to_each_other, (70, 120)),
    "brawl": (_brawl, (80, 120)),
    "gather": (_gather, (80, 120)),
}


def actions_for(persons: int) -> tuple[str, ...]:
    """The synthetic action names for a person count (1, 2, or 3-5)."""
    if isinstance(persons, (int, np.integer)) and not isinstance(persons, bool):
        if persons == 1:
            return SINGLE_PERSON_ACTIONS
        if persons == 2:
            return TWO_PERSON_ACTIONS
        if MIN_GROUP_PERSONS <= persons <= MAX_GROUP_PERSONS:
            return GROUP_ACTIONS
    raise ValueError(
        f"synthetic motion supports 1, 2 or {MIN_GROUP_PERSONS}-{MAX_GROUP_PERSONS} persons, "
        f"got {persons!r}"
    )


def _persons_for(action: str) -> str:
    if action in SINGLE_PERSON_ACTIONS:
        return "1 person"
    if action in TWO_PERSON_ACTIONS:
        return "2 persons"
    return f"{MIN_GROUP_PERSONS}-{MAX_GROUP_PERSONS} persons"


def synthesize(
    action: str, persons: int, rng: np.random.Generator, frames: int | None = None
) -> Motion:
    """One synthetic clip of ``action`` with ``persons`` persons.

    Args:
        action: one of ``actions_for(persons)``.
        persons: 1, 2 or 3-5.
        rng: the generator all randomness (style, body, timing) is drawn from.
        frames: clip length; by default drawn per action (50-120 frames at 30 fps).

    Raises:
        ValueError: unknown action, an action that needs another person count, a bad person
            count or fewer than ``MIN_FRAMES`` frames.
    """
    valid = actions_for(persons)
    if action not in valid:
        if action in _BUILDERS:
            raise ValueError(
                f"action {action!r} needs {_persons_for(action)}, not {persons}; actions for "
                f"{persons} person{'s' if persons > 1 else ''}: {', '.join(valid)}"
            )
        raise ValueError(
            f"unknown synthetic action {action!r} for {persons} person"
            f"{'s' if persons > 1 else ''}; valid actions: {', '.join(valid)}"
        )
    builder, (lo, hi) = _BUILDERS[action]
    if frames is None:
        frames = int(rng.integers(lo, hi + 1))
    elif not isinstance(frames, (int, np.integer)) or isinstance(frames, bool):
        raise ValueError(f"frames must be an integer or None, got {frames!r}")
    elif frames < MIN_FRAMES:
        raise ValueError(f"frames must be at least {MIN_FRAMES}, got {frames}")
    ctx = _Ctx(rng, int(frames), persons)
    people = builder(ctx)
    joints = np.stack(people)  # (P, T, J, 3)
    yaw = float(rng.uniform(-np.pi, np.pi))
    start = rng.uniform(-1.0, 1.0, 2)
    joints = _apply(_ry(yaw), joints) + np.array([start[0], 0.0, start[1]])
    style = dict(ctx.style)
    style.update(
        heights_m=ctx.heights,
        yaw_deg=round(float(np.degrees(yaw)), 3),
        start_m=[round(float(start[0]), 4), round(float(start[1]), 4)],
    )
    return Motion(
        joints=joints.astype(np.float32),
        skeleton=NTU25,
        fps=FPS,
        action=action,
        metadata={"style": style},
    )


def synthetic_clips(
    persons: int, clips_per_action: int = 64, seed: int = 0
) -> tuple[list[Motion], np.ndarray, tuple[str, ...]]:
    """All actions for ``persons``: ``(clips, labels (n,) int64, class_names)``.

    Clip ``index`` of class ``label`` is drawn from ``np.random.default_rng((seed, label,
    index))``, so any clip can be regenerated on its own and results do not depend on order.
    """
    names = actions_for(persons)
    if not isinstance(clips_per_action, (int, np.integer)) or clips_per_action < 0:
        raise ValueError(
            f"clips_per_action must be a non-negative integer, got {clips_per_action!r}"
        )
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    clips: list[Motion] = []
    labels: list[int] = []
    for label, name in enumerate(names):
        for index in range(int(clips_per_action)):
            clips.append(_data_set_clip(name, persons, label, index, int(seed)))
            labels.append(label)
    return clips, np.asarray(labels, dtype=np.int64), names


def synthetic_clip(action: str, persons: int, index: int, seed: int = 0) -> Motion:
    """Clip ``index`` of ``action`` in the synthetic data set ``seed`` for ``persons``:
    the very clip `synthetic_clips` (and so training) holds at that place, with ``source``
    and ``index`` in its metadata. Raises ValueError for an action the data set lacks or a
    negative index."""
    names = actions_for(persons)
    if action not in names:
        raise ValueError(
            f"the synthetic data set for {persons} person(s) has no action {action!r}; "
            f"it has: {', '.join(names)}"
        )
    if not isinstance(index, (int, np.integer)) or isinstance(index, bool) or index < 0:
        raise ValueError(f"clip index must be a non-negative integer, got {index!r}")
    motion = _data_set_clip(action, persons, names.index(action), int(index), int(seed))
    motion.metadata.update(source="synthetic", index=int(index))
    return motion


def _data_set_clip(action: str, persons: int, label: int, index: int, seed: int) -> Motion:
    return synthesize(action, persons, np.random.default_rng((seed, label, index)))
