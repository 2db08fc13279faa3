"""Synthetic detection data: domain-randomised renders of the three stations with exact labels.

A *scene* is one station build (one seed: its item looks, floor, lights, camera jitter); it is
rearranged `frames_per_scene` times (a random number of items, 1 to dense clutter, dropped in the
sensor cameras' view and left to settle, so they pile and occlude) and every sensor camera is
rendered each time. Images split 80/10/10 by index. A scene whose images all exist is skipped, so
an interrupted run completes when rerun with the same arguments.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from wastesort import stations
from wastesort.errors import ConfigError
from wastesort.sense.camera import RGBDCamera
from wastesort.tasks import Task, Where, run_tasks, settings_of
from wastesort.world.config_file import station_layout
from wastesort.world.spawn import drop_items

from . import sensor_effects
from .formats import image_annotations, split_of
from .sensor_effects import SensorEffects

SENSOR_CAMERAS = {
    "conveyor": ("overhead",),
    "pedestals": ("top", "side", "left"),
    "floor": ("head",),
}


@dataclass(frozen=True)
class DatasetSpec:
    out: Path
    images: int
    seed: int = 0
    stations: tuple[str, ...] = ("conveyor", "pedestals", "floor")
    frames_per_scene: int = 6
    max_items: int = 12
    width: int = 640
    height: int = 480
    sensor_effects: bool = True  # blur, noise, exposure, JPEG, other backgrounds on some images
    # Of the images with sensor effects, the share whose floor and belt are swapped for a random
    # pattern: the effect that costs the detector most (docs/design/detector.md).
    background_share: float = SensorEffects.p_background

    def validate(self) -> None:
        if self.images < 1:
            raise ConfigError("images", f"must be >= 1, got {self.images}")
        for s in self.stations:
            if s not in SENSOR_CAMERAS:
                raise ConfigError(
                    "station", f"unknown station {s!r}; known: {', '.join(SENSOR_CAMERAS)}"
                )
        if self.frames_per_scene < 1:
            raise ConfigError("frames_per_scene", f"must be >= 1, got {self.frames_per_scene}")
        if self.max_items < 1:
            raise ConfigError("max_items", f"must be >= 1, got {self.max_items}")
        if not 0.0 <= self.background_share <= 1.0:
            raise ConfigError("background_share", f"must be in [0, 1], got {self.background_share}")


@dataclass(frozen=True)
class SceneJob:
    station: str
    scene: int  # scene number, also its build seed offset
    first_image: int
    n_images: int


def plan_jobs(spec: DatasetSpec) -> list[SceneJob]:
    """Stations take turns scene by scene; each scene yields frames × cameras images."""
    jobs, i, k = [], 0, 0
    while i < spec.images:
        st = spec.stations[k % len(spec.stations)]
        n = min(spec.frames_per_scene * len(SENSOR_CAMERAS[st]), spec.images - i)
        jobs.append(SceneJob(st, k, i, n))
        i, k = i + n, k + 1
    return jobs


def image_name(job: SceneJob, i: int, seed: int) -> str:
    return f"{job.station}_s{seed}_{i:06d}"


def job_done(spec: DatasetSpec, job: SceneJob) -> bool:
    return all(
        (spec.out / "ann" / f"{image_name(job, i, spec.seed)}.json").is_file()
        for i in range(job.first_image, job.first_image + job.n_images)
    )


def _layout(station: str, spec: DatasetSpec):
    overrides = {
        "conveyor": {"items": spec.max_items, "items_on_belt": 0, "feed_rate": 0.0},
        "floor": {"items": spec.max_items},
    }.get(station, {})
    layout = station_layout(station, **overrides)
    layout.camera.width, layout.camera.height = spec.width, spec.height
    return layout


def rearrange(st, station: str, rng: np.random.Generator, max_items: int) -> None:
    """A new random arrangement of a random number of the scene's items, settled."""
    items = list(range(len(st.scene.items)))
    if station == "conveyor":
        st.layout.belt_speed = float(rng.uniform(0.0, 0.3))
        n = int(rng.integers(1, max_items + 1))
        chosen = list(rng.permutation(items)[:n])
        for it in items:
            if it not in chosen:
                st.park(it)
        spread = 0.1 + 0.6 * rng.random()  # tight heaps to spread-out items
        xy = np.c_[rng.uniform(-spread, spread, n), st.belt.y_center + rng.uniform(-0.2, 0.2, n)]
        drop_items(st.scene, rng, chosen, xy, st.belt.top_z)
    elif station == "pedestals":
        tops = st.pedestal_tops_W
        drop_items(
            st.scene,
            rng,
            items,
            tops[:, :2] + rng.normal(0, 0.02, (len(items), 2)),
            float(tops[0, 2]),
        )
    else:
        d = st.scene.data
        x, y, yaw = rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi)
        for j, v in zip(("base/x", "base/y", "base/yaw"), (x, y, yaw)):
            d.joint(j).qpos[0] = v
        n = int(rng.integers(1, max_items + 1))
        ahead = rng.uniform(0.9, 2.2, n)
        side = ahead * rng.uniform(-0.45, 0.45, n)
        c, s = np.cos(yaw), np.sin(yaw)
        xy = np.c_[x + c * ahead - s * side, y + s * ahead + c * side]
        far = np.array([[20.0 + 0.5 * i, 20.0] for i in range(len(items))])
        chosen = list(rng.permutation(items)[:n])
        rest = [i for i in items if i not in chosen]
        drop_items(st.scene, rng, rest, far[: len(rest)], 0.0)
        drop_items(st.scene, rng, chosen, xy, 0.0)
    st.run(0.6)


