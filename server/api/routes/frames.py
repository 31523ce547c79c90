"""Stored camera frames of steps and examples: the PNG as recorded, and a small JPEG thumbnail.

A frame never changes (it is stored by its sha256), so both are served with a year-long,
immutable cache lifetime and the sha256 as their ETag.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Header, Request, Response, status

from server.api.deps import ReadSessionDep
from server.errors import MAX_ID, NotFound
from server.services import frames

router = APIRouter(prefix="/frames", tags=["frames"])

CACHE_CONTROL = "public, max-age=31536000, immutable"
NOT_FOUND = {404: {"description": "no frame with this id"}, 304: {"description": "not modified (ETag)"}}


def get_thumbnail_cache(request: Request) -> frames.ThumbnailCache:
    return request.app.state.thumbnails


ThumbnailCacheDep = Annotated[frames.ThumbnailCache, Depends(get_thumbnail_cache)]
IfNoneMatch = Annotated[str | None, Header(description="ETag(s) the client already has")]


def _etag(sha256: str) -> str:
    return f'"{sha256}"'


def _matches(if_none_match: str | None, etag: str) -> bool:
    if if_none_match is None:
        return False
    tags = {tag.strip().removeprefix("W/") for tag in if_none_match.split(",")}
    return "*" in tags or etag in tags


def _cached(body: bytes | None, media_type: str, etag: str) -> Response:
    headers = {"Cache-Control": CACHE_CONTROL, "ETag": etag}
    if body is None:
        return Response(status_code=status.HTTP_304_NOT_MODIFIED, headers=headers)
    return Response(body, media_type=media_type, headers=headers)


def _digest(session, frame_id: int) -> str:
    digest = frames.frame_digest(session, frame_id) if 1 <= frame_id <= MAX_ID else None
    if digest is None:
        raise NotFound(f"frame {frame_id} does not exist")
    return digest


@router.get("/{frame_id}.png", response_class=Response, responses={
    200: {"content": {"image/png": {}}, "description": "the frame exactly as recorded"}, **NOT_FOUND})
def frame_png(frame_id: int, session: ReadSessionDep, if_none_match: IfNoneMatch = None) -> Response:
    with session.begin():
        etag = _etag(_digest(session, frame_id))
        if _matches(if_none_match, etag):
            return _cached(None, "image/png", etag)
        stored = frames.frame_png(session, frame_id)
    if stored is None:  # deleted since the digest was read
        raise NotFound(f"frame {frame_id} does not exist")
    return _cached(stored[1], "image/png", _etag(stored[0]))


@router.get("/{frame_id}/thumbnail.jpg", response_class=Response, responses={
    200: {"content": {"image/jpeg": {}}, "description": "a JPEG of the frame, at most "
                                                         f"{frames.THUMBNAIL_SIDE} pixels wide"},
    **NOT_FOUND})
def frame_thumbnail(frame_id: int, session: ReadSessionDep, cache: ThumbnailCacheDep,
                    if_none_match: IfNoneMatch = None) -> Response:
    with session.begin():
        digest = _digest(session, frame_id)
        etag = _etag(digest)
        if _matches(if_none_match, etag):
            return _cached(None, "image/jpeg", etag)
        jpeg = cache.get(digest)
        stored = frames.frame_png(session, frame_id) if jpeg is None else None
    if jpeg is None:
        if stored is None:
            raise NotFound(f"frame {frame_id} does not exist")
        jpeg = frames.thumbnail_jpeg(stored[1])  # outside the transaction: no lock held meanwhile
        cache.put(digest, jpeg)
    return _cached(jpeg, "image/jpeg", etag)
