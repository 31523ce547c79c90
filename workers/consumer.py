"""A Huey consumer for the training queue, plus a reaper that re-queues runs whose worker died.

What the reaper looks for is the ``reap`` callable the composition root hands in
(``server.services.training_process.RunReaper``): given the run ids that tasks waiting on the
queue stand for, it returns the runs to put on the queue again.

Usage::

    TrainingConsumer(queue, reap, workers=2).run()            # cobot worker: blocks, handles signals
    consumer = TrainingConsumer(queue, reap, embedded=True)   # cobot serve: in the app's lifespan
    consumer.start(); ...; consumer.stop()

Consumer threads only wait: each training runs in a child process (the queue's ``run_task``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from huey.consumer import Consumer
from redis.exceptions import RedisError

from workers.queue import TrainingQueue

log = logging.getLogger(__name__)

QUEUE_OUTAGE_LOG_EVERY_S = 60.0
"""While Redis is unreachable, Huey's consumer threads say so once a minute (each would log a
traceback several times a second)."""


Reap = Callable[[set[int]], list[int]]
"""``reap(pending_run_ids) -> run ids to enqueue again``."""


class ServiceUnavailable(Exception):
    """Raised by a ``reap`` callable when a service it needs (the database) is away for a while:
    logged once as a warning, and the next round tries again."""


class _QueueOutageLog(logging.Filter):
    """On Huey's consumer loggers: a failed read of an unreachable queue (a ``RedisError``) is
    logged as one warning line, and at most once every ``every_s`` per message; the consumer
    tries again all the while (with a backoff of at most a second), and goes on when it is back."""

    def __init__(self, every_s: float = QUEUE_OUTAGE_LOG_EVERY_S) -> None:
        super().__init__()
        self.every_s = every_s
        self._last: dict[tuple[str, str], float] = {}
        self._lock = threading.Lock()

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        if not isinstance(error, RedisError):
            return True
        key, now = (record.name, str(record.msg)), time.monotonic()
        with self._lock:
            if now - self._last.get(key, -self.every_s) < self.every_s:
                return False
            self._last[key] = now
        record.msg = (f"{record.getMessage()}: {type(error).__name__}: {error} (the queue is "
                      f"unreachable; trying again, said at most every {self.every_s:.0f} s)")
        record.args, record.exc_info, record.exc_text = (), None, None
        record.levelno, record.levelname = logging.WARNING, "WARNING"
        return True


def _quiet_queue_outages() -> None:
    for name in ("huey.consumer.Worker", "huey.consumer.Scheduler", "huey.consumer"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, _QueueOutageLog) for f in logger.filters):
            logger.addFilter(_QueueOutageLog())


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
    def __init__(self, queue: TrainingQueue, reap: Reap, workers: int = 1, embedded: bool = False,
                 reap_every_s: float = 15.0) -> None:
        """``reap_every_s``: seconds between two rounds of the reaper (at least half a second)."""
        self.queue = queue
        self._reap = reap
        self.reap_every_s = max(0.5, reap_every_s)
        options = dict(workers=workers, worker_type="thread", periodic=False, initial_delay=0.1,
                       backoff=1.15, max_delay=1.0)
        self.consumer = _Consumer(queue.huey, **options)
        self.consumer.embedded = embedded
        self.consumer.stopping = queue.stopping
        self._reaping = threading.Event()
        self._reaper = threading.Thread(target=self._reap_periodically, name="training-reaper", daemon=True)
        _quiet_queue_outages()

    def reap(self) -> list[int]:
        """Put the runs ``reap`` finds (stale heartbeats, tasks taken but never started) on the
        queue again; their ids."""
        pending = self.queue.pending_run_ids()  # before the rows: a task taken meanwhile counts as pending
        ids = self._reap(pending)
        for run_id in ids:
            self.queue.enqueue(run_id)
        return ids

    def _reap_periodically(self) -> None:
        """Reap every ``reap_every_s``. While the database or the queue is unavailable (a restart
        of PostgreSQL or Redis) the rounds fail, said once per outage in the log; the first round
        after it re-queues whatever the outage cost: runs whose heartbeats went stale, and runs
        queued meanwhile that never reached the queue, or whose tasks a restarted Redis lost."""
        interval = self.reap_every_s
        failing_since = None
        while True:
            try:
                self.reap()
            except Exception as exc:  # noqa: BLE001 - the database and queue may be back next round
                if failing_since is None:
                    failing_since = time.monotonic()
                    if isinstance(exc, ServiceUnavailable | RedisError):
                        log.warning("could not look for stale or lost training runs (%s: %s); "
                                    "trying again every %.1f s", type(exc).__name__,
                                    str(exc).strip().splitlines()[0] if str(exc).strip() else "", interval)
                    else:
                        log.exception("could not look for stale or lost training runs")
            else:
                if failing_since is not None:
                    log.warning("looking for stale and lost training runs again, after %.1f s",
                                time.monotonic() - failing_since)
                    failing_since = None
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
