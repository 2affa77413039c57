"""Pinhole cameras mounted on the ego: specs, intrinsics, extrinsics and the default six-camera rig.

Frames (all right-handed as coordinate tuples, SI units):
- ego frame: x forward, y to the right, z up (CARLA's convention), origin at the ego's centre on
  the ground;
- camera mount frame: the ego frame rotated by (roll, pitch, yaw) with CARLA's rotation matrix
  (yaw positive = turned right, pitch positive = nose up, roll positive = right side down) and
  moved to (x, y, z);
- camera optical frame: x right, y down, z forward (OpenCV). Pixel (u, v) = K @ p_opt / z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# optical (x right, y down, z forward) -> mount (x forward, y right, z up)
OPTICAL_TO_MOUNT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rotation_rpy(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """CARLA's rotation matrix (3, 3): mount axes expressed in the ego frame (columns)."""
    r, p, y = (math.radians(a) for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), \
        math.sin(y)
    return np.array([
        [cp * cy, cy * sp * sr - sy * cr, -cy * sp * cr - sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, -sy * sp * cr + cy * sr],
        [sp, -cp * sr, cp * cr],
    ])


@dataclass(frozen=True)
class CameraSpec:
    """One camera: id, mount pose in the ego frame (x, y, z m; roll, pitch, yaw degrees), the
    horizontal field of view `fov` (degrees, in (0, 180)) and the image size (px)."""

    id: str
    x: float
    y: float
    z: float
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    fov: float = 70.0
    width: int = 704
    height: int = 384

    def __post_init__(self) -> None:
        for name in ("x", "y", "z", "roll", "pitch", "yaw", "fov"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"camera {self.id!r}: {name} = {v!r} must be a finite number")
        if not 0.0 < self.fov < 180.0:
            raise ValueError(f"camera {self.id!r}: fov = {self.fov!r} degrees must be in (0, 180)")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise ValueError(f"camera {self.id!r}: {name} = {v!r} must be an integer > 0")

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (square pixels): width / (2 tan(fov / 2))."""
        return self.width / (2.0 * math.tan(math.radians(self.fov) / 2.0))

    def intrinsics(self) -> np.ndarray:
        """K (3, 3): fx = fy = focal_px, principal point at the image centre (CARLA's)."""
        f = self.focal_px
        return np.array([[f, 0.0, self.width / 2.0], [0.0, f, self.height / 2.0],
                         [0.0, 0.0, 1.0]])

    def cam_to_ego(self) -> np.ndarray:
        """(4, 4) homogeneous transform taking optical-frame points to the ego frame."""
        m = np.eye(4)
        m[:3, :3] = rotation_rpy(self.roll, self.pitch, self.yaw) @ OPTICAL_TO_MOUNT
        m[:3, 3] = (self.x, self.y, self.z)
        return m

    def extrinsics(self) -> np.ndarray:
        """(4, 4) ego -> camera optical frame (the inverse of `cam_to_ego`)."""
        c = self.cam_to_ego()
        m = np.eye(4)
        m[:3, :3] = c[:3, :3].T
        m[:3, 3] = -c[:3, :3].T @ c[:3, 3]
        return m

    def project_ego(self, pts_ego: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project ego-frame points (N, 3) m: pixels (N, 2) (u right, v down) and optical depth
        z (N,) m; points with z <= 0 are behind the camera (their pixels are meaningless)."""
        e = self.extrinsics()
        p = np.asarray(pts_ego, float) @ e[:3, :3].T + e[:3, 3]
        uvw = p @ self.intrinsics().T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = uvw[:, :2] / uvw[:, 2:3]
        return uv, p[:, 2]


# id, x, y, z, yaw, fov (REFERENCE.md section 5)
RIG_TABLE: tuple[tuple[str, float, float, float, float, float], ...] = (
    ("CAM_FRONT", 0.80, 0.00, 1.60, 0.0, 70.0),
    ("CAM_FRONT_LEFT", 0.27, -0.55, 1.60, -55.0, 70.0),
    ("CAM_FRONT_RIGHT", 0.27, 0.55, 1.60, 55.0, 70.0),
    ("CAM_BACK_LEFT", -0.32, -0.55, 1.60, -110.0, 70.0),
    ("CAM_BACK", -2.00, 0.00, 1.60, 180.0, 110.0),
    ("CAM_BACK_RIGHT", -0.32, 0.55, 1.60, 110.0, 70.0),
)


def rig(width: int = 704, height: int = 384) -> tuple[CameraSpec, ...]:
    """The six-camera rig of REFERENCE.md section 5 at `width` x `height` px."""
    return tuple(CameraSpec(cid, x, y, z, 0.0, 0.0, yaw, fov, width, height)
                 for cid, x, y, z, yaw, fov in RIG_TABLE)


DEFAULT_RIG: tuple[CameraSpec, ...] = rig()
