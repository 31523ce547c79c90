"""Export a demonstration as one archive, and import such an archive as a new demonstration.

The archive is a ZIP file::

    manifest.json            the demonstration, its steps in order (poses, joints, action,
                             gripper, controller) with their examples, and the frames by sha256
    frames/<sha256>.png      each frame once, its bytes exactly as stored (ZIP_STORED: PNG is
                             compressed already)

See :mod:`server.services.archive_manifest` for the manifest's schema. An archive comes from
outside, so :func:`read_archive` trusts nothing in it: it bounds the archive's size, its number
of entries and the size of every entry, both as declared and as actually inflated, refuses
entry names that are not exactly those above, and checks every frame's sha256, PNG and size
before :func:`import_demonstration` writes anything.

Usage::

    with database.transaction() as session:
        data = export_demonstration(session, demonstration_id)
    with other_database.transaction() as session:
        demonstration = import_demonstration(session, data)
"""

from __future__ import annotations

import io
import json
import re
import stat
import struct
import zipfile
import zlib
from dataclasses import dataclass
from datetime import UTC, datetime

from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from server.db.models import Demonstration, Example, Frame, Step
from server.errors import InvalidRequest, NotFound, check_id, describe_validation_errors
from server.services import frames as frame_store
from server.services.archive_manifest import (
    FORMAT_NAME,
    FORMAT_VERSION,
    MAX_FRAMES,
    Manifest,
    consistency_problem,
    describe_errors,
)

MANIFEST_NAME = "manifest.json"
FRAMES_DIR = "frames/"
FRAME_NAME = re.compile(r"^frames/([0-9a-f]{64})\.png$")

MAX_ARCHIVE_BYTES = 200 * 1024 * 1024
MAX_ENTRIES = MAX_FRAMES + 2  # the manifest, the frames and perhaps a "frames/" folder entry
MAX_CENTRAL_DIRECTORY_BYTES = MAX_ENTRIES * 1024
MAX_MANIFEST_BYTES = 16 * 1024 * 1024
MAX_FRAME_BYTES = 32 * 1024 * 1024
MAX_TOTAL_BYTES = 512 * 1024 * 1024  # all entries inflated
MAX_RATIO = 100  # inflated / compressed, for anything over RATIO_FREE_BYTES
RATIO_FREE_BYTES = 1024 * 1024
READ_CHUNK = 256 * 1024

_END_RECORD = struct.Struct("<4s4H2LH")
_END_SIGNATURE = b"PK\x05\x06"


@dataclass(frozen=True)
class ArchiveContents:
    """A checked archive: its manifest, and every frame's PNG bytes by sha256."""

    manifest: Manifest
    frames: dict[str, bytes]


# -- export --------------------------------------------------------------------------------


def export_demonstration(session: Session, demonstration_id: int) -> bytes:
    """The demonstration as archive bytes; :class:`NotFound` for an unknown id."""
    check_id(demonstration_id, "demonstration")
    demonstration = session.scalar(
        select(Demonstration).where(Demonstration.id == demonstration_id)
        .options(selectinload(Demonstration.steps).selectinload(Step.examples)))
    if demonstration is None:
        raise NotFound(f"no demonstration with id {demonstration_id}")
    frame_ids: list[int] = []
    for step in demonstration.steps:
        frame_ids += [step.frame_id] if step.frame_id is not None else []
        frame_ids += [example.frame_id for example in step.examples]
    by_id = {frame.id: frame for frame in session.scalars(select(Frame).where(Frame.id.in_(set(frame_ids))))}
    used = [by_id[i] for i in dict.fromkeys(frame_ids)]  # each once, in order of first use

    exported_at = datetime.now(UTC)
    manifest = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "exported_at": exported_at.isoformat(),
        "demonstration": {
            "name": demonstration.name,
            "description": demonstration.description,
            "created_at": _iso(demonstration.created_at),
            "updated_at": _iso(demonstration.updated_at),
        },
        "steps": [_step_entry(step, by_id) for step in demonstration.steps],
        "frames": [{"sha256": f.sha256, "width": f.width, "height": f.height} for f in used],
    }
    buffer = io.BytesIO()
    stamp = exported_at.timetuple()[:6]
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr(_entry(MANIFEST_NAME, stamp, zipfile.ZIP_DEFLATED),
                         json.dumps(manifest, indent=1, ensure_ascii=False).encode())
        for frame in used:
            archive.writestr(_entry(f"{FRAMES_DIR}{frame.sha256}.png", stamp, zipfile.ZIP_STORED), frame.png)
    return buffer.getvalue()


