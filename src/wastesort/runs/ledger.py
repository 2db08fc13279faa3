"""The run's accounting: every item the station brings (a *lot*: a feeder may recycle its pool,
so one body comes round many times), what the robot did with it, and where it came to rest.

It reads the simulator's ground truth (which body is which item, where it rests) and nothing
of it reaches the robot's decisions. How items arrive, leave and count as still in play is the
station's own part, a *flow* (`ConveyorFlow`, `PedestalFlow`); the rest is shared. Fates, final
for a lot:
- `sorted`: released by the arm and at rest in the bin of its true material;
- `wrong_bin`: at rest in another sorting bin (a wrong label, or a toss that went astray);
- `missed`: released and at rest in no sorting bin (floor, rim, back on the belt);
- `dropped`: lost from the pads between the grasp and the release, and off the belt;
- `passed`: carried off the belt's end into the catch bin, never released by the arm;
- `residual`: the same, for an item the station has no sorting bin for (glass, say): the end of
  the line is where it belongs;
- `off_belt`, `off_pedestal`: pushed or rolled off its support without a grasp (an arm that
  misses can knock an item off).
On the conveyor, lots at rest off the belt go back to the feeder's pool, so a long run does not
run dry.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

FATES = ("sorted", "wrong_bin", "missed", "dropped", "passed", "residual", "off_belt",
         "off_pedestal")  # fmt: skip
REST_SPEED = 0.03  # m/s: slower than this, an item has come to rest
WATCH_S = 0.05  # how often the run calls `Ledger.watch`, in simulated seconds
FLIGHT_MOST_S = 6.0  # an item released this long ago and still not at rest in a bin: missed


@dataclass
class Lot:
    lot: int
    item: int
    kind: str
    bin: str  # the bin its true material goes to
    t_fed: float
    seen: bool = False
    grasps: int = 0
    label: str | None = None  # the bin the robot's classifier chose
    target: str | None = None  # the bin site it was thrown or placed at
    t_release: float | None = None
    landed_in: str | None = None  # the sorting bin site it rests in
    p_rest_W: list[float] | None = None  # where a released item came to rest
    # In plan view, from the centre of its target's opening to where it first came down
    # through the rim's height (None if it never did).
    landing_error_m: float | None = None
    fate: str | None = None
    t_fate: float | None = None


class EventLog:
    """Every state change of the run, in order; each also appended to `path` as it happens, so
    what a run has done survives its interruption."""

    def __init__(self, path: Path | None = None):
        self.events: list[dict] = []
        self._file = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = path.open("w")

    def add(self, t: float, event: str, **fields) -> None:
        e = {"t": round(float(t), 3), "event": event} | fields
        self.events.append(e)
        if self._file:
            self._file.write(json.dumps(e) + "\n")
            self._file.flush()

    def close(self) -> None:
        if self._file:
            self._file.close()


class ConveyorFlow:
    """The conveyor's part of the books: the feeder's drops arrive, the catch bin's catches
    leave, an item is in play on the belt, and a lot with a fate goes back to the pool."""

    off_support = "off_belt"
    fallback_bin = None  # an item with no sorting bin rides to the end: its fate is `residual`

    def __init__(self, station):
        self.st = station
        self._fed = self._passed = 0
        self.belt_slow_s = 0.0  # sim time the belt ran below 80 % of its command: a jam

    def arrivals(self) -> list[tuple[float, int]]:
        new = self.st.fed[self._fed :]
        self._fed = len(self.st.fed)
        return new

    def departures(self) -> list[tuple[float, int]]:
        new = self.st.passed[self._passed :]
        self._passed = len(self.st.passed)
        return new

    def tick(self, d) -> None:
        if float(d.joint(self.st.belt.joint).qvel[0]) < 0.8 * self.st.layout.belt_speed:
            self.belt_slow_s += WATCH_S

    def fallen(self, p: np.ndarray) -> bool:
        return bool(p[2] < self.st.belt.top_z - 0.15)

    def past_the_end(self, p: np.ndarray) -> bool:
        return bool(p[0] > self.st.belt.length / 2)

    def in_play(self, p: np.ndarray) -> bool:
        belt = self.st.belt
        return bool(p[2] > belt.top_z - 0.02 and abs(p[1] - belt.y_center) < belt.width / 2)

    def recycle(self, item: int) -> None:
        self.st.park(item)


class PedestalFlow:
    """The pedestals' part: the items standing on the pedestals when the run starts arrive, and
    those the station's stream sets on emptied ones; none leaves by itself; an item is in play
    while it stands on a pedestal top, and a lot with a fate goes back to the pool."""

    off_support = "off_pedestal"
    belt_slow_s = 0.0
    fallback_bin = "residual"  # an item of a material with no bin here belongs in the collection

    def __init__(self, station):
        self.st = station
        t = float(station.scene.data.time)
        self._new = [(t, it.id) for it in station.scene.items
                     if self.in_play(station.scene.p_W(it.id))]  # fmt: skip
        self._fed = len(station.fed)

    def arrivals(self) -> list[tuple[float, int]]:
        new, self._new = self._new + self.st.fed[self._fed :], []
        self._fed = len(self.st.fed)
        return new

    def departures(self) -> list[tuple[float, int]]:
        return []

    def tick(self, d) -> None:
        pass

    def fallen(self, p: np.ndarray) -> bool:
        return bool(p[2] < self.st.pedestal_tops_W[0, 2] - 0.15)

    def past_the_end(self, p: np.ndarray) -> bool:
        return False

    def in_play(self, p: np.ndarray) -> bool:
        return self.st.on_pedestal(p) is not None

    def recycle(self, item: int) -> None:
        self.st.park(item)


class FloorFlow:
    """The floor's part in the books: every item on the floor at the start arrives then; an item
    is in play while it lies on the floor; none leaves by itself."""

    off_support = "off_floor"
    belt_slow_s = 0.0
    fallback_bin = None  # a material with no bin on the back stays a lot with no right bin

    def __init__(self, station):
        self.st = station
        t = float(station.scene.data.time)
        self._new = [(t, it.id) for it in station.scene.items]

    def arrivals(self):
        new, self._new = self._new, []
        return new

    def departures(self):
        return []

    def tick(self, d) -> None:
        pass

    def fallen(self, p) -> bool:
        return False

    def past_the_end(self, p) -> bool:
        return False

    def in_play(self, p) -> bool:
        return bool(p[2] < 0.2)

    def recycle(self, item: int) -> None:
        pass


class Ledger:
    def __init__(self, station, log: EventLog, flow=None):
        self.st, self.log = station, log
        self.flow = ConveyorFlow(station) if flow is None else flow
        self.lots: list[Lot] = []
        self.current: dict[int, Lot] = {}  # item id → its lot now in play
        self.loose: list[Lot] = []  # released or dropped, not yet at rest
        self._last_p: dict[int, np.ndarray] = {}  # lot → where it was at the last watch
        self._sweeps = 0
        catch = getattr(station, "catch_bin", None)
        self.sorting_bins = [b for b in station.scene.bins if b is not catch]
        self.hand = hand_bodies(station)
        self.bin_names = {b.bin.value for b in self.sorting_bins}
        self.sync()

    @property
    def belt_slow_s(self) -> float:
        return self.flow.belt_slow_s

    def sync(self) -> None:
        """Take in the station's arrivals and departures since the last call."""
        sc = self.st.scene
        for t, item in self.flow.arrivals():
            it = sc.items[item]
            belongs = it.bin.value
            if self.flow.fallback_bin is not None and belongs not in self.bin_names:
                belongs = self.flow.fallback_bin
            lot = Lot(len(self.lots), item, it.kind, belongs, t)
            self.lots.append(lot)
            self.current[item] = lot
        for t, item in self.flow.departures():
            lot = self.current.get(item)
            if lot is not None and lot.fate is None:
                self._final(lot, self._end_fate(lot), t)

    def _end_fate(self, lot: Lot) -> str:
        """The fate of a lot that reached the end of the line."""
        if lot.t_release is not None:
            return "missed"
        return "passed" if lot.bin in self.bin_names else "residual"

    def lot_of(self, item: int) -> Lot | None:
        lot = self.current.get(item)
        return lot if lot is not None and lot.fate is None else None

    def seen(self, item: int) -> None:
        lot = self.lot_of(item)
        if lot is not None and not lot.seen:
            lot.seen = True
            self.log.add(self.st.scene.data.time, "seen", lot=lot.lot, kind=lot.kind)

    def released(self, lot: Lot, target: str, label: str) -> None:
        lot.t_release, lot.target, lot.label = float(self.st.scene.data.time), target, label
        self.loose.append(lot)

    def dropped(self, lot: Lot) -> None:
        self.loose.append(lot)

    def watch(self) -> None:
        """Settle the fates of loose items that have come to rest (call every WATCH_S)."""
        sc, flow = self.st.scene, self.flow
        m, d = sc.model, sc.data
        self._sweeps += 1
        flow.tick(d)
        if self._sweeps % 20 == 0:  # once a second: the floor beside the support
            for lot in list(self.current.values()):
                if lot.fate is None and lot not in self.loose:
                    p = sc.p_W(lot.item)
                    if flow.fallen(p) and sc.item_speed(lot.item) < REST_SPEED:
                        self._final(
                            lot,
                            self._end_fate(lot) if flow.past_the_end(p) else flow.off_support,
                            d.time,
                        )
        for lot in list(self.loose):
            if lot.fate is not None:
                self.loose.remove(lot)
                continue
            p = sc.p_W(lot.item)
            resting = sc.item_speed(lot.item) < REST_SPEED
            site = next((b for b in self.sorting_bins if b.contains(m, d, p)), None)
            in_play = flow.in_play(p)
            if lot.t_release is not None and lot.landing_error_m is None:
                self._landing(lot, p)
            if lot.t_release is None:  # dropped: back in play if it fell on the support
                if in_play and resting:
                    self.loose.remove(lot)
                elif resting:
                    self._final(lot, "dropped", d.time)
                continue
            if site is not None and resting:
                lot.landed_in = site.name
                self._final(lot, "sorted" if site.bin.value == lot.bin else "wrong_bin", d.time)
            elif d.time - lot.t_release > FLIGHT_MOST_S or (
                resting and not in_play and not self._touches_hand(lot.item)
            ):
                # Still in the open hand, at rest with it, the item has not come down anywhere
                # yet: a cup wedged between the open fingers over a bin on the floor robot's back
                # was booked as missed there (seed 9317), before the hand moved off.
                self._final(lot, "missed", d.time)

    def _landing(self, lot: Lot, p: np.ndarray) -> None:
        """The lot's landing error once it comes down through its target's rim height (between
        two watches, taken on the line between them)."""
        site = next((b for b in self.sorting_bins if b.name == lot.target), None)
        prev = self._last_p.get(lot.lot)
        self._last_p[lot.lot] = p.copy()
        if site is None or prev is None:
            return
        d = self.st.scene.data
        body = self.st.scene.model.body(site.body).id
        p_B, rim_z = d.xpos[body], float(d.xpos[body][2] + site.size[2])
        if prev[2] >= rim_z > p[2]:
            at = prev + (prev[2] - rim_z) / (prev[2] - p[2]) * (p - prev)
            lot.landing_error_m = round(float(np.hypot(*(at - p_B)[:2])), 4)

    def _touches_hand(self, item: int) -> bool:
        sc = self.st.scene
        d, body = sc.data, int(sc.item_body[item])
        b1 = sc.model.geom_bodyid[d.contact.geom1]
        b2 = sc.model.geom_bodyid[d.contact.geom2]
        on = ((b1 == body) & np.isin(b2, self.hand)) | ((b2 == body) & np.isin(b1, self.hand))
        return bool(np.any(on))

    def landing_errors(self) -> list[float]:
        return [lot.landing_error_m for lot in self.lots if lot.landing_error_m is not None]

    def _final(self, lot: Lot, fate: str, t: float) -> None:
        lot.fate, lot.t_fate = fate, float(t)
        if lot.t_release is not None:
            lot.p_rest_W = [round(float(x), 4) for x in self.st.scene.p_W(lot.item)]
        self.log.add(t, fate, lot=lot.lot, kind=lot.kind, bin=lot.bin, target=lot.target,
                     landed_in=lot.landed_in)  # fmt: skip
        if lot in self.loose:
            self.loose.remove(lot)
        if fate not in ("passed", "residual"):  # back to the pool (the catch bin parks its own)
            self.flow.recycle(lot.item)
            self.current.pop(lot.item, None)

    def keep_up(self, progress=None) -> None:
        """Watch every WATCH_S of the station's stepping from now on, and tell `progress` the
        simulated seconds as they go."""

        def watch():
            self.watch()
            if progress:
                progress(WATCH_S)

        every_watch(self.st, watch)

    def wait_for_landings(self, most_s: float = 3.0) -> None:
        """Let what is in the air come down (at most `most_s`), then settle the books."""
        t_stop = self.st.scene.data.time
        while self.loose and self.st.scene.data.time < t_stop + most_s:
            self.st.run(0.1)
        self.sync()
        self.watch()

    def released_lots(self) -> list[Lot]:
        """Lots let go over a bin by the arm whose fate is settled."""
        return [lot for lot in self.lots if lot.t_release is not None and lot.fate]

    def landed_in_target(self) -> int:
        """Released lots at rest in the bin they were thrown or placed at."""
        return sum(lot.landed_in is not None and lot.landed_in == lot.target
                   for lot in self.released_lots())  # fmt: skip

    def settled(self) -> int:
        """Lots whose fate is final."""
        return sum(lot.fate is not None for lot in self.lots)

    def counts(self) -> dict[str, int]:
        return {f: sum(lot.fate == f for lot in self.lots) for f in FATES}

    def purity_by_bin(self) -> dict[str, float | None]:
        out = {}
        for b in self.sorting_bins:
            inside = [lot for lot in self.lots if lot.landed_in == b.name]
            right = sum(lot.bin == b.bin.value for lot in inside)
            out[b.name] = round(right / len(inside), 4) if inside else None
        return out

    def rows(self) -> list[dict]:
        return [asdict(lot) for lot in self.lots]


