"""Checks every run's settings share: a choice among known values, and how long a run lasts."""

from __future__ import annotations

from wastesort.errors import ConfigError


def check_choices(choices) -> None:
    """Each (field, value, known values): the value is one of them, or a ConfigError naming the
    field and what it may be."""
    for name, value, known in choices:
        if value not in known:
            raise ConfigError(name, f"unknown {value!r}; known: {', '.join(known)}")


# A run or an episode lasts at most a week of simulated time.
MOST_MINUTES = 7 * 24 * 60
# The most each gripper holds with: the Robotiq 2F-85's datasheet grip force (20–235 N) and the
# Franka Hand's continuous force (70 N).
MOST_GRIP_N = {"2f85": 235.0, "franka_hand": 70.0}


def check_grip(field: str, newtons: float, gripper: str) -> None:
    most = MOST_GRIP_N[gripper]
    if not 0 < newtons <= most:
        raise ConfigError(field, f"must be in (0, {most:g}] N for the {gripper}, got {newtons}")


def check_length(minutes: float, items: int | None) -> None:
    """A run lasts some simulated minutes, or until some items have a fate."""
    if not 0 < minutes <= MOST_MINUTES:
        raise ConfigError("minutes", f"must be in (0, {MOST_MINUTES}], got {minutes}")
    if items is not None and items < 1:
        raise ConfigError("items", f"must be >= 1, got {items}")
