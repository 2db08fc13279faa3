"""Items on a moving belt: the belt's speed from two looks, where each item will be, and when
the arm can meet it.

Speed (the conveyor paper): detect the items in two frames Δt ≥ 1 s apart; an item seen at p₀
and again at p₁ moved p₁ − p₀ = v Δt along the belt. The belt moves every item on it by the same
amount, so its move is the one most items agree on: of the forward moves the belt could have made
from one item to another, the one that the most items have a move within 3 cm of. Pairs are then
matched greedily by the smallest cross-belt offset among the moves that agree with it, and v is
the median of their along-belt moves over Δt. Matched by offset alone, an item can pair with
the next one on its line along the belt (seed 7025: two of four pairs, 0.32 m/s for 0.20).

Intercept: the arm needs T(p) seconds to reach a grasp at p; the item at p₀ (seen at t₀) is at
p(t) = p₀ + v (t − t₀) e_belt. The meeting time solves t = t_now + T(p(t)), found by fixed-point
iteration (T changes slowly with p, so it converges in a few steps).

The paper instead measured a fudge offset between where the item was seen and where the arm
should grasp, and fitted it against belt speed; `fit_offset` fits that curve (quadratic or cubic,
chosen by adjusted R²) so that both can be compared.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class BeltEstimate:
    speed: float  # m/s along the belt
    pairs: int  # items matched between the two looks
    dt: float
    matches: tuple[tuple[int, int], ...] = ()  # (index at the first look, at the second)


def estimate_belt_speed(
    p0_W: np.ndarray,
    p1_W: np.ndarray,
    dt: float,
    along_W=(1.0, 0.0, 0.0),
    max_speed: float = 2.0,
    max_cross_m: float = 0.03,
    agree_m: float = 0.03,
) -> BeltEstimate | None:
    """Belt speed from item centres seen at two times dt apart; None if no item matches."""
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    e = np.asarray(along_W, float)
    e /= np.linalg.norm(e)
    p0, p1 = np.atleast_2d(p0_W), np.atleast_2d(p1_W)
    if len(p0) == 0 or len(p1) == 0:
        return None
    d = p1[None, :, :] - p0[:, None, :]  # (i, j): from item i at t0 to item j at t1
    along = d @ e
    # Across the belt, in its plane: a centre's height changes with the side a camera sees.
    off = d - along[..., None] * e
    cross = np.linalg.norm(off[..., :2], axis=-1)
    ok = (along >= -0.01) & (along <= max_speed * dt) & (cross <= max_cross_m)
    if not ok.any():
        return None
    agree = ok[..., None] & (np.abs(along[..., None] - along[ok]) <= agree_m)  # (i, j, k)
    support = agree.any(axis=1).sum(axis=0)  # for each candidate move k, the items that agree
    move = along[ok][np.argmax(support)]
    pairs = greedy_pairs(np.where(ok & (np.abs(along - move) <= agree_m), cross, np.inf))
    moves = [along[i, j] for i, j in pairs]
    return BeltEstimate(float(np.median(moves)) / dt, len(moves), dt, tuple(pairs))


def greedy_pairs(cost: np.ndarray) -> list[tuple[int, int]]:
    """(row, column) pairs in order of increasing finite cost, each row and column used once."""
    pairs, rows, cols = [], set(), set()
    for flat in np.argsort(cost, axis=None):
        i, j = (int(k) for k in np.unravel_index(flat, cost.shape))
        if not np.isfinite(cost[i, j]):
            break
        if i not in rows and j not in cols:
            rows.add(i)
            cols.add(j)
            pairs.append((i, j))
    return pairs


@dataclass(frozen=True)
class Track:
    """An item as last seen: where, when, and what it is; with its own velocity where two looks
    measured one (a can rolling on the belt does not ride at the belt's speed)."""

    p_W: np.ndarray
    t_seen: float
    label: str | None = None
    v_W: np.ndarray | None = None

    def at(self, t: float, speed: float, along_W=(1.0, 0.0, 0.0)) -> np.ndarray:
        v = speed * np.asarray(along_W, float) if self.v_W is None else self.v_W
        return self.p_W + (t - self.t_seen) * v


TRACK_RADIUS_M = 0.06  # an item of a look this near where the previous look's will be is it


def with_velocities(
    prev: list[Track], now: list[Track], speed: float, along_W=(1.0, 0.0, 0.0),
    radius_m: float = TRACK_RADIUS_M,
) -> list[Track]:
    """The tracks of a new look, each given the velocity its own move since the previous look
    shows, where an item of that look, carried on at the belt's speed, lands within `radius_m`
    of it (greedy, nearest first; others keep none)."""
    now = list(now)
    if not prev or not now or now[0].t_seen - prev[0].t_seen < 0.3:
        return now
    dt = now[0].t_seen - prev[0].t_seen
    e = np.asarray(along_W, float)
    pred = np.array([tr.at(now[0].t_seen, speed, e) for tr in prev])
    cur = np.array([tr.p_W for tr in now])
    dist = np.linalg.norm(pred[:, None, :2] - cur[None, :, :2], axis=-1)
    for i, j in greedy_pairs(np.where(dist <= radius_m, dist, np.inf)):
        v = (cur[j] - prev[i].p_W) / dt
        v[2] = 0.0  # a centre's height changes with the side the camera sees
        now[j] = Track(now[j].p_W, now[j].t_seen, now[j].label, v)
    return now


class BeltSpeed:
    """The belt's speed as the robot estimates it, look after look.

    Items seen twice give samples of their along-belt speed; the estimate is the median of the
    recent ones. A sample more than `gate` off the estimate is left out: an item stuck against
    another moves at no belt speed, and a few of those would drag the median along. But items
    are matched with their previous look where the estimate says they will be, within
    TRACK_RADIUS_M: once the belt changes speed, the looks further apart than a second or two
    (the arm missing the items it was timed for) match none of them, and the estimate is never
    refined again. So each pair of looks is also measured as the run's first one is
    (`estimate_belt_speed`, the move most items agree on): where that explains more of the items
    seen in both, at least two, than the estimate does, and the two speeds' predictions lie
    apart by half the matching radius or more, the belt has changed, and the estimate starts
    again from it."""

    def __init__(self, gate: float = 0.3, gate_floor_m_s: float = 0.02, window: int = 30):
        self.speed = 0.0
        self.gate, self.gate_floor, self.window = gate, gate_floor_m_s, window
        self.samples: list[float] = []

    def within_gate(self, v: float) -> bool:
        return abs(v - self.speed) <= self.gate * self.speed + self.gate_floor

    def start(self, speed: float) -> None:
        self.speed, self.samples = float(speed), []

    def refine(self, prev: list[Track], now: list[Track], top_z: float = np.inf,
               along_W=(1.0, 0.0, 0.0)):  # fmt: skip
        """`now` with velocities from `prev` (`with_velocities`) and the estimate refined from
        the tracks lower than `top_z` (one in the hand moves at the arm's speed); also the two
        looks' own estimate where the belt changed speed between them (None if it did not)."""
        now = with_velocities(prev, now, self.speed, along_W)
        e = np.asarray(along_W, float) / np.linalg.norm(along_W)
        low_prev = [t for t in prev if t.p_W[2] < top_z]
        low_now = [t for t in now if t.p_W[2] < top_z]
        changed = None
        dt = now[0].t_seen - prev[0].t_seen if prev and now else 0.0
        if low_prev and low_now and dt >= 0.3:
            est = estimate_belt_speed(np.array([t.p_W for t in low_prev]),
                                      np.array([t.p_W for t in low_now]), dt, e)  # fmt: skip
            matched = sum(t.v_W is not None for t in low_now)
            if (est is not None and est.pairs >= 2 and est.pairs > matched
                    and abs(est.speed - self.speed) * dt >= TRACK_RADIUS_M / 2):  # fmt: skip
                self.start(est.speed)
                now = with_velocities(prev, [replace(t, v_W=None) for t in now], self.speed, e)
                changed = est
        self.samples += [float(t.v_W @ e) for t in now
                         if t.v_W is not None and t.p_W[2] < top_z
                         and self.within_gate(float(t.v_W @ e))]  # fmt: skip
        if len(self.samples) >= 3:
            self.speed = float(np.median(self.samples[-self.window:]))
        return now, changed


def intercept(
    track: Track,
    speed: float,
    t_now: float,
    time_to_reach: Callable[[np.ndarray], float | None],
    iterations: int = 8,
    tol_s: float = 1e-3,
) -> tuple[float, np.ndarray] | None:
    """When and where the arm meets the item: t = t_now + T(p(t)); None where T has no answer
    (the item is, or will by then be, out of reach)."""
    t = t_now
    for _ in range(iterations):
        T = time_to_reach(track.at(t, speed))
        if T is None:
            return None
        t_next = t_now + T
        if abs(t_next - t) < tol_s:
            t = t_next
            break
        t = t_next
    return t, track.at(t, speed)


@dataclass(frozen=True)
class OffsetFit:
    degree: int
    coefficients: tuple[float, ...]  # highest power first, as numpy.polyval takes them
    adjusted_r2: float

    def __call__(self, speed: float) -> float:
        return float(np.polyval(self.coefficients, speed))


def fit_offset(speeds: np.ndarray, offsets: np.ndarray, degrees=(2, 3)) -> OffsetFit:
    """The paper's grasp offset against belt speed: of the polynomial degrees tried, the one
    with the best adjusted R² (plain R² always favours the higher degree)."""
    x, y = np.asarray(speeds, float), np.asarray(offsets, float)
    best = None
    for k in degrees:
        if len(x) <= k + 1:
            continue
        c = np.polyfit(x, y, k)
        ss_res = float(((np.polyval(c, x) - y) ** 2).sum())
        ss_tot = float(((y - y.mean()) ** 2).sum()) or 1e-12
        adj = 1 - (ss_res / (len(x) - k - 1)) / (ss_tot / (len(x) - 1))
        if best is None or adj > best.adjusted_r2:
            best = OffsetFit(k, tuple(float(v) for v in c), adj)
    if best is None:
        raise ValueError(f"need more than {min(degrees) + 1} points to fit, got {len(x)}")
    return best
