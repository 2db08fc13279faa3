"""Instance segmentation at run time with onnxruntime only, for a YOLO11-seg ONNX export.

The export has two outputs: `out0` of shape (B, 4 + C + 32, N), each column a candidate with box
centre/size (cx, cy, w, h) in input pixels, C class scores (already sigmoid) and 32 mask
coefficients; and `protos` of shape (B, 32, h, w), prototype masks at 1/4 of the input. Decoding,
as YOLACT (GarbageNet's network) defines it: keep candidates whose best class score passes `conf`,
non-maximum suppression per class, then each instance mask is σ(coefficients · protos) cropped to
its box, upsampled, un-letterboxed to the original image and thresholded at 0.5; then its
outline is moved onto the image's edges (`mask_refine`) and its box is the refined outline's.

With a kind classifier (`kind_classifier.KindClassifier`), the detector only says where items are:
a candidate passes `conf` on its chance of being some item (`decode`, `agnostic`), suppression
runs across classes, and each kept item's kind is the classifier's reading of its full-resolution
patch, its score that chance times the classifier's probability of the kind to the power
KIND_CONFIDENCE_POWER. For the metrics (`multi_label`) an item is listed under each kind whose
score passes `conf`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from wastesort.errors import ConfigError
from wastesort.perceive.kind_classifier import KindClassifier
from wastesort.perceive.mask_refine import refine_mask
from wastesort.perceive.material_classifier import MATERIALS, MaterialClassifier
from wastesort.perceive.onnx_model import (
    SHIPPED_DETECTOR,
    SHIPPED_KINDS_MODEL,
    class_names,
    open_session,
)
from wastesort.world.taxonomy import KINDS, MATERIAL_BIN, Bin, Material, bin_of, material_of

STRIDE = 32
# An item the classifier is unsure of is more often misnamed than one the detector is unsure of
# is a false find: weighing the kind's probability more ranks those lower. Chosen on the
# training sets' validation images (`docs/design/detector.md`), never on a test set.
KIND_CONFIDENCE_POWER = 3.0


@dataclass(frozen=True)
class Detection:
    kind: str
    material: Material
    bin: Bin
    score: float
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 in the original image's pixels
    mask: np.ndarray  # (H, W) bool, the original image's size
    # An item listed already under a likelier kind (`Detector(multi_label=True)`).
    alternative: bool = False


@dataclass(frozen=True)
class Letterbox:
    """How an image was fitted into the network input: scale, then pad right/bottom."""

    scale: float
    shape_in: tuple[int, int]  # network input (h, w)
    shape_orig: tuple[int, int]


def letterbox(image: np.ndarray, imgsz: int) -> tuple[np.ndarray, Letterbox]:
    h, w = image.shape[:2]
    s = imgsz / max(h, w)
    nh, nw = round(h * s), round(w * s)
    ph, pw = -(-nh // STRIDE) * STRIDE, -(-nw // STRIDE) * STRIDE  # up to the stride: no waste
    out = np.full((ph, pw, 3), 114, np.uint8)
    out[:nh, :nw] = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR)
    return out, Letterbox(s, (ph, pw), (h, w))


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression of xyxy `boxes`, best first."""
    order = np.argsort(-scores)
    keep = []
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    while len(order):
        i = order[0]
        keep.append(i)
        rest = order[1:]
        xx0 = np.maximum(boxes[i, 0], boxes[rest, 0])
        yy0 = np.maximum(boxes[i, 1], boxes[rest, 1])
        xx1 = np.minimum(boxes[i, 2], boxes[rest, 2])
        yy1 = np.minimum(boxes[i, 3], boxes[rest, 3])
        inter = np.clip(xx1 - xx0, 0, None) * np.clip(yy1 - yy0, 0, None)
        overlap = inter / (area[i] + area[rest] - inter + 1e-9)
        order = rest[overlap <= iou]
    return np.array(keep, dtype=int)


