"""Movement primitives shared by the synthetic actions (gait, steps, arm swings) and `_Ctx`,
the per-clip random style (tempo, amplitude, noise) and time axis every action is drawn from.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from core.data.synthetic.rig import _LEFT, _RIGHT, _add_noise, _Body, _Person, _Track
from core.data.synthetic.timing import FPS, _keys, _ramp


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
