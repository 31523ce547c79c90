"""``/api/events``: a WebSocket streaming JSON messages ``{"type", "time", "data"}``.

Types: ``robot_state`` (at ``COBOT_EVENTS_STATE_HZ``, 20 by default), and the replay engine's
``replay_progress`` and ``step_result``.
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