def render_job(spec: DatasetSpec, job: SceneJob) -> int:
    """Build, rearrange and render one scene; returns the number of images written."""
    rng = np.random.default_rng([spec.seed, job.scene])
    st = stations.build(job.station, _layout(job.station, spec), seed=int(rng.integers(2**31)))
    cams = [
        RGBDCamera(st.scene.model, c, spec.width, spec.height) for c in SENSOR_CAMERAS[job.station]
    ]
    effects = SensorEffects(p_background=spec.background_share)
    i, end = job.first_image, job.first_image + job.n_images
    while i < end:
        rearrange(st, job.station, rng, spec.max_items)
        for cam in cams:
            if i == end:
                break
            name = image_name(job, i, spec.seed)
            # Finished images are kept; the scene is still replayed so later ones come out the same.
            if not (spec.out / "ann" / f"{name}.json").is_file():
                frame = cam.capture(st.scene.data, st.scene.geom_item)
                rgb = frame.rgb
                if spec.sensor_effects:  # its own stream: the scene's arrangements stay the same
                    rgb = sensor_effects.apply(
                        rgb, frame.seg, np.random.default_rng([spec.seed, i]), effects
                    )
                _write(spec, name, split_of(i), rgb, frame.seg, st.scene.items)
            i += 1
    for cam in cams:
        cam.close()
    return job.n_images


def _write(spec: DatasetSpec, name: str, split: str, rgb, seg, items) -> None:
    img = spec.out / "images" / split / f"{name}.png"
    lbl = spec.out / "labels" / split / f"{name}.txt"
    ann = spec.out / "ann" / f"{name}.json"
    for p in (img, lbl, ann):
        p.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(img, rgb)
    record = image_annotations(seg, [it.kind for it in items], f"images/{split}/{name}.png")
    lbl.write_text("".join(line + "\n" for line in record["yolo"]))
    # The annotation file is written last: its presence marks the image as complete.
    ann.write_text(json.dumps({k: v for k, v in record.items() if k != "yolo"}))


def _scene_task(spec: DatasetSpec, job: SceneJob) -> dict:
    return {"station": job.station, "images": render_job(spec, job)}


def generate(spec: DatasetSpec, where: Where = Where(), progress=None) -> tuple[int, list[dict]]:
    """Render what is missing (the images on disk are the record of what is done: a scene with
    any missing is rendered), one task a scene, then (re)write the COCO files and data.yaml.
    Returns the images made and the failed scenes' rows; every scene's row is in scenes.jsonl."""
    from .formats import write_coco, write_data_yaml

    spec.validate()
    jobs = plan_jobs(spec)
    todo = [j for j in jobs if not job_done(spec, j)]
    if progress:
        progress(len(jobs) - len(todo))
    tasks = [Task({"scene": j.scene, "first_image": j.first_image, "n_images": j.n_images},
                  spec.seed, _scene_task, (spec, j)) for j in todo]  # fmt: skip
    rows = run_tasks(tasks, where, spec.out / "scenes.jsonl", settings_of(spec, "out", "images"),
                     progress, resume=False)  # fmt: skip
    made = sum(r.get("images", 0) for r in rows)
    write_coco(spec.out)
    write_data_yaml(spec.out)
    return made, [r for r in rows if r.get("failed")]
