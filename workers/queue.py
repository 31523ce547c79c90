"""The training task queue: the one Huey instance of a process, its storage chosen by class from
the settings: a ``SqliteHuey`` in the data dir (the embedded default), or a ``RedisHuey`` when a
Redis URL is configured (workers on other machines). Nothing is opened at import.

Usage::

    queue = TrainingQueue.from_settings(settings)   # producer and consumer alike
    queue.enqueue(run_id)                           # some consumer trains it
    TrainingConsumer(queue, workers=2).run()        # see workers.consumer
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Protocol

from huey import Huey, RedisHuey, SqliteHuey

from workers import tasks


class QueueSettings(Protocol):
    data_dir: Path
    database_url: str
    redis_url: str | None
    queue_name: str
    training_stale_after_s: float
    training_nice: int


def create_huey(settings: QueueSettings) -> Huey:
    """A Huey on Redis if ``settings.redis_url`` is set, else on SQLite in the data dir."""
    if settings.redis_url:
        return RedisHuey(settings.queue_name, url=settings.redis_url, results=False)
    data_dir = Path(settings.data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    return SqliteHuey(settings.queue_name, filename=str(data_dir / "queue.db"), results=False)


class TrainingQueue:
    """A Huey instance with the training tasks registered on it, and what they need to run: the
    database URL (workers need nothing else) and the heartbeat age after which a run is stale."""

    def __init__(self, huey: Huey, database_url: str, stale_after_s: float, nice: int = 0) -> None:
        self.huey = huey
        self.database_url = database_url
        self.stale_after_s = stale_after_s
        self.nice = nice
        """Niceness added to each training process (it yields the CPU to the robot and the UI)."""
        self.stopping = threading.Event()
        """Set when this process's consumer shuts down: running trainings give their runs back."""
        self.train_step = tasks.register(self)

    @classmethod
    def from_settings(cls, settings: QueueSettings) -> "TrainingQueue":
        return cls(create_huey(settings), settings.database_url, settings.training_stale_after_s,
                   settings.training_nice)

    def enqueue(self, run_id: int) -> None:
        self.train_step(run_id)

    def pending_run_ids(self) -> set[int]:
        """The runs that tasks waiting on the queue stand for."""
        return {int(task.args[0]) for task in self.huey.pending()
                if task.name == self.train_step.name and task.args}

    def close(self) -> None:
        self.huey.storage.close()
