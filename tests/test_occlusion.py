"""An object's view is flagged as part-hidden where nearer things or the image edge border it."""

import numpy as np

from wastesort.perceive.occlusion import occluded_fraction


def _scene():
    depth = np.full((120, 160), 1.0, np.float32)  # the belt, 1 m from the camera
    mask = np.zeros((120, 160), bool)
    mask[40:80, 50:110] = True
    depth[mask] = 0.95  # an item 5 cm tall
    return depth, mask


def test_an_item_in_full_view_is_not_hidden():
    depth, mask = _scene()
    assert occluded_fraction(depth, mask) == 0.0


def test_a_rounded_item_falling_away_at_its_outline_is_not_hidden_by_itself():
    depth, mask = _scene()
    rows, cols = np.nonzero(mask)
    # A cylinder's top: 4 cm nearer along its axis than at its flanks.
    depth[rows, cols] = 0.99 - 0.04 * np.cos((rows - 60) / 20 * np.pi / 2)
    assert occluded_fraction(depth, mask) == 0.0


def test_something_nearer_over_one_end_hides_that_share_of_the_outline():
    depth, mask = _scene()
    depth[30:90, 95:130] = 0.6  # the arm passing over the item's right end
    mask_visible = mask & (depth > 0.9)
    f = occluded_fraction(depth, mask_visible)
    # the cut edge is 40 px of an outline of about 2·(40 + 45) px
    assert 0.15 < f < 0.35


def test_an_item_cut_off_by_the_image_edge_is_part_hidden():
    depth, mask = _scene()
    cut = np.zeros_like(mask)
    cut[40:80, 0:30] = True
    depth[cut] = 0.95
    assert occluded_fraction(depth, cut) > 0.2
    assert occluded_fraction(depth, np.zeros_like(mask)) == 1.0


def test_invalid_depth_beside_an_item_hides_nothing():
    depth, mask = _scene()
    depth[30:90, 110:115] = np.nan
    depth[20:40, 50:110] = 0.0
    assert occluded_fraction(depth, mask) == 0.0
