"""Names each detected item's kind: a YOLO11-cls ONNX model reading the item's patch of the
full-resolution image (`kind_crops.item_crop`), with onnxruntime only. The detector then only
says where items are; in our data its own class was right for half of the items it found."""

from __future__ import annotations

import ast
from pathlib import Path

from wastesort.errors import WastesortError
from wastesort.perceive.onnx_model import class_names, open_session
from wastesort.perceive.patch_classifier import PatchClassifier
from wastesort.world.taxonomy import KINDS


class KindClassifier(PatchClassifier):
    labels = KINDS

    def __init__(self, model: Path, threads: int = 2, mirrored: bool = True):
        """`mirrored`: average each patch's reading with its mirror image's (validation top-1
        0.924 → 0.935 for the shipped model, at about 0.4 ms an item)."""
        self.session, meta = open_session(model, threads)
        self.mirrored = mirrored
        if meta.get("task") != "classify" or "names" not in meta:
            raise WastesortError(f"{model}: not a kind classifier (task {meta.get('task')!r})")
        names = class_names(model, meta)
        # Its classes are in folder order; columns are put in the taxonomy's order once, here.
        self.columns = [names.index(k) if k in names else -1 for k in KINDS]
        self.size = int(ast.literal_eval(meta.get("imgsz", "[64, 64]"))[0])
        self.input = self.session.get_inputs()[0].name
