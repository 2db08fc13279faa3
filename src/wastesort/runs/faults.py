"""Faults injected into a run (`wastesort run … --fault NAME=RATE`), each seeded on its own, each
injection an event, and counted in the summary under `faults` beside what the station did.

Where each enters: the sensing faults between the cameras and perception (a frame lost or
black, depth holes, depth noise), the perception faults between the masks or the classifier and
fusion (a detection lost, a label swapped), the VLM faults between the client and its endpoint
(a share of requests sent to a local server on 127.0.0.1 that stalls or answers nonsense), the
item faults on the items' physics when the run starts (less friction, more mass), and the
station faults in the stepping (the belt's speed jumps, the base is shoved). The robot is told
of none of them: what it does about them is what its sensors let it do.
"""

from __future__ import annotations

import copy
import threading
from collections import Counter
from dataclasses import dataclass, replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

from wastesort.errors import ConfigError
from wastesort.perceive.labels import MaterialLabel
from wastesort.world.items import KIND_SPECS
from wastesort.world.taxonomy import MATERIAL_BIN


@dataclass(frozen=True)
class FaultKind:
    name: str
    rate_is: str  # what a rate of this fault counts
    most: float  # the largest rate taken
    stations: tuple[str, ...] = ("conveyor", "pedestals", "floor")
    classifier: str | None = None  # the one classifier it acts on, if only one


ALL = ("conveyor", "pedestals", "floor")
KINDS = {k.name: k for k in (
    FaultKind("camera_dropout", "share of frames lost (half of them arrive black)", 1.0),
    FaultKind("depth_holes", "share of each frame's depth pixels set to NaN or 0", 1.0),
    FaultKind("depth_noise", "mm of extra Gaussian depth noise, one sigma", 100.0),
    FaultKind("detector_miss", "share of detections removed", 1.0),
    FaultKind("mislabel", "share of labels replaced by a wrong material", 1.0),
    FaultKind("vlm_timeout", "share of VLM requests that stall past the timeout", 1.0,
              classifier="vlm"),
    FaultKind("vlm_garbage", "share of VLM answers that are nonsense", 1.0, classifier="vlm"),
    FaultKind("slippery", "share of items at a quarter of their friction", 1.0),
    FaultKind("heavy", "share of items at twice their kind's heaviest", 1.0),
    FaultKind("belt_jump", "chance a simulated second that the belt's speed jumps", 1.0,
              stations=("conveyor",)),
    FaultKind("base_push", "chance a simulated second that the base is shoved", 1.0,
              stations=("floor",)),
)}  # fmt: skip

SLIPPERY_FRICTION = 0.25  # of the item's own sliding friction
HEAVY_OF_HEAVIEST = 2.0  # of its kind's heaviest mass
BELT_JUMP = (0.5, 1.5)  # the new speed, of the layout's
# A shove: a horizontal force on the base, this long, that drives it this fast against its
# velocity servos (a force of 300 N moved it 5 mm: the servos are stiff).
PUSH_M_S, PUSH_S = 0.2, 0.3
ESTIMATE_AFTER_S = 5.0  # a belt jump's estimate is judged this long after it


@dataclass(frozen=True)
class FaultRate:
    name: str
    rate: float


def parse_fault(text: str) -> FaultRate:
    """`NAME=RATE` → FaultRate; anything else a ConfigError naming `fault`."""
    name, sep, value = str(text).partition("=")
    name = name.strip()
    if not sep:
        raise ConfigError("fault", f"{text!r}: write NAME=RATE, NAME one of {', '.join(KINDS)}")
    if name not in KINDS:
        raise ConfigError("fault", f"unknown {name!r}; known: {', '.join(KINDS)}")
    try:
        rate = float(value)
    except ValueError:
        raise ConfigError(f"fault {name}", f"rate {value.strip()!r} is not a number") from None
    return FaultRate(name, rate)


