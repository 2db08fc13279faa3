"""Procedural garbage: one random, real-sized item per taxonomy kind, added to an MjSpec.

Items are thin shells, so mass is material density x nominal shell area x wall thickness and the
inertia is a shell's; collision uses convex hulls of the dented visual mesh, because MuJoCo
collides meshes by their convex hulls anyway: one for most items, two for a bottle (its neck
apart from its body), and a cup's base and wall in sectors, so that its open top is open.
"""

from __future__ import annotations

import colorsys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from wastesort.errors import ConfigError
from wastesort.world.taxonomy import KIND_MATERIAL, KINDS, Material, material_of

Range = tuple[float, float]
RGB = tuple[float, float, float]
Rng = np.random.Generator

# One density per material, so a kind whose real material differs (tinplate food cans, PE bags)
# states its wall thickness as the equivalent gauge at this density: the mass is what is real.
DENSITY_KG_M3: dict[Material, float] = {  # metal: aluminium; plastic: PE/PP/PS/PET span 0.9-1.4
    Material.METAL: 2700.0,
    Material.GLASS: 2500.0,
    Material.PLASTIC: 1000.0,
    Material.PAPER: 800.0,
    Material.CARDBOARD: 700.0,
    Material.OTHER: 1000.0,
}


@dataclass(frozen=True)
class KindSpec:
    kind: str
    extents_m: tuple[Range, Range, Range]
    mass_kg: Range
    wall_thickness_m: Range
    friction: Range


def _spec(kind: str, x: Range, y: Range, z: Range, g: Range, t: Range, mu: Range) -> KindSpec:
    """Table row in mm and g, stored in m and kg."""
    mm = [(lo / 1000, hi / 1000) for lo, hi in (x, y, z, t)]
    return KindSpec(kind, (mm[0], mm[1], mm[2]), (g[0] / 1000, g[1] / 1000), mm[3], mu)


# Bounds of what the generators make: extents are worst cases (a dent takes at most its depth off
# each side), masses were checked at every corner of the sampled ranges; tests hold items to both.
_SPECS = [  # kind, x, y, z extents (mm), mass (g), wall (mm), friction
    _spec("drink_can", (37, 76), (37, 76), (51, 168), (8.5, 19), (0.13, 0.17), (0.3, 0.5)),
    _spec("food_can", (57, 83), (57, 83), (70, 120), (24, 81), (0.45, 0.7), (0.3, 0.5)),
    _spec("aerosol_can", (41, 66), (41, 66), (150, 220), (23, 79), (0.4, 0.6), (0.3, 0.5)),
    _spec("plastic_bottle", (19, 88), (42, 88), (162, 330), (8.5, 35), (0.3, 0.4), (0.3, 0.6)),
    _spec("glass_bottle", (53, 82), (53, 82), (151, 290), (135, 490), (2.2, 3.4), (0.3, 0.5)),
    _spec("glass_jar", (60, 82), (60, 82), (75, 132), (110, 350), (2.5, 3.2), (0.3, 0.5)),
    _spec("drink_carton", (15, 70), (43, 92), (73, 223), (6.5, 30), (0.45, 0.6), (0.5, 0.8)),
    _spec("cardboard_box", (60, 250), (38, 85), (15, 70), (3.5, 52), (0.4, 0.8), (0.5, 0.8)),
    _spec("crumpled_paper", (30, 110), (30, 110), (30, 110), (0.8, 17), (0.08, 0.12), (0.5, 0.8)),
    _spec("paper_cup", (30, 84), (54, 84), (63, 108), (2.7, 10), (0.3, 0.45), (0.5, 0.8)),
    _spec("plastic_cup", (27, 83), (54, 83), (70, 120), (1.3, 10), (0.12, 0.35), (0.3, 0.6)),
    _spec("plastic_bag", (100, 250), (60, 85), (20, 50), (1.0, 22), (0.015, 0.05), (0.4, 0.7)),
]
KIND_SPECS: dict[str, KindSpec] = {s.kind: s for s in _SPECS}


