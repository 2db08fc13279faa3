"""DrakeSort's keyframed throw as the paper plans it: eq. 2 reproduces Table I's opt_dist and
opt_lift from a throw_start 0.1 m before the base at y = 0; eq. 3's speed lands on the target;
the snap and eq. 4 as written."""

import numpy as np
import pytest

from wastesort.toss.ballistics import direction, landing
from wastesort.toss.keyframes import OVERKILL, TABLE_I, TARGET_Z_M, V_MIN, plan_keyframes

P_START = np.array([0.1, 0.0, TARGET_Z_M])  # the base at the origin, as in the paper's frame


def test_table_i_holds_the_papers_twenty_targets_in_five_directions():
    assert len(TABLE_I) == 20
    assert {r.direction for r in TABLE_I} == {"left", "right", "forward", "left-forward",
                                              "right-forward"}  # fmt: skip
    assert sorted({np.hypot(r.x, r.y).round(2) for r in TABLE_I if r.direction == "forward"}) == [
        0.5, 1.0, 1.5, 2.0]  # fmt: skip


@pytest.mark.parametrize("row", TABLE_I, ids=lambda r: f"{r.direction}-{r.x}-{r.y}")
def test_eq_2_gives_table_is_swing_and_lift(row):
    k = plan_keyframes(P_START, (row.x, row.y, TARGET_Z_M))
    # Within 0.01 m: the paper's start sits about 2 cm to the right of y = 0 (its left and right
    # rows differ by that), ours on it.
    assert abs(k.d_throw_m - row.opt_dist) < 0.01 and abs(k.h_lift_m - row.opt_lift) < 0.01
    assert 0.25 <= k.d_throw_m <= 0.6 and np.isclose(k.h_lift_m, 0.7 * k.d_throw_m)
    assert np.degrees(k.theta) == pytest.approx(35.0, abs=0.1)


@pytest.mark.parametrize("row", TABLE_I[::3], ids=lambda r: f"{r.direction}-{r.x}-{r.y}")
def test_eq_3_speed_lands_on_the_target_and_the_snap_and_eq_4_follow(row):
    p_T = np.array([row.x, row.y, TARGET_Z_M])
    k = plan_keyframes(P_START, p_T)
    v = k.v_req * direction(k.theta, p_T[:2] - k.p_mid_W[:2])
    assert np.linalg.norm(landing(k.p_mid_W, v, TARGET_Z_M) - p_T) < 1e-6
    assert k.v_throw == pytest.approx(max(V_MIN, OVERKILL * k.v_req))
    assert k.t_swing_s == pytest.approx(k.d_throw_m / k.v_throw)
    raw = plan_keyframes(P_START, p_T, snap=False)
    assert raw.v_throw == pytest.approx(k.v_req) and raw.t_swing_s > k.t_swing_s


def test_a_target_straight_above_the_start_has_no_throw():
    assert plan_keyframes(P_START, P_START + [0, 0, 1.0]) is None
