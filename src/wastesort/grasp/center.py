"""2D picking (the conveyor paper): grasp the object's centre from above, fingers across its
narrow side.

The object's points, projected onto the support plane, give its minimum-area rectangle (what the
conveyor paper takes from the mask): the centre is the grasp point, the short side the closing
direction and width. Height comes from the plane-filtered points: the pads are centred on the
object's mid-height where they can, so they close across its widest part; but never so low that
the object's top reaches the hand behind the pads (the 2F-85's linkage leaves 1.6 mm there), and
never into the support.
"""

from __future__ import annotations

import numpy as np

from wastesort.sense.cloud import Plane

from .candidate import (
    Grasp,
    GraspConstraints,
    GraspPlan,
    clean_cloud,
    deviation_deg,
    footprint,
    grasp_frame,
    hand_collides,
    no_grasp,
)
from .hand import HandGeometry


def plan_center(
    p_W: np.ndarray,
    hand: HandGeometry,
    constraints: GraspConstraints = GraspConstraints(),
    sample_points: np.ndarray | None = None,
) -> GraspPlan:
    p_W, why = clean_cloud(p_W)
    if why:
        return no_grasp(why)
    support = constraints.support or Plane(np.array([0, 0, 1.0]), float(p_W[:, 2].min()))
    B = support.basis()
    (cx, cy), sides = footprint(p_W, support)
    top = float((p_W @ B[:, 2]).max() - support.d)  # the whole height: the top must clear the hand
    pad_mid = max(
        top / 2,
        top - hand.finger_depth / 2 - hand.palm_room + 0.001,  # a mm clear of the linkage
        constraints.clearance_m + hand.finger_depth / 2,
    )
    approach = -B[:, 2]
    if deviation_deg(approach, constraints) > constraints.max_deviation_deg:
        return no_grasp("the support's normal is outside the approach constraint")
    grasps, fits = [], hand.max_stroke - 0.005
    for rank, (width, ax) in enumerate(sides):
        if width > fits:
            continue
        tcp_h = pad_mid - hand.finger_depth / 2 + hand.pad_reach(width)
        p = B @ np.r_[cx, cy, support.d + tcp_h]
        closing = B[:, :2] @ ax
        X = grasp_frame(p, approach, closing)
        if hand_collides(X, float(width), p_W, hand, constraints):
            continue  # a neighbour stands where a pad would go
        grasps.append(Grasp(X, float(width), 1.0 / (1 + rank), "center"))
    if not grasps:
        if sides[0][0] > fits:
            return no_grasp(f"object wider than the stroke ({sides[0][0]:.3f} > {fits:.3f} m)", 2)
        return no_grasp("a neighbour stands where the pads would go", 2)
    return GraspPlan(grasps, None, 2)
