"""Make the stations' Menagerie robots available before anything runs: `wastesort fetch-robots`.

`make run` and `make test` call it as an install step. With `MENAGERIE_ROOT` set (an offline
Menagerie copy) it only checks that the copy holds every robot and fetches nothing. Without it,
the robots missing from `mujoco-menagerie`'s cache are fetched once; cached ones are skipped, so
every later call is a look-up. Run time never downloads (`robots.load_spec` refuses instead).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco_menagerie

from wastesort.errors import RobotModelMissing
from wastesort.world.robots import IIWA14, PANDA, ROBOTIQ_2F85, UR5E

STATION_ROBOTS: tuple[str, ...] = tuple(name for name, _ in (UR5E, IIWA14, PANDA, ROBOTIQ_2F85))


@dataclass(frozen=True)
class RobotsReady:
    """Where the robots come from and what this call had to fetch."""

    source: str  # "MENAGERIE_ROOT" (an offline copy) or "cache" (mujoco-menagerie's own)
    where: Path
    fetched: tuple[str, ...]
    already_there: tuple[str, ...]


def ensure_robots(names: tuple[str, ...] = STATION_ROBOTS, progress=None) -> RobotsReady:
    """Every robot in `names` resolvable offline afterwards, or `RobotModelMissing` naming the
    first one that is not (one line: what failed and how to get it)."""
    cache = mujoco_menagerie.Cache()
    if cache.root is not None:
        missing = [n for n in names if not (cache.root / n).is_dir()]
        if missing:
            raise RobotModelMissing(
                f"MENAGERIE_ROOT={cache.root} has no {missing[0]}/: point it at a Menagerie copy "
                f"holding {', '.join(names)}, or unset it to fetch them into the package's cache"
            )
        return RobotsReady("MENAGERIE_ROOT", cache.root, (), names)
    robots = [mujoco_menagerie.get(n) for n in names]
    to_fetch = tuple(r.name for r in robots if not cache.is_cached(r))
    if progress is not None and to_fetch:
        progress(to_fetch, cache.dir)
    for name in to_fetch:
        try:
            mujoco_menagerie.prefetch([name], cache)
        except (mujoco_menagerie.MenagerieError, OSError) as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            host = cache.base_url.split("/")[2]
            raise RobotModelMissing(
                f"could not fetch robot model {name!r} into {cache.dir} ({first}): connect once "
                f"to {host}, or set MENAGERIE_ROOT to an offline Menagerie copy"
            ) from None
    already = tuple(n for n in names if n not in to_fetch)
    return RobotsReady("cache", cache.dir, to_fetch, already)


def describe(ready: RobotsReady) -> str:
    """One line for a person: where the robots are and what was fetched."""
    n = len(ready.already_there)
    if ready.source == "MENAGERIE_ROOT":
        return f"robot models: {n} in MENAGERIE_ROOT={ready.where}, none fetched"
    if ready.fetched:
        return f"robot models: fetched {', '.join(ready.fetched)} into {ready.where}"
    return f"robot models: {n} already in the cache {ready.where}, none fetched"