def check_faults(faults: tuple[FaultRate, ...], station: str, classifier: str) -> None:
    seen = set()
    for f in faults:
        kind = KINDS.get(f.name)
        if kind is None:
            raise ConfigError("fault", f"unknown {f.name!r}; known: {', '.join(KINDS)}")
        where = f"fault {f.name}"
        if f.name in seen:
            raise ConfigError(where, "given twice")
        seen.add(f.name)
        if not (np.isfinite(f.rate) and 0 <= f.rate <= kind.most):
            raise ConfigError(where, f"rate must be in [0, {kind.most:g}] ({kind.rate_is}), "
                                     f"got {f.rate}")  # fmt: skip
        if station not in kind.stations:
            raise ConfigError(where, f"acts on the {', '.join(kind.stations)} station only")
        if kind.classifier is not None and classifier != kind.classifier:
            raise ConfigError(where, f"acts on --classifier {kind.classifier} only")


class Faults:
    """The faults of one run: a generator each, seeded by the run's seed and the fault's name so
    that adding one fault leaves the draws of the others as they were."""

    def __init__(self, faults: tuple[FaultRate, ...], seed: int, log):
        self.rates = {f.name: f.rate for f in faults if f.rate > 0}
        names = tuple(KINDS)
        self.rng = {n: np.random.default_rng([seed, 104729, names.index(n)]) for n in self.rates}
        self.log = log
        self.injected: Counter[str] = Counter()
        self.responses: dict[str, Counter[str]] = {n: Counter() for n in self.rates}
        self.belt_errors: list[float] = []
        self._servers: list[ThreadingHTTPServer] = []

    def __bool__(self) -> bool:
        return bool(self.rates)

    def _hit(self, name: str) -> bool:
        return name in self.rates and self.rng[name].random() < self.rates[name]

    def _note(self, t: float, name: str, n: int = 1, **detail) -> None:
        self.injected[name] += n
        self.log.add(t, "fault", fault=name, **({"count": n} if n != 1 else {}), **detail)

    def responded(self, name: str, what: str) -> None:
        if name in self.responses:
            self.responses[name][what] += 1

    # --- sensing ----------------------------------------------------------------------------

    def frames(self, frames: list, t: float) -> list:
        """The frames as perception gets them: lost (None), black, holed or noisier."""
        out = []
        for f in frames:
            if self._hit("camera_dropout"):
                black = bool(self.rng["camera_dropout"].random() < 0.5)
                self._note(t, "camera_dropout", camera=f.camera, arrived="black" if black else "no")
                if not black:
                    out.append(None)
                    continue
                f = replace(f, rgb=np.zeros_like(f.rgb), depth=np.zeros_like(f.depth))
            if "depth_holes" in self.rates:
                rng = self.rng["depth_holes"]
                holes = rng.random(f.depth.shape) < self.rates["depth_holes"]
                depth = f.depth.copy()
                depth[holes] = np.where(rng.random(int(holes.sum())) < 0.5, np.nan, 0.0)
                f = replace(f, depth=depth)
                self._note(t, "depth_holes", int(holes.sum()), camera=f.camera)
            if "depth_noise" in self.rates:
                sigma = 1e-3 * self.rates["depth_noise"]
                hit = f.depth > 0
                depth = f.depth.copy()
                noise = self.rng["depth_noise"].normal(0.0, sigma, int(hit.sum()))
                depth[hit] = np.maximum(depth[hit] + noise, 1e-3).astype(depth.dtype)
                f = replace(f, depth=depth)
                self._note(t, "depth_noise", int(hit.sum()), camera=f.camera)
            out.append(f)
        if frames and all(f is None or not np.any(f.depth > 0) for f in out):
            self.responded("camera_dropout", "looks_with_no_usable_frame")
        return out

    # --- perception ---------------------------------------------------------------------------

    def masks(self, masks, clock):
        return _MissingDetections(masks, self, clock) if "detector_miss" in self.rates else masks

    def classifier(self, classifier, clock):
        return _SwappedLabels(classifier, self, clock) if "mislabel" in self.rates else classifier

    def vlm_client(self, client, timeout_s: float, clock):
        """`client` with a share of its requests sent to a misbehaving local endpoint instead."""
        bad = {n: self._bad_endpoint(n, timeout_s) for n in ("vlm_timeout", "vlm_garbage")
               if n in self.rates}  # fmt: skip
        return _FaultyVlmClient(client, bad, self, clock) if bad else client

    def _bad_endpoint(self, name: str, timeout_s: float):
        from openai import OpenAI

        server = ThreadingHTTPServer(("127.0.0.1", 0), _stalling(timeout_s + 1.0)
                                     if name == "vlm_timeout" else _NonsenseHandler)  # fmt: skip
        server.daemon_threads = True
        threading.Thread(target=server.serve_forever, daemon=True).start()
        self._servers.append(server)
        port = server.server_address[1]
        return OpenAI(base_url=f"http://127.0.0.1:{port}/v1", api_key="none", timeout=timeout_s,
                      max_retries=0)  # fmt: skip

    # --- items and the station ----------------------------------------------------------------

    def items(self, scene, t: float) -> None:
        """Lower the friction of a share of the items and make a share heavier, in the model. A
        contact takes the larger friction of its two geoms unless one has the higher priority
        (the 2F-85's pads have 1): a slippery item's geoms get 2, so its own friction counts."""
        m = scene.model
        for it in scene.items:
            body = int(scene.item_body[it.id])
            geoms = np.flatnonzero(m.geom_bodyid == body)
            if self._hit("slippery"):
                m.geom_friction[geoms, 0] *= SLIPPERY_FRICTION
                m.geom_priority[geoms] = 2
                self._note(t, "slippery", item=it.id, kind=it.kind)
            if self._hit("heavy"):
                heaviest = KIND_SPECS[it.kind].mass_kg[1]
                factor = HEAVY_OF_HEAVIEST * heaviest / float(m.body_mass[body])
                m.body_mass[body] *= factor
                m.body_inertia[body] *= factor
                kg = round(float(m.body_mass[body]), 3)
                self._note(t, "heavy", item=it.id, kind=it.kind, kg=kg)
        if "heavy" in self.rates:
            _refresh_mass_constants(m)

    def keep_up(self, station, belt_estimate=None) -> None:
        """Belt jumps and base shoves as the station steps; `belt_estimate()` is the robot's own
        estimate of the belt's speed, judged ESTIMATE_AFTER_S after each jump."""
        if "belt_jump" in self.rates:
            station.watchers.append(_BeltJumps(station, self, belt_estimate))
        if "base_push" in self.rates:
            station.watchers.append(_BasePushes(station, self))

    def report(self) -> dict:
        if not self.rates:
            return {}
        out = {}
        for name, rate in self.rates.items():
            row = {"rate": rate, "rate_is": KINDS[name].rate_is, "injected": self.injected[name]}
            row |= dict(self.responses[name])
            if name == "belt_jump" and self.belt_errors:
                row["belt_estimate_error_median_m_s"] = round(float(np.median(self.belt_errors)), 4)
            out[name] = row
        return {"faults": out}

    def close(self) -> None:
        for s in self._servers:
            s.shutdown()
            s.server_close()
        self._servers.clear()


