"""Where the camera is: the extrinsics file `knead calibrate camera` writes (the Rust reader
is shared/perception/src/extrinsics.rs; this one accepts and refuses the same files), and the
look-at pose of a scene's camera in the same optical-frame convention.

File format:

    # knead camera extrinsics: camera (optical frame: x right, y down, z forward) → world
    [extrinsics]
    serial = ""                       # the camera it belongs to; "" = any
    translation = [0.22, -0.18, 0.30] # m: optical centre in the world
    rotation = [[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]]  # world_from_camera, row major
    [fit]                             # optional; written by `knead calibrate camera`
    positions = 8
    rms_mm = 0.3
    max_mm = 0.6

A point p_c in the camera's optical frame (librealsense's: x right, y down, z forward) is
p_w = rotation · p_c + translation in the world. Every refusal names the file and the field
(exit 2): a camera publishing in a wrong frame would poison every stage after it silently."""

import math
import re
import tomllib
from dataclasses import dataclass

import numpy as np

from .errors import CameraError

#: Largest |entry| of RᵀR − I accepted (the Rust reader's ORTHONORMAL_TOLERANCE).
ORTHONORMAL_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Extrinsics:
    """World-from-camera: p_w = rotation @ p_c + translation."""

    serial: str
    rotation: np.ndarray  # (3, 3) float64
    translation: np.ndarray  # (3,) float64
    source: str  # the file, or a description of where the pose came from
    fit: dict | None = None

    def pose7(self):
        """x y z qx qy qz qw, as PointCloud.camera_pose carries it."""
        return tuple(float(v) for v in self.translation) + quaternion_from_matrix(self.rotation)

    def check_serial(self, device_serial: str, device_name: str):
        """Refuses extrinsics calibrated for another camera."""
        if self.serial and self.serial != device_serial:
            raise CameraError(
                f"{self.source}: extrinsics.serial: the file is for camera {self.serial!r}, "
                f"but the opened device {device_name} has serial {device_serial!r}"
            )


def look_at_rotation(position, look_at):
    """world_from_camera of a camera at `position` looking at `look_at`, as the Rust
    synthetic camera (shared/perception/src/camera.rs) builds it: forward = the unit
    direction to look_at; up = world z (y when forward is parallel to z);
    right = forward × up; down = forward × right; columns [right, down, forward]."""
    p = np.asarray(position, float)
    f = np.asarray(look_at, float) - p
    n = np.linalg.norm(f)
    if not np.isfinite(n) or n < 1e-6:
        raise CameraError(f"camera position {tuple(p)} and look_at {tuple(look_at)}: expected two different points")
    f = f / n
    up = np.array([0.0, 0.0, 1.0])
    if np.linalg.norm(np.cross(f, up)) <= 1e-6:
        up = np.array([0.0, 1.0, 0.0])
    right = np.cross(f, up)
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    return np.column_stack([right, down, f])


def from_look_at(position, look_at, source, serial=""):
    return Extrinsics(serial, look_at_rotation(position, look_at), np.asarray(position, float), source)


def quaternion_from_matrix(r):
    """(qx, qy, qz, qw) of a rotation matrix, qw ≥ 0 (Shepperd's method: the largest of the
    four diagonal combinations is the pivot, so no division by a small number)."""
    r = np.asarray(r, float)
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (
            (r[2, 1] - r[1, 2]) / s,
            (r[0, 2] - r[2, 0]) / s,
            (r[1, 0] - r[0, 1]) / s,
            0.25 * s,
        )
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = (0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s)
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = ((r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = ((r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s)
    q = np.array(q)
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return tuple(float(v) for v in q)


_KEYS = {"extrinsics": {"serial", "translation", "rotation"}, "fit": {"positions", "rms_mm", "max_mm"}}


def _finite_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _numbers(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def load_extrinsics(path) -> Extrinsics:
    """Reads and validates `path` (CameraError, exit 2, naming the file and the field)."""
    path = str(path)
    try:
        with open(path, "rb") as f:
            text = f.read().decode("utf-8")
    except FileNotFoundError:
        raise CameraError(f"{path}: extrinsics file not found") from None
    except UnicodeDecodeError as e:
        raise CameraError(f"{path}: not UTF-8 text (byte {e.start})") from None
    except OSError as e:
        raise CameraError(f"{path}: cannot read the extrinsics file: {e.strerror}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(e))
        line = m.group(1) if m else "1"
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(e))
        raise CameraError(f"{path}:{line}: TOML syntax: {msg}") from None

    def bad(field, message):
        return CameraError(f"{path}: {field}: {message}")

    for key in doc:
        if key not in _KEYS:
            raise bad(key, f"unknown section or key (expected [extrinsics] and an optional [fit])")
    sec = doc.get("extrinsics")
    if not isinstance(sec, dict):
        raise bad("extrinsics", "missing [extrinsics] section" if sec is None else "expected a table")
    for key in sec:
        if key not in _KEYS["extrinsics"]:
            raise bad(f"extrinsics.{key}", "unknown key (expected serial, translation, rotation)")
    serial = sec.get("serial", "")
    if not isinstance(serial, str):
        raise bad("extrinsics.serial", f"expected a string, got {serial!r}")
    if "translation" not in sec:
        raise bad("extrinsics.translation", "missing (expected [x, y, z] in m)")
    t = sec["translation"]
    if not (isinstance(t, list) and len(t) == 3 and all(_numbers(v) for v in t)):
        raise bad("extrinsics.translation", f"expected 3 numbers [x, y, z], got {t!r}")
    if not all(math.isfinite(v) for v in t):
        raise bad("extrinsics.translation", f"expected finite metres, got {t!r}")
    if "rotation" not in sec:
        raise bad("extrinsics.rotation", "missing (expected a 3 × 3 row-major matrix)")
    r = sec["rotation"]
    if not (
        isinstance(r, list)
        and len(r) == 3
        and all(isinstance(row, list) and len(row) == 3 and all(_numbers(v) for v in row) for row in r)
    ):
        raise bad("extrinsics.rotation", f"expected 3 rows of 3 numbers, got {r!r}")
    if not all(math.isfinite(v) for row in r for v in row):
        raise bad("extrinsics.rotation", "expected finite entries")
    rot = np.array(r, float)
    off = float(np.abs(rot.T @ rot - np.eye(3)).max())
    det = float(np.linalg.det(rot))
    if off > ORTHONORMAL_TOLERANCE or det < 0:
        raise bad(
            "extrinsics.rotation",
            f"expected a rotation (orthonormal, determinant +1): ‖RᵀR − I‖ = {off:.2e}, det = {det:.6f}",
        )
    fit = doc.get("fit")
    if fit is not None:
        if not isinstance(fit, dict):
            raise bad("fit", "expected a table")
        for key in fit:
            if key not in _KEYS["fit"]:
                raise bad(f"fit.{key}", "unknown key (expected positions, rms_mm, max_mm)")
        for key in ("positions", "rms_mm", "max_mm"):
            if key not in fit:
                raise bad(f"fit.{key}", "missing")
        if not (isinstance(fit["positions"], int) and not isinstance(fit["positions"], bool) and fit["positions"] >= 0):
            raise bad("fit.positions", f"expected a count, got {fit['positions']!r}")
        if not (_finite_number(fit["rms_mm"]) and _finite_number(fit["max_mm"]) and fit["rms_mm"] >= 0):
            raise bad("fit", "expected finite residuals")
    return Extrinsics(serial, rot, np.array(t, float), path, fit)
