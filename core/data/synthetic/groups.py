"""Group synthetic actions for 3-5 persons: brawl, gather."""

from __future__ import annotations

import numpy as np

from core.data.synthetic.primitives import _Ctx, _gait, _walk_arms
from core.data.synthetic.rig import _DEG, _GUARD, _HEAD, _LEFT, _NECK, _RIGHT, _SPINE_SHOULDER
from core.data.synthetic.single import _fight_stance, _kick_leg, _wave_arm
from core.data.synthetic.timing import FPS, _bump, _ramp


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


# action → (builder, (shortest, longest) default frame count)
ACTIONS = {
    "brawl": (_brawl, (80, 120)),
    "gather": (_gather, (80, 120)),
}
