"""The books' watch on a mobile base: how often its chassis runs into things."""

from __future__ import annotations

import numpy as np

REARM_S = 0.5  # a thing touched again after this long without touching is a new collision

class Collisions:
    """Counts the base's chassis running into a wall, an obstacle or an item on the floor (each
    new touch once), but the item it is picking: the books' watch, never the robot's."""

    def __init__(self, st, on_touch=None):
        m = st.scene.model
        self.m, self.d, self.sc = m, st.scene.data, st.scene
        self.chassis = m.geom("base/chassis").id
        self.statics = {g for g in range(m.ngeom) if m.geom_bodyid[g] == 0 and m.geom_type[g] != 0}
        self.items = set(int(b) for b in st.scene.item_body)
        self.low_z = st.layout.base_height - 0.05  # an item this low is on the floor, not on top
        self.last_touch: dict[int, float] = {}
        self.count = 0
        self.allowed: set[int] = set()
        self.on_touch = on_touch  # told the name of each new thing touched

    def __call__(self) -> None:
        now = set()
        for i in range(self.d.ncon):
            g1, g2 = self.d.contact[i].geom
            if self.chassis not in (g1, g2):
                continue
            other = g2 if g1 == self.chassis else g1
            body = int(self.m.geom_bodyid[other])
            if other in self.statics or (
                body in self.items and body not in self.allowed
                and self.d.xpos[body][2] < self.low_z
            ):  # fmt: skip
                now.add(body if body else -other)
        t = float(self.d.time)
        # A touch counts once: contacts flicker as the chassis rubs along a thing.
        new = {b for b in now if t - self.last_touch.get(b, -np.inf) > REARM_S}
        for b in now:
            self.last_touch[b] = t
        self.count += len(new)
        if new and self.on_touch is not None:
            for b in sorted(new):
                self.on_touch(self.m.body(b).name if b > 0 else self.m.geom(-b).name)
