"""What a recorder keeps, per topic and episode (pure Python, no rclpy)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sar_msgs_py import names

RecordMode = Literal["all", "light", "eval_only", "off"]


@dataclass(frozen=True)
class RecordPolicy:
    """What a recorder keeps, per topic and episode.

    - ``all``: every topic, every episode.
    - ``light`` (default): every topic except ``image_raw``; camera frames only on every
      ``frames_every``-th training episode (0, 25, 50, ...) and on every evaluation episode.
    - ``eval_only``: evaluation episodes only (all their topics).
    - ``off``: nothing.

    Camera frames are most of a run's bytes, so ``light`` thins them and keeps a 400-episode
    run small while every evaluation episode can still be watched; ``all`` keeps every frame.
    What each mode costs on disk: docs/benchmarks.md ("Bag sizes").
    """

    mode: RecordMode = "light"
    frames_every: int = 25
    image_topic: str = names.TOPIC_IMAGE

    def __post_init__(self) -> None:
        if self.mode not in ("all", "light", "eval_only", "off"):
            raise ValueError(f"bad record mode {self.mode!r}")
        if self.frames_every < 1:
            raise ValueError("frames_every must be >= 1")

    def records(self, topic: str, episode: int, is_eval: bool) -> bool:
        """True when ``topic`` should be recorded during ``episode`` (0-based)."""
        if self.mode == "off":
            return False
        if self.mode == "all":
            return True
        if self.mode == "eval_only":
            return is_eval
        if topic.lstrip("/") != self.image_topic.lstrip("/"):
            return True
        return is_eval or episode % self.frames_every == 0
