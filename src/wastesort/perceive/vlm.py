"""Zero-shot material labels from a vision-language model, as DrakeSort does with GPT-4o.

Each detection's crop goes to an OpenAI-compatible chat-completions endpoint (OpenAI, or a local
vLLM / Ollama serving Qwen-VL or SmolVLM) with a prompt that demands one strict JSON object
`{"name": …, "category": …}`. The reply is validated (pydantic) against the allowed categories.
Timeouts and retries with exponential back-off are the `openai` client's own; crops are sent
concurrently up to a limit, and identical crops are answered from a cache. Any failure — no
answer in time, an endpoint that is down, malformed JSON, a category not allowed — falls back to
the detector's label for that crop and is counted, so a run never stops for the VLM.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import re
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from wastesort.errors import ConfigError
from wastesort.sense.camera import RGBDFrame
from wastesort.text_files import read_text
from wastesort.world.taxonomy import Material

from .detector import Detection
from .labels import MaterialLabel

CATEGORIES = tuple(m.value for m in Material)

PROMPT = (
    "You sort waste for recycling. Look at the object in the image and answer with one JSON "
    'object and nothing else: {"name": "<short description of the object>", "category": '
    f'"<one of: {", ".join(CATEGORIES)}>"}}. The category is the object\'s main material; use '
    '"other" when it is none of the rest.'
)


class VlmAnswer(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    name: str
    category: Literal[CATEGORIES]  # type: ignore[valid-type]


@dataclass(frozen=True)
class VlmSettings:
    model: str = "gpt-4o"
    base_url: str | None = None  # else OPENAI_BASE_URL, else the client's default
    # A file that holds the key, else $OPENAI_API_KEY. The key itself is held by no settings
    # object, so no summary, row or repr that writes the settings can show it; and not on the
    # command line, where every user of the machine sees it in the process list.
    api_key_file: str | None = None
    timeout_s: float = 10.0
    retries: int = 2
    concurrency: int = 4
    crop_margin: float = 0.15  # of the box size, on each side, so the object's outline shows
    confidence: float = 0.9  # vote weight of a valid answer; a VLM gives no calibrated score

    def __post_init__(self) -> None:
        from urllib.parse import urlsplit

        if self.base_url is not None:
            url = urlsplit(self.base_url)
            if url.scheme not in ("http", "https") or not url.netloc:
                raise ConfigError("vlm-base-url", f"an http(s) URL such as "
                                  f"http://127.0.0.1:8000/v1, not {self.base_url!r}")  # fmt: skip


@dataclass
class VlmStats:
    requests: int = 0
    answered: int = 0
    cached: int = 0
    fallbacks: int = 0
    failures: dict[str, int] = field(default_factory=dict)  # reason → count

    def failed(self, reason: str) -> None:
        self.fallbacks += 1
        self.failures[reason] = self.failures.get(reason, 0) + 1

    def as_dict(self) -> dict:
        return {"requests": self.requests, "answered": self.answered, "cached": self.cached,
                "fallbacks": self.fallbacks, "failures": dict(self.failures)}  # fmt: skip


def crop(rgb: np.ndarray, box, margin: float) -> np.ndarray:
    x0, y0, x1, y1 = box
    mx, my = margin * (x1 - x0), margin * (y1 - y0)
    h, w = rgb.shape[:2]
    xa, ya = max(int(x0 - mx), 0), max(int(y0 - my), 0)
    xb, yb = min(int(np.ceil(x1 + mx)), w), min(int(np.ceil(y1 + my)), h)
    return rgb[ya : max(yb, ya + 1), xa : max(xb, xa + 1)]


def png_data_url(rgb: np.ndarray) -> str:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode()


def parse_answer(text: str) -> VlmAnswer:
    """The reply's JSON object; models often wrap it in a ```json fence, which is allowed."""
    m = re.fullmatch(r"\s*(?:```(?:json)?\s*)?(\{.*\})\s*(?:```)?\s*", text or "", re.S)
    if not m:
        raise ValueError("no JSON object in the reply")
    return VlmAnswer.model_validate(json.loads(m.group(1)))


def api_key(settings: VlmSettings) -> str | None:
    """The endpoint's key: the first line of `settings.api_key_file`, else $OPENAI_API_KEY."""
    if settings.api_key_file is None:
        return os.environ.get("OPENAI_API_KEY")
    path = Path(settings.api_key_file)
    lines = read_text(path, "vlm_api_key_file").splitlines()
    if not lines or not lines[0].strip():
        raise ConfigError("vlm_api_key_file", f"{path}: empty; put the key on its first line")
    return lines[0].strip()


class VlmClassifier:
    name = "vlm"

    def __init__(self, settings: VlmSettings = VlmSettings(), client=None):
        from openai import OpenAI

        self.settings = settings
        self.client = client or OpenAI(
            base_url=settings.base_url or os.environ.get("OPENAI_BASE_URL"),
            api_key=api_key(settings) or "none",
            timeout=settings.timeout_s,
            max_retries=settings.retries,
        )
        self.cache: dict[str, VlmAnswer] = {}
        self.stats = VlmStats()
        self._lock = threading.Lock()  # counters are bumped from the request threads

    def _ask(self, image: np.ndarray) -> VlmAnswer | str:
        """The validated answer, or the reason there is none."""
        url = png_data_url(image)
        key = hashlib.sha1(url.encode()).hexdigest()
        with self._lock:
            if key in self.cache:
                self.stats.cached += 1
                return self.cache[key]
            self.stats.requests += 1
        try:
            reply = self.client.chat.completions.create(
                model=self.settings.model,
                temperature=0,
                max_tokens=100,
                messages=[
                    {
                        "role": "user",
                        "content": [
                            {"type": "text", "text": PROMPT},
                            {"type": "image_url", "image_url": {"url": url}},
                        ],
                    }
                ],
            )
            text = reply.choices[0].message.content
        except Exception as e:  # the client's own types: timeout, connection, HTTP status
            return type(e).__name__
        try:
            answer = parse_answer(text)
        except (ValueError, ValidationError) as e:
            return "invalid_category" if "category" in str(e) else "malformed"
        with self._lock:
            self.cache[key] = answer
            self.stats.answered += 1
        return answer

    def labels(self, frame: RGBDFrame, detections: list[Detection]) -> list[MaterialLabel]:
        crops = [crop(frame.rgb, d.box, self.settings.crop_margin) for d in detections]
        with ThreadPoolExecutor(self.settings.concurrency) as pool:
            answers = list(pool.map(self._ask, crops))
        out = []
        for d, a in zip(detections, answers):
            if isinstance(a, str):
                self.stats.failed(a)
                out.append(MaterialLabel.of_kind(d.kind, d.score, "fallback"))
            else:
                out.append(
                    MaterialLabel.of_material(
                        Material(a.category), self.settings.confidence, "vlm", name=a.name
                    )
                )
        return out
