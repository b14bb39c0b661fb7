"""Checks every command runs on its arguments before the long work starts: numbers, seeds and outputs.

The argparse types turn a bad number into argparse's own one-line usage error (exit 2); the output checks
raise ``SimError`` naming the option, so a command fails in its first milliseconds, not after its work.
An empty path (``--out ""``) is refused: it is not the current folder.

The output checks create the folders they need and remember those that were new; a command refused after
that (exit 2) leaves none of them behind: ``rosebot`` removes each that is still empty
(:func:`remove_new_empty_folders`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from rosebot.sim.errors import SimError
from rosebot.sim.files import probe_writable

__all__ = ["check_output_dir", "check_output_file", "forget_new_folders", "non_negative_int", "positive_float",
           "positive_int", "remove_new_empty_folders", "seed"]

#: Folders the output checks created in this process, parents first (see remove_new_empty_folders).
_NEW_FOLDERS: list[Path] = []


def _int(text: str, what: str, minimum: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if v < minimum:
        raise argparse.ArgumentTypeError(f"expected {what}, got {v}")
    return v


def positive_int(text: str) -> int:
    """Return ``text`` as an integer >= 1 (an argparse type)."""
    return _int(text, "an integer >= 1", 1)


def non_negative_int(text: str) -> int:
    """Return ``text`` as an integer >= 0 (an argparse type)."""
    return _int(text, "an integer >= 0", 0)


def seed(text: str) -> int:
    """Return ``text`` as a seed: an integer in [0, 2**63) (an argparse type)."""
    v = _int(text, "a seed: an integer >= 0", 0)
    if v >= 2**63:
        raise argparse.ArgumentTypeError(f"expected a seed below 2**63, got {v}")
    return v


def positive_float(text: str) -> float:
    """Return ``text`` as a finite number > 0 (an argparse type)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def wind_speed(text: str) -> float:
    """Return ``text`` as a mean wind speed in [0, MAX_WIND_MPS] m/s (an argparse type)."""
    from rosebot.sim.world.wind import MAX_WIND_MPS

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a wind speed in m/s, got {text!r}") from None
    if not 0.0 <= v <= MAX_WIND_MPS:
        raise argparse.ArgumentTypeError(f"expected a wind speed in [0, {MAX_WIND_MPS:g}] m/s, got {text!r}")
    return v


def forget_new_folders() -> None:
    """Return None; forget the folders the output checks created so far (a command starts)."""
    _NEW_FOLDERS.clear()


def remove_new_empty_folders() -> list[Path]:
    """Return the folders removed: those the output checks created that are still empty, deepest first."""
    removed = []
    for p in reversed(_NEW_FOLDERS):
        try:
            if p.is_dir() and not any(p.iterdir()):
                p.rmdir()
                removed.append(p)
        except OSError:
            pass  # in use or no longer ours to remove: leave it
    _NEW_FOLDERS.clear()
    return removed


def _not_empty(path: str | Path, option: str) -> None:
    if isinstance(path, str) and not path.strip():
        raise SimError(f"{option} is empty; give a path (use . for the current folder)")


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Return ``path`` as a folder that exists (created if missing) and can be written; raise SimError otherwise."""
    _not_empty(path, option)
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise SimError(f"{option} {str(p)!r} is a file; expected a folder (it is created if missing)")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise SimError(f"{option} {str(p)!r}: {str(parent)!r} is a file, not a folder")
            break
    new = [q for q in (*reversed(p.parents), p) if not q.exists()]
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SimError(f"{option} {str(p)!r}: cannot create the folder ({e.strerror or e})") from None
    finally:
        _NEW_FOLDERS.extend(q.absolute() for q in new if q.is_dir())
    probe_writable(p, option, p)
    return p


def check_output_file(path: str | Path, option: str = "--out", suffixes: Sequence[str] | None = None) -> Path:
    """Return ``path`` as a file that can be written (its folder created if missing); raise SimError otherwise.

    ``suffixes`` (lower case, with the dot) are the file types the command can write.
    """
    _not_empty(path, option)
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise SimError(f"{option} {str(p)!r} must end in {' or '.join(suffixes)}")
    if p.is_dir():
        raise SimError(f"{option} {str(p)!r} is a folder; expected a file name")
    check_output_dir(p.parent if str(p.parent) else Path("."), option)
    return p