def _step_entry(step: Step, frames_by_id: dict[int, Frame]) -> dict:
    return {
        "position": step.position,
        "action": step.action,
        "ee_position": list(step.ee_position),
        "ee_orientation": list(step.ee_orientation),
        "joint_positions": list(step.joint_positions),
        "gripper_width": step.gripper_width,
        "controller": step.controller,
        "frame": frames_by_id[step.frame_id].sha256 if step.frame_id is not None else None,
        "examples": [{
            "ee_position": list(example.ee_position),
            "ee_orientation": list(example.ee_orientation),
            "joint_positions": list(example.joint_positions),
            "frame": frames_by_id[example.frame_id].sha256,
            "created_at": _iso(example.created_at),
        } for example in step.examples],
        "created_at": _iso(step.created_at),
        "updated_at": _iso(step.updated_at),
    }


def _iso(value: datetime) -> str:
    return (value.replace(tzinfo=UTC) if value.tzinfo is None else value).isoformat()


def _entry(name: str, stamp: tuple, compression: int) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, date_time=stamp)
    info.compress_type = compression
    info.external_attr = (stat.S_IFREG | 0o644) << 16  # a plain file when unzipped
    return info


# -- import --------------------------------------------------------------------------------


def import_demonstration(session: Session, data: bytes) -> Demonstration:
    """Check the archive whole (:class:`InvalidRequest` says what is wrong, and nothing is
    written), then add it as a new demonstration in the caller's transaction.

    The name is kept as it is: an import is the same program, and the new id and creation time
    tell it apart from another copy. Frames already stored (same sha256) are reused. Steps and
    examples keep the times they were recorded; the demonstration itself is created now.
    """
    contents = read_archive(data)
    return write_demonstration(session, contents)


def write_demonstration(session: Session, contents: ArchiveContents) -> Demonstration:
    """Add a checked archive's demonstration (see :func:`read_archive`)."""
    manifest = contents.manifest
    frames: dict[str, Frame] = {
        entry.sha256: frame_store.store_png(session, contents.frames[entry.sha256], entry.width, entry.height)
        for entry in manifest.frames
    }
    demonstration = Demonstration(name=manifest.demonstration.name,
                                  description=manifest.demonstration.description)
    for entry in manifest.steps:
        demonstration.steps.append(Step(
            position=entry.position,
            action=entry.action,
            ee_position=list(entry.ee_position),
            ee_orientation=list(entry.ee_orientation),
            joint_positions=list(entry.joint_positions),
            gripper_width=entry.gripper_width,
            controller=entry.controller,
            frame=frames[entry.frame] if entry.frame is not None else None,
            created_at=entry.created_at,
            updated_at=entry.updated_at,
            examples=[Example(
                ee_position=list(example.ee_position),
                ee_orientation=list(example.ee_orientation),
                joint_positions=list(example.joint_positions),
                frame=frames[example.frame],
                created_at=example.created_at,
            ) for example in entry.examples],
        ))
    session.add(demonstration)
    session.flush()
    return demonstration


