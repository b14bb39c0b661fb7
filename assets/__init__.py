"""rosebot's data files (MJCF, textures, trained weights); no code. Resolve paths with ``asset_path``."""

from pathlib import Path

__all__ = ["ASSETS_DIR", "asset_path"]

ASSETS_DIR = Path(__file__).resolve().parent


def asset_path(*parts: str) -> Path:
    """Return the absolute path of a shipped asset, e.g. ``asset_path("robot", "ur5e_cutter.xml")``."""
    p = ASSETS_DIR.joinpath(*parts)
    if not p.exists():
        raise FileNotFoundError(f"asset {'/'.join(parts)!r} is not shipped in {ASSETS_DIR}")
    return p
