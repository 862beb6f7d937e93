"""The MCAP logs' formats, importable without the writer (the CLI lists them)."""

from __future__ import annotations

from dataclasses import dataclass

LOG_ENCODINGS = ("json", "ros2")
# ROS 2 (CDR) by default: outside readers decode it where they do not decode JSON
# (BENCHMARKS.md: deepen-grade, forge), and it is no larger (bytes, not base64).
DEFAULT_LOG_ENCODING = "ros2"


@dataclass(frozen=True)
class LogFormat:
    """How a log is written: its camera channel (``images``) and its message encoding."""

    images: str | None = None  # "h264" (default, even image sides) or "raw"
    encoding: str = DEFAULT_LOG_ENCODING  # "json" (Foxglove's JSON schemas) or "ros2" (CDR, recorders.mcap_ros2)
