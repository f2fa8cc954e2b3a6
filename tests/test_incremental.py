"""The manifest that lets `aptmd run` skip unchanged steps."""

from __future__ import annotations

import os
from pathlib import Path

from pipeline.incremental import Manifest, fingerprint, output_records, sha256_file


def test_fingerprint_is_stable_and_order_free() -> None:
    assert fingerprint({"a": 1, "b": [1, 2]}) == fingerprint({"b": [1, 2], "a": 1})
    assert fingerprint({"a": 1}) != fingerprint({"a": 2})


def test_step_is_fresh_only_with_same_inputs_and_outputs(tmp_path: Path) -> None:
    out = tmp_path / "out.txt"
    out.write_text("x")
    m = Manifest(tmp_path / "manifest.json")
    inputs = {"raw": "abc", "config": "def"}
    assert not m.is_fresh("simulate/r1", inputs, [out])
    assert m.why_stale("simulate/r1", inputs, [out]) == "never ran"
    m.record("simulate/r1", inputs, [out])
    m.save()
    again = Manifest(tmp_path / "manifest.json")
    assert again.is_fresh("simulate/r1", inputs, [out])
    changed = {**inputs, "config": "xyz"}
    assert not again.is_fresh("simulate/r1", changed, [out])
    assert again.why_stale("simulate/r1", changed, [out]) == "changed: config"
    out.unlink()
    assert not again.is_fresh("simulate/r1", inputs, [out])
    assert again.why_stale("simulate/r1", inputs, [out]) == "missing output: out.txt"


def test_file_hash_cache_notices_content_changes(tmp_path: Path) -> None:
    f = tmp_path / "raw.parquet"
    f.write_bytes(b"one")
    m = Manifest(tmp_path / "manifest.json")
    first = m.file_hash(f)
    assert first == sha256_file(f)
    f.write_bytes(b"two")
    st = f.stat()
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert m.file_hash(f) == sha256_file(f) != first
    assert m.file_hash(tmp_path / "absent") is None


def test_hashes_taken_from_the_writing_step_are_used_and_still_checked(tmp_path: Path) -> None:
    """A step hashes what it wrote (in its worker); the planner uses those hashes while the
    files keep their size and mtime, and hashes again when they change."""
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "a.parquet").write_bytes(b"a")
    single = tmp_path / "sim.parquet"
    single.write_bytes(b"sim")
    records = output_records([single, folder, tmp_path / "never-written"])
    assert sorted(records) == [str(single), str(folder / "a.parquet")]
    m = Manifest(tmp_path / "manifest.json")
    m.remember(records)
    assert m.file_hash(single) == sha256_file(single)
    m.remember({str(single): {**records[str(single)], "sha256": "taken from the step"}})
    assert m.file_hash(single) == "taken from the step"  # same size and mtime: not re-read
    single.write_bytes(b"changed")
    assert m.file_hash(single) == sha256_file(single)


def test_damaged_manifest_means_everything_reruns(tmp_path: Path) -> None:
    path = tmp_path / "manifest.json"
    path.write_text("{not json")
    assert Manifest(path).steps == {}


def test_file_hash_cache_notices_a_change_with_the_mtime_put_back(tmp_path: Path) -> None:
    """Same size, same mtime: the ctime (which no program can set back) still changed."""
    f = tmp_path / "clean.parquet"
    f.write_bytes(b"one")
    m = Manifest(tmp_path / "manifest.json")
    first = m.file_hash(f)
    st = f.stat()
    f.write_bytes(b"onf")
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert f.stat().st_mtime_ns == st.st_mtime_ns and f.stat().st_size == st.st_size
    assert m.file_hash(f) == sha256_file(f) != first


def test_verify_trusts_no_cached_hash(tmp_path: Path) -> None:
    f = tmp_path / "clean.parquet"
    f.write_bytes(b"one")
    m = Manifest(tmp_path / "manifest.json")
    m.remember({str(f): {**output_records([f])[str(f)], "sha256": "as cached"}})
    assert m.file_hash(f) == "as cached"  # the stat is unchanged: trusted
    m.save()
    assert Manifest(m.path, verify=True).file_hash(f) == sha256_file(f)


def test_a_manifest_changed_but_still_json_is_dropped(tmp_path: Path) -> None:
    """A flipped bit that keeps the JSON valid (a key renamed, a hash changed) is caught by the
    manifest's own hash: nothing is trusted, nothing fails with a traceback."""
    out = tmp_path / "out.txt"
    out.write_text("x")
    m = Manifest(tmp_path / "manifest.json")
    m.record("clean/r1", {"raw": "abc"}, [out], output_records([out]))
    m.save()
    assert Manifest(m.path).steps
    for old, new in ((b'"inputs"', b'"inpuvs"'), (b'"abc"', b'"abd"')):
        text = m.path.read_bytes()
        m.path.write_bytes(text.replace(old, new, 1))
        again = Manifest(m.path)
        assert again.steps == {} and again.damaged
        assert (
            again.why_stale("clean/r1", {"raw": "abc"}, [out])
            == "never ran (damaged manifest.json dropped)"
        )
        m.path.write_bytes(text)