@dataclass
class ItemGeometry:
    kind: str
    visual: trimesh.Trimesh
    uv: np.ndarray
    hulls: list[trimesh.Trimesh]
    extents: np.ndarray
    mass: float
    friction: float
    rgba: tuple[float, float, float, float]
    texture: np.ndarray


@dataclass
class Shape:
    """A generator's surface in its own frame, before `item_geometry` centres it."""

    vertices: np.ndarray  # deformed
    faces: np.ndarray
    area: float  # nominal shell (or sheet) area, m^2: denting does not change how much material
    pieces: list[np.ndarray] | None = None  # vertex mask per hull, covering all; None: one hull


_N_SEG = 24


def convex_hull(points: np.ndarray) -> trimesh.Trimesh:
    """Hull wound outwards by qhull's own facet normals (trimesh's repair path needs networkx)."""
    h = ConvexHull(points)
    f, p = h.simplices.copy(), h.points
    cross = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    flip = np.einsum("ij,ij->i", cross, h.equations[:, :3]) < 0
    f[flip] = f[flip][:, ::-1]
    mesh = trimesh.Trimesh(p, f, process=False)
    mesh.remove_unreferenced_vertices()
    return mesh


def profile_area(keys: Sequence[tuple[float, float]]) -> float:
    r, z = np.asarray(keys, dtype=float).T
    return float(np.sum(np.pi * (r[:-1] + r[1:]) * np.hypot(np.diff(r), np.diff(z))))


def lathe(keys: Sequence[tuple[float, float]], step: float) -> trimesh.Trimesh:
    """Surface of revolution of the (r, z) polyline `keys`, with rings at most `step` apart in z
    (so dents have vertices to bend); a point with r == 0 becomes a single pole vertex."""
    pts = np.asarray(keys, dtype=float)
    prof = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        n = max(1, int(np.ceil(abs(b[1] - a[1]) / step)))
        prof.extend(a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:])
    th = np.linspace(0, 2 * np.pi, _N_SEG, endpoint=False)
    verts, rows = [], []
    for ri, zi in prof:
        rows.append(np.full(_N_SEG, len(verts)) if ri <= 0 else len(verts) + np.arange(_N_SEG))
        verts.extend(
            [(0.0, 0.0, zi)]
            if ri <= 0
            else np.column_stack([ri * np.cos(th), ri * np.sin(th), np.full(_N_SEG, zi)])
        )
    j1 = np.roll(np.arange(_N_SEG), -1)
    f = np.vstack(
        [
            np.column_stack(c)
            for a, b in zip(rows[:-1], rows[1:], strict=True)
            for c in ((a, a[j1], b[j1]), (a, b[j1], b))
        ]
    )
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return trimesh.Trimesh(np.array(verts), f[keep], process=False)


def _dents(v: np.ndarray, outward: np.ndarray, rng: Rng, count: int, depth: float, sigma: Range):
    """Smooth Gaussian push-ins against `outward` (unit, per vertex), overlapping ones capped at
    `depth` in total: so a dent never grows the box, nor shrinks it by more than 2 x depth."""
    push = np.zeros(len(v))
    for c in v[rng.integers(len(v), size=count)]:
        s = rng.uniform(*sigma)
        push += rng.uniform(0.3, 1.0) * np.exp(-np.sum((v - c) ** 2, axis=1) / (2 * s * s))
    return v - outward * (depth * np.minimum(push, 1.0))[:, None]


def _radial(v: np.ndarray) -> np.ndarray:
    """Outward radial unit vectors: both walls of a cup must dent together, unlike their normals."""
    xy = np.column_stack([v[:, 0], v[:, 1], np.zeros(len(v))])
    return xy / np.maximum(np.linalg.norm(xy, axis=1, keepdims=True), 1e-9)


def _squash(v: np.ndarray, factor: float, weight: np.ndarray) -> np.ndarray:
    """Flatten along x, as a bottle or cup stepped on; `weight` (0-1, per vertex) says how much."""
    return v * np.column_stack([1 - (1 - factor) * weight, np.ones((len(v), 2))])