def read_archive(data: bytes) -> ArchiveContents:
    """The checked contents of archive bytes, or :class:`InvalidRequest` naming the problem."""
    if len(data) > MAX_ARCHIVE_BYTES:
        raise InvalidRequest(f"the archive is {len(data)} bytes; at most {MAX_ARCHIVE_BYTES} are accepted")
    _check_end_record(data)
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError, OSError) as exc:
        raise InvalidRequest(f"not a readable ZIP archive: {exc}") from None
    with archive:
        infos = archive.infolist()
        _check_entries(infos, len(data))
        by_name = {info.filename: info for info in infos if not info.is_dir()}
        if MANIFEST_NAME not in by_name:
            raise InvalidRequest(f"the archive has no {MANIFEST_NAME}")
        manifest = _parse_manifest(_read_entry(archive, by_name.pop(MANIFEST_NAME), MAX_MANIFEST_BYTES))

        stored = {FRAME_NAME.match(name).group(1): info for name, info in by_name.items()}
        listed = {entry.sha256 for entry in manifest.frames}
        unreferenced = sorted(stored.keys() - listed)
        if unreferenced:
            raise InvalidRequest(f"{FRAMES_DIR}{unreferenced[0]}.png is not referenced by the manifest")
        frames: dict[str, bytes] = {}
        for entry in manifest.frames:
            name = f"{FRAMES_DIR}{entry.sha256}.png"
            if entry.sha256 not in stored:
                raise InvalidRequest(f"frame {entry.sha256} is referenced by the manifest but {name} "
                                     "is missing from the archive")
            png = _read_entry(archive, stored[entry.sha256], MAX_FRAME_BYTES)
            _check_frame(name, png, entry.sha256, entry.width, entry.height)
            frames[entry.sha256] = png
    return ArchiveContents(manifest=manifest, frames=frames)


def _check_end_record(data: bytes) -> None:
    """Bound the central directory before :mod:`zipfile` parses all of it into memory."""
    at = data.rfind(_END_SIGNATURE, max(0, len(data) - _END_RECORD.size - 0xFFFF))
    if at < 0 or len(data) - at < _END_RECORD.size:
        raise InvalidRequest("not a ZIP archive (no end of central directory record)")
    _, _, _, _, entries, directory_size, _, _ = _END_RECORD.unpack_from(data, at)
    if entries > MAX_ENTRIES:
        raise InvalidRequest(f"the archive has {entries} entries; at most {MAX_ENTRIES} are accepted")
    if directory_size > MAX_CENTRAL_DIRECTORY_BYTES:
        raise InvalidRequest(f"the archive's central directory is {directory_size} bytes; "
                             f"at most {MAX_CENTRAL_DIRECTORY_BYTES} are accepted")


def _check_entries(infos: list[zipfile.ZipInfo], archive_size: int) -> None:
    """Names, kinds, compression and declared sizes of every entry, before any is read."""
    if len(infos) > MAX_ENTRIES:
        raise InvalidRequest(f"the archive has {len(infos)} entries; at most {MAX_ENTRIES} are accepted")
    seen: set[str] = set()
    total = 0
    for info in infos:
        name = info.orig_filename
        _check_name(info)
        if name in seen:
            raise InvalidRequest(f"entry {name!r} appears more than once")
        seen.add(name)
        if info.flag_bits & 0x1:
            raise InvalidRequest(f"entry {name!r} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise InvalidRequest(f"entry {name!r} uses compression method {info.compress_type}; "
                                 "only stored and deflated entries are accepted")
        limit = MAX_MANIFEST_BYTES if name == MANIFEST_NAME else MAX_FRAME_BYTES
        if info.file_size > limit:
            raise InvalidRequest(f"entry {name!r} declares {info.file_size} bytes; at most {limit} are "
                                 "accepted")
        if info.file_size > RATIO_FREE_BYTES and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise InvalidRequest(f"entry {name!r} would inflate "
                                 f"{info.file_size / max(info.compress_size, 1):.0f} "
                                 f"times (at most {MAX_RATIO}): refusing a likely zip bomb")
        total += info.file_size
    if total > MAX_TOTAL_BYTES:
        raise InvalidRequest(f"the archive's entries declare {total} bytes in all; at most "
                             f"{MAX_TOTAL_BYTES} are accepted")
    if total > RATIO_FREE_BYTES and total > MAX_RATIO * archive_size:
        raise InvalidRequest(f"the archive would inflate {total / archive_size:.0f} times (at most "
                             f"{MAX_RATIO}): refusing a likely zip bomb")


