"""The `wastesort` command line. User errors print one line naming the field or file, exit 2."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import typer  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

from wastesort.errors import ConfigError, WastesortError  # noqa: E402
from wastesort.perceive.onnx_model import (  # noqa: E402
    SHIPPED_DETECTOR,
    SHIPPED_KINDS_MODEL,
    SHIPPED_MATERIALS_MODEL,
    SHIPPED_PHOTO_DETECTOR,
)

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Robotic waste sorting in MuJoCo: see, grasp, place or toss into the right bin.",
)
bench_app = typer.Typer(no_args_is_help=True, help="Measure the system: speeds, rates, accuracies.")
app.add_typer(bench_app, name="bench")
console = Console()

STATION_HELP = "conveyor | pedestals | floor"
FAULT_OPTION = typer.Option(
    None, "--fault", help="NAME=RATE, repeatable: a fault injected into every run "
    "(camera_dropout, depth_holes, depth_noise, detector_miss, mislabel, vlm_timeout, "
    "vlm_garbage, slippery, heavy, belt_jump, base_push; docs/RELIABILITY.md).")


def faults_given(texts: list[str] | None) -> tuple:
    from wastesort.runs.faults import parse_fault

    return tuple(parse_fault(t) for t in texts or ())
LAYOUT_HELP = "TOML or YAML file of conveyor layout fields (bins, belt, camera, ...)."
RUN_THROW_DEFAULT = "arc"  # RunConfig.throw
TOSS_THROW_DEFAULT = "line"  # TossBench.throw
THROW_HELP = "line (the conveyor paper's move_L toss) | arc (let go at the end of one joint move)"
RUN_THROW_HELP = (
    "arc (let go at the end of one joint move) | line (conveyor: the conveyor paper's move_L) | "
    "keyframes (pedestals: DrakeSort's keyframed swing)"
)


def report(result: dict, as_json: bool, title: str, skip: tuple[str, ...] = ()) -> None:
    """One JSON object on stdout, or a table of measure → value for a person."""
    if as_json:
        print(json.dumps(result))
        return
    table = Table(title=title)
    table.add_column("measure")
    table.add_column("value", justify="right")
    for k, v in result.items():
        if k not in skip:
            table.add_row(k, str(v))
    console.print(table)


def with_bar(label: str, total: int, job):
    """job(advance) under a progress bar on stderr that leaves stdout to the result and vanishes
    when done; returns what job returns."""
    from rich.progress import Progress

    bar = Progress(transient=True, console=Console(stderr=True))
    task = bar.add_task(label, total=total)
    with bar:
        return job(lambda n: bar.advance(task, n))


# The models that ship with the package load as the commands use them; a user's own is loaded
# once more up front.
SHIPPED_MODELS = {m.resolve() for m in (SHIPPED_DETECTOR, SHIPPED_PHOTO_DETECTOR,
                                        SHIPPED_KINDS_MODEL, SHIPPED_MATERIALS_MODEL)}  # fmt: skip
# Every whole-number option (seeds, counts, sizes) is at most this: numpy's legacy seeds and
# int32 indices both stop here, and no count of episodes or images comes near it.
MAX_COUNT = 2**32 - 1
OUTPUT_PATHS = ("out", "video")  # the path options a command writes; it reads every other one


def option_names(fn) -> dict[str, str]:
    """Each parameter of a command → its option as the user types it, named as the settings'
    fields are (`bin_index` → `bin`, `vlm_api_key_file` as it is, `as_json` → `json`)."""
    import inspect

    names = {}
    for name, p in inspect.signature(fn).parameters.items():
        decls = getattr(p.default, "param_decls", None) or ()
        longs = [d for d in decls if d.startswith("--")]
        names[name] = longs[0][2:].replace("-", "_") if longs else name
    return names


def check_options(options: dict, names: dict[str, str] | None = None) -> None:
    """What every command asks of its options before it starts: each path it reads exists,
    each one it writes is not under a regular file, each number is finite. A file given to an
    option the other options leave unused (`--model` with truth masks) is checked all the same:
    it is a mistake the user wants to hear of."""
    for key, value in options.items():
        name = (names or {}).get(key, key)
        for v in value if isinstance(value, (list, tuple)) else (value,):
            if isinstance(v, float) and not math.isfinite(v):
                raise ConfigError(name, f"must be a finite number, got {v}")
            if isinstance(v, int) and not isinstance(v, bool) and not 0 <= v <= MAX_COUNT:
                raise ConfigError(name, f"must be a whole number from 0 to {MAX_COUNT}, got {v}")
            if not isinstance(v, Path):
                continue
            if key in OUTPUT_PATHS:
                blocked = next((p for p in v.parents if p.exists() and not p.is_dir()), None)
                if blocked is not None:
                    raise ConfigError(name, f"cannot write {str(v)!r}: {str(blocked)!r} is a file")
            elif not v.exists():
                raise ConfigError(name, f"no such file or folder: {str(v)!r}")
            elif key == "model" and v.resolve() not in SHIPPED_MODELS:
                from wastesort.perceive.onnx_model import open_session

                open_session(v, threads=1)  # a model of one's own loads, used or not


def one_line(text: str) -> str:
    return text.replace("\r", "\\r").replace("\n", "\\n")


def user_errors(fn):
    """Check the options (`check_options`), then run; turn a WastesortError into its one-line
    message on stderr and exit code 2, and Ctrl-C into one line and 130 (what a long command
    wrote stays, for the same command to resume)."""

    names = option_names(fn)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            check_options(kwargs, names)
            return fn(*args, **kwargs)
        except WastesortError as e:
            print(f"wastesort: {one_line(str(e))}", file=sys.stderr)
            raise typer.Exit(2) from None
        except KeyboardInterrupt:
            print("wastesort: interrupted; the same command resumes", file=sys.stderr)
            raise typer.Exit(130) from None

    return wrapper


WORKERS_HELP = "Local Dask worker processes, one task each at a time (1: one after another, here)."
SCHEDULER_OPTION = typer.Option(
    None, help="tcp://HOST:PORT of a running Dask scheduler to run the tasks on (--workers is "
    "then the cluster's)."
)
CLUSTER_OPTION = typer.Option(
    None, help="slurm | pbs: start Dask workers as batch jobs with dask-jobqueue."
)
CLUSTER_CONFIG_OPTION = typer.Option(
    None, help="YAML for --cluster: cores, memory, walltime, jobs, queue, … "
    "(docs/cluster.example.yaml)."
)


def episodes_under_a_bar(masks: str, model: Path, total: int, as_json: bool, title: str,
                         job) -> None:  # fmt: skip
    """Load the detector here first where the masks come from it, so a bad model fails before
    any episode starts; then `job(model as the workers find it, advance)` under a progress bar,
    and its result reported."""
    if masks == "model":
        from wastesort.perceive.detector import Detector

        Detector(model, threads=1)
    worker_model = for_workers(model)
    result = with_bar("episodes", total, lambda advance: job(worker_model, advance))
    report(result, as_json, title)


def for_workers(model: Path) -> Path | None:
    """The shipped detector as None, which each worker finds in its own install; another model
    by its path, the same on every worker's machine."""
    return None if Path(model).resolve() == SHIPPED_DETECTOR.resolve() else model


def where_to_run(workers: int, scheduler: str | None, cluster: str | None,
                 cluster_config: Path | None):  # fmt: skip
    """The tasks' `Where`, checked before anything runs."""
    from wastesort.tasks import Where

    where = Where(workers, scheduler, cluster, cluster_config)
    where.validate()
    return where