def _crush_height(v: np.ndarray, rng: Rng, height: float) -> np.ndarray:
    """Axial crush: shorten, and let the wall fold outwards in a few lobes as real cans do."""
    s = rng.uniform(0.45, 0.9)
    lobes, phase = rng.integers(2, 5), rng.uniform(0, 2 * np.pi)
    lobe = 0.5 + 0.5 * np.cos(lobes * np.arctan2(v[:, 1], v[:, 0]) + phase)
    bulge = 1 + 0.25 * (1 - s) * np.sin(np.pi * v[:, 2] / height) ** 2 * lobe
    return v * np.column_stack([bulge, bulge, np.full(len(v), s)])


_DRINK_CANS = [(0.066, 0.115), (0.066, 0.168), (0.058, 0.146), (0.053, 0.134)]  # 330/500/sleek/slim


def _can(kind: str, rng: Rng) -> Shape:
    if kind == "drink_can":
        d, h = _DRINK_CANS[rng.integers(len(_DRINK_CANS))]
        r = d / 2
        keys = [
            (0, 0.008),
            (0.78 * r, 0),
            (r, 0.012),
            (r, h - 0.014),
            (0.86 * r, h - 0.002),
            (0.84 * r, h),
            (0.8 * r, h - 0.003),
            (0, h - 0.003),
        ]
    elif kind == "food_can":
        r, h = rng.uniform(0.0325, 0.0415), rng.uniform(0.07, 0.12)
        keys = [
            (0, 0.002),
            (0.96 * r, 0),
            (r, 0.002),
            (r, h - 0.002),
            (0.96 * r, h),
            (0.9 * r, h - 0.002),
            (0, h - 0.002),
        ]
    else:  # aerosol: domed shoulder, valve cup and stem on top
        r, h = rng.uniform(0.0225, 0.033), rng.uniform(0.15, 0.22)
        zd = h - 0.012
        dome = [
            (r * (0.35 + 0.65 * np.cos(a)), zd - 0.5 * r * (1 - np.sin(a)))
            for a in np.linspace(0, np.pi / 2, 5)
        ]
        keys = [
            (0, 0.008),
            (0.8 * r, 0),
            (r, 0.008),
            *dome,
            (0.33 * r, zd + 0.005),
            (0.2 * r, zd + 0.005),
            (0.004, zd + 0.006),
            (0.004, h),
            (0, h),
        ]
    mesh = lathe(keys, h / 12)
    depth = {"drink_can": 0.3, "food_can": 0.12, "aerosol_can": 0.08}[kind] * r
    v = _dents(mesh.vertices, _radial(mesh.vertices), rng, rng.integers(5), depth, (0.008, 0.02))
    if kind == "drink_can" and rng.random() < 0.35:
        v = _crush_height(v, rng, h)
    return Shape(v, mesh.faces, profile_area(keys))


