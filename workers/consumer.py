"""A Huey consumer for the training queue, plus a reaper that re-queues runs whose worker died.

Usage::

    TrainingConsumer(queue, workers=2).run()            # cobot worker: blocks, handles signals
    consumer = TrainingConsumer(queue, embedded=True)   # cobot serve: in the app's lifespan
    consumer.start(); ...; consumer.stop()

Consumer threads only wait: each training runs in a child process (``workers.process``).
"""

from __future__ import annotations

import logging
import threading

from huey.consumer import Consumer

from server.db.database import Database
from workers.queue import TrainingQueue
from workers.runs import requeue_lost_runs, requeue_stale_runs

log = logging.getLogger(__name__)


class _Consumer(Consumer):
    embedded = False
    stopping: threading.Event

    def _set_signal_handlers(self) -> None:
        if not self.embedded:  # else the host process (uvicorn) owns the signals
            super()._set_signal_handlers()

    def stop(self, graceful: bool = False) -> None:
        # Trainings take minutes: rather than wait for them, give their runs back to the queue.
        self.stopping.set()
        super().stop(graceful)


class TrainingConsumer:
    def __init__(self, queue: TrainingQueue, workers: int = 1, embedded: bool = False) -> None:
        self.queue = queue
        options = dict(workers=workers, worker_type="thread", periodic=False, initial_delay=0.1,
                       backoff=1.15, max_delay=1.0)
        self.consumer = _Consumer(queue.huey, **options)
        self.consumer.embedded = embedded
        self.consumer.stopping = queue.stopping
        self._reaping = threading.Event()
        self._reaper = threading.Thread(target=self._reap_periodically, name="training-reaper", daemon=True)

    def reap(self) -> list[int]:
        """Re-queue (in the database and on the queue) the runs whose heartbeat is stale, and the
        queued runs whose task a worker took but never started."""
        pending = self.queue.pending_run_ids()  # before the rows: a task taken meanwhile counts as pending
        database = Database(self.queue.database_url)
        try:
            with database.session() as session:
                ids = requeue_stale_runs(session, self.queue.stale_after_s)
                ids += requeue_lost_runs(session, pending | set(ids), self.queue.stale_after_s)
        finally:
            database.dispose()
        for run_id in ids:
            self.queue.enqueue(run_id)
        return ids

    def _reap_periodically(self) -> None:
        interval = max(0.5, self.queue.stale_after_s / 2)
        while True:
            try:
                self.reap()
            except Exception:  # noqa: BLE001 - the database may be back at the next round
                log.exception("could not look for stale training runs")
            if self._reaping.wait(interval):
                return

    def start(self) -> None:
        self.queue.stopping.clear()
        self._reaper.start()
        self.consumer.start()
        log.info("training consumer started (%d worker(s))", self.consumer.workers)

    def stop(self, timeout: float = 10.0) -> None:
        """Stop taking tasks; trainings in progress give their runs back to the queue."""
        self.queue.stopping.set()
        self._reaping.set()
        self.consumer.stop(graceful=False)
        for _, thread in self.consumer.worker_threads:
            thread.join(timeout)
        self._reaper.join(timeout)
        log.info("training consumer stopped")

    def run(self) -> None:
        """Consume until SIGINT / SIGTERM (the main thread's signal handlers are Huey's)."""
        self._reaper.start()
        try:
            self.consumer.run()
        finally:
            self.queue.stopping.set()
            self._reaping.set()
            for _, thread in self.consumer.worker_threads:
                thread.join(10.0)
