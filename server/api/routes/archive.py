"""Demonstrations as one archive file: export one, import one as a new demonstration.

The archive format is described in :mod:`server.services.archive`.
"""

from __future__ import annotations

import re
import unicodedata
from email.message import Message
from email.parser import BytesHeaderParser
from urllib.parse import quote

import anyio
from fastapi import APIRouter, HTTPException, Request, Response, status

from server.api.deps import DatabaseDep, ReadSessionDep
from server.api.schemas.archive import ImportedDemonstrationOut
from server.db.database import Database
from server.db.models import Demonstration
from server.errors import InvalidRequest
from server.services import archive

router = APIRouter(tags=["demonstrations"])

MAX_UPLOAD_BYTES = archive.MAX_ARCHIVE_BYTES + 64 * 1024  # room for a multipart envelope
MAX_MULTIPART_PARTS = 16
ARCHIVE_SUFFIX = ".cobot.zip"

_ARCHIVE_BODY = {
    "requestBody": {
        "required": True,
        "description": "the archive itself (`application/zip` or `application/octet-stream`), "
                       "or a `multipart/form-data` upload with the archive in the field `file`",
        "content": {
            "application/zip": {"schema": {"type": "string", "format": "binary"}},
            "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
            "multipart/form-data": {"schema": {
                "type": "object", "required": ["file"],
                "properties": {"file": {"type": "string", "format": "binary"}}}},
        },
    },
}


@router.get(
    "/demonstrations/{demonstration_id}/export",
    response_class=Response,
    responses={200: {"content": {"application/zip": {}}, "description": "the demonstration as one archive"},
               404: {"description": "no demonstration with this id"}},
)
def export_archive(demonstration_id: int, session: ReadSessionDep) -> Response:
    """A demonstration with its steps, examples and frames as one ZIP archive, for
    `POST /api/demonstrations/import` on this or another installation."""
    with session.begin():
        data = archive.export_demonstration(session, demonstration_id)
        name = session.get(Demonstration, demonstration_id).name
    return Response(data, media_type="application/zip", headers={
        "Content-Disposition": content_disposition(name, demonstration_id),
        "Cache-Control": "no-store",
    })


@router.post(
    "/demonstrations/import",
    status_code=status.HTTP_201_CREATED,
    response_model=ImportedDemonstrationOut,
    openapi_extra=_ARCHIVE_BODY,
    responses={413: {"description": "the upload is larger than the limit"},
               422: {"description": "not a valid archive (the message says what is wrong); nothing was "
                                    "written"}},
)
async def import_archive(request: Request, database: DatabaseDep,
                         response: Response) -> ImportedDemonstrationOut:
    """Add an exported archive as a new demonstration (new ids; same name, steps, poses and
    frames). The archive is checked whole first: a bad one is refused and changes nothing."""
    body = await _read_body(request, MAX_UPLOAD_BYTES)
    content_type = request.headers.get("content-type", "")
    if content_type.split(";")[0].strip().lower() == "multipart/form-data":
        body = multipart_field(body, content_type, "file")
    created = await anyio.to_thread.run_sync(_import, database, body)
    response.headers["Location"] = f"/api/demonstrations/{created.id}"
    return created


def _import(database: Database, data: bytes) -> ImportedDemonstrationOut:
    contents = archive.read_archive(data)  # before the transaction: no lock held while checking
    with database.transaction() as session:
        demonstration = archive.write_demonstration(session, contents)
        return ImportedDemonstrationOut(id=demonstration.id, name=demonstration.name,
                                        step_count=len(demonstration.steps))


async def _read_body(request: Request, limit: int) -> bytes:
    """The request body, refused with 413 as soon as it is known to exceed ``limit``."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise HTTPException(413,
                            f"the upload is {declared} bytes; at most {limit} are accepted")
    chunks: list[bytes] = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise HTTPException(413,
                                f"the upload is more than {limit} bytes, the most accepted")
        chunks.append(chunk)
    return b"".join(chunks)


def multipart_field(body: bytes, content_type: str, field: str) -> bytes:
    """The content of form field ``field`` of a ``multipart/form-data`` body."""
    header = Message()
    header["content-type"] = content_type
    boundary = header.get_param("boundary")
    if not isinstance(boundary, str) or not boundary:
        raise InvalidRequest("multipart/form-data upload without a boundary")
    delimiter = b"\r\n--" + boundary.encode("latin-1")
    body = b"\r\n" + body  # so that the first delimiter looks like the others
    at = body.find(delimiter)
    for _ in range(MAX_MULTIPART_PARTS):
        if at < 0:
            break
        line_end = body.find(b"\r\n", at + len(delimiter))
        if line_end < 0 or body[at + len(delimiter):at + len(delimiter) + 2] == b"--":
            break  # the closing delimiter
        headers_end = body.find(b"\r\n\r\n", line_end)
        if headers_end < 0:
            break
        headers = BytesHeaderParser().parsebytes(body[line_end + 2:headers_end + 2])
        next_at = body.find(delimiter, headers_end + 4)
        if next_at < 0:
            break
        if headers.get_param("name", header="content-disposition") == field:
            return body[headers_end + 4:next_at]
        at = next_at
    raise InvalidRequest(f"the multipart/form-data upload has no complete field {field!r}")


def content_disposition(name: str, demonstration_id: int) -> str:
    """``attachment`` with an ASCII file name made from the demonstration's name (and the
    name itself, UTF-8, for clients that read ``filename*``)."""
    ascii_name = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode()
    stem = (re.sub(r"[^A-Za-z0-9._-]+", "-", ascii_name).strip("-._")[:80]
            or f"demonstration-{demonstration_id}")
    utf8_stem = " ".join(re.sub(r'[\x00-\x1f\x7f/\\"<>:|?*]', " ", name).split()).strip(" .-")[:80] or stem
    return (f'attachment; filename="{stem}{ARCHIVE_SUFFIX}"; '
            f"filename*=UTF-8''{quote(utf8_stem + ARCHIVE_SUFFIX, safe='')}")
