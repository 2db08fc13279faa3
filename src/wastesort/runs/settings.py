"""Checks every run's settings share: a choice among known values, and how long a run lasts."""

from __future__ import annotations

from wastesort.errors import ConfigError


def check_choices(choices) -> None:
    """Each (field, value, known values): the value is one of them, or a ConfigError naming the
    field and what it may be."""
    for name, value, known in choices:
        if value not in known:
            raise ConfigError(name, f"unknown {value!r}; known: {', '.join(known)}")


def check_length(minutes: float, items: int | None) -> None:
    """A run lasts some simulated minutes, or until some items have a fate."""
    if not minutes > 0:
        raise ConfigError("minutes", f"must be > 0, got {minutes}")
    if items is not None and items < 1:
        raise ConfigError("items", f"must be >= 1, got {items}")
