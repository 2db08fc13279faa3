"""Every long command's work as seeded tasks, each giving one JSON row, run on Dask.

A task is a function and its arguments; its key (a few JSON fields such as `episode`) names the
row it gives, and orders the results file. Where the tasks run is one `Where`:

- here, one after another, with one worker and no scheduler;
- a local Dask cluster of `workers` single-threaded processes bound to 127.0.0.1;
- an existing Dask cluster, by its scheduler's address;
- a cluster `dask-jobqueue` starts on SLURM or PBS from a YAML file.

Rows are appended to the results file as they finish, each with the bench's settings, so a
rerun with the same settings runs only the missing keys; once all are in, the file is rewritten
with this bench's rows in key order (rows of other settings kept ahead of them). A task that
raises gives a failed row with its error and seed, and the rest go on; a rerun runs it again. A
worker that dies has its task run again on another (Dask's own rescheduling), up to the
scheduler's allowed failures, then it too gives a failed row. Tasks run here give back the
memory they freed after each (`release_memory`), as Dask's workers do.
"""

from __future__ import annotations

import ctypes
import functools
import gc
import json
import os
import socket
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from importlib.metadata import version
from pathlib import Path

from distributed import WorkerPlugin

from wastesort import atomic
from wastesort.errors import ConfigError
from wastesort.lock import installed_lock
from wastesort.sense.camera import one_render_thread
from wastesort.text_files import read_text

CLUSTERS = ("slurm", "pbs")
# A run is deterministic for its seed under one install; physics, IK and trajectories move with
# these packages' versions. `make` installs them from the lock, but an install need not come from
# it, so rows record both, and resume, and benches compare, only under the same ones.
STACK = ("mujoco", "numpy", "scipy", "ruckig", "mink", "onnxruntime")
# What a row carries that differs from one machine or run to the next, and nothing else does.
RUN_FIELDS = ("host", "task_seconds")


def stack_versions() -> dict[str, str]:
    return {name: version(name) for name in STACK}


def settings_of(cfg, *free: str) -> dict:
    """What makes two runs' tasks the same, as each row records it: a config dataclass's fields
    but the `free` ones (those that choose tasks, such as a trial count, not what a task is),
    with the stack's versions and the lock they were installed from (`wastesort.lock`)."""
    return {k: v for k, v in asdict(cfg).items() if k not in free} | {
        "versions": stack_versions(), "lock": installed_lock()}


MOST_LOCAL_WORKERS = 256  # worker processes on one machine; a cluster may have any number
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")  # the transports Dask's scheduler listens on


def check_address(address: str) -> None:
    """SCHEME://HOST:PORT, checked before anything connects (a host name that is not one would
    be looked up, and a wrong address waits out Dask's connect timeout)."""
    from urllib.parse import urlsplit

    problem = f"an address such as tcp://HOST:PORT, not {address!r}"
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError:
        raise ConfigError("scheduler", problem) from None
    if parts.scheme not in SCHEMES or not parts.hostname or port is None or not port > 0:
        raise ConfigError("scheduler", problem)


@dataclass(frozen=True)
class Where:
    """Where the tasks run. `workers` counts the local cluster's processes; with a scheduler or
    a cluster it is theirs that count."""

    workers: int = 1
    scheduler: str | None = None  # tcp://HOST:PORT of a running Dask scheduler
    cluster: str | None = None  # slurm | pbs, started with dask-jobqueue
    cluster_config: Path | None = None  # the YAML `cluster` is started from

    def validate(self) -> None:
        if self.workers < 1:
            raise ConfigError("workers", f"must be >= 1, got {self.workers}")
        if self.scheduler is None and self.cluster is None and self.workers > MOST_LOCAL_WORKERS:
            raise ConfigError("workers", f"at most {MOST_LOCAL_WORKERS} on this machine, got "
                              f"{self.workers}")  # fmt: skip
        if self.scheduler is not None and self.cluster is not None:
            raise ConfigError("scheduler", "give --scheduler or --cluster, not both")
        if self.scheduler is not None:
            check_address(self.scheduler)
        if self.cluster is not None:
            if self.cluster not in CLUSTERS:
                raise ConfigError("cluster", f"unknown {self.cluster!r}; known: "
                                  f"{', '.join(CLUSTERS)}")  # fmt: skip
            if self.cluster_config is None:
                raise ConfigError("cluster-config", f"--cluster {self.cluster} needs a YAML file")
            cluster_settings(self.cluster_config)
        elif self.cluster_config is not None:
            raise ConfigError("cluster-config", "is for --cluster slurm|pbs")

    @property
    def here(self) -> bool:
        return self.workers == 1 and self.scheduler is None and self.cluster is None


