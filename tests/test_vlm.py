"""The VLM classifier against a local HTTP server speaking the chat-completions protocol.

No VLM is reachable from here, so the server in this test stands in for one: it answers as a
model would (good JSON, JSON in a code fence, malformed text, a category not allowed, or too
late), and the classifier's real `openai` client talks to it over loopback.
"""

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from wastesort.perceive.detector import Detection
from wastesort.perceive.vlm import VlmClassifier, VlmSettings, parse_answer
from wastesort.sense.camera import RGBDFrame
from wastesort.world.taxonomy import Bin, Material


class FakeVlm(BaseHTTPRequestHandler):
    reply = '{"name": "soda can", "category": "metal"}'
    delay_s = 0.0
    requests: list[dict] = []
    keys: list[str] = []  # the Authorization header of each request

    def do_POST(self):  # noqa: N802 (http.server's naming)
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        type(self).requests.append(body)
        type(self).keys.append(self.headers.get("Authorization", ""))
        time.sleep(self.delay_s)
        payload = {
            "id": "x",
            "object": "chat.completion",
            "created": 0,
            "model": body["model"],
            "choices": [
                {
                    "index": 0,
                    "finish_reason": "stop",
                    "message": {"role": "assistant", "content": self.reply},
                }
            ],
        }
        data = json.dumps(payload).encode()
        try:
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client gave up waiting: that is the case under test

    def log_message(self, *args):
        pass


@pytest.fixture
def server():
    FakeVlm.reply = '{"name": "soda can", "category": "metal"}'
    FakeVlm.delay_s = 0.0
    FakeVlm.requests = []
    FakeVlm.keys = []
    srv = ThreadingHTTPServer(("127.0.0.1", 0), FakeVlm)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{srv.server_address[1]}/v1"
    srv.shutdown()
    srv.server_close()


def _frame_and_detections(n=2):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    frame = RGBDFrame("top", rgb, np.ones((120, 160), np.float32), None, np.eye(3), np.eye(4))
    mask = np.zeros((120, 160), bool)
    dets = [
        Detection("plastic_bottle", Material.PLASTIC, Bin.PLASTIC, 0.7, box, mask)
        for box in [(10, 10, 40, 50), (80, 30, 150, 100)][:n]
    ]
    return frame, dets


def _classifier(url, **kw):
    return VlmClassifier(VlmSettings(model="test-vlm", base_url=url, **kw))


def test_a_good_answer_becomes_the_label_and_the_request_carries_the_crop(server):
    frame, dets = _frame_and_detections()
    vlm = _classifier(server)
    labels = vlm.labels(frame, dets)
    assert [lb.material for lb in labels] == [Material.METAL, Material.METAL]
    assert labels[0].bin is Bin.METAL and labels[0].source == "vlm"
    assert labels[0].name == "soda can"
    assert vlm.stats.answered == 2 and vlm.stats.fallbacks == 0
    content = FakeVlm.requests[0]["messages"][0]["content"]
    assert "JSON" in content[0]["text"]
    assert content[1]["image_url"]["url"].startswith("data:image/png;base64,")
    assert FakeVlm.requests[0]["model"] == "test-vlm"


def test_the_same_crop_is_answered_from_the_cache(server):
    frame, dets = _frame_and_detections(1)
    vlm = _classifier(server)
    vlm.labels(frame, dets)
    vlm.labels(frame, dets)
    assert len(FakeVlm.requests) == 1 and vlm.stats.cached == 1


@pytest.mark.parametrize(
    "reply, reason",
    [
        ("It looks like a can to me.", "malformed"),
        ('{"name": "can", "category": "metal"', "malformed"),
        ('{"name": "can", "category": "aluminium"}', "invalid_category"),
    ],
)
def test_bad_replies_fall_back_to_the_detector_and_are_counted(server, reply, reason):
    FakeVlm.reply = reply
    frame, dets = _frame_and_detections()
    vlm = _classifier(server)
    labels = vlm.labels(frame, dets)
    assert [lb.material for lb in labels] == [Material.PLASTIC, Material.PLASTIC]
    assert all(lb.source == "fallback" for lb in labels)
    assert vlm.stats.fallbacks == 2 and vlm.stats.failures == {reason: 2}