def _check_name(info: zipfile.ZipInfo) -> None:
    name = info.orig_filename  # before zipfile cuts it at a NUL
    if any(ord(c) < 0x20 or ord(c) == 0x7F for c in name):
        raise InvalidRequest(f"entry {name!r} has a control character in its name")
    if "\\" in name:
        raise InvalidRequest(f"entry {name!r} has a backslash in its path")
    if name.startswith("/") or re.match(r"^[A-Za-z]:", name):
        raise InvalidRequest(f"entry {name!r} has an absolute path")
    if ".." in name.split("/"):
        raise InvalidRequest(f"entry {name!r} has a '..' component (path traversal)")
    if stat.S_ISLNK(info.external_attr >> 16):
        raise InvalidRequest(f"entry {name!r} is a symbolic link")
    if info.is_dir():
        if name != FRAMES_DIR or info.file_size != 0:
            raise InvalidRequest(f"unexpected folder {name!r} in the archive")
        return
    if name != MANIFEST_NAME and not FRAME_NAME.match(name):
        raise InvalidRequest(f"unexpected entry {name!r}: an archive holds only {MANIFEST_NAME} and "
                             f"{FRAMES_DIR}<sha256>.png files")


def _read_entry(archive: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int) -> bytes:
    """An entry's bytes, inflated chunk by chunk: never more than its declared size or
    ``limit``, whatever its headers claim."""
    bound = min(limit, info.file_size)
    chunks: list[bytes] = []
    size = 0
    try:
        with archive.open(info) as stream:
            while chunk := stream.read(READ_CHUNK):
                size += len(chunk)
                if size > bound:
                    raise InvalidRequest(f"entry {info.filename!r} inflates to more than its declared "
                                         f"{info.file_size} bytes")
                chunks.append(chunk)
    except InvalidRequest:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, NotImplementedError, RuntimeError,
            OSError) as exc:
        raise InvalidRequest(f"entry {info.filename!r} is corrupt: {exc}") from None
    if size != info.file_size:
        raise InvalidRequest(f"entry {info.filename!r} holds {size} bytes but declares {info.file_size}")
    return b"".join(chunks)


def _parse_manifest(raw: bytes) -> Manifest:
    try:
        manifest = Manifest.model_validate_json(raw)
    except ValidationError as exc:
        errors = describe_errors(list(exc.errors()))
        raise InvalidRequest(f"{MANIFEST_NAME}: {describe_validation_errors(errors)}") from None
    problem = consistency_problem(manifest)
    if problem is not None:
        raise InvalidRequest(f"{MANIFEST_NAME}: {problem}")
    return manifest


def _check_frame(name: str, png: bytes, sha: str, width: int, height: int) -> None:
    actual = frame_store.sha256_hex(png)
    if actual != sha:
        raise InvalidRequest(f"{name}: its sha256 is {actual}, not the {sha} its name says")
    # Read the size from the PNG header first: decoding a PNG that claims a huge size would
    # allocate all of it.
    declared = _png_header_size(png)
    if declared is None:
        raise InvalidRequest(f"{name}: not a PNG image")
    if declared[0] * declared[1] > frame_store.MAX_FRAME_PIXELS:
        raise InvalidRequest(f"{name}: a frame of {declared[0]}x{declared[1]} pixels is larger "
                             "than 1920x1080")
    try:
        rgb = frame_store.decode_png(png)
    except InvalidRequest as exc:
        raise InvalidRequest(f"{name}: {exc}") from None
    if (rgb.shape[1], rgb.shape[0]) != (width, height):
        raise InvalidRequest(f"{name}: the image is {rgb.shape[1]}x{rgb.shape[0]} pixels but the manifest "
                             f"says {width}x{height}")


def _png_header_size(png: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR chunk, or ``None`` if it does not start like a PNG."""
    if len(png) < 24 or not png.startswith(b"\x89PNG\r\n\x1a\n") or png[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", png[16:24])
