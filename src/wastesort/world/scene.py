"""A compiled station: the MuJoCo model and data plus what each body means (items, bins, cameras).

Stations build a `mujoco.MjSpec`, record the items and bins they added, and call `compile_scene`.
Everything downstream (cameras, perception ground truth, bookkeeping of each item's fate) reads
this one record instead of parsing names.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from wastesort.world.parts import BinSite
from wastesort.world.taxonomy import Bin, Material

MESH = mujoco.mjtGeom.mjGEOM_MESH


def mesh_vertices_W(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """(N, 3) vertices of mesh geom `geom` in W, as of the last forward pass."""
    k = model.geom_dataid[geom]
    v = model.mesh_vert[model.mesh_vertadr[k] : model.mesh_vertadr[k] + model.mesh_vertnum[k]]
    return v @ data.geom_xmat[geom].reshape(3, 3).T + data.geom_xpos[geom]


@dataclass(frozen=True)
class Item:
    """One garbage item in the scene; `id` is its index in `Scene.items` and its segmentation id."""

    id: int
    kind: str
    material: Material
    bin: Bin
    body: str
    mass: float
    extents: tuple[float, float, float]


@dataclass
class Scene:
    model: mujoco.MjModel
    data: mujoco.MjData
    items: list[Item]
    bins: list[BinSite]
    cameras: list[str]
    geom_item: np.ndarray = field(repr=False)  # (ngeom,) item id of each geom, −1 for the rest
    item_body: np.ndarray = field(repr=False)  # (n_items,) body id of each item
    item_qadr: np.ndarray = field(repr=False)  # (n_items,) qpos address of each item's free joint

    # Poses are read from the free joints' qpos, which is current even right after a teleport,
    # when xpos still holds the previous step's kinematics.
    def p_W(self, item: int) -> np.ndarray:
        a = self.item_qadr[item]
        return self.data.qpos[a : a + 3].copy()

    def X_W(self, item: int) -> np.ndarray:
        """4×4 pose of item `item`'s body frame in W."""
        a = self.item_qadr[item]
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, self.data.qpos[a + 3 : a + 7])
        X = np.eye(4)
        X[:3, :3] = R.reshape(3, 3)
        X[:3, 3] = self.data.qpos[a : a + 3]
        return X

    def set_item_pose(self, item: int, p_W, quat_W=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Teleport an item (at rest) to a pose; used to feed and to park items."""
        a = self.item_qadr[item]
        self.data.qpos[a : a + 3] = p_W
        self.data.qpos[a + 3 : a + 7] = quat_W
        dof = self.model.jnt_dofadr[self.model.body_jntadr[self.item_body[item]]]
        self.data.qvel[dof : dof + 6] = 0.0

    def item_vertices_W(self, item: int) -> np.ndarray:
        """(N, 3) vertices of item `item`'s collision meshes in W, as of the last step: its true
        shape, for judging a trial's outcome (perception never reads it)."""
        m = self.model
        meshes = np.nonzero(
            (self.geom_item == item) & (m.geom_type == MESH) & (m.geom_contype != 0)
        )
        return np.vstack([mesh_vertices_W(m, self.data, g) for g in meshes[0]])

    def item_of_body(self, body: int | None) -> int:
        """The item whose body `body` is, −1 for none (or a body that is no item)."""
        hits = np.flatnonzero(self.item_body == body) if body is not None else ()
        return int(hits[0]) if len(hits) else -1

    def item_speed(self, item: int) -> float:
        dof = self.model.jnt_dofadr[self.model.body_jntadr[self.item_body[item]]]
        return float(np.linalg.norm(self.data.qvel[dof : dof + 3]))


def compile_scene(
    spec: mujoco.MjSpec, items: list[Item], bins: list[BinSite], cameras: list[str]
) -> Scene:
    model = spec.compile()
    data = mujoco.MjData(model)
    geom_item = np.full(model.ngeom, -1, dtype=np.int32)
    item_body = np.array([model.body(it.body).id for it in items], dtype=np.int32)
    for it, b in zip(items, item_body):
        geom_item[model.geom_bodyid == b] = it.id
    item_qadr = np.array(
        [model.jnt_qposadr[model.body_jntadr[b]] for b in item_body], dtype=np.int32
    )
    mujoco.mj_forward(model, data)
    return Scene(model, data, items, bins, cameras, geom_item, item_body, item_qadr)


AIR_DENSITY_KG_M3 = 1.204  # at 20 °C, sea level
AIR_VISCOSITY_PA_S = 1.81e-5


def new_world_spec(name: str, timestep: float = 0.002) -> mujoco.MjSpec:
    """An empty world with the solver options every station shares.

    Elliptic friction cones with impratio 10 are what the Robotiq 2F-85 model needs to hold items;
    `attach` keeps the parent's options, so they must be set here, on the world.
    """
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False
    spec.option.timestep = timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Air (MuJoCo's inertia-box fluid model): a tossed bag or cup flies short of the ballistic
    # landing point, which is what the toss's learned residual corrects.
    spec.option.density = AIR_DENSITY_KG_M3
    spec.option.viscosity = AIR_VISCOSITY_PA_S
    # Stiff contacts for everything the world itself adds (floors, bins, belts), matching the
    # items' own; attached robots keep their Menagerie defaults.
    spec.default.geom.solref = [0.005, 1.0]
    spec.default.geom.solimp = [0.95, 0.99, 0.001, 0.5, 2.0]
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.visual.quality.shadowsize = 2048
    return spec