def test_a_reply_past_the_timeout_falls_back_after_the_retries(server):
    FakeVlm.delay_s = 1.0
    frame, dets = _frame_and_detections(1)
    vlm = _classifier(server, timeout_s=0.2, retries=1)
    t0 = time.perf_counter()
    (label,) = vlm.labels(frame, dets)
    assert time.perf_counter() - t0 < 5.0
    assert label.source == "fallback" and label.material is Material.PLASTIC
    assert vlm.stats.failures == {"APITimeoutError": 1}
    assert len(FakeVlm.requests) == 2  # the first try and one retry


def test_an_endpoint_that_is_down_falls_back():
    frame, dets = _frame_and_detections(1)
    vlm = _classifier("http://127.0.0.1:9/v1", timeout_s=0.5, retries=0)
    (label,) = vlm.labels(frame, dets)
    assert label.source == "fallback"
    assert vlm.stats.failures == {"APIConnectionError": 1}


def test_fenced_json_is_accepted_and_extra_fields_are_not():
    assert parse_answer('```json\n{"name": "box", "category": "cardboard"}\n```').category == (
        "cardboard"
    )
    with pytest.raises(ValueError):
        parse_answer('{"name": "box", "category": "paper", "confidence": 0.3}')


def test_the_conveyor_run_sorts_by_what_the_vlm_says(server):
    """The whole run with its material labels from the (local) VLM: it says every crop is
    metal, so everything the arm releases goes to the metal bin, whatever it really is."""
    from wastesort.runs.conveyor import RunConfig, run

    vlm = VlmSettings("fake-vlm", server, timeout_s=2.0, retries=0)
    cfg = RunConfig(
        minutes=0.3, masks="truth", classifier="vlm", seed=3, placement="place", vlm=vlm
    )
    result = run(cfg)
    assert FakeVlm.requests  # the crops went to the endpoint
    grasped = [e for e in result.events if e["event"] == "grasped"]
    assert grasped and all(e["bin"] == "metal" for e in grasped)
    released = [e for e in result.events if e["event"] == "released"]
    assert all(e["target"] == "bin_metal" for e in released)
    vlm_books = result.summary["vlm"]
    assert vlm_books["answered"] == vlm_books["requests"] > 0 and vlm_books["fallbacks"] == 0


def test_a_run_whose_vlm_is_down_goes_on_with_the_detectors_labels_and_counts_each_fallback():
    """DrakeSort's pipeline with its VLM unreachable mid-run (a closed loopback port): every
    label falls back, is counted by reason in the summary, and the arm still puts items away."""
    from wastesort.runs.pedestals import PedestalsRunConfig, run

    vlm = VlmSettings("fake-vlm", "http://127.0.0.1:9/v1", timeout_s=0.5, retries=0)
    cfg = PedestalsRunConfig(masks="truth", classifier="vlm", seed=1, minutes=0.3,
                             stream_pool=0, vlm=vlm)  # fmt: skip
    result = run(cfg)
    books = result.summary["vlm"]
    assert books["requests"] > 0 and books["answered"] == 0
    assert books["fallbacks"] == books["requests"] == sum(books["failures"].values())
    assert result.summary["released"] >= 1


def test_the_perception_bench_scores_the_labels_the_vlm_gives(server):
    """The simulator's masks with a VLM that calls every crop metal: the fused accuracy is the
    share of the scene's items that are metal, not the masks' own (always right) kinds."""
    from wastesort.bench.perception import PerceptionBench, _station, run

    vlm = VlmSettings("fake-vlm", server, timeout_s=2.0, retries=0)
    cfg = PerceptionBench(trials=1, masks="truth", classifier="vlm", width=320, height=240,
                          vlm=vlm)  # fmt: skip
    result = run(cfg, None, VlmClassifier(vlm))
    items = _station(cfg, 0).scene.items
    metal = sum(it.material is Material.METAL for it in items)
    assert result["objects"] == len(items) and 0 < metal < len(items)
    assert result["material_accuracy_fused"] == round(metal / len(items), 4)
    assert result["vlm"]["answered"] == result["vlm"]["requests"] == len(FakeVlm.requests) > 0


