"""The event bus behind ``/api/events``: robot state, replay progress and step results as JSON
messages, published from any thread and fanned out to every WebSocket subscriber.

A slow subscriber never holds anyone up: its queue is bounded and the oldest message is dropped
when it is full (state is sent again a moment later anyway).
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)


class Subscription:
    def __init__(self, loop: asyncio.AbstractEventLoop, maxsize: int) -> None:
        self.loop = loop
        self.queue: asyncio.Queue[dict] = asyncio.Queue(maxsize)
        self.dropped = 0

    def _put(self, event: dict) -> None:  # runs in the subscriber's event loop
        if self.queue.full():
            self.queue.get_nowait()
            self.dropped += 1
        self.queue.put_nowait(event)

    async def get(self) -> dict:
        return await self.queue.get()


class EventBus:
    def __init__(self, queue_size: int = 256) -> None:
        self.queue_size = queue_size
        self._subscriptions: set[Subscription] = set()
        self._listeners: list[Callable[[str, Any], None]] = []
        self._lock = threading.Lock()

    @property
    def subscriber_count(self) -> int:
        return len(self._subscriptions)

    def publish(self, event_type: str, data: Any) -> None:
        """Send ``{"type", "time", "data"}`` to every subscriber. Callable from any thread."""
        event = {"type": event_type, "time": time.time(), "data": data}
        with self._lock:
            subscriptions = list(self._subscriptions)
            listeners = list(self._listeners)
        for listener in listeners:
            try:
                listener(event_type, data)
            except Exception:  # noqa: BLE001 - a listener must not break the publisher
                log.exception("event listener %r failed on %s", listener, event_type)
        for subscription in subscriptions:
            try:
                subscription.loop.call_soon_threadsafe(subscription._put, event)
            except RuntimeError:  # its loop has closed
                self.unsubscribe(subscription)

    def listen(self, listener: Callable[[str, Any], None]) -> Callable[[], None]:
        """Call ``listener(event_type, data)`` for every event from now on, synchronously in the
        publishing thread (so it sees an event before anything the publisher does next: keep it
        quick; its exceptions are logged). Returns the function that stops it."""
        with self._lock:
            self._listeners.append(listener)

        def stop() -> None:
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return stop

    def subscribe(self) -> Subscription:
        """A subscription for the calling coroutine's event loop."""
        subscription = Subscription(asyncio.get_running_loop(), self.queue_size)
        with self._lock:
            self._subscriptions.add(subscription)
        return subscription

    def unsubscribe(self, subscription: Subscription) -> None:
        with self._lock:
            self._subscriptions.discard(subscription)


async def publish_robot_state(bus: EventBus, read_state, hz: float) -> None:
    """Publish the robot's state ``hz`` times a second while anyone listens (a lifespan task).
    ``read_state`` is a blocking callable returning a JSON-able dict."""
    period = 1.0 / hz
    while True:
        started = time.monotonic()
        if bus.subscriber_count:
            try:
                bus.publish("robot_state", await asyncio.to_thread(read_state))
            except Exception as exc:  # noqa: BLE001 - keep streaming; the robot may come back
                log.warning("could not read the robot state for the event stream: %s", exc)
        await asyncio.sleep(max(0.0, period - (time.monotonic() - started)))