@app.command("fetch-robots")
@user_errors
def fetch_robots() -> None:
    """Fetch the stations' four Menagerie robots into the package's cache once (an install step
    of `make run` and `make test`); with MENAGERIE_ROOT set, check that copy and fetch nothing."""
    from wastesort.world.robot_cache import describe, ensure_robots

    def announce(names: tuple[str, ...], where: Path) -> None:
        print(f"fetching robot models {', '.join(names)} into {where} (once)", flush=True)

    print(describe(ensure_robots(progress=announce)))


@app.command()
@user_errors
def render(
    station: str = typer.Option("conveyor", help=STATION_HELP),
    seed: int = typer.Option(0, help="Seeds items, looks, lights and camera jitter."),
    out: Path = typer.Option(Path("out/render"), help="Folder for per-camera PNGs and scene.json."),
    config: Path | None = typer.Option(None, help="TOML or YAML file overriding layout fields."),
) -> None:
    """Build a station, let it settle, and write rgb/depth/seg PNGs per camera and scene.json."""
    from wastesort import stations
    from wastesort.sense.snapshot import write_snapshot
    from wastesort.world.config_file import station_layout

    t0 = time.perf_counter()
    layout = station_layout(station, config)
    st = stations.build(station, layout, seed)
    result = write_snapshot(station, st, seed, out)
    wall = time.perf_counter() - t0

    table = Table(
        title=f"{station} (seed {seed}): {len(st.scene.items)} items, "
        f"{len(st.scene.bins)} bins, rendered in {wall:.1f} s"
    )
    table.add_column("camera")
    table.add_column("size")
    table.add_column("items in view", justify="right")
    table.add_column("files")
    for f in result.frames:
        table.add_row(
            f.camera,
            f"{f.rgb.shape[1]}×{f.rgb.shape[0]}",
            str(result.items_visible[f.camera]),
            str(out / f.camera) + "/{rgb,depth,seg}.png",
        )
    console.print(table)
    kinds = sorted({it.kind for it in st.scene.items})
    console.print(f"item kinds in the scene: {', '.join(kinds)}")
    console.print(f"ground truth: {out / 'scene.json'}")
    console.print(f"all cameras at a glance: {out / 'sheet.png'}")