@dataclass(frozen=True)
class Task:
    key: dict  # the JSON fields that name the task's row, e.g. {"episode": 3}
    seed: int  # recorded in a failed row
    fn: Callable[..., dict]
    args: tuple = ()


# --- cluster files ------------------------------------------------------------------------------

# The YAML keys of --cluster-config, with the dask-jobqueue argument each becomes.
CLUSTER_KEYS = {"queue": "queue", "account": "account", "cores": "cores", "memory": "memory",
                "walltime": "walltime", "processes": "processes", "python": "python",
                "local_directory": "local_directory", "interface": "interface",
                "job_extra_directives": "job_extra_directives",
                "job_script_prologue": "job_script_prologue"}  # fmt: skip
CLUSTER_REQUIRED = ("cores", "memory", "walltime")


def cluster_settings(path: Path) -> dict:
    """The YAML of --cluster-config, checked: `jobs` (batch jobs to start, 1 if absent) and the
    dask-jobqueue arguments of CLUSTER_KEYS; one line naming the key and the file if off."""
    import yaml

    if not path.is_file():
        raise ConfigError("cluster-config", f"{path}: no such file")
    try:
        raw = yaml.safe_load(read_text(path, "cluster-config"))
    except yaml.YAMLError as e:
        raise ConfigError("cluster-config", f"not YAML ({str(e).splitlines()[0]})",
                          str(path)) from None  # fmt: skip
    if not isinstance(raw, dict):
        raise ConfigError("cluster-config", "must be a mapping of keys to values", str(path))
    for k in raw:
        if k != "jobs" and k not in CLUSTER_KEYS:
            raise ConfigError(str(k), f"unknown key; known: jobs, {', '.join(CLUSTER_KEYS)}",
                              str(path))  # fmt: skip
    for k in CLUSTER_REQUIRED:
        if k not in raw:
            raise ConfigError(k, "missing", str(path))
    for k in ("cores", "jobs", "processes"):
        if k in raw and (not isinstance(raw[k], int) or raw[k] < 1):
            raise ConfigError(k, f"must be a whole number >= 1, got {raw[k]!r}", str(path))
    return raw


def jobqueue_arguments(path: Path) -> tuple[dict, int]:
    """The dask-jobqueue cluster's arguments from the file, single-threaded workers (one a core
    unless `processes` says otherwise), and the batch jobs to start."""
    raw = cluster_settings(path)
    kw = {CLUSTER_KEYS[k]: v for k, v in raw.items() if k != "jobs"}
    kw.setdefault("processes", kw["cores"])
    return kw, raw.get("jobs", 1)


def jobqueue_cluster(kind: str, path: Path, scheduler_host: str | None = None):
    """A SLURM or PBS cluster of the file's jobs, its scheduler on this machine."""
    import dask_jobqueue

    kw, jobs = jobqueue_arguments(path)
    cls = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}[kind]
    options = {"dashboard_address": None} | ({"host": scheduler_host} if scheduler_host else {})
    cluster = cls(scheduler_options=options, **kw)
    cluster.scale(jobs=jobs)
    return cluster


# --- the workers --------------------------------------------------------------------------------


class WorkerSetup(WorkerPlugin):
    """A Dask worker plugin: one Mesa render thread per worker (the workers fill the cores), and
    the robot models where this process finds them, unless the worker's machine says otherwise."""

    name = "wastesort-worker-setup"

    def __init__(self, menagerie_root: str | None):
        self.menagerie_root = menagerie_root

    def setup(self, worker) -> None:
        one_render_thread()
        if self.menagerie_root:
            os.environ.setdefault("MENAGERIE_ROOT", self.menagerie_root)


