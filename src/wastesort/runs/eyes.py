"""A station's eyes: one RGB-D frame from each of its sensing cameras per look (the conveyor's
overhead one, the pedestals' top, side and left), through the masks (the detector's or the
simulator's), the material classifier and back-projection onto the calibrated support, fused
into objects and tracks; with, for the run's books only, which simulated item each shows."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from wastesort.perceive.classify import DetectorClassifier, OracleClassifier, observed_item
from wastesort.perceive.detector import Detector
from wastesort.perceive.oracle import GroundTruthMasks
from wastesort.perceive.pipeline import PerceptionSettings, perceive
from wastesort.perceive.tracking import Track
from wastesort.perceive.vlm import VlmClassifier, VlmSettings
from wastesort.sense.camera import RGBDCamera
from wastesort.stations.calibration import support_plane

from .faults import Faults


@dataclass
class Seen:
    """One look: the tracks the robot uses, and what the ledger needs to know of them."""

    tracks: list[Track]  # each labelled with the bin its classifier chose
    objects: list  # FusedObject per track
    items: list[int]  # ground-truth item id per track (−1: none), for the accounting only
    t: float


class Eyes:
    """The sensing cameras and the perception step on their frames."""

    def __init__(
        self,
        st,
        masks: str,
        classifier: str,
        model: Path | None,
        vlm: VlmSettings | None = None,
        cameras: tuple[str, ...] = ("overhead",),
        station: str = "conveyor",
        only_kinds: tuple[str, ...] | None = None,
        max_height_m: float = float("inf"),
        faults: Faults | None = None,
    ):
        """`only_kinds`: the detector names every item one of these (see `Detector`);
        `max_height_m`: no item stands taller over the support (`PerceptionSettings`);
        `faults`: what it injects between the cameras, the masks, the classifier and fusion."""
        sc = st.scene
        cam = st.layout.camera
        self.st = st
        self.cameras = [RGBDCamera(sc.model, name, cam.width, cam.height) for name in cameras]
        kinds = [it.kind for it in sc.items]
        if masks == "truth":
            self.masks = GroundTruthMasks(kinds)
        else:
            self.masks = Detector(model, only_kinds=only_kinds)
        if classifier == "oracle":
            self.classifier = OracleClassifier(kinds)
        elif classifier == "vlm":
            self.classifier = VlmClassifier(vlm or VlmSettings())
        else:
            self.classifier = DetectorClassifier()
        self.faults = faults
        if faults:
            clock = lambda: float(sc.data.time)  # noqa: E731
            if isinstance(self.classifier, VlmClassifier):
                self.classifier.client = faults.vlm_client(
                    self.classifier.client, self.classifier.settings.timeout_s, clock
                )
            self.masks = faults.masks(self.masks, clock)
            self.classifier = faults.classifier(self.classifier, clock)
        self.settings = PerceptionSettings(support=support_plane(st, station),
                                           max_height_m=max_height_m)  # fmt: skip
        self.looks = 0
        self.p_W_eye = None  # where the camera stood at the last look, with a single camera
        self.frames: list = []

    def look(self) -> Seen:
        sc = self.st.scene
        frames = [c.capture(sc.data, sc.geom_item) for c in self.cameras]
        if self.faults:
            frames = self.faults.frames(frames, float(sc.data.time))
        self.frames = frames  # the last look's (None: lost), for what else the robot builds
        if len(frames) == 1 and frames[0] is not None:
            self.p_W_eye = frames[0].X_WC[:3, 3].copy()
        seen = perceive(frames, self.masks, self.classifier, self.settings, seed=self.looks)
        self.looks += 1
        tracks, items = [], []
        for o in seen.objects:
            tracks.append(Track(o.p_WO, float(sc.data.time), o.bin.value))
            items.append(observed_item(o.views[0], [f for f in frames if f is not None]))
        return Seen(tracks, seen.objects, items, float(sc.data.time))

    def report(self) -> dict:
        """For the summary: with the VLM classifier, its requests, answers and fallbacks (a VLM
        that times out or answers garbage mid-run falls back to the detector's label)."""
        stats = getattr(self.classifier, "stats", None)
        return {} if stats is None else {"vlm": stats.as_dict()}

    def close(self) -> None:
        for c in self.cameras:
            c.close()
        if self.faults:
            self.faults.close()
