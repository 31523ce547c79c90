"""The training task queue: the one Huey instance of a process, its storage chosen by class from
the settings: a ``SqliteHuey`` in the data dir (the embedded default), or a ``RedisHuey`` when a
Redis URL is configured (workers on other machines). Nothing is opened at import.

The queue carries run ids and knows nothing of what a run is: what a task does with its id is the
``run_task`` callable the composition root hands in (``server.services.training_process``: train
the run in a child process).

Usage::

    queue = TrainingQueue(create_huey(settings), run_task)   # producer and consumer alike
    queue.enqueue(run_id)                                    # some consumer runs run_task(run_id, ...)
    TrainingConsumer(queue, reap, workers=2).run()           # see workers.consumer
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from huey import Huey, RedisHuey, SqliteHuey

RELEASED = "released"
"""What ``run_task`` returns when it gave its run back because the consumer is stopping: the
task is put on the queue again, for another consumer."""

RunTask = Callable[[int, threading.Event], str]
"""``run_task(run_id, stopping) -> outcome``: execute the run; give it back (and return
:data:`RELEASED`) once ``stopping`` is set."""


class QueueSettings(Protocol):
    data_dir: Path
    redis_url: str | None
    queue_name: str


def create_huey(settings: QueueSettings) -> Huey:
    """A Huey on Redis if ``settings.redis_url`` is set, else on SQLite in the data dir."""
    if settings.redis_url:
        return RedisHuey(settings.queue_name, url=settings.redis_url, results=False)
    data_dir = Path(settings.data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    return SqliteHuey(settings.queue_name, filename=str(data_dir / "queue.db"), results=False)


class TrainingQueue:
    """A Huey instance with the one task registered on it: ``train_step(run_id)``, a thin wrapper
    around ``run_task``."""

    def __init__(self, huey: Huey, run_task: RunTask) -> None:
        self.huey = huey
        self.run_task = run_task
        self.stopping = threading.Event()
        """Set when this process's consumer shuts down: running tasks give their runs back."""

        @huey.task(name="train_step")
        def train_step(run_id: int) -> None:
            if self.run_task(run_id, self.stopping) == RELEASED:  # another consumer takes it on
                self.enqueue(run_id)

        self.train_step = train_step

    def enqueue(self, run_id: int) -> None:
        self.train_step(run_id)

    def pending_run_ids(self) -> set[int]:
        """The runs that tasks waiting on the queue stand for."""
        return {int(task.args[0]) for task in self.huey.pending()
                if task.name == self.train_step.name and task.args}

    def close(self) -> None:
        self.huey.storage.close()