def every_watch(station, call) -> None:
    """`call()` every WATCH_S of the station's stepping from now on."""
    steps, every = 0, round(WATCH_S / station.scene.model.opt.timestep)

    def watcher():
        nonlocal steps
        steps += 1
        if steps % every == 0:
            call()

    station.watchers.append(watcher)


def lot_number(lot: Lot | None) -> int | None:
    """A lot's number for the event log; None for what the books cannot name."""
    return None if lot is None else lot.lot


def rate_per_hour(count: int, sim_seconds: float) -> float:
    return round(3600.0 * count / sim_seconds, 1) if sim_seconds > 0 else 0.0


def fraction(k: int, n: int) -> float | None:
    return round(k / n, 4) if n else None


def median(values, digits: int = 4) -> float | None:
    """The median, rounded; None of nothing."""
    return round(float(np.median(values)), digits) if len(values) else None


def hand_bodies(station) -> np.ndarray:
    """The ids of the arm's wrist body and of what hangs from it (the gripper), in the
    station's model: an item touching one is in the hand or on it."""
    m = station.scene.model
    unit = station.drive.unit
    wrist = int(m.jnt_bodyid[m.joint(unit.joints[-1]).id])
    out = {wrist}
    for b in range(wrist + 1, m.nbody):  # MuJoCo numbers a body's subtree after it
        if int(m.body_parentid[b]) in out:
            out.add(b)
    return np.array(sorted(out))