def _call(fn: Callable[..., dict], args: tuple) -> dict:
    t0 = time.perf_counter()
    row = fn(*args)
    return row | {"host": socket.gethostname(), "task_seconds": round(time.perf_counter() - t0, 3)}


def _plain(x):
    """numpy's scalars and arrays as JSON's numbers and lists."""
    return x.tolist() if hasattr(x, "tolist") else str(x)


def error_text(error: BaseException) -> str:
    """An exception as a row records it: its class and its message."""
    return f"{type(error).__name__}: {error}"


def _failed(task: Task, error: BaseException) -> dict:
    return task.key | {"seed": task.seed, "failed": True, "error": error_text(error)}


@functools.cache
def _malloc_trim():
    """glibc's `malloc_trim`, or None where the C library has none (macOS, musl)."""
    try:
        return ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return None


def release_memory() -> None:
    """Collect the garbage and hand what malloc holds free back to the system. glibc keeps
    freed pages for reuse, and over many tasks in one process they add up to more than any one
    task needs, as its heaps fragment (docs/RELIABILITY.md, soak); Dask's nanny has its workers'
    malloc trim itself (`MALLOC_TRIM_THRESHOLD_`), and the tasks run here get this after each."""
    gc.collect()
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


def _here(tasks: list[Task]) -> Iterator[tuple[Task, dict]]:
    for t in tasks:
        try:
            yield t, _call(t.fn, t.args)
        except Exception as e:  # the task's own fault: recorded, and the rest go on
            yield t, _failed(t, e)
        release_memory()


# The workers this runner starts keep Dask's sampling profiler off: nothing reads its profiles
# (no dashboard), and it samples each task's stack every 10 ms.
WORKER_CONFIG = {"distributed.worker.profile.enabled": False}


def _start(where: Where):
    """A Dask client for `where` and the cluster it started (None for an existing one)."""
    import dask
    from distributed import Client, LocalCluster

    if where.scheduler is not None:
        try:
            return Client(where.scheduler, timeout="10s"), None
        except (OSError, TimeoutError) as e:
            raise ConfigError("scheduler", f"cannot reach {where.scheduler}: {e}") from None
    with dask.config.set(WORKER_CONFIG):
        if where.cluster is not None:
            cluster = jobqueue_cluster(where.cluster, where.cluster_config)
        else:
            cluster = LocalCluster(n_workers=where.workers, threads_per_worker=1,
                                   processes=True, host="127.0.0.1", dashboard_address=None,
                                   env={"LP_NUM_THREADS": "1"})  # fmt: skip
    return Client(cluster), cluster


@contextmanager
def _dask_client(where: Where) -> Iterator:
    """A client on `where`'s cluster with every worker set up; closed, with any cluster it
    started, on the way out (Ctrl-C included)."""
    client, cluster = _start(where)
    try:
        client.register_plugin(WorkerSetup(os.environ.get("MENAGERIE_ROOT")))
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _on_dask(tasks: list[Task], where: Where) -> Iterator[tuple[Task, dict]]:
    from distributed import as_completed

    with _dask_client(where) as client:
        futures = {client.submit(_call, t.fn, t.args, pure=False): t for t in tasks}
        for f in as_completed(futures):
            t = futures[f]
            if f.status == "error":
                yield t, _failed(t, f.exception())
            else:
                yield t, f.result()
            f.release()


def _nothing(i: int) -> dict:
    return {}


