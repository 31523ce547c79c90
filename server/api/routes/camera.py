"""The wrist camera: single frames and an MJPEG stream."""

from __future__ import annotations

import time
from collections.abc import AsyncIterator
from typing import Literal

import anyio
from fastapi import APIRouter, Query, Response
from fastapi.responses import StreamingResponse

from server.api.deps import RobotServiceDep
from server.api.schemas.camera import CameraInfoOut
from server.errors import NotSupported
from server.services.camera import CameraStream

router = APIRouter(prefix="/camera", tags=["camera"])

BOUNDARY = "frame"
# A stream with no new frame for this long has lost its renderer: end it.
STREAM_STALL_TIMEOUT = 15.0


@router.get("/info", response_model=CameraInfoOut,
            responses={501: {"description": "the robot does not know its camera's model"}})
def camera_info(service: RobotServiceDep) -> CameraInfoOut:
    """The wrist camera's intrinsics (pinhole, from its field of view) and its mount on the hand."""
    spec = service.robot.camera_model
    if spec is None:
        raise NotSupported("this robot backend does not report its camera's model")
    return CameraInfoOut.from_spec(spec)


@router.get(
    "/frame",
    response_class=Response,
    responses={200: {"content": {"image/jpeg": {}, "image/png": {}}, "description": "RGB frame"}},
)
def frame(service: RobotServiceDep,
          format: Literal["jpeg", "png"] = Query("jpeg", description="image encoding")) -> Response:
    """A frame of the scene as it is now (captured after the request arrived)."""
    image = service.camera.frame()
    body = image.jpeg if format == "jpeg" else image.png()
    height, width = image.rgb.shape[:2]
    return Response(body, media_type=f"image/{format}", headers={
        "Cache-Control": "no-store",
        "X-Sim-Time": f"{image.sim_time:.4f}",
        "X-Frame-Size": f"{width}x{height}",
    })


async def mjpeg_parts(camera: CameraStream) -> AsyncIterator[bytes]:
    """Each new frame as one multipart part, for as long as the client stays connected."""
    poll = min(0.01, camera.period / 4)
    last_seq = -1
    connected_at = last_new = time.monotonic()
    with camera.consumer():  # leaving the block (client gone, task cancelled) stops rendering
        while True:
            latest = camera.latest
            # Skip a frame cached before this client came: it may show an old scene.
            if latest is not None and latest.seq != last_seq and latest.captured_at >= connected_at:
                last_seq, last_new = latest.seq, time.monotonic()
                yield (f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                       f"Content-Length: {len(latest.jpeg)}\r\n\r\n").encode() + latest.jpeg + b"\r\n"
            elif time.monotonic() - last_new > STREAM_STALL_TIMEOUT:
                return
            else:
                await anyio.sleep(poll)


@router.get(
    "/stream",
    response_class=StreamingResponse,
    responses={200: {"content": {f"multipart/x-mixed-replace; boundary={BOUNDARY}": {}},
                     "description": "MJPEG stream at up to the camera frame rate"}},
)
def stream(service: RobotServiceDep) -> StreamingResponse:
    """Motion-JPEG of the wrist camera (use as an ``<img>`` source)."""
    return StreamingResponse(mjpeg_parts(service.camera),
                             media_type=f"multipart/x-mixed-replace; boundary={BOUNDARY}",
                             headers={"Cache-Control": "no-store"})