# Put on a run's path as its sitecustomize: logs each socket connection the process opens and
# each file it opens for reading through Python.
WATCH = """
import builtins, io, os, socket
_log = open({log!r}, "a", buffering=1)
_connect, _open = socket.socket.connect, io.open
def connect(self, address):
    _log.write(f"connect {{address}}\\n")
    return _connect(self, address)
def watched_open(file, mode="r", *args, **kwargs):
    if isinstance(file, (str, os.PathLike)) and "r" in mode:
        _log.write(f"open {{os.fspath(file)}}\\n")
    return _open(file, mode, *args, **kwargs)
socket.socket.connect = connect
builtins.open = io.open = watched_open
"""


def test_the_key_comes_from_a_file_reaches_the_endpoint_and_is_in_nothing_a_run_writes(
    server, tmp_path
):
    """A key on the command line is in the process list for every user of the machine: it comes
    from a file (or $OPENAI_API_KEY). The endpoint gets it; no output, event, summary or line on
    the terminal shows it. The run connects to nothing but the endpoint, and of the model files
    reads JSON only (the ONNX models onnxruntime reads itself): no pickles."""
    import os
    import subprocess
    import sys

    key = "sk-test-" + "7f3a9c" * 6
    key_file = tmp_path / "vlm.key"
    key_file.write_text(key + "\n")
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "wastesort.cli", "run", "--station", "conveyor",
            "--classifier", "vlm", "--masks", "truth", "--placement", "place", "--minutes", "0.2",
            "--seed", "3", "--vlm-model", "fake-vlm", "--vlm-base-url", server,
            "--vlm-api-key-file", str(key_file), "--out", str(out), "--json"]  # fmt: skip
    # Every connection the run opens and every file it reads, recorded from inside it.
    watch, seen = tmp_path / "watch", tmp_path / "seen.txt"
    watch.mkdir()
    (watch / "sitecustomize.py").write_text(WATCH.format(log=str(seen)))
    env = {k: v for k, v in os.environ.items() if k != "OPENAI_API_KEY"}
    env["PYTHONPATH"] = os.pathsep.join([str(watch), env.get("PYTHONPATH", "")])
    r = subprocess.run(argv, capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert key not in " ".join(argv)
    log = [line.split(" ", 1) for line in seen.read_text().splitlines()]
    port = int(server.rsplit(":", 1)[1].split("/")[0])
    assert {a for k, a in log if k == "connect"} == {f"('127.0.0.1', {port})"}
    models = {Path(a).suffix for k, a in log if k == "open" and "/models/" in a}
    assert models and models <= {".json", ".onnx"}
    assert FakeVlm.keys and set(FakeVlm.keys) == {f"Bearer {key}"}
    written = [p for p in out.rglob("*") if p.is_file()]
    assert {p.name for p in written} >= {"summary.json", "events.jsonl", "lots.jsonl"}
    for text in [r.stdout, r.stderr] + [p.read_bytes().decode("latin-1") for p in written]:
        assert key not in text and key[8:] not in text
    # A key file that is empty or missing: one line naming the option, exit 2, before the run.
    key_file.write_text("")
    for path in (key_file, tmp_path / "no.key"):
        argv[argv.index("--vlm-api-key-file") + 1] = str(path)
        r = subprocess.run(argv, capture_output=True, text=True, env=env)
        said = [line for line in r.stderr.splitlines() if line.strip()]
        assert r.returncode == 2 and len(said) == 1 and "vlm_api_key_file" in said[0]