def _bottle(kind: str, rng: Rng) -> Shape:
    if kind == "glass_jar":  # wide mouth under a screw lid: nearly convex, so one hull
        r, hb = rng.uniform(0.03, 0.041), rng.uniform(0.055, 0.11)
        zs = hb + 0.12 * r
        keys = [
            (0, 0.004),
            (0.9 * r, 0),
            (r, 0.008),
            (r, hb),
            (0.86 * r, zs),
            (0.86 * r, zs + 0.004),
            (0.88 * r, zs + 0.005),
            (0.88 * r, zs + 0.016),
            (0.8 * r, zs + 0.017),
            (0, zs + 0.017),
        ]
        mesh = lathe(keys, (zs + 0.017) / 12)
        return Shape(mesh.vertices, mesh.faces, profile_area(keys))
    glass = kind == "glass_bottle"
    lo, hi = (0.25e-3, 0.75e-3) if glass else (0.33e-3, 1.5e-3)
    vol = rng.uniform(lo, hi)
    grow = 0.0125 if glass else 0.0155  # bigger bottles are wider as well as taller
    r = 0.0275 + grow * (vol - lo) / (hi - lo) + rng.uniform(-0.001, 0.001)
    rn = rng.uniform(0.0125, 0.015) if glass else 0.0135
    ls = rng.uniform(0.6, 1.6) * r
    hb = vol / (np.pi * r * r) - 0.5 * ls  # the shoulder holds about half a cylinder of its height
    zs = hb + ls  # neck base: where the body hull ends and the neck hull starts
    shoulder = [
        (rn + (r - rn) * (0.5 + 0.5 * np.cos(np.pi * t)), hb + ls * t) for t in np.linspace(0, 1, 5)
    ]
    if glass:
        zt = zs + rng.uniform(0.04, 0.09)
        neck = [(rn + 0.0015, zt), (rn + 0.0015, zt + 0.008), (0, zt + 0.008)]
    else:  # support ring, then a 28 mm screw cap
        neck = [
            (rn, zs + 0.004),
            (0.0175, zs + 0.004),
            (0.0175, zs + 0.006),
            (0.0155, zs + 0.007),
            (0.0155, zs + 0.025),
            (0, zs + 0.025),
        ]
    keys = [(0, 0.005), (0.8 * r, 0), (r, 0.012), *shoulder, (rn, zs + 0.002), *neck]
    mesh = lathe(keys, neck[-1][1] / 12)
    v, z = mesh.vertices, mesh.vertices[:, 2]
    pieces = [z <= zs + 1e-9, z >= zs - 1e-9]
    if not glass:
        v = _dents(v, _radial(v), rng, rng.integers(5), 0.2 * r, (0.01, 0.03))
        if rng.random() < 0.4:
            v = _squash(v, rng.uniform(0.45, 0.9), np.clip((zs - z) / ls, 0, 1))
    return Shape(v, mesh.faces, profile_area(keys), pieces)


_BRICKS = [(0.040, 0.063, 0.083), (0.045, 0.057, 0.1), (0.06, 0.063, 0.135), (0.063, 0.092, 0.165)]
_GABLES = [(0.07, 0.07, 0.105), (0.07, 0.07, 0.195), (0.057, 0.057, 0.165)]  # roof on top


def _box(kind: str, rng: Rng) -> Shape:
    roof = 0.0
    if kind == "cardboard_box":  # lying flat, long side along x
        x, y, z = rng.uniform(0.08, 0.25), rng.uniform(0.05, 0.085), rng.uniform(0.02, 0.07)
    elif rng.random() < 0.4:
        x, y, z = _GABLES[rng.integers(len(_GABLES))]
        roof = 0.4 * x
    else:
        x, y, z = _BRICKS[rng.integers(len(_BRICKS))]
    pm = (-0.5, 0.5)
    corners = [(a * x, b * y, c * z) for a in pm for b in pm for c in (0, 1)]
    ridge = [(0, b * y, z + roof) for b in pm] if roof else []
    mesh = convex_hull(np.array(corners + ridge))
    for _ in range(3):  # enough vertices for a dent to look smooth
        mesh = mesh.subdivide()
    depth = 0.12 * min(x, y, z)
    v = _dents(mesh.vertices, mesh.vertex_normals, rng, rng.integers(4), depth, (0.015, 0.04))
    if kind == "drink_carton" and rng.random() < 0.3:
        v = _squash(v, rng.uniform(0.5, 0.9), np.ones(len(v)))
    return Shape(v, mesh.faces, float(mesh.area))


