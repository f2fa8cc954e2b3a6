"""A policy run's length commands, kept beside its journal as the chunks are and put into the
raw file's metadata when the journal is finalised (:mod:`pipeline.acquire.recorder`)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from pipeline.acquire.base import RunSource

COMMANDS_NAME = "commands.jsonl"
"""A policy run's length commands in its journal, one JSON line per read: the sample from which
the command holds, the commanded length (m) and the frequency the policy identified (Hz, null
when none). The raw file keeps them in its metadata (``source.commands``)."""


def journal_commands(folder: Path, source: RunSource, written: int) -> int:
    """Append the commands a policy in the loop gave since the last read (fsynced, as the
    chunks are); return how many are in the journal."""
    commands = getattr(source, "commands", None)
    if not commands or len(commands) <= written:
        return written
    lines = "".join(
        json.dumps({"sample": int(n), "commanded_length_m": float(length),
                    "identified_hz": float(hz) if math.isfinite(hz) else None}) + "\n"
        for n, length, hz in commands[written:]
    )  # fmt: skip
    with open(folder / COMMANDS_NAME, "a", encoding="utf-8") as fh:
        fh.write(lines)
        fh.flush()
        os.fsync(fh.fileno())
    return len(commands)


def add_commands(meta: dict[str, Any], folder: Path, samples: int) -> None:
    """Put the journal's commands, those from sample 0 to ``samples``, into the raw metadata
    (a line cut by a kill is dropped with those after it)."""
    try:
        text = (folder / COMMANDS_NAME).read_text(encoding="utf-8")
    except FileNotFoundError:
        return
    keys = ("sample", "commanded_length_m", "identified_hz")
    rows = []
    for line in text.splitlines():
        try:
            row = json.loads(line)
            if not row["sample"] <= samples:
                continue
            rows.append({k: row[k] for k in keys})
        except (ValueError, KeyError, TypeError):  # cut or damaged: those after it are left
            break
    if rows:
        meta["source"] = {**meta["source"], "commands": {k: [r[k] for r in rows] for k in keys}}
