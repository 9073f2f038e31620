"""The platform's geometry as a viewer draws it: anchors, the base's and the platform's outlines,
the legs' end points at a pose, the pose as a translation and a quaternion, force colours.

The parameters are the C++ model's own (`stewart-model params`); this module only places them:
B_i in the base frame, A_i = p + R a_i with R = Rx(alpha) Ry(beta) Rz(gamma) (the model's
convention, `stewart-model --help`). tests/python/test_foxglove.py checks the end points against
`stewart-model ik`'s at random poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stewart_hil import model
from stewart_hil.paths import rig_settings


@dataclass(frozen=True)
class Geometry:
    """What the scene needs of a rig file: the plant's true model's anchors and the legs'
    stroke and force limits."""

    a_platform_m: np.ndarray  # (6, 3) A_i in the platform frame [m]
    b_base_m: np.ndarray  # (6, 3) B_i in the base frame [m]
    zero_length_m: np.ndarray  # (6,) leg length at the retracted mechanical end stop [m]
    stroke_m: np.ndarray  # (6,) zero_length + stroke: the extended mechanical end stop [m]
    min_length_m: np.ndarray  # (6,) soft stroke limits the supervisor enforces [m]
    max_length_m: np.ndarray  # (6,)
    max_force_n: float  # the drives' force limit (0x6072 x 0x6076) [N]

    @property
    def end_stops_m(self) -> tuple[np.ndarray, np.ndarray]:
        """The mechanical end stops as leg lengths [m]: (retracted, extended)."""
        return self.zero_length_m, self.zero_length_m + self.stroke_m


def geometry(rig_file: Path | None = None) -> Geometry:
    """The rig file's geometry (default config/rig.toml): the true model, the plant's."""
    rig = rig_settings(rig_file)
    legs = rig["resolved"]["legs"]
    p = model.query(["--config", rig["file"], "--model", "true", "params"])
    return Geometry(
        a_platform_m=np.asarray(p["a"], dtype=float),
        b_base_m=np.asarray(p["b"], dtype=float),
        zero_length_m=np.asarray(legs["zero_length_m"], dtype=float),
        stroke_m=np.asarray(legs["stroke_m"], dtype=float),
        min_length_m=np.asarray(legs["min_length_m"], dtype=float),
        max_length_m=np.asarray(legs["max_length_m"], dtype=float),
        max_force_n=float(rig["drive"]["max_force_N"]),
    )


def rotation(pose: np.ndarray) -> np.ndarray:
    """R = Rx(alpha) Ry(beta) Rz(gamma) of pose = x y z alpha beta gamma [m, rad]."""
    al, be, ga = (float(v) for v in pose[3:6])
    ca, sa, cb, sb, cg, sg = (
        math.cos(al),
        math.sin(al),
        math.cos(be),
        math.sin(be),
        math.cos(ga),
        math.sin(ga),
    )
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cg, -sg, 0], [sg, cg, 0], [0, 0, 1]])
    return rx @ ry @ rz


def quaternion(pose: np.ndarray) -> tuple[float, float, float, float]:
    """The rotation of `pose` as a unit quaternion (x, y, z, w): qx(alpha) qy(beta) qz(gamma)."""
    al, be, ga = (0.5 * float(v) for v in pose[3:6])
    x1, w1 = math.sin(al), math.cos(al)  # about x
    y2, w2 = math.sin(be), math.cos(be)  # about y
    z3, w3 = math.sin(ga), math.cos(ga)  # about z
    # (w1 + x1 i)(w2 + y2 j) = w1w2 + x1w2 i + w1y2 j + x1y2 k
    w, x, y, z = w1 * w2, x1 * w2, w1 * y2, x1 * y2
    # (w + x i + y j + z k)(w3 + z3 k)
    return (x * w3 + y * z3, y * w3 - x * z3, w * z3 + z * w3, w * w3 - z * z3)


def platform_points(pose: np.ndarray, a_platform_m: np.ndarray) -> np.ndarray:
    """The platform's joint points A_i = p + R a_i in the base frame at `pose` [m], (6, 3)."""
    pose = np.asarray(pose, dtype=float)
    return pose[:3] + np.asarray(a_platform_m) @ rotation(pose).T


def leg_points(g: Geometry, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The legs' end points in the base frame at `pose` [m]: (B_i, A_i = p + R a_i), (6, 3)."""
    return g.b_base_m, platform_points(pose, g.a_platform_m)


def outline(points: np.ndarray) -> np.ndarray:
    """The anchors as a closed polygon (7, 3): ordered by angle about their centroid in the
    frame's x-y plane, the first repeated at the end."""
    c = points.mean(axis=0)
    order = np.argsort(np.arctan2(points[:, 1] - c[1], points[:, 0] - c[0]))
    ring = points[order]
    return np.vstack([ring, ring[:1]])


def force_colour(force_n: float, max_force_n: float) -> tuple[float, float, float, float]:
    """RGBA in [0, 1]: grey at 0 N, to red as the leg pushes (> 0) and to blue as it pulls
    (< 0), full at the force limit."""
    u = max(-1.0, min(1.0, force_n / max_force_n)) if max_force_n > 0 else 0.0
    grey = 0.6
    if u >= 0:
        return (grey + (1.0 - grey) * u, grey * (1 - u), grey * (1 - u), 1.0)
    u = -u
    return (grey * (1 - u), grey * (1 - u) + 0.3 * u, grey + (1.0 - grey) * u, 1.0)
