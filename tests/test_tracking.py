import numpy as np
import pytest

from wastesort.perceive.tracking import (
    BeltSpeed,
    Track,
    estimate_belt_speed,
    fit_offset,
    intercept,
    with_velocities,
)


def test_belt_speed_from_two_looks_shrugs_off_a_stranger():
    rng = np.random.default_rng(0)
    p0 = np.c_[rng.uniform(-1.0, 0.0, 6), rng.uniform(0.2, 0.7, 6), np.full(6, 0.8)]
    p1 = p0 + [0.2 * 1.5, 0.0, 0.0] + rng.normal(0, 0.003, (6, 3))  # 1.5 s at 0.2 m/s
    p1 = np.vstack([p1, [[0.5, 0.45, 0.8]]])  # fed onto the belt in between: no partner
    est = estimate_belt_speed(p0, p1[::-1], 1.5)
    assert est.pairs == 6 and est.speed == pytest.approx(0.2, abs=0.005)
    assert estimate_belt_speed(p0, np.zeros((0, 3)), 1.5) is None
    assert estimate_belt_speed(p0, p0 + [0, 0.5, 0], 1.0) is None  # moved across: not the belt
    with pytest.raises(ValueError, match="dt"):
        estimate_belt_speed(p0, p1, 0.0)


def test_belt_speed_is_the_move_most_items_agree_on():
    """Seed 7025's first two looks, 1 s apart (the shipped detector's centres, in W): items on a
    line along the belt, one just fed and still falling. Matched by the smallest cross-belt
    offset alone, two of the four pairs joined an item with the next one on its line, and the
    median said 0.32 m/s for the belt's 0.20; a run on that never held an item."""
    p0 = np.array([[0.286, 0.454, 0.79], [-0.555, 0.315, 0.81], [0.059, 0.283, 0.797],
                   [-0.369, 0.304, 0.788]])  # fmt: skip
    p1 = np.array([[-0.591, 0.328, 0.784], [0.485, 0.454, 0.79], [0.257, 0.282, 0.78],
                   [-0.117, 0.31, 0.979], [0.073, 0.309, 0.775],
                   [-0.363, 0.328, 0.815]])  # fmt: skip
    est = estimate_belt_speed(p0, p1, 1.0)
    assert est.speed == pytest.approx(0.2, abs=0.005), est
    assert est.pairs == 3


def test_intercept_meets_the_item_where_it_will_be():
    track = Track(np.array([-0.6, 0.45, 0.8]), t_seen=10.0)
    reach = lambda p: 0.5 + 0.8 * np.linalg.norm(p[:2] - [0.0, 0.45])  # noqa: E731
    t, p = intercept(track, 0.2, 10.5, reach)
    assert t == pytest.approx(10.5 + reach(p), abs=2e-3)  # the arm arrives as the item does
    assert np.allclose(p, track.at(t, 0.2))
    assert intercept(track, 0.2, 10.5, lambda p: None) is None


def test_offset_fit_chooses_the_degree_by_adjusted_r2():
    v = np.linspace(0.05, 0.4, 12)
    quad = 0.02 + 0.3 * v + 0.5 * v**2 + np.random.default_rng(1).normal(0, 0.002, len(v))
    assert fit_offset(v, quad).degree == 2
    cubic = 0.02 + 0.1 * v - 2.0 * v**2 + 8.0 * v**3
    fit = fit_offset(v, cubic)
    assert fit.degree == 3 and fit(0.3) == pytest.approx(0.02 + 0.03 - 0.18 + 0.216)
    with pytest.raises(ValueError):
        fit_offset(v[:3], quad[:3])


def test_tracks_take_their_own_velocity_from_the_previous_look():
    v = np.array([0.2, 0.0, 0.0])
    p0 = np.array([[-0.5, 0.4, 0.8], [-0.2, 0.55, 0.8]])
    rolling = np.array([0.16, 0.01, 0.0])  # a can that rolls back against the belt
    p1 = np.array([p0[0] + v, p0[1] + rolling, [-1.2, 0.3, 0.8]])  # the third is new
    now = with_velocities([Track(p, 0.0) for p in p0], [Track(p, 1.0) for p in p1], 0.2)
    assert np.allclose(now[0].v_W, v)
    assert np.allclose(now[1].v_W, rolling)
    assert now[2].v_W is None  # no earlier sighting: it rides at the belt's speed


def _looks(speeds, rng, n=6, dt=1.5, stuck=False):
    """Tracks of `n` items riding a belt at each speed in turn, looked at every `dt` s; with
    `stuck`, one more that never moves (held against a guide)."""
    p = np.c_[rng.uniform(-1.0, 0.0, n), rng.uniform(0.2, 0.7, n), np.full(n, 0.8)]
    looks = []
    for k, v in enumerate(speeds):
        p = p + [v * dt, 0.0, 0.0]
        seen = p + rng.normal(0, 0.003, p.shape)
        tracks = [Track(q, k * dt) for q in seen]
        if stuck:
            tracks.append(Track(np.array([0.3, 0.1, 0.8]), k * dt))
        looks.append(tracks)
    return looks


@pytest.mark.parametrize("new_speed, dt", [(0.29, 1.5), (0.27, 3.0)])
def test_belt_speed_follows_a_jump_at_the_next_look(new_speed, dt):
    """A jump of 45 %, beyond the samples' 30 % gate; one of 35 %, within it, but with looks 3 s
    apart, where no item is where the old speed puts it (seed 7000's jump to 0.278 m/s)."""
    rng = np.random.default_rng(1)
    belt = BeltSpeed()
    belt.start(0.2)
    speeds = [0.2] * 4 + [new_speed] * 4
    looks = _looks(speeds, rng, dt=dt)
    changes = []
    for prev, now in zip(looks, looks[1:]):
        _, changed = belt.refine(prev, now)
        changes.append(changed is not None)
    assert belt.speed == pytest.approx(new_speed, abs=0.005)
    assert changes == [False, False, False, True, False, False, False]


def test_belt_speed_is_not_dragged_off_by_an_item_that_does_not_ride():
    rng = np.random.default_rng(2)
    belt = BeltSpeed()
    belt.start(0.2)
    looks = _looks([0.2] * 8, rng, n=3, stuck=True)
    for prev, now in zip(looks, looks[1:]):
        _, changed = belt.refine(prev, now)
        assert changed is None
    assert belt.speed == pytest.approx(0.2, abs=0.005)
    # Nor is an item in the hand, above the belt, taken for one on it.
    held = [Track(np.array([0.0, 0.4, 1.2]), 0.0)], [Track(np.array([1.0, 0.4, 1.2]), 1.0)]
    _, changed = belt.refine(*held, top_z=1.0)
    assert changed is None and belt.speed == pytest.approx(0.2, abs=0.005)
