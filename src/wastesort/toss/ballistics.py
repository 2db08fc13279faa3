"""Point-mass ballistics for tossing: from a release state to the landing point, and back.

A released item flies (no drag) as

    p(t) = p_R + v_R t − ½ g t² e_z.

Inverse: to land on a target T from a release point R with the velocity at elevation θ above
the horizontal, pointing at T in plan view, over a horizontal distance d while dropping
h = z_R − z_T,

    d = v cos θ · t,    −h = v sin θ · t − ½ g t²   ⇒   v² = g d² / (2 cos²θ (d tan θ + h)),

which has a solution only when d tan θ + h > 0 (the line of release points above the target).
Release noise (speed, elevation, heading, each Gaussian) spreads the landing point; the chance
of landing inside a bin's opening is estimated on one fixed set of random draws, the same for
every θ, so θ can be chosen by maximising it (the conveyor paper found θ* ≈ 47°).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

G = 9.81


@dataclass(frozen=True)
class ReleaseNoise:
    """One standard deviation of each release error. The defaults are what 127 simulated throws
    showed (robust σ of the item's velocity as it left the pads against the plan; `wastesort
    bench toss`, models/README.md), so θ is chosen against the simulator's own scatter."""

    speed_frac: float = 0.023  # of the release speed
    elevation_deg: float = 1.1
    heading_deg: float = 1.1
    timing_s: float = 0.003  # when the item leaves the pads


def direction(theta: float, heading_xy: np.ndarray) -> np.ndarray:
    """Unit vector at elevation θ (rad) above the horizontal, heading along heading_xy."""
    h = np.asarray(heading_xy, float)[:2]
    h = h / np.linalg.norm(h)
    return np.array([h[0] * np.cos(theta), h[1] * np.cos(theta), np.sin(theta)])


def release_speed(p_R: np.ndarray, p_T: np.ndarray, theta: float, g: float = G) -> float | None:
    """Speed at elevation θ that carries an item from p_R to p_T; None if no throw at θ can."""
    d = float(np.hypot(*(np.asarray(p_T) - p_R)[:2]))
    h = float(p_R[2] - p_T[2])
    denom = 2.0 * np.cos(theta) ** 2 * (d * np.tan(theta) + h)
    if d <= 0 or denom <= 0:
        return None
    return float(np.sqrt(g * d * d / denom))


def release_velocity(p_R: np.ndarray, p_T: np.ndarray, theta: float) -> np.ndarray | None:
    v = release_speed(p_R, p_T, theta)
    return None if v is None else v * direction(theta, np.asarray(p_T) - p_R)


def landing(p_R: np.ndarray, v_R: np.ndarray, z_land: float, g: float = G) -> np.ndarray:
    """Where flights from p_R with velocities v_R (each …, 3) come down through the height
    z_land (on the way down); NaN where they never reach it."""
    p, v = np.asarray(p_R, float), np.asarray(v_R, float)
    disc = v[..., 2] ** 2 + 2 * g * (p[..., 2] - z_land)
    t = (v[..., 2] + np.sqrt(np.where(disc >= 0, disc, np.nan))) / g
    return p + v * t[..., None] - 0.5 * g * (t**2)[..., None] * np.array([0, 0, 1.0])


def perturbed_releases(
    p_R: np.ndarray, v_R: np.ndarray, noise: ReleaseNoise, samples: int = 4000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Release points and velocities with the errors drawn from a fixed seed: every θ and target
    is judged on the same draws, so comparisons between them carry no sampling noise. A timing
    error moves the release along the velocity."""
    z = np.random.default_rng(seed).standard_normal((samples, 4))
    speed = float(np.linalg.norm(v_R))
    theta = float(np.arcsin(v_R[2] / speed))
    heading = float(np.arctan2(v_R[1], v_R[0]))
    s = speed * (1 + noise.speed_frac * z[:, 0])
    e = theta + np.radians(noise.elevation_deg) * z[:, 1]
    h = heading + np.radians(noise.heading_deg) * z[:, 2]
    v = np.stack([s * np.cos(e) * np.cos(h), s * np.cos(e) * np.sin(h), s * np.sin(e)], -1)
    p = np.asarray(p_R, float) + np.outer(noise.timing_s * z[:, 3], v_R)
    return p, v


def in_opening(p_W: np.ndarray, p_BW: np.ndarray, yaw: float, half: tuple[float, float]):
    """Which points (…, 3) lie inside a rectangle of half-sizes `half` centred on p_BW and
    turned by yaw about z (a bin's opening, in plan view)."""
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = p_W[..., 0] - p_BW[0], p_W[..., 1] - p_BW[1]
    return (np.abs(c * dx + s * dy) <= half[0]) & (np.abs(-s * dx + c * dy) <= half[1])


def hit_probability(
    p_R: np.ndarray,
    v_R: np.ndarray,
    p_T: np.ndarray,
    yaw: float,
    half_opening: tuple[float, float],
    noise: ReleaseNoise = ReleaseNoise(),
) -> float:
    """Chance that a release with Gaussian errors comes down through the opening of half-sizes
    `half_opening`, centred on p_T and turned by yaw, at p_T's height."""
    p, v = perturbed_releases(np.asarray(p_R, float), np.asarray(v_R, float), noise)
    land = landing(p, v, float(p_T[2]))
    return float(in_opening(land, p_T, yaw, half_opening).mean())
