"""What the kind and material classifiers share: an ONNX classifier reading one square patch
an item (`kind_crops.item_crop`), as it is and mirrored, its columns put in our order once."""

from __future__ import annotations

import numpy as np

from wastesort.perceive.kind_crops import item_crop


class PatchClassifier:
    """A subclass sets `session`, `input`, `size`, `mirrored`, `labels` (our order) and
    `columns` (each label's column in the model's output, -1 where it has none)."""

    session: object
    input: str
    size: int
    mirrored: bool
    labels: tuple
    columns: list[int]

    def patches(self, rgb: np.ndarray, boxes, masks=None) -> np.ndarray:
        """(n, size, size, 3) uint8 patches for n boxes (xyxy, image pixels) and their masks
        (None: the plain box) in one image."""
        if len(boxes) == 0:
            return np.zeros((0, self.size, self.size, 3), np.uint8)
        masks = [None] * len(boxes) if masks is None else masks
        return np.stack([item_crop(rgb, b, m, self.size) for b, m in zip(boxes, masks)])

    def probabilities(self, patches: np.ndarray) -> np.ndarray:
        """(n, len(labels)) probabilities in our order, one batch for all; a label the model
        does not know reads 0."""
        if len(patches) == 0:
            return np.zeros((0, len(self.labels)), np.float32)
        x = patches.transpose(0, 3, 1, 2).astype(np.float32) / 255.0
        if self.mirrored:
            x = np.concatenate([x, x[..., ::-1]])
        (p,) = self.session.run(None, {self.input: x})
        if self.mirrored:
            p = (p[: len(patches)] + p[len(patches) :]) / 2
        cols = np.array(self.columns)
        return np.where(cols >= 0, p[:, np.maximum(cols, 0)], 0.0)
