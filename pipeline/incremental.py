"""Incremental bookkeeping: what each step consumed, so that unchanged work is skipped.

Every step of ``aptmd run`` has a key (``simulate/l020``, ``report``...), a set of input
fingerprints (content hashes of input files, a hash of the relevant part of the campaign, the
fitted parameters, the aptmd version) and the files it writes. The campaign's manifest
(``processed/<id>/manifest.json``) records the fingerprints of the last successful execution; a
step whose fingerprints are unchanged and whose outputs all exist is skipped. File hashes are
cached by (size, mtime) so that a no-change re-run does not re-read gigabytes of raw data.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

from pipeline.atomic import write_json_atomic
from pipeline.store import sha256_file

MANIFEST_VERSION = 1


def fingerprint(value: Any) -> str:
    """A stable hash of a JSON-able value (dataclasses are converted, keys sorted)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    text = json.dumps(value, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def file_record(path: Path) -> dict[str, Any]:
    """A file's size, mtime and content hash: the cache entry of :meth:`Manifest.file_hash`.
    The stat is taken before the content is read, so a file changed meanwhile is hashed
    again next time."""
    st = Path(path).stat()
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "sha256": sha256_file(path)}


def output_records(outputs: tuple[Path, ...] | list[Path]) -> dict[str, dict[str, Any]]:
    """:func:`file_record` of every file among ``outputs`` (folders are walked)."""
    files = []
    for path in map(Path, outputs):
        if path.is_dir():
            files.extend(sorted(p for p in path.rglob("*") if p.is_file()))
        elif path.is_file():
            files.append(path)
    return {str(p): file_record(p) for p in files}


class Manifest:
    """The per-campaign record of executed steps, with a file-hash cache."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        doc: dict[str, Any] = {}
        if self.path.exists():
            try:
                doc = json.loads(self.path.read_text())
            except ValueError:
                doc = {}  # a damaged manifest only costs a full re-run
        if doc.get("version") != MANIFEST_VERSION:
            doc = {}
        self.steps: dict[str, Any] = doc.get("steps", {})
        self._hashes: dict[str, Any] = doc.get("file_hashes", {})

    def file_hash(self, path: Path) -> str | None:
        """Content hash of ``path`` (None when it does not exist), cached by size and mtime."""
        path = Path(path)
        try:
            st = path.stat()
        except FileNotFoundError:
            return None
        key = str(path)
        cached = self._hashes.get(key)
        if cached and cached["size"] == st.st_size and cached["mtime_ns"] == st.st_mtime_ns:
            return cached["sha256"]
        record = file_record(path)
        self._hashes[key] = record
        return record["sha256"]

    def remember(self, records: dict[str, dict[str, Any]]) -> None:
        """Take file hashes computed elsewhere (by the step that wrote the files, in its own
        worker, instead of here when the next step is planned)."""
        self._hashes.update(records)

    def is_fresh(self, key: str, inputs: dict[str, Any], outputs: list[Path]) -> bool:
        entry = self.steps.get(key)
        if entry is None or entry.get("inputs") != inputs:
            return False
        return all(Path(p).exists() for p in outputs)

    def why_stale(self, key: str, inputs: dict[str, Any], outputs: list[Path]) -> str:
        """A short reason a step must run (for the summary)."""
        entry = self.steps.get(key)
        if entry is None:
            return "never ran"
        changed = sorted(
            k
            for k in inputs.keys() | entry["inputs"].keys()
            if inputs.get(k) != entry["inputs"].get(k)
        )
        if changed:
            return "changed: " + ", ".join(changed)
        missing = [Path(p).name for p in outputs if not Path(p).exists()]
        return "missing output: " + ", ".join(missing) if missing else "forced"

    def record(self, key: str, inputs: dict[str, Any], outputs: list[Path]) -> None:
        self.steps[key] = {"inputs": inputs, "outputs": sorted(str(p) for p in outputs)}

    def forget(self, key: str) -> None:
        self.steps.pop(key, None)

    def save(self) -> None:
        doc = {"version": MANIFEST_VERSION, "steps": self.steps, "file_hashes": self._hashes}
        write_json_atomic(self.path, doc)