def decode(
    out0: np.ndarray,
    n_classes: int,
    conf: float,
    iou: float,
    max_det: int = 100,
    agnostic: bool = False,
    class_mask: np.ndarray | None = None,
):
    """One image's candidates (4 + C + 32, N) → xyxy boxes, scores, classes, mask coefficients.
    `agnostic` (when a classifier names the kinds): a candidate's score is the chance that it is
    some item, 1 − Π(1 − s_c) over its class scores, and overlaps are suppressed whatever their
    classes. Otherwise a candidate takes its best class among those `class_mask` (C booleans)
    allows."""
    pred = out0.T
    scores_all = pred[:, 4 : 4 + n_classes]
    if class_mask is not None and not agnostic:
        scores_all = scores_all * class_mask
    cls = scores_all.argmax(1)
    if agnostic:
        # The per-class sigmoids split an item's evidence over the kinds the detector confuses:
        # with the best one alone, recall at conf 0.25 on the seed-97 test set was 0.73, with
        # this 0.94.
        score = 1.0 - np.prod(1.0 - scores_all, axis=1)
    else:
        score = scores_all[np.arange(len(pred)), cls]
    keep = score > conf
    pred, cls, score = pred[keep], cls[keep], score[keep]
    cx, cy, w, h = pred[:, 0], pred[:, 1], pred[:, 2], pred[:, 3]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    # Class-aware NMS in one pass: shift each class's boxes apart so classes never suppress.
    shifted = boxes if agnostic else boxes + (cls * 10_000.0)[:, None]
    k = nms(shifted, score, iou)[:max_det]
    return boxes[k], score[k], cls[k], pred[k, 4 + n_classes :]


def instance_masks(coeffs: np.ndarray, protos: np.ndarray, boxes: np.ndarray, lb: Letterbox):
    """Full-resolution boolean masks for boxes (input pixels) from coefficients and prototypes.

    The mask logits are upsampled first and cut to the box at full resolution: cutting at the
    prototypes' 1/4 scale, then upsampling, blurs a few pixels off every side the box bounds
    (class-agnostic mask mAP75 on the first 150 seed-99 test images: 0.32 that way, 0.43 this
    way)."""
    n = len(coeffs)
    H, W = lb.shape_orig
    if n == 0:
        return np.zeros((0, H, W), bool)
    c, ph, pw = protos.shape
    logits = (coeffs @ protos.reshape(c, -1)).reshape(n, ph, pw)
    # Crop the letterbox padding off, then resize to the original image.
    ih, iw = lb.shape_in
    vh, vw = round(H * lb.scale * ph / ih), round(W * lb.scale * pw / iw)
    # Pixel x (centre x + 0.5) is inside a box [x0, x1] when ceil(x0 - 0.5) <= x <= x1 - 0.5.
    b = boxes / lb.scale
    lo = np.clip(np.ceil(b[:, :2] - 0.5), 0, [W, H]).astype(int)
    hi = np.clip(np.floor(b[:, 2:] - 0.5) + 1, 0, [W, H]).astype(int)
    out = np.zeros((n, H, W), bool)
    sx, sy = vw / W, vh / H
    for i in range(n):
        (x0, y0), (x1, y1) = lo[i], hi[i]
        if x1 <= x0 or y1 <= y0:
            continue
        # Only the box is upsampled: the same sampling as cv2.resize of the whole map (source
        # coordinate (x + 0.5)·s − 0.5), at a fraction of the pixels.
        A = np.array([[sx, 0, (x0 + 0.5) * sx - 0.5], [0, sy, (y0 + 0.5) * sy - 0.5]])
        up = cv2.warpAffine(logits[i, :vh, :vw], A, (x1 - x0, y1 - y0),
                            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                            borderMode=cv2.BORDER_REPLICATE)  # fmt: skip
        out[i, y0:y1, x0:x1] = up > 0  # σ > 0.5
    return out


