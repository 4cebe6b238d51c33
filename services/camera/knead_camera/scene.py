"""What the camera service takes from a scene file: the camera's nominal pose and
intrinsics (the software and sim sources render from it, and it is the default extrinsics),
its noise, the table height, the EE sphere's radius, the workspace box (the crop) and the
dough's initial box (the software source's default object).

The Rust scene loader is the authority on the file; this reads only the fields above, with
tomllib, and names the file and the field when one is missing or malformed."""

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .errors import CameraError


@dataclass(frozen=True)
class SceneCamera:
    position: tuple
    look_at: tuple
    fov_y_deg: float
    width: int
    height: int
    noise_sigma: float
    dropout: float
    outlier_fraction: float
    period: float


@dataclass(frozen=True)
class Scene:
    path: str
    camera: SceneCamera
    table_height: float
    ee_radius: float
    #: (xmin, xmax, ymin, ymax, zmin, zmax), from `[bridge] workspace_min/max`.
    workspace: tuple
    #: (cx, cy, cz, sx, sy, sz): the dough block's initial box, from `[network]`.
    dough_box: tuple


def _get(doc, path, field):
    node = doc
    for part in field.split("."):
        if not isinstance(node, dict) or part not in node:
            raise CameraError(f"{path}: {field}: missing")
        node = node[part]
    return node


def _number(doc, path, field):
    v = _get(doc, path, field)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CameraError(f"{path}: {field}: expected a finite number, got {v!r}")
    return float(v)


def _vector(doc, path, field, n=3):
    v = _get(doc, path, field)
    if (
        not isinstance(v, list)
        or len(v) != n
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
        or not all(math.isfinite(x) for x in v)
    ):
        raise CameraError(f"{path}: {field}: expected {n} finite numbers, got {v!r}")
    return tuple(float(x) for x in v)


def load_scene(path) -> Scene:
    """Reads `path`; a CameraError (exit 2) names the file and the field on any problem."""
    path = str(path)
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise CameraError(f"{path}: scene file not found") from None
    except OSError as e:
        raise CameraError(f"{path}: cannot read the scene: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise CameraError(f"{path}: TOML syntax: {e}") from None
    cam = SceneCamera(
        position=_vector(doc, path, "camera.position"),
        look_at=_vector(doc, path, "camera.look_at"),
        fov_y_deg=_number(doc, path, "camera.fov_y_deg"),
        width=int(_number(doc, path, "camera.width")),
        height=int(_number(doc, path, "camera.height")),
        noise_sigma=_number(doc, path, "camera.noise_sigma"),
        dropout=_number(doc, path, "camera.dropout"),
        outlier_fraction=_number(doc, path, "camera.outlier_fraction"),
        period=_number(doc, path, "camera.period"),
    )
    if not cam.period > 0:
        raise CameraError(f"{path}: camera.period: expected a period > 0 s, got {cam.period}")
    lo = _vector(doc, path, "bridge.workspace_min")
    hi = _vector(doc, path, "bridge.workspace_max")
    if not all(a < b for a, b in zip(lo, hi)):
        raise CameraError(f"{path}: bridge.workspace_min: expected below workspace_max, got {lo} / {hi}")
    corner = _vector(doc, path, "network.min_corner")
    size = _vector(doc, path, "network.size")
    return Scene(
        path=path,
        camera=cam,
        table_height=_number(doc, path, "table.height"),
        ee_radius=_number(doc, path, "end_effector.radius"),
        workspace=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]),
        dough_box=tuple(c + 0.5 * s for c, s in zip(corner, size)) + size,
    )


def default_scene_path() -> Path:
    """shared/scenes/flatten.toml of the repository this service lives in."""
    return Path(__file__).resolve().parents[3] / "shared" / "scenes" / "flatten.toml"
