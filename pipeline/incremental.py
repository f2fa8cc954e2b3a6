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

MANIFEST_VERSION = 2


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
        self._read: set[str] = set()  # files hashed in full by this process

    def file_hash(self, path: Path, trust_stat: bool = True) -> str | None:
        """Content hash of ``path`` (None when it does not exist; a folder's from those of its
        files), cached by size and mtime; with ``trust_stat`` False (raw files) read in full
        once in this process, so that a changed byte is caught even where the mtime was
        kept."""
        path = Path(path)
        try:
            st = path.stat()
        except FileNotFoundError:
            return None
        if path.is_dir():
            files = sorted(p for p in path.rglob("*") if p.is_file())
            return fingerprint({str(p.relative_to(path)): self.file_hash(p) for p in files})
        key = str(path)
        cached = self._hashes.get(key)
        if (
            (trust_stat or key in self._read)
            and cached
            and cached["size"] == st.st_size
            and cached["mtime_ns"] == st.st_mtime_ns
        ):
            return str(cached["sha256"])
        record = file_record(path)
        self._hashes[key] = record
        self._read.add(key)
        return str(record["sha256"])

    def remember(self, records: dict[str, dict[str, Any]]) -> None:
        """Take file hashes computed elsewhere (by the step that wrote the files, in its own
        worker, instead of here when the next step is planned)."""
        self._hashes.update(records)
        self._read.update(records)

    def is_fresh(self, key: str, inputs: dict[str, Any], outputs: list[Path]) -> bool:
        """Whether the step last ran on these ``inputs`` and its outputs are still what it
        wrote."""
        return self.why_stale(key, inputs, outputs) is None

    def why_stale(self, key: str, inputs: dict[str, Any], outputs: list[Path]) -> str | None:
        """A short reason a step must run (for the summary); None when it need not."""
        entry = self.steps.get(key)
        if entry is None:
            return "never ran"
        changed = sorted(
            k
            for k in inputs.keys() | entry["inputs"].keys()
            if inputs.get(k) != entry["inputs"].get(k)
        )
        if changed:  # files by name, the first few
            names = list(dict.fromkeys(Path(k).name for k in changed))
            more = f" and {len(names) - 3} more" if len(names) > 4 else ""
            return "changed: " + ", ".join(names[:3] if more else names) + more
        missing = [Path(p).name for p in outputs if not Path(p).exists()]
        if missing:
            return "missing output: " + ", ".join(missing)
        written = entry.get("written", {})
        edited = [p.name for p, sha in self._resolved(written) if self.file_hash(p) != sha]
        return "output changed since it was written: " + ", ".join(edited) if edited else None

    def record(
        self,
        key: str,
        inputs: dict[str, Any],
        outputs: list[Path],
        written: dict[str, dict[str, Any]] | None = None,
    ) -> None:
        """Keep what the step ran on and wrote (``written``: :func:`output_records`)."""
        self.steps[key] = {
            "inputs": inputs,
            "outputs": sorted(str(p) for p in outputs),
            "written": {self._relative(p): r["sha256"] for p, r in sorted((written or {}).items())},
        }

    def _relative(self, path: str) -> str:
        """A written file's path under the campaign's root (so a copied folder keeps its
        record), which is three levels above ``processed/<id>/manifest.json``."""
        root = self.path.parent.parent.parent
        try:
            return str(Path(path).relative_to(root))
        except ValueError:
            return str(path)

    def _resolved(self, written: dict[str, str]) -> list[tuple[Path, str]]:
        root = self.path.parent.parent.parent
        return [(root / p, sha) for p, sha in written.items()]

    def forget(self, key: str) -> None:
        self.steps.pop(key, None)

    def save(self) -> None:
        doc = {"version": MANIFEST_VERSION, "steps": self.steps, "file_hashes": self._hashes}
        write_json_atomic(self.path, doc)