class Detector:
    """The shipped (or any YOLO11-seg) ONNX model on CPU; `detect` takes a batch of RGB images."""

    def __init__(
        self,
        model: Path | None,
        imgsz: int = 320,
        conf: float = 0.25,
        iou: float = 0.5,
        threads: int = 2,
        kinds: Path | None = SHIPPED_KINDS_MODEL,
        refine_masks: bool = True,
        multi_label: bool = False,
        only_kinds: tuple[str, ...] | None = None,
        materials: Path | None = None,
    ):
        """`kinds`: a kind classifier's ONNX file to name the items, or None for the detector's
        own classes. `only_kinds`: name every item one of these (a station whose bins take
        only some materials knows its items are of those), or any kind if None.
        `refine_masks`: move each mask's outline onto the image's edges (`mask_refine`).
        `multi_label`: with a classifier, each item is also reported under
        every other kind whose score passes `conf`, as Ultralytics' validator scores a box
        under every class that passes (its `multi_label`): the metrics' protocol, where a
        station takes one kind an item. `model` None: the shipped detector, where this
        process's install has it (a worker on another machine has it at its own path).
        `materials`: a material classifier's ONNX file (`material_classifier`) that names each
        item's material in place of its kind's, for photos unlike our renders; its kind is
        then the kind classifier's likeliest of that material."""
        model = SHIPPED_DETECTOR if model is None else model
        self.session, meta = open_session(model, threads)
        self.names = class_names(model, meta)
        self.imgsz, self.conf, self.iou = imgsz, conf, iou
        self.input = self.session.get_inputs()[0].name
        self.kinds = KindClassifier(kinds, threads) if kinds is not None else None
        self.materials = MaterialClassifier(materials, threads) if materials is not None else None
        self.refine_masks = refine_masks
        self.multi_label = multi_label
        # Masks over the classifier's kinds and the detector's own classes; None: any kind.
        self.kind_mask = self.class_mask = None
        if only_kinds is not None:
            allowed = set(only_kinds)
            unknown = sorted(allowed - set(KINDS))
            if unknown:
                raise ConfigError("only_kinds", f"unknown item kind {unknown[0]!r}")
            materials = {material_of(k).value for k in allowed}
            self.kind_mask = np.array([k in allowed for k in KINDS], float)
            self.class_mask = np.array([n in allowed or n in materials for n in self.names], float)

    def detect_frames(self, frames) -> list[list[Detection]]:
        """Detections in each RGB-D frame's colour image, all views in one batch."""
        return self.detect([f.rgb for f in frames])

    def detect(self, images: list[np.ndarray]) -> list[list[Detection]]:
        for i, im in enumerate(images):
            if not (
                isinstance(im, np.ndarray)
                and im.dtype == np.uint8
                and im.ndim == 3
                and im.shape[2] == 3
            ):
                got = getattr(im, "shape", type(im).__name__), getattr(im, "dtype", "")
                raise ConfigError(f"image[{i}]", f"must be an (H, W, 3) uint8 RGB array, got {got}")
        boxes_in, lbs = zip(*(letterbox(im, self.imgsz) for im in images))
        # A batch must share one input shape: pad every image to the largest.
        ph = max(b.shape[0] for b in boxes_in)
        pw = max(b.shape[1] for b in boxes_in)
        batch = np.full((len(images), 3, ph, pw), 114 / 255, np.float32)
        for i, b in enumerate(boxes_in):
            batch[i, :, : b.shape[0], : b.shape[1]] = b.transpose(2, 0, 1) / 255.0
        out0, protos = self.session.run(None, {self.input: batch})
        # Per image: boxes (original pixels) and masks of the items found, then what is listed:
        # each entry's item (its row in boxes and masks), score, class and whether it is an
        # alternative. Entries index the items rather than copy their masks.
        found = []
        for i, lb in enumerate(lbs):
            lb = Letterbox(lb.scale, (ph, pw), lb.shape_orig)
            boxes, scores, cls, coeffs = decode(
                out0[i], len(self.names), self.conf, self.iou,
                agnostic=self.kinds is not None or self.materials is not None,
                class_mask=self.class_mask,
            )  # fmt: skip
            masks = instance_masks(coeffs, protos[i], boxes, lb)
            H, W = lb.shape_orig
            boxes = np.clip(boxes / lb.scale, 0, [W, H, W, H])
            if self.refine_masks:
                masks, boxes = self._refined(images[i], masks, boxes)
            found.append(
                (boxes, masks, np.arange(len(boxes)), scores, cls, np.zeros(len(boxes), bool))
            )
        if self.materials is not None:
            return self._named_by_materials(images, found)
        names = self.names
        if self.kinds is not None:
            found, names = self._named_by_classifier(images, found), list(KINDS)
        results = []
        for boxes, masks, item, scores, cls, alternative in found:
            results.append(
                [
                    Detection(
                        names[int(c)],
                        material_of(names[int(c)]),
                        bin_of(names[int(c)]),
                        float(s),
                        tuple(float(v) for v in boxes[j]),
                        masks[j],
                        bool(a),
                    )
                    for j, s, c, a in zip(item, scores, cls, alternative)
                ]
            )
        return results

    def _refined(self, image, masks, boxes):
        # One item after another: a thread per item measured slower (37 against 29 ms a frame).
        refined = [refine_mask(image, m, b) for m, b in zip(masks, boxes)]
        if not refined:
            return masks, boxes
        return np.array([m for m, _ in refined]), np.array([b for _, b in refined], float)

    def _named_by_classifier(self, images, found):
        """Each item's kind from the classifier, all views' patches in one batch; its score the
        detector's times the classifier's probability of that kind, to KIND_CONFIDENCE_POWER.
        An item reported under several kinds is listed once per kind, best first."""
        patches = [self.kinds.patches(im, f[0], f[1]) for im, f in zip(images, found)]
        p_all = self.kinds.probabilities(np.concatenate(patches))
        if self.kind_mask is not None:
            p_all = p_all * self.kind_mask
            p_all /= np.maximum(p_all.sum(1, keepdims=True), 1e-12)
        out, start = [], 0
        for boxes, masks, _, scores, _, _ in found:
            p = p_all[start : start + len(boxes)]
            start += len(boxes)
            ranked = np.argsort(-p, axis=1, kind="stable")[
                :, : len(KINDS) if self.multi_label else 1
            ]
            item, rank = np.indices(ranked.shape).reshape(2, -1)
            cls = ranked[item, rank]
            s = scores[item] * p[item, cls] ** KIND_CONFIDENCE_POWER
            keep = (rank == 0) | (s >= self.conf)
            out.append((boxes, masks, item[keep], s[keep], cls[keep], rank[keep] > 0))
        return out

    def _named_by_materials(self, images, found) -> list[list[Detection]]:
        """Each item's material from the material classifier, one batch for all images; its
        score the detector's times the material's probability to KIND_CONFIDENCE_POWER, as a
        kind's is. Its kind: the kind classifier's likeliest of that material (or the
        detector's own), "other" for a material no kind is made of."""
        patches = [self.materials.patches(im, f[0]) for im, f in zip(images, found)]
        p_all = self.materials.probabilities(np.concatenate(patches))
        k_all = None
        if self.kinds is not None:
            kp = [self.kinds.patches(im, f[0], f[1]) for im, f in zip(images, found)]
            k_all = self.kinds.probabilities(np.concatenate(kp))
        kind_material = np.array([[material_of(k) == m for k in KINDS] for m in MATERIALS])
        results, start = [], 0
        for boxes, masks, _, scores, cls, _ in found:
            dets = []
            for j in range(len(boxes)):
                p = p_all[start + j]
                m = int(np.argmax(p))
                material = MATERIALS[m]
                if not kind_material[m].any():
                    kind = "other"
                elif k_all is not None:
                    kind = KINDS[int(np.argmax(np.where(kind_material[m], k_all[start + j], -1)))]
                else:
                    own = self.names[int(cls[j])]
                    kind = own if material_of(own) == material else KINDS[
                        int(np.argmax(kind_material[m]))]  # fmt: skip
                dets.append(
                    Detection(kind, material, MATERIAL_BIN[material],
                              float(scores[j] * p[m] ** KIND_CONFIDENCE_POWER),
                              tuple(float(v) for v in boxes[j]), masks[j])  # fmt: skip
                )
            start += len(boxes)
            results.append(sorted(dets, key=lambda d: -d.score))
        return results
