"""Single-person synthetic actions: walk, run, jump, squat, wave, punch, kick, bow, turn, sit_down."""

from __future__ import annotations

import numpy as np

from core.data.synthetic.primitives import _Ctx, _gait, _smooth_signal, _walk_arms
from core.data.synthetic.rig import _DEG, _GRAVITY, _GUARD, _HANG, _LEFT, _RIGHT, _STAND_EXT, _Track
from core.data.synthetic.timing import _bump, _fit, _keys, _ramp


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


# action → (builder, (shortest, longest) default frame count)
ACTIONS = {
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
}
