"""Train a YOLO11-seg detector, or a YOLO11-cls kind classifier, from scratch on our synthetic
data and export it to ONNX.

Needs the `[train]` extra (Ultralytics + torch); nothing else in wastesort imports torch. It runs
with no network: Ultralytics is kept offline, given a private config folder with sync off, and
handed a local font (matplotlib's DejaVuSans, saved as the Arial.ttf it would otherwise fetch).
The architecture comes from its yaml, or from one of our own checkpoints: nothing is downloaded.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from wastesort.errors import ConfigError, WastesortError

MOST_HOURS = 1000.0  # a cap on training's wall time beyond which no cap is meant


@dataclass(frozen=True)
class TrainResult:
    onnx: Path
    seconds: float
    epochs: int
    imgsz: int
    device: str


def _offline_ultralytics(workdir: Path) -> None:
    cfg = workdir / "ultralytics_config"
    cfg.mkdir(parents=True, exist_ok=True)
    os.environ["YOLO_OFFLINE"] = "1"
    os.environ["YOLO_CONFIG_DIR"] = str(cfg)
    import matplotlib

    font = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
    for name in ("Arial.ttf", "Arial.Unicode.ttf"):
        if not (cfg / name).exists():
            shutil.copy(font, cfg / name)


def combined_data_yaml(sets: list[Path], workdir: Path) -> Path:
    """One data.yaml over several `wastesort dataset` folders (their splits pooled), so a new
    set adds to the old one instead of replacing it."""
    for d in sets:
        if not (d / "data.yaml").is_file():
            raise WastesortError(
                f"{d / 'data.yaml'}: not found; make the set with `wastesort dataset`"
            )
    if len(sets) == 1:
        return sets[0] / "data.yaml"
    import yaml

    first = yaml.safe_load((sets[0] / "data.yaml").read_text())
    for d in sets[1:]:
        if yaml.safe_load((d / "data.yaml").read_text())["names"] != first["names"]:
            raise WastesortError(f"{d / 'data.yaml'}: its classes differ from {sets[0]}'s")
    pooled = {
        split: [str((d / "images" / split).resolve()) for d in sets]
        for split in ("train", "val", "test")
    }
    workdir.mkdir(parents=True, exist_ok=True)
    out = workdir / "data.yaml"
    out.write_text(yaml.safe_dump(pooled | {"names": first["names"]}, sort_keys=False))
    return out


def classify_folder(sets: list[Path]) -> Path:
    """A classifier trains on one patch folder (`wastesort kind-crops`), train/ and val/ inside."""
    if len(sets) != 1:
        raise ConfigError("data", f"a classifier trains on one patch folder, got {len(sets)}")
    for split in ("train", "val"):
        if not (sets[0] / split).is_dir():
            raise WastesortError(
                f"{sets[0] / split}: not found; cut the patches with `wastesort kind-crops`"
            )
    return sets[0]


def train(
    data: Path | list[Path],
    out: Path,
    epochs: int,
    imgsz: int = 320,
    model: str = "yolo11n-seg.yaml",
    batch: int = 16,
    device: str = "cpu",
    workdir: Path = Path("runs"),
    hours: float | None = None,
) -> TrainResult:
    """`hours` caps the wall time; Ultralytics then fits its learning-rate schedule to it.
    `model` is an architecture yaml (from scratch) or one of our own .pt checkpoints: a -seg one
    trains a detector on `wastesort dataset` folders (several are pooled), a -cls one a kind
    classifier on a `wastesort kind-crops` folder."""
    sets = [data] if isinstance(data, Path) else list(data)
    if epochs < 1:
        raise ConfigError("epochs", f"must be >= 1, got {epochs}")
    if imgsz < 32 or imgsz % 32:
        raise ConfigError("imgsz", f"must be a multiple of 32, got {imgsz}")
    if batch < 1:
        raise ConfigError("batch", f"must be >= 1, got {batch}")
    if hours is not None and not 0 < hours <= MOST_HOURS:
        raise ConfigError("hours", f"must be in (0, {MOST_HOURS}], got {hours}")
    if model.endswith(".pt") and not Path(model).is_file():
        raise WastesortError(f"{model}: checkpoint not found")
    for d in sets:  # before the extra is looked for: a wrong folder is the first thing to say
        if not ((d / "data.yaml").is_file() or (d / "train").is_dir()):
            raise ConfigError("data", f"{d}: not a set made by `wastesort dataset` or "
                              "`wastesort kind-crops`")  # fmt: skip
    _offline_ultralytics(workdir.resolve())
    try:
        from ultralytics import YOLO, settings
    except ImportError:
        raise WastesortError(
            "training needs the [train] extra: pip install -e '.[train]'"
        ) from None
    settings.update({"sync": False})
    t0 = time.perf_counter()
    net = YOLO(model)
    options = {}
    if net.task == "classify":
        data_arg = classify_folder(sets)
        # Our patches are already jittered in place and scale (`kind-crops`); ImageNet's random
        # resized crop on top stretches them by up to 4/3, and length against width is what
        # tells a drink can from an aerosol can, the pair the classifier confused most.
        options["scale"] = 0.0
        if model.endswith(".pt"):
            # Training on from our checkpoint: a restart at the full rate with warm-up undid the
            # first 8 of 18 epochs (validation top-1 0.818 → 0.623 → 0.870 at the end). Only
            # measured for the classifier; a detector trains on with Ultralytics' own choice.
            options |= {"optimizer": "SGD", "lr0": 0.002, "warmup_epochs": 0.0}
    else:
        data_arg = combined_data_yaml(sets, workdir)
    net.train(
        data=str(data_arg),
        epochs=epochs,
        imgsz=imgsz,
        batch=batch,
        device=device,
        project=str(workdir.resolve()),
        name="train",
        exist_ok=True,
        pretrained=model if model.endswith(".pt") else False,  # ours, never a download
        amp=device != "cpu",
        plots=False,
        verbose=False,
        workers=2,
        cache="ram",  # a CPU run would otherwise spend a good part of each epoch decoding PNGs
        **({"time": hours} if hours else {}),
        **options,
    )
    epochs_run = net.trainer.epoch + 1  # fewer than asked when `hours` stopped it
    best = workdir.resolve() / "train" / "weights" / "best.pt"
    exported = Path(YOLO(str(best)).export(format="onnx", dynamic=True, imgsz=imgsz, simplify=True))
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(exported, out)
    # The checkpoint goes beside the export, so a later run (or a GPU) can train on from it.
    shutil.copy(best, out.with_suffix(".pt"))
    return TrainResult(out, time.perf_counter() - t0, epochs_run, imgsz, device)
