"""``/api/events``: a WebSocket streaming JSON messages ``{"type", "time", "data"}``.

Types: ``robot_state`` (at ``COBOT_EVENTS_STATE_HZ``, 20 by default), the replay engine's
``replay_progress`` and ``step_result``, and training: ``training.queued``,
``training.cancelled``, ``training.progress`` and ``training.finished``
(:mod:`server.services.training_events`).
"""

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

router = APIRouter(tags=["events"])


@router.websocket("/events")
async def events(websocket: WebSocket) -> None:
    bus = websocket.app.state.events
    await websocket.accept()
    subscription = bus.subscribe()
    try:
        while True:
            await websocket.send_json(await subscription.get())
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        bus.unsubscribe(subscription)
