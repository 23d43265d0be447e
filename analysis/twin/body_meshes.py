"""Triangle meshes of the phantom's slab and foreign bodies, written as glTF 2.0 with PBR
materials (pure numpy; one .gltf file with its buffer embedded as base64).

Why glTF: Drake's own materials have no specular term; glTF meshes with a PBR material
(metallicFactor 0, low roughnessFactor) under a point light at the lens do glint, which is
the paper's failure mode (DESIGN.md, "Camera model"). The body's curved top (scene.top_height)
turns the glint into a spot (dome) or a streak (cylindrical bend).

Frames: meshes are built in the body frame F of analysis/twin/scene.py (z up, the phantom plane at
z = 0; the slab's top face at z = 0 in its own frame S, the slab below it). glTF is Y-up and
Drake maps the file's +Y to Drake's +Z (and the file's +Z to Drake's -Y), so the writer stores a
Drake point (x, y, z) as the glTF point (x, z, -y).

Files are cached under a directory, named by a hash of everything that shapes them, written
atomically (temporary file, then rename) and reused across runs and processes.
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import json
import math
import os
from pathlib import Path

import cv2
import numpy as np

from dwellcam.analysis.camera.charuco import CharucoBoardSpec
from dwellcam.analysis.common.files import write_atomically
from dwellcam.analysis.twin.scene import (
    STAIN_RGB,
    VESSEL_RGB,
    ForeignBody,
    Instrument,
    NoiseTexture,
    Slab,
    SlabMarkings,
    roughness_from_glossiness,
)
from dwellcam.analysis.twin.shapes import outline_F, shape_of, top_gradient, top_height

MESH_VERSION = 3
"""Bumped whenever the generated geometry changes, so stale cache files are not reused."""

_DRAKE_TO_GLTF = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""glTF point = _DRAKE_TO_GLTF @ Drake point (the inverse of Drake's +Y-up -> +Z-up map)."""


@dataclasses.dataclass(frozen=True)
class PbrMaterial:
    """glTF pbrMetallicRoughness parameters."""

    base_color_rgb: tuple[float, float, float]
    """Linear RGB 0..1 (glTF baseColorFactor)."""
    roughness: float
    metallic: float = 0.0
    texture_png: bytes | None = None
    """Optional sRGB base-colour texture (PNG bytes), multiplied by base_color_rgb."""


@dataclasses.dataclass
class MeshPart:
    """One glTF primitive: triangles with per-vertex normals (and texture coordinates)."""

    positions: np.ndarray
    """(N, 3) m in the Drake frame of the part."""
    normals: np.ndarray
    """(N, 3) unit outward normals."""
    triangles: np.ndarray
    """(M, 3) vertex indices, counter-clockwise seen from outside."""
    uv: np.ndarray | None = None
    """(N, 2) texture coordinates (glTF: (0, 0) is the image's top-left)."""

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=float)
        self.normals = np.asarray(self.normals, dtype=float)
        self.normals /= np.linalg.norm(self.normals, axis=1, keepdims=True)
        self.triangles = np.asarray(self.triangles, dtype=np.int64)


def _merge(parts: list[MeshPart]) -> MeshPart:
    offsets = np.cumsum([0] + [len(p.positions) for p in parts[:-1]])
    with_uv = any(p.uv is not None for p in parts)
    return MeshPart(
        positions=np.concatenate([p.positions for p in parts]),
        normals=np.concatenate([p.normals for p in parts]),
        triangles=np.concatenate([p.triangles + o for p, o in zip(parts, offsets, strict=True)]),
        uv=(
            np.concatenate(
                [p.uv if p.uv is not None else np.zeros((len(p.positions), 2)) for p in parts]
            )
            if with_uv
            else None
        ),
    )