def _crumpled(kind: str, rng: Rng) -> Shape:
    paper = kind == "crumpled_paper"
    sphere = trimesh.creation.icosphere(subdivisions=1 if paper else 2)  # paper folds coarsely
    dirs = sphere.vertices
    radius = 1 + rng.normal(0, 0.06, len(dirs))  # per-vertex jitter: creases
    for _ in range(rng.integers(6, 11)):  # big lumps and hollows
        c = rng.normal(size=3)
        s = rng.uniform(0.3, 0.7)
        bump = np.exp(-np.sum((dirs - c / np.linalg.norm(c)) ** 2, axis=1) / (2 * s * s))
        radius += rng.uniform(-0.3, 0.2) * bump
    v = dirs * radius[:, None]
    # A few flat faces cut off the paper ball: without them a round one rolls for seconds.
    for n in rng.normal(size=(rng.integers(2, 5) if paper else 0, 3)):
        n /= np.linalg.norm(n)
        v -= np.outer(np.maximum(v @ n - rng.uniform(0.55, 0.8), 0), n)
    if paper:
        d = rng.uniform(0.04, 0.11)
        size = d * rng.uniform(0.75, 1.0, 3)
        area = rng.uniform(8, 14) * d * d  # a crumpled A4 sheet makes a ball of about 75 mm
    else:  # bag: a flattened blob whose film, unfolded, is much larger than the blob
        size = np.array([rng.uniform(0.1, 0.25), rng.uniform(0.06, 0.085), rng.uniform(0.02, 0.05)])
        area = rng.uniform(12, 20) * size[0] * size[1]
    lo, hi = v.min(0), v.max(0)
    mesh = trimesh.Trimesh((v - lo) / (hi - lo) * size, sphere.faces, process=False)
    if paper:  # flat facets split once more, only so the texture has vertices to map onto
        mesh = mesh.subdivide()
        return Shape(mesh.vertices, mesh.faces, float(area))
    x = mesh.vertices[:, 0]  # two overlapping halves follow the long blob better than one hull
    return Shape(mesh.vertices, mesh.faces, float(area), [x <= 0.6 * size[0], x >= 0.4 * size[0]])


def _frustum(kind: str, rng: Rng) -> Shape:
    """Cups: outer wall, rolled rim and inner wall, so the open top looks like a cup."""
    rt = rng.uniform(0.030, 0.040)
    if kind == "paper_cup":
        rb, h = rt * rng.uniform(0.66, 0.75), 2 * rt * rng.uniform(1.05, 1.35)
        outer = [(0, 0.006), (0.97 * rb, 0.006), (rb, 0), (rt, h - 0.003)]
        rim = [(rt + 0.002, h - 0.002), (rt + 0.001, h), (rt - 0.001, h - 0.001)]
        inner = [(rb - 0.001, 0.009), (0, 0.009)]
    else:
        rb, h = rt * rng.uniform(0.6, 0.72), rng.uniform(0.07, 0.12)
        outer = [(0, 0), (rb, 0), (rt, h - 0.002)]
        rim = [(rt + 0.0015, h - 0.001), (rt + 0.0005, h), (rt - 0.0008, h - 0.001)]
        inner = [(rb - 0.0008, 0.0015), (0, 0.0015)]
    mesh = lathe(outer + rim + inner, h / 8)
    pieces = open_top_pieces(mesh.vertices, inner[-1][1])
    v = _dents(mesh.vertices, _radial(mesh.vertices), rng, rng.integers(4), 0.15 * rt, (0.01, 0.03))
    if rng.random() < 0.35:  # stepped on: the rim flattens, the base stays round
        v = _squash(v, rng.uniform(0.3, 0.85), np.clip(v[:, 2] / h, 0, 1))
    return Shape(v, mesh.faces, profile_area(outer), pieces)


CUP_WALL_SECTORS = 8  # each a 45° slab of wall: its hull stands 3 mm proud of the inner wall


def open_top_pieces(
    v: np.ndarray, bottom_z: float, sectors: int = CUP_WALL_SECTORS
) -> list[np.ndarray]:
    """Vertex masks of an open vessel's hulls: the base, and the wall in `sectors` (a divisor of
    the lathe's 24 columns) that share their edges. One hull of a cup is a solid frustum, and a
    pad or a neighbour that goes into the cup, where the camera sees room, lands on its lid
    instead. A sector's hull stands r (1 − cos(π / sectors)) proud of an inner wall of radius
    r: wider vessels need more of them."""
    step = 2 * np.pi / _N_SEG
    column = np.round(np.arctan2(v[:, 1], v[:, 0]) / step).astype(int) % _N_SEG
    on_axis = np.hypot(v[:, 0], v[:, 1]) < 1e-9
    width = _N_SEG // sectors
    walls = [~on_axis & ((column - k * width) % _N_SEG <= width) for k in range(sectors)]
    return [v[:, 2] <= bottom_z + 1e-9, *walls]


