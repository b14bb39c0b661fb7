"""Files written whole or not at all, and the check that a folder can be written before the work starts.

A file is written under a temporary name beside it (``.NAME.part``) and renamed over ``NAME`` once complete
(``os.replace``, atomic on one filesystem), so a reader never meets half a file and an interrupted run leaves
the previous one, or none.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from rosebot.sim.errors import SimError

__all__ = ["probe_writable", "write_bytes", "write_json"]


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Return ``path`` after writing ``data`` to it whole or not at all (a temporary file, then a rename)."""
    path = Path(path)
    part = path.with_name(f".{path.name}.part")
    try:
        part.write_bytes(data)
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
    return path


def write_json(path: str | Path, obj, indent: int | None = 2, sort_keys: bool = False) -> Path:
    """Return ``path`` after writing ``obj`` as JSON whole or not at all; ``indent=None`` writes it compact."""
    text = json.dumps(obj, indent=indent, sort_keys=sort_keys, separators=None if indent is not None else (",", ":"))
    return write_bytes(path, text.encode())


def probe_writable(folder: str | Path, option: str, path: str | Path) -> None:
    """Return None when a file can be created in ``folder``; raise SimError naming ``option`` and ``path`` if not."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".rosebot-write-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise SimError(f"{option} {str(path)!r}: cannot write in {str(folder)!r} ({e.strerror or e})") from None
