"""ROS ``map_server`` maps: a YAML description beside a PGM/PNG image.

YAML keys (ROS 1 map_server / ROS 2 nav2_map_server): ``image`` (path relative to the YAML),
``resolution`` (m/pixel), ``origin`` ``[x, y, yaw]`` (world pose of the *lower-left* pixel, metres /
radians), ``negate`` (0/1), ``occupied_thresh``, ``free_thresh``, optional ``mode`` (trinary).
Pixel value p (0..255) gives occupancy probability ``(255 - p) / 255`` (``p / 255`` if negate).
The image's top row is the highest y; arrays returned here are in :class:`GridSpec` order
(row 0 = lowest y).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pslam.core.geometry import GridSpec
from pslam.io.atomic import write_image_atomic, write_text_atomic
from pslam.io.strict_parse import load_yaml_strict, read_text_strict

#: Trinary pixel values written by ROS map_saver.
PIXEL_OCCUPIED, PIXEL_FREE, PIXEL_UNKNOWN = 0, 254, 205


class MapFileError(ValueError):
    """A ROS map YAML or its image is malformed; the message names the file and field."""


@dataclass
class RosMap:
    """A loaded map. ``state`` is int8 per cell: 1 occupied, 0 free, -1 unknown; ``prob`` the
    occupancy probability of each pixel; ``spec`` the grid geometry (row 0 = lowest y)."""

    state: np.ndarray
    prob: np.ndarray
    spec: GridSpec
    yaml_path: Path
    image_path: Path

    @property
    def occupied(self) -> np.ndarray:
        """Boolean occupied mask."""
        return self.state == 1


def read_ros_map(yaml_path: str | Path) -> RosMap:
    """Read a map_server YAML and its image. Raises :class:`MapFileError` naming the file/field."""
    yaml_path = Path(yaml_path)
    try:
        text = read_text_strict(yaml_path)
    except (OSError, ValueError) as e:
        raise MapFileError(str(e) if isinstance(e, ValueError) else f"{yaml_path}: cannot read: {e}") from None
    try:
        meta = load_yaml_strict(text)
    except ValueError as e:
        raise MapFileError(f"{yaml_path}: not valid YAML: {e}") from None
    if not isinstance(meta, dict):
        raise MapFileError(f"{yaml_path}: expected a mapping with image, resolution, origin")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapFileError(f"{yaml_path}: {key}: required field is missing")
    try:
        res = float(meta["resolution"])
        origin = [float(v) for v in meta["origin"]]
    except (TypeError, ValueError):
        raise MapFileError(f"{yaml_path}: resolution/origin: expected numbers, got "
                           f"{meta['resolution']!r} / {meta['origin']!r}") from None
    if not (res > 0 and math.isfinite(res)):
        raise MapFileError(f"{yaml_path}: resolution: must be a positive number of metres, got {meta['resolution']!r}")
    if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
        raise MapFileError(f"{yaml_path}: origin: expected [x, y, yaw], got {meta['origin']!r}")
    if abs(origin[2]) > 1e-9:
        raise MapFileError(f"{yaml_path}: origin: a rotated map (yaw {origin[2]}) is not supported")
    occ_t = _fraction(meta, "occupied_thresh", 0.65, yaml_path)
    free_t = _fraction(meta, "free_thresh", 0.196, yaml_path)
    if free_t > occ_t:
        raise MapFileError(f"{yaml_path}: free_thresh: {free_t:g} is above occupied_thresh {occ_t:g}")
    negate = meta.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise MapFileError(f"{yaml_path}: negate: expected 0 or 1, got {negate!r}")
    if not isinstance(meta["image"], str) or not meta["image"]:
        raise MapFileError(f"{yaml_path}: image: expected a file name, got {meta['image']!r}")
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path
    img = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise MapFileError(f"{yaml_path}: image: cannot read {image_path}")
    img = np.flipud(img).astype(np.float64)
    prob = img / 255.0 if negate else (255.0 - img) / 255.0
    state = np.full(img.shape, -1, np.int8)
    state[prob > occ_t] = 1
    state[prob < free_t] = 0
    spec = GridSpec(res, origin[0], origin[1], img.shape[1], img.shape[0])
    return RosMap(state, prob, spec, yaml_path, image_path)


def _fraction(meta: dict, key: str, default: float, yaml_path: Path) -> float:
    """``meta[key]`` as a probability in [0, 1]; :class:`MapFileError` naming the field otherwise."""
    v = meta.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
        raise MapFileError(f"{yaml_path}: {key}: expected a number in [0, 1], got {v!r}")
    return float(v)


def write_ros_map(path: str | Path, state: np.ndarray, spec: GridSpec) -> tuple[Path, Path]:
    """Write ``state`` (int8/bool per cell: 1 occupied, 0 free, -1 unknown; row 0 = lowest y) as
    ``<path>.yaml`` + ``<path>.pgm`` in map_saver's trinary form. Returns both paths."""
    path = Path(path)
    if path.suffix in (".yaml", ".pgm", ".png"):
        path = path.with_suffix("")
    state = np.asarray(state)
    if state.shape != spec.shape:
        raise ValueError(f"state has shape {state.shape}, grid spec says {spec.shape}")
    if state.dtype == bool:
        state = state.astype(np.int8)
    img = np.full(state.shape, PIXEL_UNKNOWN, np.uint8)
    img[state == 0] = PIXEL_FREE
    img[state == 1] = PIXEL_OCCUPIED
    pgm = path.with_suffix(".pgm")
    yml = path.with_suffix(".yaml")
    path.parent.mkdir(parents=True, exist_ok=True)
    write_image_atomic(pgm, np.ascontiguousarray(np.flipud(img)))
    write_text_atomic(
        yml,
        f"image: {pgm.name}\nmode: trinary\nresolution: {spec.resolution:g}\n"
        f"origin: [{spec.origin_x:.6g}, {spec.origin_y:.6g}, 0.0]\nnegate: 0\n"
        f"occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return yml, pgm
