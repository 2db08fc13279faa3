"""Detector evaluation: COCO box and mask mAP (pycocotools) and per-frame latency on a split."""

from __future__ import annotations

import contextlib
import io
import json
import time
from pathlib import Path

import imageio.v3 as iio
import numpy as np
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from wastesort.errors import WastesortError
from wastesort.perceive.detector import Detector
from wastesort.perceive.onnx_model import SHIPPED_KINDS_MODEL
from wastesort.world.taxonomy import KINDS


def _coco_eval(gt: COCO, dets: list[dict], iou_type: str, any_kind: bool = False) -> COCOeval:
    """`any_kind`: a detection matches an item of whatever kind (how well items are found and
    outlined, apart from how well they are named)."""
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints its tables
        dt = gt.loadRes(dets) if dets else COCO()
        ev = COCOeval(gt, dt, iou_type)
        ev.params.useCats = int(not any_kind)
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return ev


def _per_class_ap(ev: COCOeval) -> dict[str, float]:
    # precision[T, R, K, A, M]: mean over IoU thresholds and recall, area "all", 100 detections.
    p = ev.eval["precision"][:, :, :, 0, -1]
    out = {}
    for k, cat in enumerate(ev.params.catIds):
        v = p[:, :, k]
        out[KINDS[cat - 1]] = round(float(v[v > -1].mean()), 4) if (v > -1).any() else None
    return out


def evaluate(
    data: Path,
    model: Path,
    split: str = "test",
    imgsz: int = 320,
    kinds: Path | None = SHIPPED_KINDS_MODEL,
    refine: bool = True,
) -> dict:
    """`kinds`: the kind classifier that names each item, or None for the detector's classes;
    `refine`: the masks' outlines moved onto the image's edges.

    The metrics follow Ultralytics' validator: an item counts under every kind whose score
    passes (its `multi_label`). The `_one_kind` figures count each item under its likeliest
    kind only, as a station reads it."""
    ann = data / f"coco_{split}.json"
    if not ann.is_file():
        raise WastesortError(f"{ann}: no COCO file; make the set with `wastesort dataset`")
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(ann))
    images = gt.loadImgs(gt.getImgIds())
    # Latency is timed on what a station runs (its conf), in a pass of its own: the metrics'
    # pass keeps up to 100 candidates a frame, which no station would refine and name.
    runtime, latency = Detector(model, imgsz=imgsz, kinds=kinds, refine_masks=refine), []
    for img in images:
        rgb = iio.imread(data / img["file_name"])[..., :3]
        t0 = time.perf_counter()
        runtime.detect([rgb])
        latency.append(1e3 * (time.perf_counter() - t0))
    del runtime
    # Low conf: a full PR curve.
    detector = Detector(
        model, imgsz=imgsz, conf=0.001, iou=0.6, kinds=kinds, refine_masks=refine, multi_label=True
    )
    dets, alternative = [], []
    for img in images:
        rgb = iio.imread(data / img["file_name"])[..., :3]
        (found,) = detector.detect([rgb])
        for d in found:
            x0, y0, x1, y1 = d.box
            if not d.alternative:  # an item's other kinds follow it, on the same mask
                rle = mask_utils.encode(np.asfortranarray(d.mask.astype(np.uint8)))
                rle["counts"] = rle["counts"].decode()
            dets.append(
                {
                    "image_id": img["id"],
                    "category_id": KINDS.index(d.kind) + 1,
                    "bbox": [x0, y0, x1 - x0, y1 - y0],
                    "score": d.score,
                    "segmentation": rle,
                }
            )
            alternative.append(d.alternative)
    box, seg = _coco_eval(gt, dets, "bbox"), _coco_eval(gt, dets, "segm")
    one_kind = [d for d, alt in zip(dets, alternative) if not alt]
    box_one, seg_one = _coco_eval(gt, one_kind, "bbox"), _coco_eval(gt, one_kind, "segm")
    # Where the kind does not matter, an item's other kinds would only count it twice.
    box_any, seg_any = (
        _coco_eval(gt, one_kind, "bbox", True),
        _coco_eval(gt, one_kind, "segm", True),
    )
    return {
        "box_map50": round(float(box.stats[1]), 4),
        "box_map75": round(float(box.stats[2]), 4),
        "box_map50_95": round(float(box.stats[0]), 4),
        "mask_map50": round(float(seg.stats[1]), 4),
        "mask_map75": round(float(seg.stats[2]), 4),
        "mask_map50_95": round(float(seg.stats[0]), 4),
        "box_map50_one_kind": round(float(box_one.stats[1]), 4),
        "mask_map75_one_kind": round(float(seg_one.stats[2]), 4),
        "box_map50_any_kind": round(float(box_any.stats[1]), 4),
        "mask_map75_any_kind": round(float(seg_any.stats[2]), 4),
        "per_class_ap": _per_class_ap(seg),
        "latency_ms_median": round(float(np.median(latency)), 2) if latency else None,
        "latency_ms_p95": round(float(np.percentile(latency, 95)), 2) if latency else None,
        "images": len(latency),
        "model": str(model),
        "kinds_model": str(kinds) if kinds is not None else None,
        "refined_masks": refine,
        "split": split,
    }


def write_json(path: Path, result: dict) -> None:
    path.write_text(json.dumps(result, indent=1))
