"""Open one of our ONNX exports on CPU with onnxruntime, and read the classes it was trained on."""

from __future__ import annotations

import ast
from pathlib import Path

from wastesort.errors import WastesortError
from wastesort.world.taxonomy import KINDS

MODELS_DIR = Path(__file__).resolve().parents[3] / "models"
SHIPPED_DETECTOR = MODELS_DIR / "garbagenet-yolo11n-seg-320.onnx"
SHIPPED_KINDS_MODEL = MODELS_DIR / "garbagenet-kinds-cls-64.onnx"
SHIPPED_MATERIALS_MODEL = MODELS_DIR / "materials-efficientnet-lite0-160.onnx"
# The detector trained on from the shipped one with real photos: it finds items in photos that
# the renders' detector misses, and is behind it on renders (models/MODEL_CARD.md), so the
# stations keep the other.
SHIPPED_PHOTO_DETECTOR = MODELS_DIR / "garbagenet-photos-yolo11n-seg-320.onnx"


def open_session(model: Path, threads: int):
    """(session, metadata) for an ONNX file; a missing or corrupt file is a one-line error."""
    import onnxruntime as ort

    model = Path(model)
    if not model.is_file():
        raise WastesortError(f"{model}: model file not found")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.log_severity_level = 3
    # Idle threads would spin for a while after each run, taking the cores from the next stage
    # (the detector and the kind classifier take turns, and GrabCut runs between them).
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        session = ort.InferenceSession(str(model), opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own types for corrupt files
        first = str(e).strip().splitlines()[0][:160]
        raise WastesortError(f"{model}: not a loadable ONNX model ({first})") from None
    return session, session.get_modelmeta().custom_metadata_map


def class_names(model: Path, meta: dict) -> list[str]:
    """The export's classes in its own order (the taxonomy's when it names none); each must be
    one of the taxonomy's kinds."""
    names = list(ast.literal_eval(meta["names"]).values()) if "names" in meta else list(KINDS)
    unknown = [n for n in names if n not in KINDS]
    if unknown:
        raise WastesortError(f"{model}: classes {unknown} are not taxonomy kinds")
    return names
