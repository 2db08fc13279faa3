"""Perception benchmark: how well, and how fast, RGB-D views become labelled 3D objects.

Each trial builds the station with a new seed (new items, looks, light, camera mounts), lets the
items settle, captures every sensor camera once and runs the perception step. Ground truth is
the simulator's: each item's pose, and its segmentation id under each view's mask.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wastesort import stations
from wastesort.dataset.generate import SENSOR_CAMERAS
from wastesort.errors import ConfigError
from wastesort.perceive.classify import DetectorClassifier, OracleClassifier, observed_item
from wastesort.perceive.detector import Detector
from wastesort.perceive.oracle import GroundTruthMasks
from wastesort.perceive.pipeline import PerceptionSettings, perceive
from wastesort.perceive.vlm import VlmClassifier, VlmSettings
from wastesort.sense.snapshot import capture_all
from wastesort.stations.calibration import support_plane
from wastesort.world.config_file import station_layout

CLASSIFIERS = ("detector", "vlm", "oracle")
MASKS = ("model", "truth")


@dataclass(frozen=True)
class PerceptionBench:
    station: str = "pedestals"
    trials: int = 20
    seed: int = 1000  # far from the seeds the shipped detector's data were made with
    classifier: str = "detector"
    masks: str = "model"  # the shipped detector's masks, or the simulator's (an ablation)
    vlm: VlmSettings = VlmSettings()
    width: int = 640
    height: int = 480

    def validate(self) -> None:
        if self.station not in SENSOR_CAMERAS:
            known = ", ".join(SENSOR_CAMERAS)
            raise ConfigError("station", f"unknown station {self.station!r}; known: {known}")
        if self.trials < 1:
            raise ConfigError("trials", f"must be >= 1, got {self.trials}")
        if self.classifier not in CLASSIFIERS:
            raise ConfigError("classifier", f"must be one of {', '.join(CLASSIFIERS)}")
        if self.masks not in MASKS:
            raise ConfigError("masks", f"must be one of {', '.join(MASKS)}")


def _station(cfg: PerceptionBench, trial: int):
    seed = int(np.random.default_rng([cfg.seed, trial]).integers(2**31))
    few = {"conveyor": {"items_on_belt": 6}, "floor": {"items": 6}}.get(cfg.station, {})
    layout = station_layout(cfg.station, **few)
    layout.camera.width, layout.camera.height = cfg.width, cfg.height
    st = stations.build(cfg.station, layout, seed)
    st.run(0.3)
    return st


def trial(cfg: PerceptionBench, index: int, detector, classifier) -> dict:
    st = _station(cfg, index)
    sc = st.scene
    frames = capture_all(sc, cfg.width, cfg.height, SENSOR_CAMERAS[cfg.station])
    kinds = [it.kind for it in sc.items]
    det = GroundTruthMasks(kinds) if cfg.masks == "truth" else detector
    if cfg.classifier == "oracle":
        classifier = OracleClassifier(kinds)
    settings = PerceptionSettings(support=support_plane(st, cfg.station))
    r = perceive(frames, det, classifier, settings, seed=index)

    visible = sorted({int(i) for f in frames for i in np.unique(f.seg[f.seg >= 0])})
    visible = [i for i in visible if max((f.seg == i).sum() for f in frames) >= 30]
    by_item: dict[int, object] = {}
    for o in r.objects:
        i = observed_item(o.views[0], frames)
        if i >= 0 and (i not in by_item or len(o.views) > len(by_item[i].views)):
            by_item[i] = o
    errors = [float(np.linalg.norm(o.p_WO - sc.p_W(i))) for i, o in by_item.items()]
    fused_ok = sum(by_item[i].material == sc.items[i].material for i in visible if i in by_item)
    single_ok, single_n = 0, 0
    for f in frames:
        seen = {}
        for o in r.observations:
            if o.camera == f.camera:
                i = observed_item(o, frames)
                if i >= 0 and (i not in seen or o.label.confidence > seen[i].label.confidence):
                    seen[i] = o
        single_n += len(visible)
        single_ok += sum(
            seen[i].label.material == sc.items[i].material for i in visible if i in seen
        )
    return {
        "objects": len(visible),
        "found": len(by_item),
        "fused": len(r.objects),
        "centroid_errors": errors,
        "fused_correct": int(fused_ok),
        "single_correct": int(single_ok),
        "single_total": single_n,
        "latency_ms": r.timings_ms.get("total", 0.0),
        "notes": r.notes,
    }


def setup(cfg: PerceptionBench, model: Path):
    """Check the settings and load the model before anything runs: bad input fails first."""
    cfg.validate()
    detector = Detector(model) if cfg.masks == "model" else None
    classifier = VlmClassifier(cfg.vlm) if cfg.classifier == "vlm" else DetectorClassifier()
    return detector, classifier


def run(cfg: PerceptionBench, detector, classifier, progress=None) -> dict:
    rows = []
    for t in range(cfg.trials):
        rows.append(trial(cfg, t, detector, classifier))
        if progress:
            progress(1)
    objects = sum(r["objects"] for r in rows)
    errors = [e for r in rows for e in r["centroid_errors"]]
    latency = [r["latency_ms"] for r in rows[1:] or rows]  # the first call warms onnxruntime up
    result = {
        "station": cfg.station,
        "trials": cfg.trials,
        "seed": cfg.seed,
        "classifier": cfg.classifier,
        "masks": cfg.masks,
        "objects": objects,
        "found": sum(r["found"] for r in rows),
        "fused_objects": sum(r["fused"] for r in rows),  # more than `found`: split or phantom
        "centroid_error_m_median": round(float(np.median(errors)), 4) if errors else None,
        "centroid_error_m_p95": round(float(np.percentile(errors, 95)), 4) if errors else None,
        "material_accuracy_single_view": round(
            sum(r["single_correct"] for r in rows) / max(sum(r["single_total"] for r in rows), 1),
            4,
        ),
        "material_accuracy_fused": round(
            sum(r["fused_correct"] for r in rows) / max(objects, 1), 4
        ),
        "latency_ms_median": round(float(np.median(latency)), 1),
        "notes": sorted({n for r in rows for n in r["notes"]}),
    }
    if isinstance(classifier, VlmClassifier):
        s = classifier.stats
        result["vlm"] = s.as_dict()
        if s.fallbacks:
            reasons = ", ".join(f"{k} ×{v}" for k, v in sorted(s.failures.items()))
            result["notes"].append(
                f"vlm: {s.fallbacks} labels fell back to the detector's ({reasons})"
            )
    return result