@app.command()
@user_errors
def dataset(
    out: Path = typer.Option(..., help="Dataset folder (YOLO-seg layout plus COCO JSON)."),
    images: int = typer.Option(1000, help="Images in all (80/10/10 train/val/test)."),
    station: list[str] = typer.Option(["conveyor", "pedestals", "floor"], help=STATION_HELP),
    seed: int = typer.Option(0, help="Seeds every scene; use a new one for a fresh test set."),
    workers: int = typer.Option(2, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
    max_items: int = typer.Option(12, help="Most items in one arrangement (dense clutter)."),
    frames_per_scene: int = typer.Option(
        6, help="Arrangements rendered per scene build; fewer gives more item looks per image."
    ),
    width: int = typer.Option(640),
    height: int = typer.Option(480),
    sensor_effects: bool = typer.Option(
        True, help="Blur, noise, exposure, JPEG and other backgrounds on a share of the images."
    ),
    background_share: float = typer.Option(
        0.25, help="Of the images with sensor effects, the share given another background."
    ),
) -> None:
    """Render labelled, domain-randomised detection data; rerun to finish an interrupted run."""
    from rich.progress import Progress

    from wastesort.dataset.generate import DatasetSpec, generate, plan_jobs

    spec = DatasetSpec(
        out, images, seed, tuple(station), max_items=max_items, width=width, height=height,
        sensor_effects=sensor_effects, frames_per_scene=frames_per_scene,
        background_share=background_share,
    )  # fmt: skip
    spec.validate()
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    with Progress(console=console) as bar:
        task = bar.add_task("rendering scenes", total=len(plan_jobs(spec)))
        made, failed = generate(spec, where, progress=lambda n: bar.advance(task, n))
    console.print(f"{made} images rendered, {images - made} already there; {out / 'data.yaml'}")
    for r in failed:
        console.print(f"scene {r['scene']} failed: {r['error']}; rerun to render it again")


@app.command("photo-set")
@user_errors
def photo_set(
    images: Path = typer.Option(..., help="Real photos of one item each, a folder per material."),
    out: Path = typer.Option(..., help="Dataset folder to write (the layout of `dataset`)."),
    labels: Path | None = typer.Option(None, help="CSV of path,material instead of folders."),
    split: list[str] = typer.Option(
        [], help="SPLIT=FILE: the set's own split, the first word of each line a file name"
        " (repeat for train, val, test); without it 80/10/10 by a hash of the name.",
    ),
    workers: int = typer.Option(2, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
) -> None:
    """A detection set from real photos of single items on a plain board, each item outlined
    against the board (a pseudo-label); rerun to finish an interrupted run."""
    from rich.progress import Progress

    from wastesort.dataset.photo_set import read_split_lists, write_photo_set
    from wastesort.dataset.photos import list_photos

    photos = list_photos(images, labels)
    splits = read_split_lists(split)
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    with Progress(console=console) as bar:
        task = bar.add_task("outlining photos", total=len(photos))
        result = write_photo_set(photos, out, splits, where, lambda n: bar.advance(task, n))
    written = ", ".join(f"{n} {s}" for s, n in result.written.items())
    console.print(f"{written} photos in {out}")
    for why, n in sorted(result.left_out.items()):
        console.print(f"left out, {why}: {n}")


@app.command("kind-crops")
@user_errors
def kind_crops(
    data: list[Path] = typer.Option(
        ..., help="Dataset folder made by `wastesort dataset`; repeat to pool several."
    ),
    out: Path = typer.Option(..., help="Patch folder (train/<kind>/, val/<kind>/)."),
    size: int = typer.Option(64, help="Patch side in pixels."),
    jitters: int = typer.Option(3, help="Patches per training item, each box jittered anew."),
    seed: int = typer.Option(0),
) -> None:
    """Cut item patches from detection data to train a kind classifier on (`train --model
    yolo11n-cls.yaml`); rerun to finish an interrupted run."""
    from rich.progress import Progress

    from wastesort.dataset.kind_crops import CropSpec, export, image_count

    spec = CropSpec(tuple(data), out, size, jitters, seed)
    spec.validate()
    with Progress(console=console) as bar:
        task = bar.add_task("cutting", total=image_count(spec.sets))
        made = export(spec, progress=lambda: bar.advance(task))
    console.print(f"{made} patches written to {out}")


def kinds_model(value: str) -> Path | None:
    """--kinds: a kind classifier's ONNX file, or `detector` for the detector's own classes."""
    return None if value == "detector" else Path(value)


KINDS_HELP = "Kind classifier ONNX that names each item, or 'detector' for the detector's classes."


@app.command()
@user_errors
def train(
    data: list[Path] = typer.Option(
        ...,
        help="Dataset folder made by `wastesort dataset` (repeat to pool several), or for a"
        " classifier one `kind-crops` folder.",
    ),
    out: Path = typer.Option(SHIPPED_DETECTOR, help="ONNX file to write."),
    epochs: int = typer.Option(60),
    imgsz: int = typer.Option(320, help="Network input size (multiple of 32)."),
    batch: int = typer.Option(16),
    device: str = typer.Option("cpu", help="cpu, or a CUDA device index such as 0."),
    model: str = typer.Option(
        "yolo11n-seg.yaml",
        help="Architecture yaml (yolo11n-seg.yaml, yolo11n-cls.yaml …), or a .pt checkpoint of"
        " ours to train on from.",
    ),
    hours: float | None = typer.Option(None, help="Cap on training wall time."),
) -> None:
    """Train a YOLO11-seg detector, or with a -cls model a kind classifier on `kind-crops`
    patches, from scratch (the train extra) and export it to ONNX."""
    from wastesort.perceive.train import train as run_training

    r = run_training(data, out, epochs, imgsz, model, batch, device, hours=hours)
    console.print(
        f"trained {r.epochs} epochs at {r.imgsz} px on {r.device} in {r.seconds:.0f} s → {r.onnx}"
    )


@app.command("train-materials")
@user_errors
def train_materials(
    photos: list[Path] = typer.Option([], help="Photo set made by `photo-set` (repeat to pool)."),
    renders: list[Path] = typer.Option([], help="Set made by `dataset` (repeat to pool)."),
    out: Path = typer.Option(SHIPPED_MATERIALS_MODEL, help="ONNX file to write."),
    epochs: int = typer.Option(8),
    imgsz: int = typer.Option(160, help="Patch size (multiple of 32)."),
    batch: int = typer.Option(32),
    renders_per_set: int = typer.Option(1500, help="Most render items a split a set."),
    seed: int = typer.Option(0),
    hours: float | None = typer.Option(None, help="Cap on training wall time."),
) -> None:
    """Fine-tune the material classifier (EfficientNet-Lite0 from ImageNet weights, the train
    extra) on real photos and renders, and export it to ONNX."""
    from rich.progress import Progress

    from wastesort.perceive.train_materials import MaterialTrainSpec, gather
    from wastesort.perceive.train_materials import train_materials as run_training

    spec = MaterialTrainSpec(tuple(photos), tuple(renders), out, imgsz, epochs, batch,
                             renders_per_set=renders_per_set, seed=seed, hours=hours)  # fmt: skip
    spec.validate()
    with Progress(console=console) as bar:
        task = bar.add_task("training", total=epochs * len(gather(spec, "train").labels))
        r = run_training(spec, lambda n: bar.advance(task, n), lambda h: console.print(
            f"epoch {h['epoch']}: val accuracy real {h['real']}, renders {h['renders']}"
            f" ({h['seconds']:.0f} s)"))  # fmt: skip
    console.print(f"{r.train_patches} patches, {r.epochs} epochs in {r.seconds:.0f} s → {r.onnx}")


@app.command("eval-detector")
@user_errors
def eval_detector(
    data: Path = typer.Option(..., help="Dataset folder with coco_<split>.json."),
    model: Path = typer.Option(SHIPPED_DETECTOR, help="ONNX model."),
    kinds: str = typer.Option(str(SHIPPED_KINDS_MODEL), help=KINDS_HELP),
    refine: bool = typer.Option(True, help="Move each mask's outline onto the image's edges."),
    split: str = typer.Option(
        "test", help="train | val | test | all (a fresh set made to test on)."
    ),
    imgsz: int = typer.Option(320),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Box and mask mAP (pycocotools), per-class AP and latency per frame. An item counts under
    every kind whose score passes, as in Ultralytics' validator; `*_one_kind` under its
    likeliest kind only."""
    from wastesort.bench.detector import evaluate

    result = evaluate(data, model, split, imgsz, kinds_model(kinds), refine)
    report(
        result,
        as_json,
        f"detector on {data} ({split}, {result['images']} images)",
        skip=("per_class_ap",),
    )


def materials_model(value: str) -> Path | None:
    """--materials: a material classifier's ONNX file, or `kinds` for the kind's material."""
    return None if value == "kinds" else Path(value)


MATERIALS_HELP = (
    "Material classifier ONNX that names each item's material (the one for real photos), or"
    " 'kinds' for the material of the kind the kind classifier names."
)
# The options `detect` and `eval-materials` share, so the evaluation runs as `detect` does.
PHOTO_DETECTOR_OPTION = typer.Option(
    SHIPPED_PHOTO_DETECTOR, "--model", help="ONNX model (the one trained on with real photos)."
)
PHOTO_KINDS_OPTION = typer.Option(str(SHIPPED_KINDS_MODEL), "--kinds", help=KINDS_HELP)
PHOTO_MATERIALS_OPTION = typer.Option(str(SHIPPED_MATERIALS_MODEL), "--materials",
                                      help=MATERIALS_HELP)  # fmt: skip
PHOTO_IMGSZ_OPTION = typer.Option(320, "--imgsz")
JSON_OPTION = typer.Option(False, "--json", help="Print one JSON object and nothing else.")


# A key given as an option's value is in the process list for every user of the machine: the
# option names a file that holds it instead.
VLM_KEY_FILE_OPTION = typer.Option(
    None, help="File whose first line is the endpoint's key; else $OPENAI_API_KEY."
)


def vlm_key_file(path: Path | None) -> str | None:
    """The key file as the settings keep it, read once now so a wrong path fails before a run."""
    from wastesort.perceive.vlm import VlmSettings, api_key

    if path is None:
        return None
    api_key(VlmSettings(api_key_file=str(path)))
    return str(path)


def say_file_problem(path, problem: str | None, note: str | None = None) -> None:
    """One stderr line for a file left out (`problem`) or read with a change (`note`)."""
    if problem or note:
        verb = "left out" if problem else "read"
        print(f"wastesort: {path}: {problem or note}; {verb}", file=sys.stderr)


def evaluate_each(label: str, inputs: list, evaluate) -> list:
    """`evaluate` on each input under a progress bar, each outcome's problem or note said as
    it comes (an outcome has `path`, `problem` and, if it may, `note`)."""
    outcomes = []

    def job(advance):
        for x in inputs:
            o = evaluate(x)
            say_file_problem(o.path, o.problem, getattr(o, "note", None))
            outcomes.append(o)
            advance(1)

    with_bar(label, len(inputs), job)
    return outcomes


def photo_detector(model: Path, imgsz: int, conf: float, kinds: str, materials: str):
    from wastesort.perceive.detector import Detector

    if not 0 <= conf <= 1:
        raise ConfigError("conf", f"must be in [0, 1], got {conf}")
    return Detector(model, imgsz=imgsz, conf=conf, kinds=kinds_model(kinds),
                    materials=materials_model(materials))  # fmt: skip


@app.command()
@user_errors
def detect(
    images: list[Path] = typer.Argument(..., help="JPEG or PNG images, any size."),
    out: Path | None = typer.Option(None, help="Folder for annotated copies."),
    model: Path = PHOTO_DETECTOR_OPTION,
    kinds: str = PHOTO_KINDS_OPTION,
    materials: str = PHOTO_MATERIALS_OPTION,
    conf: float = typer.Option(0.35, help="Least score of an item kept, as reported."),
    imgsz: int = PHOTO_IMGSZ_OPTION,
    as_json: bool = JSON_OPTION,
) -> None:
    """Find garbage in your own photos: kind, material, bin, score and box of each item. A photo
    that cannot be read gives one line naming it; the others are still looked at."""
    import imageio.v3 as iio

    from wastesort.dataset.photos import read_photo
    from wastesort.perceive.annotate import draw_detections

    detector = photo_detector(model, imgsz, conf, kinds, materials)
    report = []
    for path in images:
        read = read_photo(path)
        say_file_problem(path, read.problem, read.note)
        if read.rgb is None:
            report.append({"path": str(path), "error": read.problem, "detections": []})
            continue
        rgb = read.rgb
        (found,) = detector.detect([rgb])
        # With a kind classifier the reported score is lower than the one candidates pass
        # (`Detector` docs); the threshold a user sets is on what they are shown.
        found = [d for d in found if d.score >= conf]
        report.append(
            {
                "path": str(path),
                "detections": [
                    {
                        "kind": d.kind,
                        "material": d.material.value,
                        "bin": d.bin.value,
                        "score": round(d.score, 4),
                        "box": [round(v, 1) for v in d.box],
                    }
                    for d in found
                ],
            }
        )
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            iio.imwrite(out / f"{path.stem}_detected.png", draw_detections(rgb, found))
    if as_json:
        print(json.dumps({"images": report}))
        return
    for r in report:
        kinds = ", ".join(f"{d['kind']} ({d['bin']}, {d['score']:.2f})" for d in r["detections"])
        console.print(f"{r['path']}: {kinds or 'nothing found'}")


@app.command("eval-materials")
@user_errors
def eval_materials(
    images: Path = typer.Option(..., help="Real photos, a folder per material (or see --labels)."),
    labels: Path | None = typer.Option(None, help="CSV of path,material instead of folders."),
    out: Path | None = typer.Option(None, help="Folder for summary.json, photos.jsonl and"
                                    " confusion.png."),  # fmt: skip
    model: Path = PHOTO_DETECTOR_OPTION,
    kinds: str = PHOTO_KINDS_OPTION,
    materials: str = PHOTO_MATERIALS_OPTION,
    conf: float = typer.Option(0.35, help="Least score of an item found, as `detect` shows."),
    imgsz: int = PHOTO_IMGSZ_OPTION,
    as_json: bool = JSON_OPTION,
) -> None:
    """How the runtime does on real photos of single items, exactly as `detect` runs: the share
    in which an item is found, the top detection's material accuracy, per class, confusion."""
    from wastesort.bench.materials import evaluate_photo, summarise, write_outcomes
    from wastesort.dataset.photos import list_photos

    photos = list_photos(images, labels)
    detector = photo_detector(model, imgsz, conf, kinds, materials)
    outcomes = evaluate_each("photos", photos, lambda ph: evaluate_photo(detector, ph, conf))
    summary = summarise(outcomes)
    if out is not None:
        write_outcomes(outcomes, summary, out)
    report(summary, as_json, f"materials on {images} ({summary['images']} photos)",
           skip=("confusion", "per_class"))  # fmt: skip
    if not as_json:
        for m, c in summary["per_class"].items():
            console.print(f"{m}: {c['right']} of {c['photos']} right, {c['found']} found")


@app.command("eval-clouds")
@user_errors
def eval_clouds(
    clouds: Path = typer.Option(..., help="Folder of real depth clouds (.pcd, .ply, .npy), each "
                                "a camera frame with the sensor at the origin."),  # fmt: skip
    method: str = typer.Option("gpd", help="gpd | antipodal | center"),
    hand: str = typer.Option("robotiq_2f85", help="robotiq_2f85 | panda"),
    out: Path | None = typer.Option(None, help="Folder for summary.json and clouds.jsonl."),
    seed: int = typer.Option(0),
    as_json: bool = JSON_OPTION,
) -> None:
    """Grasps on real clouds, planned as `grasp --cloud` plans them: the share of objects with
    a grasp on their own surface within the stroke, scored against the points' labels where a
    PCD has them (OSD's scheme), else against the objects found."""
    from wastesort.bench.clouds import evaluate_cloud, list_clouds, summarise, write_outcomes
    from wastesort.grasp.hand import HANDS
    from wastesort.grasp.planners import PLANNERS

    if method not in PLANNERS:
        raise ConfigError("method", f"unknown {method!r}; known: {', '.join(PLANNERS)}")
    if hand not in HANDS:
        raise ConfigError("hand", f"unknown {hand!r}; known: {', '.join(HANDS)}")
    paths, geometry = list_clouds(clouds), HANDS[hand]()
    outcomes = evaluate_each("clouds", paths, lambda p: evaluate_cloud(p, geometry, method, seed))
    summary = summarise(outcomes)
    if out is not None:
        write_outcomes(outcomes, summary, out)
    report(summary, as_json, f"grasps on {clouds} ({summary['clouds']} clouds)")


@app.command("taco-convert")
@user_errors
def taco_convert(
    annotations: Path = typer.Argument(..., help="TACO's annotations.json."),
    images: Path = typer.Option(..., help="Folder TACO's file_name paths are relative to."),
    out: Path = typer.Option(..., help="YOLO-seg dataset folder to write."),
) -> None:
    """Convert TACO's COCO annotations to YOLO-seg labels in our taxonomy."""
    from wastesort.dataset.taco_convert import convert

    r = convert(annotations, images, out)
    console.print(f"{r.images} images, {r.labels} labels → {out / 'data.yaml'}")
    if r.dropped:
        top = ", ".join(f"{k} ({v})" for k, v in r.dropped.most_common(8))
        console.print(f"dropped {sum(r.dropped.values())} annotations with no kind of ours: {top}")


@app.command("grasp")
@user_errors
def grasp_cloud(
    cloud: Path = typer.Option(..., help="Point cloud: .pcd (ascii/binary), .ply or .npy."),
    method: str = typer.Option("gpd", help="gpd (local grasps, as GPD) | antipodal | center"),
    hand: str = typer.Option("robotiq_2f85", help="robotiq_2f85 | panda"),
    out: Path | None = typer.Option(None, help="PNG drawing the best grasps."),
    best: int = typer.Option(5, help="Grasps to list and draw."),
    seed: int = typer.Option(0),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Plan grasps on a real depth camera's cloud: support plane removed, objects split."""
    from wastesort.grasp.draw import draw_grasps
    from wastesort.grasp.hand import HANDS
    from wastesort.grasp.planners import PLANNERS
    from wastesort.grasp.raw_cloud import plan_on_cloud
    from wastesort.sense.cloud_files import load_cloud

    if method not in PLANNERS:
        raise ConfigError("method", f"unknown {method!r}; known: {', '.join(PLANNERS)}")
    if hand not in HANDS:
        raise ConfigError("hand", f"unknown {hand!r}; known: {', '.join(HANDS)}")
    points = load_cloud(cloud)
    result = plan_on_cloud(points, HANDS[hand](), method, seed)
    if out is not None:
        draw_grasps(result, out, best)
    rows = [
        {
            "position": [round(float(v), 4) for v in g.position],
            "approach": [round(float(v), 4) for v in g.approach],
            "closing": [round(float(v), 4) for v in g.closing],
            "width": round(g.width, 4),
            "score": round(g.score, 4),
            "object": k,
        }
        for k, g in result.grasps[:best]
    ]
    if as_json:
        print(json.dumps({"points": result.points, "grasps": rows, "reason": result.reason}))
        return
    console.print(
        f"{result.points} points, {len(result.objects)} objects, {len(result.grasps)} grasps"
        + (f" ({result.reason})" if result.reason else "")
    )
    for i, r in enumerate(rows):
        console.print(f"{i + 1}. at {r['position']} width {r['width']} m, score {r['score']}")


@app.command("grasp-data")
@user_errors
def grasp_data(
    out: Path = typer.Option(..., help="JSONL file of grasp outcomes (appended; resumable)."),
    trials: int = typer.Option(300, help="Scenes, one executed grasp each."),
    seed: int = typer.Option(3000, help="Keep apart from the benchmark's seeds."),
    station: str = typer.Option("pedestals", help="pedestals | conveyor (heaps)"),
    explore: int = typer.Option(20, help="Pick at random among each scene's best N hands."),
    workers: int = typer.Option(1, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
) -> None:
    """Execute GPD hand candidates in simulation and record their features and outcome."""
    from wastesort.bench.grasp import GraspBench, collect_outcomes

    cfg = GraspBench("gpd", station, trials, seed)
    cfg.validate()
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    n = with_bar(
        "grasp outcomes", trials, lambda a: collect_outcomes(cfg, out, explore, a, where)
    )
    console.print(f"{n} new trials → {out}")


@app.command("fit-grasp-scorer")
@user_errors
def fit_grasp_scorer(
    data: list[Path] = typer.Option(..., help="JSONL from `wastesort grasp-data`; repeatable."),
    out: Path = typer.Option(Path("models/grasp_scorer.json"), help="Scorer to write."),
    compare: Path | None = typer.Option(
        None,
        help="A scorer to rank the same rows with, read before --out is written: does the fit "
        "beat it? (default: the shipped one)",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Fit GPD's hand scorer (logistic, cross-validated) to simulated outcomes."""
    import numpy as np

    from wastesort.grasp.scorer import (
        DEFAULT_SCORER,
        cross_validate,
        fit_logistic,
        load_outcomes,
        load_weights,
        roc_auc,
        save_scorer,
    )

    parts = [load_outcomes(d) for d in data]
    X, y = np.vstack([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    result = {"rows": len(y)} | cross_validate(X, y)
    compare = compare or DEFAULT_SCORER
    if compare.is_file():  # not fitted to these rows, unless they are the ones it was made from
        w_cmp = load_weights(compare)
        result |= {"auc_compared": round(roc_auc(X @ w_cmp, y), 4), "compared": str(compare)}
    w = fit_logistic(X, y)
    names = " ".join(f"--data {d.name}" for d in data)
    save_scorer(out, w, result, f"wastesort fit-grasp-scorer {names}")
    report(result | {"out": str(out)}, as_json, "grasp scorer")


@app.command("run")
@user_errors
def run_station(
    station: str = typer.Option("conveyor", help=STATION_HELP),
    placement: str | None = typer.Option(
        None, help="toss (the default) | place (pedestals: into the collection bin)"
    ),
    throw: str = typer.Option(RUN_THROW_DEFAULT, help=RUN_THROW_HELP),
    items: int | None = typer.Option(None, help="Stop once this many items have a fate."),
    stream_pool: int = typer.Option(
        12, help="Pedestals: items kept to set on emptied pedestals; 0: only the first three."
    ),
    minutes: float = typer.Option(2.0, help="Simulated minutes (the run stops at the first)."),
    belt_speed: float = typer.Option(0.2, help="m/s"),
    feed_rate: float = typer.Option(1.0, help="Items per second onto the belt."),
    classifier: str = typer.Option("detector", help="detector | vlm | oracle"),
    masks: str = typer.Option(
        "model", help="model (the shipped detector's) | truth (the simulator's)"
    ),
    picker: str | None = typer.Option(
        None,
        help="center | gpd | antipodal; default center (2D, the conveyor paper's) on the "
        "conveyor, antipodal (DrakeSort's) on the pedestals",
    ),
    schedule: str = typer.Option("fifo", help="fifo | nearest"),
    item_velocity: str = typer.Option(
        "belt", help="What carries a track between looks: belt (its speed) | own (each item's)."
    ),
    seed: int = typer.Option(0),
    residual: bool = typer.Option(True, help="Correct each kind's toss by the shipped residual."),
    config: Path | None = typer.Option(None, help=LAYOUT_HELP),
    out: Path | None = typer.Option(None, help="Folder for summary, events, plots (and video)."),
    video: bool = typer.Option(
        False,
        "--video",
        help="Also write run.mp4 (conveyor: overhead + side; pedestals: overview).",
    ),
    model: Path = typer.Option(SHIPPED_DETECTOR, help="ONNX detector."),
    vlm_model: str = typer.Option("gpt-4o", help="Model name at the VLM endpoint."),
    vlm_base_url: str | None = typer.Option(None, help="OpenAI-compatible endpoint."),
    vlm_api_key_file: Path | None = VLM_KEY_FILE_OPTION,
    fault: list[str] | None = FAULT_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """A station sorting closed-loop (the conveyor: what the belt brings; the pedestals: every
    item on them; the floor: a room to clean), and how it went."""
    from wastesort.perceive.vlm import VlmSettings
    from wastesort.runs.report import write_outputs
    from wastesort.runs.video import Video

    if station not in ("conveyor", "pedestals", "floor"):
        raise ConfigError("station", f"must be conveyor, pedestals or floor, not {station!r}")
    vlm = VlmSettings(vlm_model, vlm_base_url, vlm_key_file(vlm_api_key_file))
    layout_file = None if config is None else str(config)
    faults = faults_given(fault)
    if station == "floor":
        from wastesort.runs.floor import FloorRunConfig, run

        if placement not in (None, "trash"):
            raise ConfigError("placement", f"the floor robot trashes, not {placement!r}")
        placement = "trash"  # into the bins on its back
        cfg = FloorRunConfig(seed, minutes, masks, classifier, vlm, layout_file=layout_file,
                             faults=faults)  # fmt: skip
        cameras = ("overview", "head")
    elif station == "pedestals":
        from wastesort.runs.pedestals import PedestalsRunConfig, run

        placement = "toss" if placement is None else placement
        picker = "antipodal" if picker is None else picker
        cfg = PedestalsRunConfig(placement, throw, minutes, items, classifier, masks,
                                 picker, seed, stream_pool=stream_pool,
                                 residual=residual, vlm=vlm, layout_file=layout_file,
                                 faults=faults)  # fmt: skip
        cameras = ("overview",)
    else:
        from wastesort.runs.conveyor import RunConfig, run

        placement = "toss" if placement is None else placement
        picker = "center" if picker is None else picker
        cfg = RunConfig(placement, minutes, items, belt_speed, feed_rate, classifier, masks,
                        picker, schedule, seed, residual, vlm=vlm,
                        item_velocity=item_velocity, layout_file=layout_file,
                        throw=throw, faults=faults)  # fmt: skip
        cameras = ("overhead", "side")
    cfg.validate()
    if masks == "model":
        from wastesort.perceive.detector import Detector

        Detector(model, threads=1)  # a missing or broken model fails here, before the run
    if out is not None and out.exists() and not out.is_dir():
        raise ConfigError("out", f"{out} is a file, not a folder")
    recording = Video(cameras) if video else None
    result = with_bar(f"{placement} run, {minutes:g} simulated min", round(60 * minutes),
                      lambda a: run(cfg, model, out, a, recording))  # fmt: skip
    if out is not None:
        write_outputs(result, out, recording)
    skip = ("purity_by_bin", "time_budget_s")
    report(result.summary, as_json, f"{station} {placement} run, seed {seed}", skip)
    if not as_json:
        console.print(f"purity by bin: {result.summary['purity_by_bin']}")
        console.print(f"simulated seconds by state: {result.summary['time_budget_s']}")
        if out is not None:
            console.print(f"wrote {out}/ (summary.json, events.jsonl, lots.jsonl, plots)")


@app.command("move-demo")
@user_errors
def move_demo(
    station: str = typer.Option("conveyor", help=STATION_HELP),
    seed: int = typer.Option(0),
    video: Path = typer.Option(Path("out/move_demo.mp4"), help="MP4 to write."),
    camera: str | None = typer.Option(None, help="Camera to record from (default: the station's)."),
    fps: int = typer.Option(25),
) -> None:
    """Show the station's controllers at work and record them to an MP4."""
    import imageio.v2 as imageio

    from wastesort import stations
    from wastesort.errors import ConfigError
    from wastesort.runs.move_demo import DEMO_CAMERA, DEMOS, Recorder
    from wastesort.world.config_file import station_layout

    if not 1 <= fps <= 240:
        raise ConfigError("fps", f"must be in [1, 240], got {fps}")
    layout = station_layout(station)
    st = stations.build(station, layout, seed)
    camera = DEMO_CAMERA[station] if camera is None else camera
    if camera not in st.scene.cameras:
        raise ConfigError(
            "camera", f"unknown camera {camera!r}; known: {', '.join(st.scene.cameras)}"
        )
    rec = Recorder(st, camera, fps)
    t0 = time.perf_counter()
    with console.status(f"simulating the {station} demo"):
        DEMOS[station](rec)
    video.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimwrite(video, rec.frames, fps=fps, macro_block_size=1)
    console.print(
        f"{station}: {st.scene.data.time:.1f} s simulated in {time.perf_counter() - t0:.1f} s, "
        f"{len(rec.frames)} frames → {video}"
    )


@bench_app.command("motion")
@user_errors
def bench_motion(
    seed: int = typer.Option(0),
    moves: int = typer.Option(5, help="Random tracked moves per station."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Plan/IK/controller speed, tracking error, limit violations, whole-body base shares."""
    from wastesort.bench.motion import run

    result = run(seed, moves)
    report(result, as_json, "motion benchmark")


@bench_app.command("perception")
@user_errors
def bench_perception(
    station: str = typer.Option("pedestals", help=STATION_HELP),
    trials: int = typer.Option(20, help="Scenes, each with a new seed."),
    seed: int = typer.Option(1000, help="Use seeds the detector was not trained on."),
    classifier: str = typer.Option("detector", help="detector | vlm | oracle"),
    masks: str = typer.Option("model", help="model (the detector's) | truth (the simulator's)"),
    model: Path = typer.Option(SHIPPED_DETECTOR, help="ONNX detector."),
    vlm_model: str = typer.Option("gpt-4o", help="Model name at the VLM endpoint."),
    vlm_base_url: str | None = typer.Option(
        None, help="OpenAI-compatible endpoint; else $OPENAI_BASE_URL."
    ),
    vlm_api_key_file: Path | None = VLM_KEY_FILE_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Centroid error, single-view vs fused material accuracy, and latency of perception."""
    from wastesort.bench.perception import PerceptionBench, run, setup
    from wastesort.perceive.vlm import VlmSettings

    cfg = PerceptionBench(
        station,
        trials,
        seed,
        classifier,
        masks,
        vlm=VlmSettings(vlm_model, vlm_base_url, vlm_key_file(vlm_api_key_file)),
    )
    detector, labeller = setup(cfg, model)
    result = with_bar("perception trials", trials, lambda a: run(cfg, detector, labeller, a))
    report(result, as_json, f"perception on {station} ({trials} trials, {classifier} labels)")


@bench_app.command("grasp")
@user_errors
def bench_grasp(
    method: list[str] = typer.Option(
        ["center"], help="gpd | antipodal | center; repeat to compare"
    ),
    station: str = typer.Option("pedestals", help="pedestals (one item each) | conveyor (heaps)"),
    trials: int = typer.Option(20, help="Picks, each in a new scene (the same scenes per method)."),
    seed: int = typer.Option(2000),
    masks: str = typer.Option("truth", help="truth (the simulator's) | model (the detector's)"),
    model: Path = typer.Option(SHIPPED_DETECTOR, help="ONNX detector, with --masks model."),
    force: float = typer.Option(20.0, help="Grip force the pads hold, N."),
    objects: str = typer.Option(
        "items",
        help="items (the station's waste) | props (one mug, bucket or open box a trial, in turn:"
        " wider than the stroke, to be taken by a rim, a wall or a handle)",
    ),
    out: Path | None = typer.Option(
        None, help="JSONL of every trial, appended as each finishes; a rerun resumes."
    ),
    workers: int = typer.Option(1, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Plan on the perceived cloud, then pick with the simulated arm: success, rates, speed.

    With one --method the JSON is that method's result; with several, {"runs": [...]}.
    """
    from wastesort.bench.grasp import GraspBench, run

    cfgs = [GraspBench(m, station, trials, seed, masks, force, objects=objects) for m in method]
    for cfg in cfgs:
        cfg.validate()
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    results = []
    for cfg in cfgs:
        results.append(
            with_bar(f"{cfg.method} grasps", trials,
                     lambda a, c=cfg: run(c, for_workers(model), a, where, out))  # fmt: skip
        )
    if as_json:
        print(json.dumps(results[0] if len(results) == 1 else {"runs": results}))
        return
    for r in results:
        report(r, False, f"{r['method']} grasps on {station}, {objects} ({trials} trials)")


@bench_app.command("toss")
@user_errors
def bench_toss(
    trials: int = typer.Option(30, help="Throws, each of one item picked off the stopped belt."),
    seed: int = typer.Option(5000),
    residual: bool = typer.Option(
        True, help="Correct each kind's speed by models/toss_residual.json."
    ),
    grip: float = typer.Option(15.0, help="Grip force, N."),
    throw: str = typer.Option(TOSS_THROW_DEFAULT, help=THROW_HELP),
    workers: int = typer.Option(1, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
    out: Path | None = typer.Option(
        None, help="JSONL of every throw (input of fit-toss-residual), appended as each "
        "finishes; a rerun resumes."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Pick and throw at the conveyor's bins: accuracy, landing error, measured release noise."""
    from wastesort.bench.toss import TossBench, run

    cfg = TossBench(trials, seed, residual, grip, throw)
    cfg.validate()
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    result = with_bar("tosses", trials, lambda a: run(cfg, a, where, out))
    report(result, as_json, f"tosses ({trials} trials)")


@bench_app.command("throw-grid")
@user_errors
def bench_throw_grid(
    throw: str = typer.Option("arc", help="arc (ours) | keyframes (DrakeSort's)"),
    trials: int = typer.Option(3, help="Throws per target, the kinds taken in turn."),
    kind: list[str] | None = typer.Option(
        None, help="Item kinds (default: cardboard_box, drink_carton, food_can, for the paper's "
        "cracker box, sugar box and soup can)."
    ),
    seed: int = typer.Option(9500),
    target: list[int] | None = typer.Option(
        None, help="Rows of Table I to throw at, 0–19 (default: all 20)."
    ),
    residual: bool = typer.Option(
        True, help="arc: correct each kind's speed by models/toss_residual_iiwa14.json."
    ),
    workers: int = typer.Option(1, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
    out: Path | None = typer.Option(
        None, help="Folder for throw_grid.jsonl (input of fit-toss-residual) and throw_grid.png."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """DrakeSort's Table I on the iiwa: S1, S2 and landing error at its 20 targets."""
    from wastesort.bench.throw_grid import STAND_INS, ThrowGridBench, run

    cfg = ThrowGridBench(throw, trials, tuple(kind or STAND_INS), seed, residual,
                         targets=tuple(target) if target else None)  # fmt: skip
    cfg.validate()
    if out is not None and out.exists() and not out.is_dir():
        raise ConfigError("out", f"{out} is a file, not a folder")
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    result = with_bar("throws", len(cfg.cells()) * trials, lambda a: run(cfg, a, where, out))
    if as_json:
        print(json.dumps(result))
        return
    cells = result.pop("cells")
    report(result, False, f"throw-grid, {throw} ({trials} per target)")
    table = Table("target", "x", "y", "S1", "S2", "landing error (m)", "not thrown")
    if throw == "keyframes":
        for col in ("opt_dist", "opt_lift", "v_throw", "T_swing", "paper's (dist, lift, v, T)"):
            table.add_column(col)
    for c in cells:
        err = c["landing_error_m_median"]
        share = ["–" if c[k] is None else f"{c[k]:.2f}" for k in ("s1", "s2")]
        row = [c["direction"], f"{c['x']:g}", f"{c['y']:g}", *share,
               "–" if err is None else f"{err:.3f}", "; ".join(c["not_thrown"])]  # fmt: skip
        if throw == "keyframes":
            p = c["paper"]
            row += [str(c.get(k, "–")) for k in ("opt_dist", "opt_lift", "v_throw", "t_swing")]
            row.append(f"{p['opt_dist']}, {p['opt_lift']}, {p['v_throw']}, {p['t_swing']}")
        table.add_row(*row)
    console.print(table)


@app.command("toss-sweep")
@user_errors
def toss_sweep(
    out: Path = typer.Option(Path("out/toss_theta_sweep.png"), help="Figure to write."),
    bin_index: int = typer.Option(1, "--bin", help="Which of the conveyor's bins: 0, 1 or 2."),
    scale: list[float] = typer.Option([1.0, 5.0, 10.0], help="Multiples of the release noise."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Chance of landing in the bin against release elevation θ (the conveyor paper's Fig. 8)."""
    from wastesort.bench.toss import theta_sweep
    from wastesort.toss.ballistics import ReleaseNoise
    from wastesort.toss.plot import plot_theta_sweep

    if bin_index not in (0, 1, 2):
        raise ConfigError("bin", f"must be 0, 1 or 2, got {bin_index}")
    if not scale or not all(0 < k <= 100 for k in scale):
        raise ConfigError("scale", f"each must be in (0, 100], got {scale}")
    base = ReleaseNoise()
    noises = {
        f"noise x{k:g}": ReleaseNoise(*(k * getattr(base, f) for f in base.__dataclass_fields__))
        for k in scale
    }
    sweep = theta_sweep(noises, bin_index)
    plot_theta_sweep(sweep, out)
    report(sweep["best_theta_deg"] | {"out": str(out)}, as_json, "θ sweep: best θ (deg)")


@app.command("fit-toss-residual")
@user_errors
def fit_toss_residual(
    data: Path = typer.Option(
        ..., help="JSONL from `wastesort bench toss --out` or `bench throw-grid --out`."
    ),
    out: Path = typer.Option(Path("models/toss_residual.json"), help="Table to write."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Fit each kind's flight ratio (real over drag-free speed) from simulated throws."""
    from wastesort.text_files import read_text
    from wastesort.toss.residual import fit_residual, save_residual

    if not data.is_file():
        raise WastesortError(f"{data}: no such file; make it with `wastesort bench toss --out`")
    rows = []
    for i, line in enumerate(read_text(data, "data").splitlines(), 1):
        try:
            rows.append(json.loads(line))
        except ValueError as e:
            raise WastesortError(f"{data}:{i}: not JSON ({e})") from None
    residual, per_kind = fit_residual(rows)
    if not residual.ratios:
        raise WastesortError(f"{data}: no kind has enough landed throws to fit")
    save_residual(out, residual, per_kind, f"wastesort fit-toss-residual --data {data.name}")
    report({"kinds": len(residual.ratios), "ratios": residual.ratios, "out": str(out)}, as_json,
           "toss residual")  # fmt: skip


@bench_app.command("run")
@user_errors
def bench_run(
    station: str = typer.Option("conveyor", help=STATION_HELP),
    episodes: int = typer.Option(4, help="Episodes per placement, each with its own seed."),
    workers: int = typer.Option(1, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
    seed: int = typer.Option(7000, help="Episode i runs with seed + i."),
    out: Path = typer.Option(Path("out/bench_run.jsonl"), help="Results, one row per episode."),
    placement: list[str] | None = typer.Option(None, help="toss and/or place (both by default)"),
    throw: str = typer.Option(RUN_THROW_DEFAULT, help=RUN_THROW_HELP),
    minutes: float = typer.Option(2.0, help="Simulated minutes per episode."),
    items: int | None = typer.Option(None, help="Each episode stops once this many have a fate."),
    stream_pool: int = typer.Option(
        12, help="Pedestals: items kept to set on emptied pedestals; 0: only the first three."
    ),
    belt_speed: float = typer.Option(0.2, help="m/s"),
    feed_rate: float = typer.Option(1.0, help="Items per second onto the belt."),
    masks: str = typer.Option("model", help="model | truth"),
    classifier: str = typer.Option("detector", help="detector | oracle"),
    picker: str | None = typer.Option(
        None, help="center | gpd | antipodal (default: center, conveyor; antipodal, pedestals)"
    ),
    schedule: str = typer.Option("fifo", help="fifo | nearest"),
    item_velocity: str = typer.Option("belt", help="belt | own"),
    config: Path | None = typer.Option(None, help=LAYOUT_HELP),
    model: Path = typer.Option(SHIPPED_DETECTOR, help="ONNX detector."),
    fault: list[str] | None = FAULT_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Episodes of a station's closed loop as Dask tasks, resumable; means with 95 % intervals."""
    from wastesort.bench.episodes import EpisodeBench, run_episodes
    from wastesort.runs.conveyor import RunConfig
    from wastesort.runs.pedestals import PedestalsRunConfig

    if station not in ("conveyor", "pedestals", "floor"):
        raise ConfigError("station", f"must be conveyor, pedestals or floor, not {station!r}")
    if classifier == "vlm":
        raise ConfigError(
            "classifier", "bench run takes detector or oracle; vlm runs one at a time"
        )
    layout_file = None if config is None else str(config)
    faults = faults_given(fault)
    if station == "floor":
        from wastesort.runs.floor import FloorRunConfig

        placement = placement or ["trash"]
        cfg = FloorRunConfig(minutes=minutes, masks=masks, classifier=classifier, items=items,
                             layout_file=layout_file, faults=faults)  # fmt: skip
    elif station == "pedestals":
        placement = placement or ["toss", "place"]
        cfg = PedestalsRunConfig(throw=throw, minutes=minutes, items=items, classifier=classifier,
                                 masks=masks, picker="antipodal" if picker is None else picker,
                                 stream_pool=stream_pool, layout_file=layout_file,
                                 faults=faults)  # fmt: skip
    else:
        placement = placement or ["toss", "place"]
        cfg = RunConfig(
            minutes=minutes, items=items, belt_speed=belt_speed, feed_rate=feed_rate,
            classifier=classifier,
            masks=masks, picker="center" if picker is None else picker, schedule=schedule,
            item_velocity=item_velocity, layout_file=layout_file, throw=throw, faults=faults,
        )  # fmt: skip
    bench = EpisodeBench(episodes, seed, tuple(placement), cfg)
    bench.validate()
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    episodes_under_a_bar(masks, model, episodes * len(placement), as_json,
                         f"{station} episodes ({episodes} × {', '.join(placement)})",
                         lambda m, a: run_episodes(bench, out, m, where, a))  # fmt: skip


@bench_app.command("faults")
@user_errors
def bench_faults(
    station: str = typer.Option("conveyor", help=STATION_HELP),
    fault: list[str] | None = typer.Option(
        None, "--fault", help="A fault to measure (repeatable); every one the station takes if "
        "none: each at its three rates (docs/RELIABILITY.md)."),
    episodes: int = typer.Option(3, help="Episodes a cell, the same seeds in every cell."),
    minutes: float = typer.Option(1.0, help="Simulated minutes per episode."),
    seed: int = typer.Option(7000, help="Episode i runs with seed + i."),
    masks: str = typer.Option("model", help="model | truth"),
    workers: int = typer.Option(1, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
    out: Path = typer.Option(Path("out/bench_faults.jsonl"), help="Results, one row a task."),
    model: Path = typer.Option(SHIPPED_DETECTOR, help="ONNX detector."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """The fault table: a station's episodes under each fault at three rates, against the same
    seeds without faults: items sorted an hour kept, accuracy, invariants."""
    from wastesort.bench.episodes import run_config
    from wastesort.bench.faults import FaultBench, fault_table

    cfg = run_config(station, minutes=minutes, masks=masks)
    bench = FaultBench(cfg, station, episodes, seed, tuple(fault or ()))
    bench.validate()
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    episodes_under_a_bar(masks, model, episodes * (1 + len(bench.cells())), as_json,
                         f"{station} under faults ({episodes} episodes a cell)",
                         lambda m, a: fault_table(bench, out, m, where, a))  # fmt: skip


@bench_app.command("soak")
@user_errors
def bench_soak(
    station: str = typer.Option("conveyor", help=STATION_HELP),
    episodes: int = typer.Option(200, help="Short episodes, one after another in this process."),
    minutes: float | None = typer.Option(
        None, help="Simulated minutes per episode (default: conveyor 0.05, pedestals 0.1, "
        "floor 0.2: a pick or so each)."
    ),
    seed: int = typer.Option(7000, help="Episode i runs with seed + i."),
    placement: str | None = typer.Option(
        None, help="toss | place | trash (default: the station's first, toss or trash)"
    ),
    masks: str = typer.Option("model", help="model | truth"),
    model: Path = typer.Option(SHIPPED_DETECTOR, help="ONNX detector, with --masks model."),
    out: Path = typer.Option(
        Path("out/soak.jsonl"), help="Rows, one per episode as it ends; the memory plot beside "
        "it (soak_memory.png). A rerun runs every episode again."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Episodes in one process: crashes, invariant violations and resident memory after each.

    Exit code 1, with one line saying why, when an episode crashed, an invariant was violated,
    or the resident memory after the last episode is over 1.10× that after the 20th (half way
    into a soak of fewer than 40)."""
    from wastesort.bench.soak import SoakBench, failures, run_soak, soak_config

    bench = SoakBench(episodes, seed, soak_config(station, placement, minutes, masks))
    bench.validate()
    if masks == "model":
        from wastesort.perceive.detector import Detector

        Detector(model, threads=1)  # a missing or broken model fails here, before the soak
    result = with_bar("soak episodes", episodes,
                      lambda a: run_soak(bench, out, for_workers(model), a))  # fmt: skip
    report(result, as_json, f"soak, {station} ({episodes} episodes)",
           skip=("crashed", "invariants", "versions"))  # fmt: skip
    why = failures(result)
    if why:
        print(f"wastesort: soak failed: {'; '.join(why)}", file=sys.stderr)
        raise typer.Exit(1)


@bench_app.command("tasks")
@user_errors
def bench_tasks(
    tasks: int = typer.Option(200, help="Tasks that do nothing, through the scheduler."),
    workers: int = typer.Option(2, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """The task runner's own cost: workers' start-up, and milliseconds per task."""
    from wastesort.tasks import scheduler_overhead

    if tasks < 1:
        raise ConfigError("tasks", f"must be >= 1, got {tasks}")
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    report(scheduler_overhead(where, tasks), as_json, "task runner overhead")


@bench_app.command("offsets")
@user_errors
def bench_offsets(
    speed: list[float] = typer.Option([0.1, 0.15, 0.2, 0.25, 0.3], help="Belt speeds, m/s."),
    minutes: float = typer.Option(1.0, help="Simulated minutes per speed."),
    seed: int = typer.Option(8000),
    workers: int = typer.Option(1, help=WORKERS_HELP),
    scheduler: str | None = SCHEDULER_OPTION,
    cluster: str | None = CLUSTER_OPTION,
    cluster_config: Path | None = CLUSTER_CONFIG_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """The conveyor paper's fitted grasp offset against belt speed vs the intercept, same picks."""
    from wastesort.bench.episodes import offset_study

    for v in speed:
        if not 0 < v <= 0.6:
            raise ConfigError("speed", f"must be in (0, 0.6] m/s, got {v}")
    where = where_to_run(workers, scheduler, cluster, cluster_config)
    result = with_bar("belt speeds", len(speed),
                      lambda a: offset_study(tuple(speed), minutes, seed, where, a))  # fmt: skip
    report(result, as_json, "grasp offset: fitted (the conveyor paper's) vs intercept")


@bench_app.command("sim")
@user_errors
def bench_sim(
    station: list[str] = typer.Option(["conveyor", "pedestals", "floor"], help=STATION_HELP),
    seconds: float = typer.Option(10.0, help="Simulated seconds to step per station."),
    frames: int = typer.Option(10, help="RGB-D frames to time per station."),
    seed: int = typer.Option(0),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object and nothing else."),
) -> None:
    """Speed of physics (× real time, no rendering) and of RGB-D rendering (ms per frame)."""
    from wastesort.bench.sim import measure

    if not 0 < seconds <= 3600:
        raise ConfigError("seconds", f"must be in (0, 3600], got {seconds}")
    if not 1 <= frames <= 10_000:
        raise ConfigError("frames", f"must be in [1, 10000], got {frames}")
    results = [measure(s, seed, seconds, frames) for s in station]
    if as_json:
        print(json.dumps({"stations": [dataclasses.asdict(r) for r in results]}))
        return
    table = Table(title="simulation speed")
    for col in ("station", "build s", "× real time", "RGB-D ms/frame", "camera"):
        table.add_column(col)
    for r in results:
        table.add_row(
            r.station,
            f"{r.build_s:.2f}",
            f"{r.realtime_factor:.1f}",
            f"{r.rgbd_ms_median:.0f}",
            f"{r.camera} {r.width}×{r.height}",
        )
    console.print(table)


def main(argv: list[str] | None = None) -> None:
    """The `wastesort` command: the parser's own errors (an unknown option, a value of the wrong
    type, a missing one) are one line on stderr and exit code 2, as the commands' are, instead
    of the usage text and a box; no arguments, or a group without its command, print the help."""
    try:
        code = app(args=argv, prog_name="wastesort", standalone_mode=False)
    except typer._click.exceptions.NoArgsIsHelpError as e:
        print(e.format_message())
        code = 0
    except typer.TyperException as e:
        print(f"wastesort: {one_line(e.format_message())}", file=sys.stderr)
        code = 2
    except typer.Abort:
        print("wastesort: aborted", file=sys.stderr)
        code = 130
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
