"""The JSON files of a data directory, read defensively: sweep manifests and failure records.

Each is parsed only when it nests at most :data:`MAX_JSON_DEPTH` deep (Python's parser recurses
once per level: a manifest nested 100,000 deep would be a RecursionError traceback), and
a manifest is checked against its schema (:func:`musclepipe.pipeline.record.RecordWriter`), its
file name and the SHA-256 of its own content that it records (:func:`seal`), so that one edited
by hand is found.  :mod:`.integrity` moves a file that fails
to ``DIR/quarantine`` and rebuilds the manifest from the summaries.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

#: Nesting a JSON file of the dataset may have: a manifest is 4 deep (object, runs, a run, its
#: labels), a failure record less.  Deeper is refused before it is parsed: Python's parser recurses
#: once per level, and 100,000 levels raised RecursionError in ``status``.
MAX_JSON_DEPTH = 32

#: Where a manifest records the SHA-256 of its own content (every other key, canonical JSON), so
#: that a hand edit is found (:func:`seal`, :func:`manifest_problem`)
SEAL = "content_sha256"

_STRINGS = None  # a compiled regex of JSON strings (made on first use)
_STEP = None  # byte -> +1 for an opening bracket, -1 for a closing one, else 0


def json_depth(raw: bytes) -> int:
    """How deep the arrays and objects of the JSON text ``raw`` nest, without parsing it (the
    strings are taken out first: a bracket inside one does not count).  ~10 ms a MB."""
    global _STRINGS, _STEP
    import re

    import numpy as np

    if _STRINGS is None:
        _STRINGS = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"')  # unrolled: no alternation per byte
        _STEP = np.zeros(256, dtype=np.int64)
        _STEP[[ord("["), ord("{")]] = 1
        _STEP[[ord("]"), ord("}")]] = -1
    bare = np.frombuffer(_STRINGS.sub(b'""', raw), dtype=np.uint8)
    return int(np.cumsum(_STEP[bare]).max(initial=0))


def load_json(raw: bytes, what: str = "JSON"):
    """``raw`` parsed, or ValueError (one line) when it is not JSON or nests deeper than
    :data:`MAX_JSON_DEPTH`."""
    depth = json_depth(raw)
    if depth > MAX_JSON_DEPTH:
        raise ValueError(f"{what} nested {depth} deep (at most {MAX_JSON_DEPTH})")
    try:
        return json.loads(raw)
    except (ValueError, RecursionError):
        raise ValueError(f"not valid {what} ({len(raw)} bytes)") from None


def seal(doc: dict) -> dict:
    """``doc`` with :data:`SEAL`: the SHA-256 of the rest of it as canonical JSON."""
    import hashlib

    body = {k: v for k, v in doc.items() if k != SEAL}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), default=str)
    return {**body, SEAL: hashlib.sha256(text.encode()).hexdigest()}


def _strings(value) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


#: a manifest's keys: what each must hold (None: may also be null)
_MANIFEST_KEYS = {"name": (str,), "digest": (str,), "created": (str,),
                  "description": (str, type(None)), "config": (str, type(None)),
                  "config_sha256": (str, type(None)), "overrides": (list,)}
_RUN_KEYS = {"run_id": str, "path": str, "describe": str, "labels": list}


def manifest_problem(doc, filename: str) -> str | None:
    """What is wrong with a parsed sweep manifest (its schema, :func:`musclepipe.pipeline.record.RecordWriter`),
    or None.  Its runs are inline (``runs``: a list of run objects) or in a file beside it
    (``record``: that file's plain name).  Also its name and digest against the file's
    (``<name>.<digest>.json``), and its seal where it has one (a manifest edited by hand is not
    trusted: it is rebuilt; one written without a seal is checked without it)."""
    if not isinstance(doc, dict):
        return f"not a sweep manifest (a JSON {type(doc).__name__}, not an object)"
    for key, types in _MANIFEST_KEYS.items():
        if key not in doc:
            return f"not a sweep manifest (no {key!r})"
        if not isinstance(doc[key], types):
            return f"not a sweep manifest ({key!r} is a {type(doc[key]).__name__})"
    if not _strings(doc["overrides"]):
        return "not a sweep manifest ('overrides' is not a list of strings)"
    if "runs" not in doc:
        record = doc.get("record")
        if not (isinstance(record, str) and record and "/" not in record and record not in (".", "..")):
            return "not a sweep manifest (neither a list of runs nor a record file's name)"
    elif not isinstance(doc["runs"], list):
        return f"not a sweep manifest ('runs' is a {type(doc['runs']).__name__})"
    for i, run in enumerate(doc.get("runs") or ()):
        if not isinstance(run, dict):
            return f"not a sweep manifest (run {i} is a {type(run).__name__}, not an object)"
        for key, typ in _RUN_KEYS.items():
            if not isinstance(run.get(key), typ):
                return f"not a sweep manifest (run {i} has no {key!r} {typ.__name__})"
        if not _strings(run["labels"]):
            return f"not a sweep manifest (run {i}'s labels are not strings)"
        parts = run["path"].split("/")
        if parts[0] != "runs" or ".." in parts:
            return f"not a sweep manifest (run {i}'s path {run['path'][:80]!r} is not under runs/)"
    if f"{doc['name']}.{doc['digest']}.json" != filename:
        return f"edited: its name and digest ({doc['name'][:80]!r}, {doc['digest'][:40]!r}) are not its file's"
    if SEAL in doc and seal(doc)[SEAL] != doc[SEAL]:
        return "edited since it was written (its content does not match its recorded SHA-256)"
    return None


#: (path, size, mtime_ns, inode) -> (manifest or None, problem or None): a manifest is read and
#: checked once a command (``heal``, then ``read_manifests``)
_SEEN: dict[tuple, tuple] = {}


def checked_manifest(path: str | os.PathLike) -> tuple[dict | None, str | None]:
    """A sweep manifest parsed and checked (:func:`manifest_problem`): (its document, None), or
    (None, what is wrong).  Remembered by size, mtime and inode."""
    path = Path(path)
    try:
        st = path.stat()
        key = (str(path), st.st_size, st.st_mtime_ns, st.st_ino)
        if key in _SEEN:
            return _SEEN[key]
        raw = path.read_bytes()
    except OSError as exc:
        return None, f"unreadable: {exc.strerror or exc}"
    if not raw:
        found = (None, "zero-byte file")
    else:
        try:
            doc = load_json(raw, "a sweep manifest")
            problem = manifest_problem(doc, path.name)
            found = (None, problem) if problem else (doc, None)
        except ValueError as exc:
            found = (None, str(exc))
    _SEEN[key] = found
    return found


def read_manifest(path: str | os.PathLike) -> dict | None:
    """A sweep manifest parsed and checked (:func:`checked_manifest`), or None when it is
    unreadable or not sound (:func:`musclepipe.pipeline.repair.heal` moves it to the
    quarantine and rebuilds it).  A copy: the caller may add keys."""
    doc = checked_manifest(path)[0]
    return None if doc is None else dict(doc)


__all__ = ["MAX_JSON_DEPTH", "SEAL", "json_depth", "load_json", "seal", "manifest_problem", "checked_manifest", "read_manifest"]
