"""Two-person synthetic interactions: handshake, high_five, push, hug, follow, point_at,
kick_partner, bow_to_each_other. Person 0 is the actor, person 1 the partner."""

from __future__ import annotations

import numpy as np

from core.data.synthetic.primitives import (
    _arm_keys,
    _Ctx,
    _facing_pair,
    _gait,
    _step,
    _steps,
    _walk_arms,
)
from core.data.synthetic.rig import (
    _ARM,
    _DEG,
    _HANG,
    _HEAD,
    _LEFT,
    _RIGHT,
    _ROOT,
    _SPINE_MID,
    _SPINE_SHOULDER,
)
from core.data.synthetic.single import _bow_track, _kick_leg
from core.data.synthetic.timing import FPS, _bump, _fit, _keys, _ramp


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


# action → (builder, (shortest, longest) default frame count)
ACTIONS = {
    "handshake": (_handshake, (70, 120)),
    "high_five": (_high_five, (50, 100)),
    "push": (_push, (60, 110)),
    "hug": (_hug, (80, 120)),
    "follow": (_follow, (60, 120)),
    "point_at": (_point_at, (60, 120)),
    "kick_partner": (_kick_partner, (60, 110)),
    "bow_to_each_other": (_bow_to_each_other, (70, 120)),
}
