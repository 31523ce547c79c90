"""The queue's tasks: thin wrappers around plain functions (``workers.process``, which runs
``workers.runs.execute_run`` in a child process).
"""

from __future__ import annotations

import logging
import os
import socket
import uuid
from typing import TYPE_CHECKING

from workers import process

if TYPE_CHECKING:
    from workers.queue import TrainingQueue

log = logging.getLogger(__name__)


def worker_id() -> str:
    """Who trains a run: host, consumer process and a tag for this attempt."""
    return f"{socket.gethostname()}/{os.getpid()}/{uuid.uuid4().hex[:6]}"


def register(queue: "TrainingQueue"):
    """Register the tasks on ``queue.huey``; returns the ``train_step`` task."""

    @queue.huey.task(name="train_step")
    def train_step(run_id: int) -> None:
        outcome = process.train_in_child_process(queue.database_url, run_id, worker_id(),
                                                 queue.stale_after_s, queue.stopping, queue.nice)
        if outcome == "released":  # this consumer is shutting down: another one takes it on
            queue.enqueue(run_id)

    return train_step