_FAMILY: dict[str, Callable[[str, Rng], Shape]] = {
    **dict.fromkeys(("drink_can", "food_can", "aerosol_can"), _can),
    **dict.fromkeys(("plastic_bottle", "glass_bottle", "glass_jar"), _bottle),
    **dict.fromkeys(("drink_carton", "cardboard_box"), _box),
    **dict.fromkeys(("crumpled_paper", "plastic_bag"), _crumpled),
    **dict.fromkeys(("paper_cup", "plastic_cup"), _frustum),
}

_CLEAR = [(0.85, 0.92, 0.95), (0.6, 0.8, 0.95), (0.55, 0.8, 0.6)]
_GLASS = [(0.15, 0.45, 0.2), (0.4, 0.22, 0.08), (0.85, 0.9, 0.88)]  # green, amber, flint
_PAPER = [(0.95, 0.95, 0.92), (0.9, 0.88, 0.8), (0.72, 0.58, 0.42)]  # white, off-white, kraft
_BASE = {
    "glass_bottle": (_GLASS, 0.6),
    "glass_jar": (_GLASS, 0.6),
    "crumpled_paper": (_PAPER, 1),
    "paper_cup": (_PAPER, 1),
    "food_can": ([(0.75, 0.75, 0.78)], 1),
}  # others: vivid print


def _look(kind: str, rng: Rng) -> tuple[RGB, RGB, RGB, float]:
    """(base, label, ink, alpha): body colour, label-band colour, print colour, opacity."""
    vivid = colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.5, 1.0), rng.uniform(0.5, 0.95))
    label = colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.0, 1.0), rng.uniform(0.6, 1.0))
    ink = colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.3, 1.0), rng.uniform(0.05, 0.5))
    if kind in ("plastic_bottle", "plastic_cup") and rng.random() < 0.6:
        return _CLEAR[rng.integers(len(_CLEAR))], vivid, ink, 0.45
    if kind not in _BASE:
        return vivid, label, ink, 1.0
    table, alpha = _BASE[kind]
    return table[rng.integers(len(table))], vivid, ink, alpha


def _texture(rng: Rng, base: RGB, label: RGB, ink: RGB, band: bool, lines: int) -> np.ndarray:
    img = np.tile(np.asarray(base, dtype=float), (64, 64, 1))
    lo, hi = 8, 56
    if band:
        lo, hi = rng.integers(4, 24), rng.integers(40, 60)
        img[lo:hi] = label
    for _ in range(rng.integers(4, 12)):  # pseudo-text: short ink blocks, like printed words
        r, c = rng.integers(lo, hi - 3), rng.integers(0, 56)
        img[r : r + rng.integers(2, 5), c : c + rng.integers(4, 16)] = ink
    img[rng.choice(64, lines, replace=False)] = ink  # stripes, or ruled lines on paper
    return np.round(img * 255).astype(np.uint8)


_NO_BAND = {"crumpled_paper", "plastic_cup", "plastic_bag"}
_LINES = {"crumpled_paper": 8, "plastic_bag": 3, "paper_cup": 2, "cardboard_box": 1}


def generate_item(kind: str, rng: np.random.Generator) -> ItemGeometry:
    """A random item of `kind` in its body frame, origin at the centre of its bounding box."""
    if kind not in KIND_SPECS:
        raise ConfigError("kind", f"unknown item kind {kind!r}; known: {', '.join(KINDS)}")
    spec = KIND_SPECS[kind]
    shape = _FAMILY[kind](kind, rng)
    thickness = rng.uniform(*spec.wall_thickness_m)
    mass = DENSITY_KG_M3[KIND_MATERIAL[kind]] * shape.area * thickness
    return item_geometry(kind, shape, mass, spec.friction, rng)


