"""The environment the Makefile builds, as a new user meets it: quiet, and LeRobot's tools run.

torchcodec is left out of requirements.lock (it cannot load without a system FFmpeg),
so LeRobot selects PyAV without a failed import and without a page of tracebacks.
"""

import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


def test_importing_lerobots_dataset_module_prints_nothing():
    proc = _python("import lerobot.datasets.lerobot_dataset, lerobot.datasets.video_utils")
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr[-2000:]


def test_lerobot_picks_pyav_without_a_failed_torchcodec_load():
    proc = _python(
        "from lerobot.utils.import_utils import get_safe_default_video_backend as b; print(b())"
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "pyav"
    assert "Traceback" not in proc.stderr and "cannot be loaded" not in proc.stderr, proc.stderr[-2000:]


def test_lerobot_info_runs():
    proc = subprocess.run([str(BIN / "lerobot-info")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "LeRobot version: 0.6.1" in proc.stdout and "Traceback" not in proc.stderr
