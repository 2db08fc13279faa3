import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
_shared = Path(__file__).resolve().parents[2] / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _shared.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_shared)

# Property tests draw the same cases on every run and machine, so CI is reproducible; a case
# they find stays found (and gets a test of its own).
from hypothesis import settings  # noqa: E402

settings.register_profile("wastesort", derandomize=True)
settings.load_profile("wastesort")
