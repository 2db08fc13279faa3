"""The space one camera cannot see behind a cloud, and hands with an open pad in it."""

import numpy as np

from wastesort.grasp.candidate import GraspConstraints, grasp_frame
from wastesort.grasp.gpd import plan_gpd
from wastesort.grasp.hand import robotiq_2f85
from wastesort.grasp.hidden import clear_first, hidden_behind, pad_in_hidden
from wastesort.sense.cloud import Plane

FLOOR = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
EYE = np.array([0.0, 0.0, 1.0])  # a camera 1 m above the floor, looking down


def _seen_from(points: np.ndarray, eye: np.ndarray = EYE) -> np.ndarray:
    """The points of a convex shape that a camera at `eye` sees: those facing it."""
    c = points.mean(0)
    return points[np.einsum("ij,ij->i", points - c, eye - points) > 0]


def _sphere(radius: float, n: int = 6000, seed: int = 0) -> np.ndarray:
    u = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * u / np.linalg.norm(u, axis=1, keepdims=True) + [0, 0, radius]


def _lying_can(radius: float = 0.033, length: float = 0.12, n: int = 4000) -> np.ndarray:
    a = np.random.default_rng(0).uniform(0, 2 * np.pi, n)
    x = np.random.default_rng(1).uniform(-length / 2, length / 2, n)
    return np.c_[x, radius * np.cos(a), radius + radius * np.sin(a)]


def test_hidden_space_lies_behind_the_cloud_and_above_the_floor():
    ball = _seen_from(_sphere(0.05))
    h = hidden_behind(ball, EYE, FLOOR)
    assert len(h) > len(ball) and FLOOR.height(h).min() > 0
    assert h[:, 2].min() < ball[:, 2].min()  # it goes on below what is seen
    # Each hidden point is on a seen point's ray, further from the camera.
    d_seen = np.linalg.norm(ball - EYE, axis=1).min()
    assert np.linalg.norm(h - EYE, axis=1).min() > d_seen


def _box(size=(0.06, 0.12, 0.05), n=6000, seed=0) -> np.ndarray:
    """Points on the surface of a box standing on the floor."""
    p = np.random.default_rng(seed).uniform(-0.5, 0.5, (n, 3))
    axis = np.arange(n) % 3
    p[np.arange(n), axis] = np.sign(p[np.arange(n), axis]) * 0.5
    return p * size + [0, 0, size[2] / 2]


def test_a_pad_beside_the_far_side_of_a_box_is_in_hidden_space():
    """A hand closing across a 6 cm box, its pads 3 cm down its sides: seen from straight above
    both sides are in view; seen from a camera off to one side, the far side is not, and the
    pad beside it is in the space hidden behind the box's top."""
    hand = robotiq_2f85()
    X_WG = grasp_frame(np.array([0, 0, 0.02 + hand.reach_open]), [0, 0, -1], [1, 0, 0])
    for eye, hidden in ((EYE, False), (np.array([0.4, 0.0, 0.8]), True)):
        seen = _seen_from(_box(), eye)
        assert pad_in_hidden(X_WG, hidden_behind(seen, eye, FLOOR), hand) == hidden


def test_hands_with_a_pad_in_hidden_space_go_after_the_clear_ones():
    hand = robotiq_2f85()
    can = _seen_from(_lying_can())
    hidden = hidden_behind(can, EYE, FLOOR)
    across = grasp_frame(np.array([0, 0, 0.03 + hand.reach_open]), [0, 0, -1], [0, 1, 0])
    along = grasp_frame(np.array([0.05, 0, 0.06 + hand.reach_open]), [0, 0, -1], [1, 0, 0])
    assert pad_in_hidden(along, hidden, hand)  # a pad over the can's far end
    X = [along, across, along]
    assert clear_first(np.array([0, 1, 2]), X, hidden, hand, keep=2, look=3) == [1, 0]
    assert clear_first(np.array([0, 1, 2]), X, hidden, hand, keep=2, look=1) == [0]


def test_gpd_told_its_viewpoint_ranks_a_clear_hand_first():
    """A box seen by a camera off to its side: GPD's best-scored hand has a pad in the space
    hidden behind it; told where the camera stands, GPD puts a clear hand first."""
    hand, eye = robotiq_2f85(), np.array([0.4, 0.0, 0.8])
    seen = _seen_from(_box(), eye)
    hidden = hidden_behind(seen, eye, FLOOR)
    blind = plan_gpd(seen, hand, GraspConstraints(support=FLOOR))
    told = plan_gpd(seen, hand, GraspConstraints(support=FLOOR, viewpoint_W=eye))
    assert pad_in_hidden(blind.best.X_WG, hidden, hand)
    assert not pad_in_hidden(told.best.X_WG, hidden, hand)


def test_a_lying_cartons_sides_drawn_down_give_a_top_grasp_that_straddles_it():
    """A carton 7 cm across lying on the floor, seen from the robot's head camera, ahead and
    above (its top and the side facing the camera): with its sides drawn down to the floor,
    the grasp closing nearest its mid-height straddles it, both pads clear of it, below its
    top; as seen, every hand closes within 1.5 cm of its top, on nothing (seed 9309)."""
    from dataclasses import replace

    from wastesort.grasp.hand import panda_hand
    from wastesort.grasp.hidden import with_sides
    from wastesort.runs.floor import mid_height_first

    size = np.array([0.133, 0.07, 0.07])
    eye = np.array([0.0, -0.9, 1.15])
    seen = _seen_from(_box(tuple(size), n=20000), eye)
    drawn = with_sides(seen, FLOOR)
    assert len(drawn) > len(seen) and FLOOR.height(drawn).min() < 0.01
    # Drawn straight down: nothing drawn outside the seen outline.
    assert np.all(np.abs(drawn[:, :2]).max(0) <= np.abs(seen[:, :2]).max(0) + 1e-9)
    hand, c = panda_hand(), GraspConstraints(support=FLOOR, viewpoint_W=eye, max_grasps=100)
    as_seen = plan_gpd(seen, hand, c, rng=np.random.default_rng(0))
    assert min(FLOOR.height(g.position[None])[0] for g in as_seen.grasps) > 0.055
    drop = plan_gpd(seen, hand, replace(c, sides_drop=True), rng=np.random.default_rng(0))
    first = mid_height_first(drop.grasps, seen, FLOOR)[0]
    assert FLOOR.height(first.position[None])[0] < 0.045
    x = np.abs(first.closing @ (np.eye(3) * size / 2))  # the carton's half extent across
    assert x.sum() < hand.max_stroke / 2  # both pads outside it
