"""Names each detected item's material from its patch of the photo: an ImageNet-pretrained
EfficientNet-Lite0 fine-tuned on real photos and our renders (`perceive/train_materials.py`),
exported to ONNX and run with onnxruntime only. It reads the plain box (`kind_crops.item_crop`
without the mask's fade): a real photo's mask is the detector's guess, and the fade would
carry that guess into the material.

The ONNX file says what it is in its metadata: `task` "materials", `names` (the materials in its
output order, a Python list literal) and `imgsz`. Its input is RGB in [0, 1]; the network's own
normalisation is inside the graph.
"""

from __future__ import annotations

import ast
from pathlib import Path

from wastesort.errors import WastesortError
from wastesort.perceive.onnx_model import open_session
from wastesort.perceive.patch_classifier import PatchClassifier
from wastesort.world.taxonomy import Material

MATERIALS: tuple[Material, ...] = tuple(Material)


class MaterialClassifier(PatchClassifier):
    labels = MATERIALS

    def __init__(self, model: Path, threads: int = 2, mirrored: bool = True):
        """`mirrored`: average each patch's reading with its mirror image's."""
        self.session, meta = open_session(model, threads)
        self.mirrored = mirrored
        if meta.get("task") != "materials" or "names" not in meta:
            raise WastesortError(f"{model}: not a material classifier (task {meta.get('task')!r})")
        names = ast.literal_eval(meta["names"])
        unknown = sorted(set(names) - {m.value for m in MATERIALS})
        if unknown:
            raise WastesortError(f"{model}: unknown material {unknown[0]!r} in its names")
        # Columns in the taxonomy's order; a material the model does not know reads 0.
        self.columns = [names.index(m.value) if m.value in names else -1 for m in MATERIALS]
        self.size = int(meta.get("imgsz", 160))
        self.input = self.session.get_inputs()[0].name