def _grid_triangles(rows: int, cols: int) -> np.ndarray:
    """Triangles of a (rows x cols) vertex grid indexed r * cols + c; counter-clockwise when
    c increases along +x and r along +y (seen from +z)."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel()
    b, d = a + 1, a + cols
    e = d + 1
    return np.concatenate([np.column_stack([a, b, e]), np.column_stack([a, e, d])])


def _wall(outline: np.ndarray, heights: np.ndarray, normals_xy: np.ndarray) -> MeshPart:
    """A vertical wall along a counter-clockwise open polyline (K, 2) from z = 0 to the given
    heights, with horizontal outward normals (K, 2)."""
    k = len(outline)
    bottom = np.column_stack([outline, np.zeros(k)])
    top = np.column_stack([outline, heights])
    normals = np.column_stack([normals_xy, np.zeros(k)])
    i = np.arange(k - 1)
    triangles = np.concatenate(
        [np.column_stack([i, i + 1, k + i + 1]), np.column_stack([i, k + i + 1, k + i])]
    )
    return MeshPart(
        positions=np.concatenate([bottom, top]),
        normals=np.concatenate([normals, normals]),
        triangles=triangles,
    )


def _top_normals(body: ForeignBody, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    gradient = top_gradient(body, x, y)
    return np.column_stack([-gradient[..., 0], -gradient[..., 1], np.ones_like(x)])


def body_mesh(body: ForeignBody, *, segments: int = 96, rings: int = 24) -> MeshPart:
    """The body's visible surface in F: the curved top face and the side wall (no bottom; it
    lies on the slab). The shape's layout (analysis/twin/shapes.py) picks the vertices:
    "polar", `rings` copies of the `segments`-point outline shrunk towards the middle (a
    disc's polar grid); "grid", a rectangular grid with about the same spacing."""
    layout = shape_of(body).layout
    if layout == "polar":
        return _polar_mesh(body, segments=segments, rings=rings)
    if layout == "grid":
        return _grid_mesh(body, rings=rings)
    raise NotImplementedError(f"no mesh layout {layout!r} (shape {body.shape!r})")


def _polar_mesh(body: ForeignBody, *, segments: int, rings: int) -> MeshPart:
    outline = outline_F(body, segments)
    n = len(outline)
    fraction = np.arange(1, rings + 1) / rings
    x = np.concatenate([[0.0], (fraction[:, None] * outline[:, 0]).ravel()])
    y = np.concatenate([[0.0], (fraction[:, None] * outline[:, 1]).ravel()])
    top = MeshPart(
        positions=np.column_stack([x, y, top_height(body, x, y)]),
        normals=_top_normals(body, x, y),
        triangles=_disc_triangles(rings, n),
    )
    closed = np.arange(n + 1) % n
    rim = outline[closed]
    wall = _wall(rim, top_height(body, *rim.T), normals_xy=_outline_normals(body, outline)[closed])
    return _merge([top, wall])


def _outline_normals(body: ForeignBody, outline: np.ndarray) -> np.ndarray:
    """(N, 2) outward unit normals at a counter-clockwise outline's points: a disc's radial
    directions, else the mean of the two adjacent edges' normals."""
    if shape_of(body).dome == "disc":
        return outline / np.linalg.norm(outline, axis=1, keepdims=True)
    edge = np.roll(outline, -1, axis=0) - outline
    edge_normals = np.column_stack([edge[:, 1], -edge[:, 0]])
    edge_normals /= np.linalg.norm(edge_normals, axis=1, keepdims=True)
    normals = edge_normals + np.roll(edge_normals, 1, axis=0)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def _grid_mesh(body: ForeignBody, *, rings: int) -> MeshPart:
    hx, hy = body.half_extents
    step = min(hx, hy) / rings
    nx = 2 * max(math.ceil(hx / step), 1) + 1  # odd: a vertex on the middle lines
    ny = 2 * max(math.ceil(hy / step), 1) + 1
    xs, ys = np.linspace(-hx, hx, nx), np.linspace(-hy, hy, ny)
    yy, xx = np.meshgrid(ys, xs, indexing="ij")
    x, y = xx.ravel(), yy.ravel()
    top = MeshPart(
        positions=np.column_stack([x, y, top_height(body, x, y)]),
        normals=_top_normals(body, x, y),
        triangles=_grid_triangles(ny, nx),
    )
    walls = [top]
    for points, normal in (
        (np.column_stack([xs, np.full(nx, -hy)]), (0.0, -1.0)),
        (np.column_stack([np.full(ny, hx), ys]), (1.0, 0.0)),
        (np.column_stack([xs[::-1], np.full(nx, hy)]), (0.0, 1.0)),
        (np.column_stack([np.full(ny, -hx), ys[::-1]]), (-1.0, 0.0)),
    ):
        normals = np.tile(normal, (len(points), 1))
        walls.append(_wall(points, top_height(body, *points.T), normals))
    return _merge(walls)


def _disc_triangles(rings: int, segments: int) -> np.ndarray:
    """Vertex 0 is the centre, then ring r (1..rings) has vertices 1 + (r - 1) * segments + k."""
    k = np.arange(segments)
    k1 = (k + 1) % segments
    fan = np.column_stack([np.zeros(segments, dtype=np.int64), 1 + k, 1 + k1])
    quads = []
    for r in range(1, rings):
        inner, outer = 1 + (r - 1) * segments, 1 + r * segments
        quads.append(np.column_stack([inner + k, outer + k, outer + k1]))
        quads.append(np.column_stack([inner + k, outer + k1, inner + k1]))
    return np.concatenate([fan, *quads])


def slab_mesh(slab: Slab) -> MeshPart:
    """The slab as a box in its frame S: top face at z = 0 (textured, u along +x, v along -y),
    bottom at z = -thickness; with a curvature, the top is a bowl (`_curved_slab_mesh`)."""
    if slab.curvature:
        return _curved_slab_mesh(slab)
    sx, sy = slab.size[0] / 2, slab.size[1] / 2
    t = slab.thickness
    faces = []
    # (normal, origin corner, edge1, edge2): edge1 x edge2 = outward normal.
    for normal, corner, e1, e2 in (
        ((0, 0, 1), (-sx, -sy, 0), (2 * sx, 0, 0), (0, 2 * sy, 0)),
        ((0, 0, -1), (-sx, -sy, -t), (0, 2 * sy, 0), (2 * sx, 0, 0)),
        ((1, 0, 0), (sx, -sy, -t), (0, 2 * sy, 0), (0, 0, t)),
        ((-1, 0, 0), (-sx, -sy, -t), (0, 0, t), (0, 2 * sy, 0)),
        ((0, 1, 0), (-sx, sy, -t), (0, 0, t), (2 * sx, 0, 0)),
        ((0, -1, 0), (-sx, -sy, -t), (2 * sx, 0, 0), (0, 0, t)),
    ):
        corner, e1, e2 = (np.asarray(v, dtype=float) for v in (corner, e1, e2))
        positions = np.array([corner, corner + e1, corner + e1 + e2, corner + e2])
        uv = np.column_stack(
            [(positions[:, 0] + sx) / (2 * sx), 1 - (positions[:, 1] + sy) / (2 * sy)]
        )
        faces.append(
            MeshPart(
                positions=positions,
                normals=np.tile(normal, (4, 1)),
                triangles=np.array([[0, 1, 2], [0, 2, 3]]),
                uv=uv if normal == (0, 0, 1) else np.tile(uv.mean(0), (4, 1)),
            )
        )
    return _merge(faces)


_CURVED_SLAB_STEPS = 100
"""Grid cells along each side of a curved slab's top face (1 mm on the 0.1 m slab)."""


def _curved_slab_mesh(slab: Slab) -> MeshPart:
    """A slab whose top face is z = c (x^2 + y^2) / 2 in S (a bowl, c = curvature), with
    side walls up to it and a flat bottom at z = -thickness."""
    sx, sy = slab.size[0] / 2, slab.size[1] / 2
    c, t, n = float(slab.curvature), slab.thickness, _CURVED_SLAB_STEPS + 1
    xs, ys = np.linspace(-sx, sx, n), np.linspace(-sy, sy, n)
    yy, xx = np.meshgrid(ys, xs, indexing="ij")
    x, y = xx.ravel(), yy.ravel()
    top = MeshPart(
        positions=np.column_stack([x, y, c * (x * x + y * y) / 2]),
        normals=np.column_stack([-c * x, -c * y, np.ones_like(x)]),
        triangles=_grid_triangles(n, n),
        uv=np.column_stack([(x + sx) / (2 * sx), 1 - (y + sy) / (2 * sy)]),
    )
    parts = [top]
    for points, normal in (
        (np.column_stack([xs, np.full(n, -sy)]), (0.0, -1.0)),
        (np.column_stack([np.full(n, sx), ys]), (1.0, 0.0)),
        (np.column_stack([xs[::-1], np.full(n, sy)]), (0.0, 1.0)),
        (np.column_stack([np.full(n, -sx), ys[::-1]]), (-1.0, 0.0)),
    ):
        heights = c * np.sum(points * points, axis=1) / 2
        wall = _wall(points, heights + t, np.tile(normal, (n, 1)))
        wall.positions[:, 2] -= t  # from the bottom (z = -t) up to the top face
        parts.append(wall)
    bottom = MeshPart(
        positions=np.array([[-sx, -sy, -t], [-sx, sy, -t], [sx, sy, -t], [sx, -sy, -t]]),
        normals=np.tile([0.0, 0.0, -1.0], (4, 1)),
        triangles=np.array([[0, 1, 2], [0, 2, 3]]),
    )
    parts.append(bottom)
    middle_uv = np.array([0.5, 0.5])
    for part in parts[1:]:
        part.uv = np.tile(middle_uv, (len(part.positions), 1))
    return _merge(parts)


def instrument_mesh(instrument: Instrument, *, segments: int = 48) -> MeshPart:
    """The shaft in its frame I: a cylinder of the instrument's radius along +x from the tip
    (x = 0, closed by a flat cap) to x = length."""
    r, length = instrument.radius, instrument.length
    angle = np.linspace(0, 2 * math.pi, segments + 1)
    ring = np.column_stack([np.zeros(segments + 1), r * np.cos(angle), r * np.sin(angle)])
    far = ring + np.array([length, 0.0, 0.0])
    normals = ring / r
    k = np.arange(segments)
    n1 = segments + 1
    side = MeshPart(
        positions=np.concatenate([ring, far]),
        normals=np.concatenate([normals, normals]),
        triangles=np.concatenate(
            [np.column_stack([k, k + n1 + 1, k + 1]), np.column_stack([k, k + n1, k + n1 + 1])]
        ),
    )
    cap = MeshPart(
        positions=np.concatenate([[[0.0, 0.0, 0.0]], ring[:-1]]),
        normals=np.tile([-1.0, 0.0, 0.0], (segments + 1, 1)),
        triangles=np.column_stack([np.zeros(segments, int), 1 + (k + 1) % segments, 1 + k]),
    )
    return _merge([side, cap])


def instrument_gltf(instrument: Instrument, *, cache_dir: str | Path | None = None) -> Path:
    """Path of the instrument's glTF (in I), written on first use."""
    key = {
        "radius": instrument.radius,
        "length": instrument.length,
        "color": [float(v) for v in instrument.color_rgb],
        "glossiness": instrument.glossiness,
        "metallic": _INSTRUMENT_METALLIC,
    }

    def make():
        material = PbrMaterial(
            base_color_rgb=tuple(float(v) for v in instrument.color_rgb),
            roughness=roughness_from_glossiness(instrument.glossiness),
            metallic=_INSTRUMENT_METALLIC,
        )
        return instrument_mesh(instrument), material

    return _cached("instrument", key, cache_dir, make)


_INSTRUMENT_METALLIC = 0.6
"""glTF metallicFactor of the shaft. Under the lens light alone (VTK has no environment for a
metal to reflect) it renders nearly black, as the insulated shafts of laparoscopic
instruments are."""


# ---------------------------------------------------------------------------- textures


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """The sRGB transfer function on linear values 0..1."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def noise_modulation(texture: NoiseTexture, size: tuple[float, float]) -> np.ndarray:
    """(H, W) linear brightness factors in [1 - amplitude, 1] over a slab of size (x, y) m:
    two octaves of smoothly interpolated Gaussian noise (features of feature_size and half)."""
    rng = np.random.default_rng(texture.seed)
    scale = texture.resolution_px / max(size)
    width = max(round(size[0] * scale), 2)
    height = max(round(size[1] * scale), 2)
    field = np.zeros((height, width))
    for octave, weight in ((1.0, 1.0), (0.5, 0.5)):
        cells = max(size) / (texture.feature_size * octave)
        cw = max(math.ceil(cells * size[0] / max(size)), 1) + 3
        ch = max(math.ceil(cells * size[1] / max(size)), 1) + 3
        coarse = rng.standard_normal((ch, cw)).astype(np.float32)
        field += weight * cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    low, high = field.min(), field.max()
    normalised = (field - low) / (high - low) if high > low else np.zeros_like(field)
    return 1.0 - texture.amplitude * normalised


def marking_factors(markings: SlabMarkings, size: tuple[float, float], slab_rgb) -> np.ndarray:
    """(H, W, 3) linear factors (<= 1) that turn the slab's base colour into the vessels' and
    stains' colours where they are painted (1 elsewhere), over a slab of size (x, y) m;
    H, W from markings.resolution_px. Texture row 0 is the slab's +y edge (v along -y)."""
    rng = np.random.default_rng(markings.seed)
    scale = markings.resolution_px / max(size)
    width, height = max(round(size[0] * scale), 2), max(round(size[1] * scale), 2)
    slab_rgb = np.maximum(np.asarray(slab_rgb, dtype=float), 1e-6)

    def to_px(p):  # (x, y) m in S -> texture (column, row)
        return np.column_stack([(p[:, 0] + size[0] / 2) * scale, (size[1] / 2 - p[:, 1]) * scale])

    factors = np.ones((height, width, 3), np.float32)
    for color, alpha_of in (
        (VESSEL_RGB, lambda: _vessel_alpha(markings, rng, to_px, scale, (height, width))),
        (STAIN_RGB, lambda: _stain_alpha(markings, rng, to_px, scale, (height, width))),
    ):
        alpha = alpha_of()[..., None]
        target = np.minimum(np.asarray(color) / slab_rgb, 1.0).astype(np.float32)
        factors = factors * (1 - alpha) + np.minimum(factors, target) * alpha
    return factors


def _vessel_alpha(markings, rng, to_px, scale, shape) -> np.ndarray:
    """Coverage (H, W) 0..1 of the vessels: smooth random curves (a random walk with a slowly
    turning heading) through points near the middle, antialiased, tapering."""
    alpha = np.zeros(shape, np.float32)
    for _ in range(markings.vessels):
        start = rng.uniform(-markings.spread, markings.spread, 2)
        heading = rng.uniform(0, 2 * math.pi)
        steps, step = 80, 2.5 * markings.spread / 80
        turn = np.cumsum(rng.normal(0, 0.12, steps))
        angles = heading + turn
        path = start + np.cumsum(step * np.column_stack([np.cos(angles), np.sin(angles)]), 0)
        points = to_px(np.concatenate([[start], path]))
        canvas = np.zeros(shape, np.uint8)
        for k in range(steps):
            w = markings.vessel_width * (1 - 0.4 * k / steps) * scale
            p, q = (np.round(points[k : k + 2] * 16).astype(np.int32)).tolist()
            cv2.line(canvas, p, q, 255, max(1, round(w)), cv2.LINE_AA, shift=4)
        alpha = np.maximum(alpha, canvas.astype(np.float32) / 255)
    return alpha


def _stain_alpha(markings, rng, to_px, scale, shape) -> np.ndarray:
    """Coverage (H, W) 0..1 of the stains: irregular discs (a few overlapping circles) with
    soft edges (blurred by a fifth of the radius)."""
    alpha = np.zeros(shape, np.float32)
    for _ in range(markings.stains):
        centre = rng.uniform(-markings.spread, markings.spread, 2)
        radius = rng.uniform(*markings.stain_radius)
        canvas = np.zeros(shape, np.float32)
        for _lobe in range(4):
            offset = rng.normal(0, 0.35 * radius, 2)
            (cx, cy), r = to_px((centre + offset)[None])[0], rng.uniform(0.5, 0.8) * radius
            cv2.circle(canvas, (round(cx), round(cy)), max(1, round(r * scale)), 1.0, -1)
        sigma = max(0.2 * radius * scale, 0.5)
        alpha = np.maximum(alpha, cv2.GaussianBlur(canvas, (0, 0), sigma) * rng.uniform(0.7, 1))
    return alpha


def _png(rgb_01: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) sRGB image with values 0..1 ((H, W, 1): grey, quantised
    once and then repeated in the three channels)."""
    image = np.round(np.clip(rgb_01, 0, 1) * 255).astype(np.uint8)
    image = np.broadcast_to(image, (*image.shape[:2], 3))
    ok, data = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
    if not ok:
        raise RuntimeError("OpenCV failed to encode a PNG texture")
    return data.tobytes()


# ------------------------------------------------------------------------------- glTF


def gltf_document(part: MeshPart, material: PbrMaterial, *, name: str = "mesh") -> dict:
    """The glTF 2.0 JSON (buffer embedded as a base64 data URI) of one textured primitive."""
    positions = (part.positions @ _DRAKE_TO_GLTF.T).astype(np.float32)
    normals = (part.normals @ _DRAKE_TO_GLTF.T).astype(np.float32)
    arrays = [positions, normals]
    if part.uv is not None:
        arrays.append(part.uv.astype(np.float32))
    indices = part.triangles.astype(np.uint32).ravel()
    chunks = [a.tobytes() for a in arrays] + [indices.tobytes()]
    views, offset = [], 0
    for i, chunk in enumerate(chunks):
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(chunk)}
        view["target"] = 34963 if i == len(chunks) - 1 else 34962
        views.append(view)
        offset += len(chunk)  # every chunk is a multiple of 4 bytes
    accessors = [
        {
            "bufferView": 0,
            "componentType": 5126,
            "count": len(positions),
            "type": "VEC3",
            "min": positions.min(0).tolist(),
            "max": positions.max(0).tolist(),
        },
        {"bufferView": 1, "componentType": 5126, "count": len(normals), "type": "VEC3"},
    ]
    attributes = {"POSITION": 0, "NORMAL": 1}
    if part.uv is not None:
        accessors.append(
            {"bufferView": 2, "componentType": 5126, "count": len(part.uv), "type": "VEC2"}
        )
        attributes["TEXCOORD_0"] = 2
    accessors.append(
        {
            "bufferView": len(chunks) - 1,
            "componentType": 5125,
            "count": int(indices.size),
            "type": "SCALAR",
        }
    )
    pbr = {
        "baseColorFactor": [*map(float, material.base_color_rgb), 1.0],
        "metallicFactor": float(material.metallic),
        "roughnessFactor": float(material.roughness),
    }
    document = {
        "asset": {"version": "2.0", "generator": f"dwellcam body_meshes v{MESH_VERSION}"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [
            {
                "name": name,
                "primitives": [
                    {
                        "attributes": attributes,
                        "indices": len(accessors) - 1,
                        "material": 0,
                        "mode": 4,
                    }
                ],
            }
        ],
        "materials": [{"name": f"{name}_material", "pbrMetallicRoughness": pbr}],
        "buffers": [
            {
                "byteLength": offset,
                "uri": "data:application/octet-stream;base64,"
                + base64.b64encode(b"".join(chunks)).decode("ascii"),
            }
        ],
        "bufferViews": views,
        "accessors": accessors,
    }
    if material.texture_png is not None:
        if part.uv is None:
            raise ValueError("a textured material needs texture coordinates on the mesh")
        pbr["baseColorTexture"] = {"index": 0}
        document["images"] = [
            {"uri": "data:image/png;base64," + base64.b64encode(material.texture_png).decode()}
        ]
        document["samplers"] = [{"magFilter": 9729, "minFilter": 9987}]
        document["textures"] = [{"sampler": 0, "source": 0}]
    return document


def write_gltf(path: str | Path, part: MeshPart, material: PbrMaterial, *, name: str) -> Path:
    """Writes a .gltf file atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(gltf_document(part, material, name=name), separators=(",", ":"))
    return write_atomically(path, text)


def default_cache_dir() -> Path:
    """$DWELLCAM_CACHE/meshes, else $XDG_CACHE_HOME/dwellcam/meshes, else ~/.cache/..."""
    if os.environ.get("DWELLCAM_CACHE"):
        return Path(os.environ["DWELLCAM_CACHE"]) / "meshes"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "dwellcam" / "meshes"


def _cached(kind: str, key: dict, cache_dir: str | Path | None, make) -> Path:
    text = json.dumps({"version": MESH_VERSION, "kind": kind, **key}, sort_keys=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:20]
    path = Path(cache_dir or default_cache_dir()) / f"{kind}-{digest}.gltf"
    if not path.exists():
        part, material = make()
        write_gltf(path, part, material, name=kind)
    return path


def body_material(body: ForeignBody) -> PbrMaterial:
    return PbrMaterial(
        base_color_rgb=body.base_color_rgb, roughness=roughness_from_glossiness(body.glossiness)
    )


def body_gltf(body: ForeignBody, *, cache_dir: str | Path | None = None) -> Path:
    """Path of the body's glTF (in F; pose it at scene.X_PF), written on first use. Bodies
    that differ only in name, position or yaw share a file."""
    key = {
        "shape": body.shape,
        "size": [float(v) for v in body.size],
        "thickness": body.thickness,
        "top": body.top,
        "dome_height": body.dome_height,
        "cylinder_axis": body.cylinder_axis,
        "color": list(body.base_color_rgb),
        "glossiness": body.glossiness,
    }
    if shape_of(body).needs_outline_seed:
        key["outline_seed"] = body.outline_seed
    return _cached(body.shape, key, cache_dir, lambda: (body_mesh(body), body_material(body)))


def _has_marks(markings: SlabMarkings) -> bool:
    return markings.vessels > 0 or markings.stains > 0


def slab_gltf(slab: Slab, *, cache_dir: str | Path | None = None) -> Path:
    """Path of the slab's glTF (in S: top face at z = 0), written on first use."""
    key = dataclasses.asdict(slab)
    for optional in ("curvature", "markings"):  # absent: the key (and cache file) as before
        if key[optional] is None:
            del key[optional]

    def make():
        texture_png = None
        color = np.asarray(slab.color_rgb, dtype=float)
        markings = slab.markings if slab.markings and _has_marks(slab.markings) else None
        factors = None
        if slab.texture is not None and slab.texture.amplitude > 0:
            factors = noise_modulation(slab.texture, tuple(slab.size))[..., None]
            color = color / (1 - slab.texture.amplitude / 2)  # keep the mean colour
        if markings is not None:
            marks = marking_factors(markings, tuple(slab.size), np.clip(color, 0, 1))
            if factors is not None:
                height, width = marks.shape[:2]
                factors = cv2.resize(factors[..., 0], (width, height), cv2.INTER_LINEAR)[..., None]
                marks = marks * factors
            factors = marks
        if factors is not None:
            texture_png = _png(linear_to_srgb(factors))  # a grey texture: one channel
        material = PbrMaterial(
            base_color_rgb=tuple(np.clip(color, 0, 1)),
            roughness=roughness_from_glossiness(slab.glossiness),
            texture_png=texture_png,
        )
        return slab_mesh(slab), material

    return _cached("slab", key, cache_dir, make)


def board_gltf(board: CharucoBoardSpec, *, cache_dir: str | Path | None = None) -> Path:
    """Path of a ChArUco board's glTF: a thin matte box in its centre frame (top face at
    z = 0, `thickness` deep), the board's image on the top face with its top-left corner at
    (-width / 2, +height / 2) (analysis/camera/charuco.py's frame D), written on first use."""
    key = dataclasses.asdict(board)
    for name in ("position", "yaw"):
        key.pop(name)

    def make():
        grey = board.image().astype(float) / 255.0
        width, height = board.size
        return slab_mesh(Slab(size=[width, height], thickness=board.thickness, texture=None)), (
            PbrMaterial(
                base_color_rgb=(1.0, 1.0, 1.0),
                roughness=1.0,
                texture_png=_png(np.repeat(grey[..., None], 3, axis=2)),
            )
        )

    return _cached("charuco", key, cache_dir, make)