def scheduler_overhead(where: Where, tasks: int = 200) -> dict:
    """What the runner itself costs on `where`: the seconds until its workers are up, and the
    milliseconds a task that does nothing takes through the scheduler, submitted and gathered
    as the benches' tasks are (the cluster's throughput over all its workers)."""
    from distributed import as_completed

    where.validate()
    if where.here:
        raise ConfigError("workers", "the overhead is a cluster's: give --workers 2 or more, "
                          "--scheduler or --cluster")  # fmt: skip
    t0 = time.perf_counter()
    with _dask_client(where) as client:
        client.wait_for_workers(where.workers if where.cluster is None else 1)
        start_s = time.perf_counter() - t0
        workers = len(client.scheduler_info()["workers"])
        t1 = time.perf_counter()
        futures = [client.submit(_call, _nothing, (i,), pure=False) for i in range(tasks)]
        for f in as_completed(futures):
            f.result()
        per_task_s = (time.perf_counter() - t1) / tasks
    return {"workers": workers, "tasks": tasks, "start_seconds": round(start_s, 3),
            "ms_per_task": round(1e3 * per_task_s, 3)}  # fmt: skip


# --- the results file ---------------------------------------------------------------------------


def _key_of(row: dict, fields: tuple[str, ...]) -> tuple:
    return tuple(row.get(k) for k in fields)


def _drop_torn_tail(out: Path) -> None:
    """An interruption in the middle of a write leaves a last line with no newline: cut it."""
    if not out.is_file():
        return
    data = out.read_bytes()
    if data and not data.endswith(b"\n"):
        with out.open("r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def read_rows(out: Path) -> list[dict]:
    if not out.is_file():
        return []
    _drop_torn_tail(out)
    rows = []
    for n, line in enumerate(out.read_bytes().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise ConfigError("out", f"{out}: line {n} is not JSON") from None
        if not isinstance(row, dict):
            raise ConfigError("out", f"{out}: line {n} is not a row (a JSON object)")
        rows.append(row)
    return rows


def _rewrite_in_order(out: Path, settings: dict, fields: tuple[str, ...]) -> list[dict]:
    """The file with its rows of other settings first, as they were, then these settings' rows
    in key order, one a key: the last written, unless that failed where another did not."""
    rows = read_rows(out)
    others = [r for r in rows if r.get("settings") != settings]
    mine: dict[tuple, dict] = {}
    for r in rows:
        k = _key_of(r, fields)
        if r.get("settings") == settings and not (r.get("failed") and k in mine
                                                  and not mine[k].get("failed")):  # fmt: skip
            mine[k] = r
    rows = others + [mine[k] for k in sorted(mine)]
    atomic.write_text(out, "".join(json.dumps(r) + "\n" for r in rows))


def run_tasks(
    tasks: list[Task],
    where: Where,
    out: Path | None = None,
    settings: dict | None = None,
    progress=None,
    resume: bool = True,
) -> list[dict]:
    """Each task's row, in key order. With `out`, new rows are appended as they finish and the
    file ends in key order, one row a key; with `resume`, rows already there under `settings`
    are taken as done, but for failed ones, which run again."""
    where.validate()
    if not tasks:
        return []
    fields = tuple(tasks[0].key)
    settings = json.loads(json.dumps(settings or {}))
    done: dict[tuple, dict] = {}
    if out is not None and resume:
        wanted = {_key_of(t.key, fields) for t in tasks}
        for r in read_rows(out):
            k = _key_of(r, fields)
            if r.get("settings") == settings and k in wanted and not r.get("failed"):
                done[k] = r
    todo = [t for t in tasks if _key_of(t.key, fields) not in done]
    if progress:
        progress(len(done))
    rows = dict(done)
    sink = None
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        _drop_torn_tail(out)
        sink = out.open("a")
    try:
        finished = _here(todo) if where.here else _on_dask(todo, where)
        for t, row in finished:
            # As the file holds it, so a resumed row and a new one are alike.
            row = json.loads(json.dumps(t.key | row, default=_plain))
            if sink is not None:
                row["settings"] = settings
                sink.write(json.dumps(row) + "\n")
                sink.flush()  # what is written survives an interruption
            rows[_key_of(t.key, fields)] = row
            if progress:
                progress(1)
    finally:
        if sink is not None:
            sink.close()
    if out is not None and todo:
        _rewrite_in_order(out, settings, fields)
    return [rows[k] for k in sorted(rows)]


def succeeded(rows: list[dict]) -> list[dict]:
    return [r for r in rows if not r.get("failed")]
