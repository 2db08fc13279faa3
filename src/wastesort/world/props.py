"""Props: a mug, a bucket and an open box, all wider than the Robotiq 2F-85's 85 mm stroke, so
a hand can take one only by local geometry (a rim, a wall, a handle). The grasp bench stands
them before the robot; they are not waste, so no detector learns them (`taxonomy.PROPS`).

Built as the items are (`world/items.py`): real sizes, mass = density × nominal shell area ×
wall, collision in convex pieces that keep the open top open: a vessel's wall in lathe sectors,
a box's five walls as slabs, a mug's handle in segments.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import trimesh

from wastesort.errors import ConfigError
from wastesort.world.items import (
    DENSITY_KG_M3,
    ItemGeometry,
    Range,
    Shape,
    convex_hull,
    item_geometry,
    lathe,
    open_top_pieces,
    profile_area,
)
from wastesort.world.taxonomy import PROPS, Material

Rng = np.random.Generator

CERAMIC_KG_M3 = 2300.0  # stoneware: the items' OTHER material has a plastic's 1000


@dataclass(frozen=True)
class PropSpec:
    name: str
    extents_m: tuple[Range, Range, Range]  # bounds of what the generator makes, x, y, z
    mass_kg: Range
    wall_m: Range
    friction: Range
    density_kg_m3: float


def _prop(
    name: str, x: Range, y: Range, z: Range, g: Range, t: Range, mu: Range, rho: float
) -> PropSpec:
    """Table row in mm and g, stored in m and kg."""
    mm = [(lo / 1000, hi / 1000) for lo, hi in (x, y, z, t)]
    return PropSpec(name, (mm[0], mm[1], mm[2]), (g[0] / 1000, g[1] / 1000), mm[3], mu, rho)


# Extents are what the generators make: a mug's x spans its body and handle, its y the body
# alone, 86 mm and up so that no mug fits the stroke across its body.
_SPECS = [  # name, x, y, z extents (mm), mass (g), wall (mm), friction, density (kg/m³)
    _prop("mug", (108, 130), (86, 95), (80, 110), (250, 400), (3, 6), (0.5, 0.7), CERAMIC_KG_M3),
    _prop("bucket", (120, 200), (120, 200), (100, 180), (100, 300), (1.5, 3), (0.4, 0.6),
          DENSITY_KG_M3[Material.PLASTIC]),
    _prop("open_box", (110, 250), (100, 200), (50, 120), (50, 300), (2, 5), (0.5, 0.7),
          DENSITY_KG_M3[Material.CARDBOARD]),
]  # fmt: skip
PROP_SPECS: dict[str, PropSpec] = {s.name: s for s in _SPECS}

MUG_WALL_SECTORS = 12  # a 30° slab of wall stands 1.4 mm proud of a 40 mm inner radius
BUCKET_WALL_SECTORS = 24  # a 15° one, 0.9 mm proud of a 100 mm one
_HANDLE_RINGS = 9  # cross-sections along the handle's half loop
_HANDLE_SEGMENTS = 4  # its hulls, 45° of loop each


def _wall(spec: PropSpec, area: float, rng: Rng) -> float:
    """A wall within the spec's whose shell, of nominal `area`, weighs within the spec's masses:
    of two vessels of one material the bigger has the thinner wall, as real ones do."""
    per_m = spec.density_kg_m3 * area
    lo = max(spec.wall_m[0], spec.mass_kg[0] / per_m)
    hi = min(spec.wall_m[1], spec.mass_kg[1] / per_m)
    return float(rng.uniform(lo, hi))


def _handle(z_low: float, z_high: float, reach: float, half_t: Range) -> np.ndarray:
    """(rings, 8, 3) vertices of a mug's handle, rooted at x = 0: a tube of elliptic section
    (`half_t`: half its thickness in the loop's plane, and across it) along half an ellipse in
    the x–z plane from heights `z_low` to `z_high`, reaching out `reach` along +x."""
    a, b, zc = reach, (z_high - z_low) / 2, (z_high + z_low) / 2
    th = np.linspace(-np.pi / 2, np.pi / 2, _HANDLE_RINGS)
    phi = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    normal = np.column_stack([b * np.cos(th), a * np.sin(th)])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    centre = np.column_stack([a * np.cos(th), zc + b * np.sin(th)])
    across = half_t[0] * np.cos(phi)  # along each ring's normal, in the loop's plane
    x = centre[:, :1] + across * normal[:, :1]
    z = centre[:, 1:] + across * normal[:, 1:]
    return np.stack([x, np.broadcast_to(half_t[1] * np.sin(phi), x.shape), z], -1)


def _tube_faces(rings: int, around: int) -> np.ndarray:
    """Triangles joining each ring of `around` vertices to the next; the ends stay open."""
    i, k = np.meshgrid(np.arange(rings - 1), np.arange(around), indexing="ij")
    a, b = i * around + k, i * around + (k + 1) % around
    quads = np.stack([a, b, b + around, a + around], -1).reshape(-1, 4)
    return np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def _mug(spec: PropSpec, rng: Rng) -> tuple[Shape, float]:
    """A straight mug with a thick floor and a loop handle on +x, whose end rings stand inside
    the wall, so that it shows no open ends."""
    r, h = rng.uniform(*spec.extents_m[1]) / 2, rng.uniform(*spec.extents_m[2])
    floor = rng.uniform(0.006, 0.009)
    reach = rng.uniform(0.022, 0.03)
    half_t = (rng.uniform(0.004, 0.006), rng.uniform(0.006, 0.009))
    rings = _handle(floor + rng.uniform(0.012, 0.02), h - rng.uniform(0.012, 0.02), reach, half_t)
    handle = trimesh.Trimesh(rings.reshape(-1, 3), _tube_faces(*rings.shape[:2]), process=False)
    # The handle counts as a shell of the wall's thickness: solid, it would weigh about the same.
    area = profile_area([(0, 0), (r, 0), (r, h)]) + handle.area
    t = _wall(spec, area, rng)
    outer = [(0, 0), (r - 0.004, 0), (r, 0.004), (r, h - t / 2)]
    # A square inner corner: a chamfer there would lean every wall sector's hull inwards.
    inner = [(r - t, h - t / 2), (r - t, floor), (0, floor)]
    cup = lathe([*outer, (r - t / 2, h), *inner], h / 8)
    v = np.vstack([cup.vertices, handle.vertices + [r - t / 2, 0, 0]])
    f = np.vstack([cup.faces, handle.faces + len(cup.vertices)])
    no_handle = np.zeros(len(handle.vertices), bool)
    walls = [np.r_[m, no_handle] for m in open_top_pieces(cup.vertices, floor, MUG_WALL_SECTORS)]
    ring = np.r_[np.full(len(cup.vertices), -1), np.repeat(np.arange(len(rings)), rings.shape[1])]
    per = (len(rings) - 1) // _HANDLE_SEGMENTS
    grips = [(ring >= s * per) & (ring <= (s + 1) * per) for s in range(_HANDLE_SEGMENTS)]
    return Shape(v, f, area, walls + grips), t


def _bucket(spec: PropSpec, rng: Rng) -> tuple[Shape, float]:
    """A tapered pail with a thin wall and a lip rolled outwards at the top."""
    d, h = rng.uniform(*spec.extents_m[0]), rng.uniform(*spec.extents_m[2])
    lip = rng.uniform(0.003, 0.005)
    rt = d / 2 - lip
    rb = rt * rng.uniform(0.75, 0.88)
    area = profile_area([(0, 0), (rb, 0), (rt, h)])
    t = _wall(spec, area, rng)
    outer = [(0, 0), (rb, 0), (rt, h - 0.008)]
    rim = [(rt + lip, h - 0.006), (rt + lip, h), (rt - t, h)]
    inner = [(rb - t, t), (0, t)]
    mesh = lathe(outer + rim + inner, h / 8)
    pieces = open_top_pieces(mesh.vertices, t, BUCKET_WALL_SECTORS)
    return Shape(mesh.vertices, mesh.faces, area, pieces), t


def _open_box(spec: PropSpec, rng: Rng) -> tuple[Shape, float]:
    """A tray or crate: a floor and four walls, one slab (and one hull) each."""
    x, y, h = (rng.uniform(*e) for e in spec.extents_m)
    area = x * y + 2 * (x + y) * h
    t = _wall(spec, area, rng)
    slabs = [  # (low corner, high corner)
        ((-x / 2, -y / 2, 0), (x / 2, y / 2, t)),
        ((-x / 2, -y / 2, 0), (-x / 2 + t, y / 2, h)),
        ((x / 2 - t, -y / 2, 0), (x / 2, y / 2, h)),
        ((-x / 2 + t, -y / 2, 0), (x / 2 - t, -y / 2 + t, h)),
        ((-x / 2 + t, y / 2 - t, 0), (x / 2 - t, y / 2, h)),
    ]
    meshes = [convex_hull(np.array(list(itertools.product(*zip(lo, hi))))) for lo, hi in slabs]
    starts = np.cumsum([0] + [len(m.vertices) for m in meshes])
    v = np.vstack([m.vertices for m in meshes])
    f = np.vstack([m.faces + s for m, s in zip(meshes, starts[:-1], strict=True)])
    index = np.arange(len(v))
    pieces = [(index >= a) & (index < b) for a, b in zip(starts[:-1], starts[1:], strict=True)]
    return Shape(v, f, area, pieces), t


_BUILDERS = {"mug": _mug, "bucket": _bucket, "open_box": _open_box}


def generate_prop(name: str, rng: Rng) -> ItemGeometry:
    """A random prop `name` standing upright in its body frame, origin at the centre of its
    bounding box; its `kind` is its name."""
    if name not in PROP_SPECS:
        raise ConfigError("prop", f"unknown prop {name!r}; known: {', '.join(PROPS)}")
    spec = PROP_SPECS[name]
    shape, wall = _BUILDERS[name](spec, rng)
    return item_geometry(name, shape, spec.density_kg_m3 * shape.area * wall, spec.friction, rng)
