"""Moved to `core.geometry`; this name remains only until ``bench/common.py`` imports from there."""

from __future__ import annotations

from core.geometry import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    matrix_to_rot6d,
    normalize_rot6d,
    quaternion_to_axis_angle,
    rot6d_to_matrix,
)

__all__ = [
    "axis_angle_to_matrix",
    "matrix_to_axis_angle",
    "matrix_to_quaternion",
    "matrix_to_rot6d",
    "normalize_rot6d",
    "quaternion_to_axis_angle",
    "rot6d_to_matrix",
]