def _refresh_mass_constants(m) -> None:
    """The constants MuJoCo derives from the masses when it compiles: each subtree's mass, which
    divides every subtree's centre of mass at each step (left stale, a paper cup made 1.5 times
    heavier put its centre of mass off its body and blew up its contacts, seed 0), and the
    inverse weights that scale its contacts. mj_setConst recomputes them, but also every other
    constant from the model's qpos0, and on the live model that left the 2F-85's pads reading a
    hold on nothing (360 checks in 18 s, seed 0): so it runs on a copy, and only these come back."""
    import mujoco

    fresh = copy.deepcopy(m)
    mujoco.mj_setConst(fresh, mujoco.MjData(fresh))
    m.body_subtreemass[:] = fresh.body_subtreemass
    m.body_invweight0[:] = fresh.body_invweight0
    m.dof_invweight0[:] = fresh.dof_invweight0


class _MissingDetections:
    def __init__(self, masks, faults: Faults, clock):
        self.inner, self.faults, self.clock = masks, faults, clock

    def detect_frames(self, frames):
        out = []
        for dets in self.inner.detect_frames(frames):
            kept = [d for d in dets if not self.faults._hit("detector_miss")]
            if len(kept) < len(dets):
                self.faults._note(self.clock(), "detector_miss", len(dets) - len(kept))
            out.append(kept)
        return out


