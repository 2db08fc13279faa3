"""The conveyor's eyes: one overhead RGB-D frame per look, through the masks (the detector's or
the simulator's), the material classifier and back-projection onto the calibrated belt plane,
into tracks; with, for the run's books only, which simulated item each track shows."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from wastesort.perceive.classify import DetectorClassifier, OracleClassifier, majority_item
from wastesort.perceive.detector import Detector
from wastesort.perceive.oracle import GroundTruthMasks
from wastesort.perceive.pipeline import PerceptionSettings, perceive
from wastesort.perceive.tracking import Track
from wastesort.perceive.vlm import VlmClassifier, VlmSettings
from wastesort.sense.camera import RGBDCamera
from wastesort.stations.calibration import support_plane


@dataclass
class Seen:
    """One look: the tracks the robot uses, and what the ledger needs to know of them."""

    tracks: list[Track]  # each labelled with the bin its classifier chose
    objects: list  # FusedObject per track
    items: list[int]  # ground-truth item id per track (−1: none), for the accounting only
    t: float


class Eyes:
    """The overhead camera and the perception step on its frames."""

    def __init__(
        self, st, masks: str, classifier: str, model: Path | None, vlm: VlmSettings | None = None
    ):
        sc = st.scene
        cam = st.layout.camera
        self.st = st
        self.camera = RGBDCamera(sc.model, "overhead", cam.width, cam.height)
        kinds = [it.kind for it in sc.items]
        self.masks = GroundTruthMasks(kinds) if masks == "truth" else Detector(model)
        if classifier == "oracle":
            self.classifier = OracleClassifier(kinds)
        elif classifier == "vlm":
            self.classifier = VlmClassifier(vlm or VlmSettings())
        else:
            self.classifier = DetectorClassifier()
        self.settings = PerceptionSettings(support=support_plane(st, "conveyor"))
        self.looks = 0
        self.p_W_eye = None  # where the camera stood at the last look

    def look(self) -> Seen:
        sc = self.st.scene
        frame = self.camera.capture(sc.data, sc.geom_item)
        self.p_W_eye = frame.X_WC[:3, 3].copy()
        seen = perceive([frame], self.masks, self.classifier, self.settings, seed=self.looks)
        self.looks += 1
        tracks, items = [], []
        for o in seen.objects:
            tracks.append(Track(o.p_WO, float(sc.data.time), o.bin.value))
            items.append(majority_item(frame.seg, o.views[0].mask))
        return Seen(tracks, seen.objects, items, float(sc.data.time))

    def close(self) -> None:
        self.camera.close()
