"""Framing: aim a camera preset so that every joint of every frame of a clip is in view.

One rule for every view (the app's viewport, the Compare views, video export, montages,
screenshots): look along the preset's direction, centre the clip's extent across the view
and step back just far enough that each joint, at its own depth, projects inside the
viewport less a margin (``margin`` of the half-size on every side, room for the caption,
the legend and the joints' round ends). With ``"follow"`` the camera tracks the group's
centre each frame (`group_centres`), so the fit is over every frame's joints relative to
that frame's centre.

`camera_fit` is the pure computation (numpy in, a `CameraFit` out); `fit_camera` applies
it to a plotter's active renderer (or a given renderer).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pyvista as pv

MARGIN = 0.12  # fraction of the half-width / half-height kept free on every side
MIN_HALF_EXTENT = 0.5  # metres: a clip never fills more than this much of the view's half

# preset → (direction from the focal point to the camera, view up)
PRESET_VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "side": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "top": ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
    "follow": ((0.5, 0.35, 0.85), (0.0, 1.0, 0.0)),
}


@dataclass(frozen=True)
class CameraFit:
    """Where the camera goes: ``focal`` and ``position`` ``(3,)``, view ``up`` ``(3,)``.

    For ``"follow"`` ``focal`` is the first frame's group centre; the camera keeps
    ``position - focal`` while the centre moves.
    """

    focal: np.ndarray
    position: np.ndarray
    up: np.ndarray

    @property
    def offset(self) -> np.ndarray:
        return self.position - self.focal


def _points(clip_positions: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
    """Each clip's joints as ``(P, T, J, 3)`` float64 arrays."""
    if isinstance(clip_positions, np.ndarray):
        clip_positions = [clip_positions]
    clips = [np.asarray(c, dtype=np.float64) for c in clip_positions]
    for c in clips:
        if c.ndim != 4 or c.shape[-1] != 3 or c.size == 0:
            raise ValueError(f"framing: joints must be (persons, frames, joints, 3), got {c.shape}")
    return clips


def group_centres(joints: np.ndarray) -> np.ndarray:
    """Mean joint position of all persons at each frame: ``(P, T, J, 3)`` → ``(T, 3)``."""
    joints = np.asarray(joints, dtype=np.float64)
    return joints.transpose(1, 0, 2, 3).reshape(joints.shape[1], -1, 3).mean(1)


def camera_fit(
    clip_positions: np.ndarray | Sequence[np.ndarray],
    preset: str,
    *,
    aspect: float = 4 / 3,
    view_angle: float = 30.0,
    margin: float = MARGIN,
) -> CameraFit:
    """The camera for ``preset`` that keeps every joint of ``clip_positions`` in view.

    Args:
        clip_positions: joints ``(P, T, J, 3)`` of one clip, or a sequence of such arrays
            (several clips seen by one camera, e.g. linked side-by-side views).
        preset: ``"front"``, ``"side"``, ``"top"`` or ``"follow"``.
        aspect: viewport width / height in pixels.
        view_angle: the camera's vertical view angle in degrees (VTK's default is 30).
        margin: the fraction of each half-size kept free on every side.
    """
    if preset not in PRESET_VIEWS:
        raise ValueError(f"unknown camera preset {preset!r}; presets are {tuple(PRESET_VIEWS)}")
    clips = _points(clip_positions)
    direction, up = (np.array(v, dtype=np.float64) for v in PRESET_VIEWS[preset])
    back = direction / np.linalg.norm(direction)  # from the focal point to the camera
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    true_up = np.cross(back, right)

    if preset == "follow":  # relative to each frame's group centre, which the camera tracks
        rel = np.concatenate(
            [(c - group_centres(c)[None, :, None, :]).reshape(-1, 3) for c in clips]
        )
        anchor = group_centres(clips[0])[0]
        centre = np.zeros(3)
    else:
        rel = np.concatenate([c.reshape(-1, 3) for c in clips])
        anchor = np.zeros(3)
        x, y = rel @ right, rel @ true_up
        depth = rel @ back
        centre = (
            right * (x.min() + x.max()) / 2
            + true_up * (y.min() + y.max()) / 2
            + back * (depth.min() + depth.max()) / 2
        )
    rel = rel - centre
    x, y, z = rel @ right, rel @ true_up, rel @ back  # z > 0: nearer the camera

    tan_v = math.tan(math.radians(view_angle) / 2) * (1.0 - margin)
    tan_h = tan_v * max(aspect, 1e-3)
    # A point at lateral offset s and depth z is in view when |s| <= (d - z) · tan.
    need = np.maximum(np.abs(x) / tan_h, np.abs(y) / tan_v) + z
    floor = MIN_HALF_EXTENT / tan_v + max(float(z.max()), 0.0)
    distance = max(float(need.max()), floor)
    focal = anchor + centre
    return CameraFit(focal=focal, position=focal + distance * back, up=true_up)


def renderer_aspect(renderer: pv.Renderer) -> float:
    """Width / height of ``renderer``'s viewport in pixels (1 before the window has a size)."""
    width, height = renderer.GetSize()
    return width / height if width > 0 and height > 0 else 1.0


def apply_fit(renderer: pv.Renderer, fit: CameraFit) -> None:
    """Put ``renderer``'s camera where ``fit`` says (perspective) and reset the clipping range."""
    camera = renderer.camera
    camera.SetParallelProjection(False)
    camera.focal_point = tuple(fit.focal)
    camera.position = tuple(fit.position)
    camera.up = tuple(fit.up)
    renderer.ResetCameraClippingRange()


def fit_camera(
    plotter: pv.BasePlotter,
    clip_positions: np.ndarray | Sequence[np.ndarray],
    preset: str,
    *,
    renderer: pv.Renderer | None = None,
    margin: float = MARGIN,
    render: bool = False,
) -> CameraFit:
    """Aim ``renderer`` (default: the plotter's active one) with ``preset`` so that every
    joint of every frame of ``clip_positions`` ``(P, T, J, 3)`` (or several such clips)
    projects inside its viewport; returns the fit. With ``"follow"`` the scene then moves
    the focal point to each frame's group centre and keeps ``fit.offset``."""
    renderer = renderer if renderer is not None else plotter.renderer
    fit = camera_fit(
        clip_positions,
        preset,
        aspect=renderer_aspect(renderer),
        view_angle=float(renderer.camera.GetViewAngle()),
        margin=margin,
    )
    apply_fit(renderer, fit)
    if render:
        plotter.render()
    return fit


def projected_display_points(renderer: pv.Renderer, points: np.ndarray) -> np.ndarray:
    """World points ``(N, 3)`` → display coordinates ``(N, 2)`` in pixels of the render
    window, through the camera's composite projection (what the renderer draws)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    width, height = renderer.GetSize()
    x0, y0 = renderer.GetOrigin()
    matrix = renderer.camera.GetCompositeProjectionTransformMatrix(
        width / height if height else 1.0, -1.0, 1.0
    )
    m = np.array([[matrix.GetElement(i, j) for j in range(4)] for i in range(4)])
    homogeneous = np.c_[points, np.ones(len(points))] @ m.T
    ndc = homogeneous[:, :2] / homogeneous[:, 3:4]
    return np.c_[x0 + (ndc[:, 0] + 1) / 2 * width, y0 + (ndc[:, 1] + 1) / 2 * height]