class _SwappedLabels:
    def __init__(self, classifier, faults: Faults, clock):
        self.inner, self.faults, self.clock = classifier, faults, clock
        self.name = classifier.name
        self.stats = getattr(classifier, "stats", None)

    def labels(self, frame, detections):
        out = []
        for label in self.inner.labels(frame, detections):
            if self.faults._hit("mislabel"):
                wrong = [m for m, b in MATERIAL_BIN.items() if b != label.bin]
                material = wrong[int(self.faults.rng["mislabel"].integers(len(wrong)))]
                self.faults._note(self.clock(), "mislabel", said=label.material.value,
                                  now=material.value)  # fmt: skip
                label = MaterialLabel.of_material(material, label.confidence, "fault")
            out.append(label)
        return out


class _FaultyVlmClient:
    """The OpenAI client's one call the VLM classifier makes, `chat.completions.create`."""

    def __init__(self, client, bad: dict, faults: Faults, clock):
        self.inner, self.bad, self.faults, self.clock = client, bad, faults, clock
        self.chat = self
        self.completions = self
        self._lock = threading.Lock()

    def create(self, **request):
        with self._lock:  # requests come from the classifier's threads; draws stay in order
            to = next((n for n in self.bad if self.faults._hit(n)), None)
            if to is not None:
                self.faults._note(self.clock(), to)
        return (self.inner if to is None else self.bad[to]).chat.completions.create(**request)


def _stalling(seconds: float):
    class Stall(BaseHTTPRequestHandler):
        def do_POST(self):  # noqa: N802 - http.server's name
            self.rfile.read(int(self.headers.get("Content-Length", 0)))
            threading.Event().wait(seconds)  # past the client's timeout: it gives up first

        def log_message(self, *args):
            pass

    return Stall


class _NonsenseHandler(BaseHTTPRequestHandler):
    REPLY = (b'{"id": "x", "object": "chat.completion", "created": 0, "model": "m", "choices": '
             b'[{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", '
             b'"content": "The object is probably made of wood, or cheese."}}]}')  # fmt: skip

    def do_POST(self):  # noqa: N802
        self.rfile.read(int(self.headers.get("Content-Length", 0)))
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(self.REPLY)))
        self.end_headers()
        self.wfile.write(self.REPLY)

    def log_message(self, *args):
        pass


class _BeltJumps:
    def __init__(self, station, faults: Faults, estimate):
        self.st, self.faults, self.estimate = station, faults, estimate
        self.dt = station.scene.model.opt.timestep
        self.nominal = station.layout.belt_speed  # the layout is the belt's truth
        self.judge_at: float | None = None

    def __call__(self) -> None:
        t = float(self.st.scene.data.time)
        if self.judge_at is not None and t >= self.judge_at and self.estimate is not None:
            self.faults.belt_errors.append(abs(self.estimate() - self.st.layout.belt_speed))
            self.judge_at = None
        rng = self.faults.rng["belt_jump"]
        if rng.random() < self.faults.rates["belt_jump"] * self.dt:
            self.st.layout.belt_speed = float(self.nominal * rng.uniform(*BELT_JUMP))
            self.faults._note(t, "belt_jump", speed=round(self.st.layout.belt_speed, 3))
            self.judge_at = t + ESTIMATE_AFTER_S


class _BasePushes:
    def __init__(self, station, faults: Faults):
        self.st, self.faults = station, faults
        m = station.scene.model
        self.dt = m.opt.timestep
        joints = ("base/x", "base/y")
        self.dofs = [m.joint(j).dofadr[0] for j in joints]
        kv = np.array([m.actuator_gainprm[m.actuator(j).id, 0] for j in joints])
        self.push_n = kv * PUSH_M_S
        self.until = -1.0

    def __call__(self) -> None:
        d = self.st.scene.data
        t = float(d.time)
        if 0 <= self.until <= t:
            d.qfrc_applied[self.dofs] = 0.0
            self.until = -1.0
        rng = self.faults.rng["base_push"]
        if self.until < 0 and rng.random() < self.faults.rates["base_push"] * self.dt:
            heading = rng.uniform(0, 2 * np.pi)
            d.qfrc_applied[self.dofs] = self.push_n * np.array([np.cos(heading), np.sin(heading)])
            self.until = t + PUSH_S
            self.faults._note(t, "base_push", heading_deg=round(float(np.degrees(heading)), 1))
