"""Incremental bookkeeping: what each step consumed, so that unchanged work is skipped.

Every step of ``aptmd run`` has a key (``simulate/l020``, ``report``...), a set of input
fingerprints (content hashes of input files, a hash of the relevant part of the campaign, the
fitted parameters, the aptmd version) and the files it writes. The campaign's manifest
(``processed/<id>/manifest.json``) records the fingerprints of the last successful execution and
the sha256 of each file a step wrote; a step whose fingerprints are unchanged and whose outputs
are still the bytes it wrote is skipped.

File hashes are cached by the file's inode, size, mtime and ctime, so that a no-change re-run
does not re-read gigabytes: any write to a file changes its ctime, which no program can set back
(``touch`` and ``os.utime`` set the mtime, and themselves change the ctime), so a file changed
in place with its mtime put back is hashed again. A change that bypasses the file system (a bit
rotting on the disk) keeps the ctime: ``verify`` (``aptmd run --verify``) hashes every file
anyway, and every run file's pages carry checksums that the store's reads check. The manifest
holds its own sha256: a damaged one is dropped (everything derived is rebuilt).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

from pipeline.atomic import cannot_write_here, write_json_atomic
from pipeline.store import sha256_file

MANIFEST_VERSION = 2
STAT_KEYS = ("size", "mtime_ns", "ctime_ns", "ino")
"""What a cached file hash is trusted by: a file whose stat differs in any of them is re-read."""


def fingerprint(value: Any) -> str:
    """A stable hash of a JSON-able value (dataclasses are converted, keys sorted)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    text = json.dumps(value, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def file_record(path: Path) -> dict[str, Any]:
    """A file's stat (``STAT_KEYS``) and content hash: the cache entry of
    :meth:`Manifest.file_hash`. The stat is taken before the content is read, so a file changed
    meanwhile is hashed again next time."""
    st = Path(path).stat()
    return {**_stat(st), "sha256": sha256_file(path)}


def _stat(st: Any) -> dict[str, int]:
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "ctime_ns": st.st_ctime_ns,
            "ino": st.st_ino}  # fmt: skip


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
    """The per-campaign record of executed steps, with a file-hash cache. With ``verify``, no
    cached hash is trusted: every file is read in full once in this process."""

    def __init__(self, path: Path, *, verify: bool = False) -> None:
        self.path = Path(path)
        self.verify = verify
        doc: dict[str, Any] = {}
        self.damaged = False  # a manifest was there but unreadable or changed: not trusted
        if self.path.exists():
            try:
                doc = json.loads(self.path.read_bytes())
            except (ValueError, OSError):
                doc = {}  # a damaged manifest only costs a full re-run
        if not isinstance(doc, dict) or not _intact(doc):
            old = isinstance(doc, dict) and "sha256" not in doc  # written before manifests
            self.damaged = self.path.exists() and not old  # held their own hash
            doc = {}
        self.steps: dict[str, Any] = doc.get("steps", {})
        self._hashes: dict[str, Any] = doc.get("file_hashes", {})
        self._read: set[str] = set()  # files hashed in full by this process
        self._saved = doc.get("sha256") if doc else None  # the digest of the one on disk
        self._saved_steps: dict[str, Any] = json.loads(json.dumps(self.steps))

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
        trusted = trust_stat and not self.verify
        if (trusted or key in self._read) and cached and _same(cached, _stat(st)):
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
            return f"never ran (damaged {self.path.name} dropped)" if self.damaged else "never ran"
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
        """Write the manifest, unless it would be the very document already on disk (a run
        with nothing to do writes nothing, so it succeeds beside a read-only processed/)."""
        doc = {"version": MANIFEST_VERSION, "steps": self.steps, "file_hashes": self._hashes}
        digest = fingerprint(doc)
        if digest == self._saved and self.path.exists():
            return
        try:
            write_json_atomic(self.path, {**doc, "sha256": digest})
        except OSError as exc:
            kept = all(self._saved_steps.get(k) == v for k, v in self.steps.items())
            if kept and cannot_write_here(exc, self.path.parent):
                # only the file-hash cache changed, or steps that failed were forgotten: the
                # manifest on disk is still true (nothing could be written beside it), and
                # the next run fills the cache again and redoes those steps
                return
            raise OSError(exc.errno, exc.strerror, str(self.path)) from None
        self._saved, self._saved_steps = digest, json.loads(json.dumps(self.steps))


def _same(cached: dict[str, Any], now: dict[str, int]) -> bool:
    return all(cached.get(k) == v for k, v in now.items())


def _intact(doc: dict[str, Any]) -> bool:
    """Whether a manifest read back is one this version wrote, with its own hash matching."""
    body = {k: v for k, v in doc.items() if k != "sha256"}
    return (
        doc.get("version") == MANIFEST_VERSION
        and doc.get("sha256") == fingerprint(body)
        and isinstance(doc.get("steps"), dict)
        and isinstance(doc.get("file_hashes"), dict)
    )
