"""The task runner on a real local Dask cluster (127.0.0.1, no mocks): the same rows whatever
runs them, a killed worker, a raising task, resume, and a scheduler given by address."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import pytest

from wastesort.bench.grasp import GraspBench
from wastesort.bench.grasp import run as grasp_bench
from wastesort.errors import ConfigError
from wastesort.tasks import (
    RUN_FIELDS,
    Task,
    Where,
    cluster_settings,
    jobqueue_arguments,
    read_rows,
    run_tasks,
)

# The workers import this test module's task functions by value: it is not on their path.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

BENCH = GraspBench("center", "pedestals", trials=3, seed=2000)


def timeless(row: dict) -> dict:
    """A row but its wall times (planning milliseconds, seconds of wall clock) and host."""
    return {k: v for k, v in row.items()
            if k not in RUN_FIELDS and "_ms" not in k and "wall" not in k}  # fmt: skip


def same_rows(rows: list[dict]) -> list[dict]:
    return [timeless(r) for r in rows]


def slow_square(i: int, seconds: float) -> dict:
    time.sleep(seconds)
    return {"square": i * i, "pid": os.getpid()}


def square_or_raise(i: int) -> dict:
    if i == 2:
        raise ValueError("no square for two")
    return {"square": i * i}


def squares(n: int, seconds: float = 0.0) -> list[Task]:
    return [Task({"i": i}, 100 + i, slow_square, (i, seconds)) for i in range(n)]


def test_a_grasp_bench_gives_the_same_rows_on_two_workers_as_on_one(tmp_path):
    one, two = tmp_path / "one.jsonl", tmp_path / "two.jsonl"
    a = grasp_bench(BENCH, where=Where(1), out=one)
    b = grasp_bench(BENCH, where=Where(2), out=two)
    assert timeless(a) == timeless(b) and a["success_rate"] > 0
    assert same_rows(read_rows(one)) == same_rows(read_rows(two))
    assert [r["trial"] for r in read_rows(two)] == [0, 1, 2]  # in order, once each
    assert all(r["host"] and r["task_seconds"] > 0 for r in read_rows(two))


def test_a_killed_worker_still_gives_every_row_exactly_once(tmp_path):
    out = tmp_path / "rows.jsonl"
    killed = []

    def kill_one_worker(n):
        # After the first row, kill the process running another task: its task runs again.
        if n == 1 and not killed:
            pids = [json.loads(line)["pid"] for line in out.read_text().splitlines()]
            killed.append(pids[0])
            os.kill(pids[0], signal.SIGKILL)

    rows = run_tasks(squares(8, 0.5), Where(2), out, {"bench": "squares"}, kill_one_worker)
    assert killed
    assert [r["i"] for r in rows] == list(range(8))
    assert [r["square"] for r in rows] == [i * i for i in range(8)]
    assert not any(r.get("failed") for r in rows)
    assert [r["i"] for r in read_rows(out)] == list(range(8))


def test_a_raising_task_gives_one_failed_row_and_the_rest_go_on(tmp_path):
    out = tmp_path / "rows.jsonl"
    tasks = [Task({"i": i}, 100 + i, square_or_raise, (i,)) for i in range(5)]
    for where in (Where(1), Where(2)):
        out.unlink(missing_ok=True)
        rows = run_tasks(tasks, where, out, {"bench": "raise"})
        failed = [r for r in rows if r.get("failed")]
        assert len(rows) == 5 and len(failed) == 1
        assert failed[0]["i"] == 2 and failed[0]["seed"] == 102
        assert failed[0]["error"] == "ValueError: no square for two"
        assert [r["square"] for r in rows if not r.get("failed")] == [0, 1, 9, 16]
        assert len(read_rows(out)) == 5


def test_an_interrupted_run_resumes_with_only_the_missing_rows(tmp_path):
    out = tmp_path / "rows.jsonl"

    def stop_after_three(n):
        if len(read_rows(out)) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_tasks(squares(6), Where(1), out, {"bench": "squares"}, stop_after_three)
    assert len(read_rows(out)) == 3
    ran = []
    run_tasks(squares(6), Where(2), out, {"bench": "squares"}, ran.append)
    assert ran == [3, 1, 1, 1]  # three taken as done, then the three missing
    assert [r["i"] for r in read_rows(out)] == list(range(6))
    # Rows of other settings stay in the file, ahead, and are not taken as done.
    run_tasks(squares(2), Where(1), out, {"bench": "other"})
    rows = read_rows(out)
    assert [r["settings"]["bench"] for r in rows] == ["squares"] * 6 + ["other"] * 2


def test_tasks_run_on_a_scheduler_given_by_address(tmp_path):
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", "0", "--no-dashboard", "--scheduler-file", str(tmp_path / "s.json")],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    worker = None
    try:
        for _ in range(200):
            if (tmp_path / "s.json").is_file():
                break
            time.sleep(0.1)
        address = json.loads((tmp_path / "s.json").read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
             "--host", "127.0.0.1", "--no-dashboard"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        out = tmp_path / "rows.jsonl"
        there = grasp_bench(BENCH, where=Where(scheduler=address), out=out)
        assert timeless(there) == timeless(grasp_bench(BENCH))
        assert len(read_rows(out)) == 3
    finally:
        for p in (worker, scheduler):
            if p is not None:
                p.terminate()
                p.wait(10)


def test_where_and_cluster_files_are_checked_by_field(tmp_path):
    with pytest.raises(ConfigError, match="workers"):
        Where(0).validate()
    with pytest.raises(ConfigError, match="scheduler"):
        Where(scheduler="localhost:8786").validate()
    with pytest.raises(ConfigError, match="cluster"):
        Where(cluster="k8s", cluster_config=tmp_path / "c.yaml").validate()
    with pytest.raises(ConfigError, match="cluster-config"):
        Where(cluster="slurm").validate()
    f = tmp_path / "c.yaml"
    f.write_text("cores: 4\nmemory: 8GB\n")
    with pytest.raises(ConfigError, match=r"c\.yaml: walltime: missing"):
        cluster_settings(f)
    f.write_text("cores: 4\nmemory: 8GB\nwalltime: '01:00:00'\ngpus: 1\n")
    with pytest.raises(ConfigError, match="gpus: unknown key"):
        cluster_settings(f)


@pytest.mark.parametrize("kind", ["slurm", "pbs"])
def test_the_example_cluster_file_makes_a_job_script(kind):
    import dask_jobqueue

    example = Path(__file__).parents[1] / "docs" / "cluster.example.yaml"
    kw, jobs = jobqueue_arguments(example)
    assert jobs >= 1 and kw["processes"] == kw["cores"]
    cls = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}[kind]
    # Built, never scaled: a job script is written, and no job is sent (no sbatch here).
    cluster = cls(scheduler_options={"dashboard_address": None, "host": "127.0.0.1"}, **kw)
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert kw["walltime"] in script and kw["queue"] in script
    assert "--nthreads 1" in script and f"--nworkers {kw['cores']}" in script
    assert "MENAGERIE_ROOT" in script


def test_bench_cli_refuses_a_bad_cluster_file_with_one_line(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("cores: 4\n")
    p = subprocess.run([sys.executable, "-m", "wastesort.cli", "bench", "grasp", "--trials", "1",
                        "--cluster", "slurm", "--cluster-config", str(f)],
                       capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [f"wastesort: {f}: memory: missing"]


def test_ctrl_c_stops_a_bench_cleanly_and_the_same_command_resumes(tmp_path):
    out = tmp_path / "grasps.jsonl"
    cmd = [sys.executable, "-m", "wastesort.cli", "bench", "grasp", "--trials", "4",
           "--workers", "2", "--out", str(out), "--json"]  # fmt: skip
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    while p.poll() is None and len(read_rows(out)) < 1:
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1] == "wastesort: interrupted; the same command resumes"
    kept = len(read_rows(out))
    assert 1 <= kept < 4
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["trials"] == 4
    assert [r["trial"] for r in read_rows(out)] == [0, 1, 2, 3]


def test_a_torn_last_line_is_cut_and_the_run_goes_on(tmp_path):
    out = tmp_path / "rows.jsonl"
    run_tasks(squares(2), Where(1), out, {"bench": "squares"})
    out.write_text(out.read_text() + '{"i": 2, "squ')  # killed in the middle of a write
    rows = run_tasks(squares(4), Where(1), out, {"bench": "squares"})
    assert [r["square"] for r in rows] == [0, 1, 4, 9]
    assert [r["i"] for r in read_rows(out)] == [0, 1, 2, 3]


def test_bench_tasks_measures_the_schedulers_cost_per_task():
    p = subprocess.run([sys.executable, "-m", "wastesort.cli", "bench", "tasks", "--tasks", "50",
                        "--workers", "2", "--json"], capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["workers"] == 2 and r["tasks"] == 50
    assert 0 < r["ms_per_task"] < 1000 and r["start_seconds"] > 0
    p = subprocess.run([sys.executable, "-m", "wastesort.cli", "bench", "tasks", "--workers", "1"],
                       capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 2 and "workers" in p.stderr


def test_the_shipped_detector_travels_as_none_and_each_worker_finds_its_own():
    from wastesort.cli import for_workers
    from wastesort.perceive.detector import Detector
    from wastesort.perceive.onnx_model import SHIPPED_DETECTOR

    assert for_workers(SHIPPED_DETECTOR) is None
    assert for_workers(Path("mine.onnx")) == Path("mine.onnx")
    assert Detector(None, kinds=None).names == Detector(SHIPPED_DETECTOR, kinds=None).names