def item_geometry(kind: str, shape: Shape, mass: float, friction: Range, rng: Rng) -> ItemGeometry:
    """`shape` centred on its bounding box, with its hulls, a random look and a friction drawn
    from `friction`: what every generated object, item or prop, is made into."""
    v = shape.vertices - (shape.vertices.min(0) + shape.vertices.max(0)) / 2
    visual = trimesh.Trimesh(v, shape.faces, process=False)
    hulls = [convex_hull(v if m is None else v[m]) for m in shape.pieces or [None]]
    base, label, ink, alpha = _look(kind, rng)
    texture = _texture(rng, base, label, ink, kind not in _NO_BAND, _LINES.get(kind, 0))
    uv = np.column_stack(
        [
            np.arctan2(v[:, 1], v[:, 0]) / (2 * np.pi) + 0.5,
            (v[:, 2] - v[:, 2].min()) / np.ptp(v[:, 2]),
        ]
    )
    return ItemGeometry(
        kind=kind,
        visual=visual,
        uv=uv,
        hulls=hulls,
        extents=visual.extents.copy(),
        mass=float(mass),
        friction=float(rng.uniform(*friction)),
        rgba=(*map(float, base), alpha),
        texture=texture,
    )


_SHINE = {Material.METAL: 0.8, Material.GLASS: 0.9, Material.PLASTIC: 0.5}


def _add_mesh(spec: mujoco.MjSpec, name: str, mesh: trimesh.Trimesh, uv=None) -> str:
    # MuJoCo takes shell inertia from the mesh asset; it refuses geom typeinertia on mesh geoms.
    m = spec.add_mesh(
        name=name,
        inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL,
        uservert=mesh.vertices.ravel().tolist(),
        userface=mesh.faces.ravel().tolist(),
    )
    if uv is not None:
        m.usertexcoord = np.asarray(uv, dtype=float).ravel().tolist()
    return name


def add_item_body(
    spec: mujoco.MjSpec, item: ItemGeometry, name: str, pos, quat=(1, 0, 0, 0)
) -> mujoco.MjsBody:
    """Add `item` as a free body. MuJoCo re-centres each mesh but moves its geom frame to match,
    so the visual and hulls stay where they are in the item's body frame."""
    body = spec.worldbody.add_body(name=name, pos=list(pos), quat=list(quat))
    body.add_freejoint(name=f"{name}/free")
    tex = spec.add_texture(
        name=f"{name}/texture", type=mujoco.mjtTexture.mjTEXTURE_2D, width=64, height=64, nchannel=3
    )
    tex.data = item.texture.tobytes()
    shine = _SHINE.get(material_of(item.kind), 0.1)
    mat = spec.add_material(
        name=f"{name}/material", rgba=[1, 1, 1, item.rgba[3]], specular=shine, shininess=shine
    )
    roles = list(mat.textures)
    roles[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    mat.textures = roles
    mesh = mujoco.mjtGeom.mjGEOM_MESH
    # The visual weighs nothing; all mass sits on the hulls, so it is counted once.
    body.add_geom(
        name=f"{name}/visual",
        type=mesh,
        contype=0,
        conaffinity=0,
        group=2,
        mass=0,
        material=mat.name,
        rgba=list(item.rgba),
        meshname=_add_mesh(spec, f"{name}/visual_mesh", item.visual, item.uv),
    )
    areas = np.array([h.area for h in item.hulls])
    for k, hull in enumerate(item.hulls):
        # Stiffer than MuJoCo's default contact (0.02 s): light items (a few grams) dropped on a
        # heap otherwise sink 2 cm into each other on impact; 5 ms is the stiffest that stays
        # stable at our 2 ms step.
        body.add_geom(
            name=f"{name}/hull{k}",
            type=mesh,
            group=3,
            rgba=[*item.rgba[:3], 0],
            friction=[item.friction, 0.005, 0.0001],
            condim=4,
            solref=[0.005, 1.0],
            solimp=[0.95, 0.99, 0.001, 0.5, 2.0],
            mass=float(item.mass * areas[k] / areas.sum()),
            meshname=_add_mesh(spec, f"{name}/hull{k}_mesh", hull),
        )
    return body
