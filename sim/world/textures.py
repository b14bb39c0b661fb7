"""Procedural, tileable surface textures (bark, hedge foliage, brick, wood, lawn, soil, gravel, mulch) and skies.

Every texture is drawn by a pure function of a fixed seed, so ``write_textures()`` reproduces the PNGs
shipped in ``assets/textures/`` byte for byte (``python -m rosebot.sim.world.textures`` rewrites them). Noise is
made periodic by filtering in the Fourier domain and strokes wrap around the borders, so the images tile.
Bark and wood are near-white so that a geom's colour tints them (MuJoCo multiplies the two). The bark atlas
holds the colours of :mod:`rosebot.sim.world.bark` itself (a branch's tint only carries its brightness), and
the skies are cube maps in a 4 x 3 cross (``SKY_GRID_LAYOUT``), the horizon across the middle row.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from rosebot.sim.errors import SimError, check_choice

__all__ = ["SKY_GRID_LAYOUT", "SKY_GRID_SIZE", "SKY_TEXTURES", "TEXTURES", "make_texture", "texture_dir",
           "texture_path", "write_textures"]

#: How a sky PNG holds the six faces of its cube (MuJoCo ``gridsize`` rows x columns and ``gridlayout``).
SKY_GRID_SIZE = (3, 4)
SKY_GRID_LAYOUT = ".U..LFRB.D.."


def _noise(rng: np.random.Generator, shape: tuple[int, int], beta: float = 1.0,
           stretch: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """Return periodic 1/f^beta noise (zero mean, unit std); ``stretch`` > 1 elongates features along (y, x)."""
    h, w = shape
    spec = np.fft.fft2(rng.normal(size=shape))
    fy = np.fft.fftfreq(h)[:, None] * stretch[0]
    fx = np.fft.fftfreq(w)[None, :] * stretch[1]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    spec = spec / f**beta
    spec[0, 0] = 0.0
    n = np.real(np.fft.ifft2(spec))
    return (n - n.mean()) / (n.std() + 1e-12)


def _to_u8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)


def _colourise(v: np.ndarray, a: tuple[float, float, float], b: tuple[float, float, float]) -> np.ndarray:
    t = np.clip(v, 0.0, 1.0)[..., None]
    return (1 - t) * np.asarray(a) + t * np.asarray(b)


def _wrap_draw(img: np.ndarray, draw: Callable[[np.ndarray, int, int], None]) -> None:
    """Call ``draw(img, dx, dy)`` for the 9 periodic offsets so that strokes wrap around the borders."""
    h, w = img.shape[:2]
    for dy in (-h, 0, h):
        for dx in (-w, 0, w):
            draw(img, dx, dy)


def _bark(rng: np.random.Generator) -> np.ndarray:
    s = (256, 256)
    streak = _noise(rng, s, 1.2, stretch=(8.0, 1.0))
    fine = _noise(rng, s, 0.5)
    v = 0.82 + 0.09 * streak + 0.04 * fine
    img = np.repeat(v[..., None], 3, axis=2) * np.array([1.0, 0.98, 0.93])
    # Lenticels: small pale dashes elongated across the stem.
    for _ in range(140):
        x, y = rng.integers(0, 256, size=2)
        length = int(rng.integers(3, 8))
        shade = float(rng.uniform(0.9, 1.0))

        def dash(im: np.ndarray, dx: int, dy: int, x=x, y=y, length=length, shade=shade) -> None:
            cv2.line(im, (int(x + dx), int(y + dy)), (int(x + dx + length), int(y + dy)), (shade,) * 3, 1)

        _wrap_draw(img, dash)
    return _to_u8(img)


def _bark_dead(rng: np.random.Generator) -> np.ndarray:
    s = (256, 256)
    base = _noise(rng, s, 1.3, stretch=(5.0, 1.0))
    ridges = np.abs(_noise(rng, s, 1.0, stretch=(12.0, 1.0)))
    cracks = np.clip(1.0 - ridges / 0.25, 0.0, 1.0)
    v = 0.78 + 0.1 * base - 0.35 * cracks
    img = np.repeat(v[..., None], 3, axis=2) * np.array([1.0, 0.97, 0.94])
    return _to_u8(img)


def _bark_atlas(rng: np.random.Generator) -> np.ndarray:
    """The bark atlas: one column per palette of :mod:`rosebot.sim.world.bark`, wood age 0 (top) to 1 (bottom).

    Streaks along the stem, pale lenticels across it on young and middle-aged wood, grey flecks and dark
    fissures growing with age; dead wood cracked. The pattern's mean is ~1, so a column's mean is its colour.
    """
    from rosebot.sim.world.bark import ATLAS_COLUMN_PX, ATLAS_COLUMNS, ATLAS_GAIN, ATLAS_ROWS, DEAD_COLUMN, bark_colours

    h, cw = ATLAS_ROWS, ATLAS_COLUMN_PX
    age = (np.arange(h) + 0.5) / h
    img = np.empty((h, cw * ATLAS_COLUMNS, 3))
    for c in range(ATLAS_COLUMNS):
        base = bark_colours(c, age)[:, None, :] * np.ones((1, cw, 1))
        streak = _noise(rng, (h, cw), 1.1, stretch=(6.0, 1.0))
        fine = _noise(rng, (h, cw), 0.4)
        pattern = 1.0 + 0.05 * streak + 0.03 * fine
        a = age[:, None]
        if c == DEAD_COLUMN:
            ridges = np.abs(_noise(rng, (h, cw), 1.0, stretch=(12.0, 1.0)))
            pattern -= 0.3 * np.clip(1.0 - ridges / 0.3, 0.0, 1.0)
        else:  # fissures of old bark
            ridges = np.abs(_noise(rng, (h, cw), 1.0, stretch=(10.0, 1.0)))
            pattern -= 0.28 * np.clip(a - 0.45, 0.0, 1.0) * np.clip(1.0 - ridges / 0.2, 0.0, 1.0)
        col = base * pattern[..., None]
        grey = np.clip(_noise(rng, (h, cw), 1.3) - 0.8, 0.0, 1.0) * np.clip(2.0 * a - 0.8, 0.0, 1.0)
        lum = col.mean(axis=2, keepdims=True)
        col = col + 0.6 * grey[..., None] * (lum * np.array([1.05, 1.02, 1.0]) - col)  # grey bark flecks
        img[:, c * cw:(c + 1) * cw] = col
        if c < DEAD_COLUMN:  # lenticels: pale dashes across the stem, fewer on old wood
            for _ in range(260):
                y = int(rng.integers(0, h))
                if rng.random() < age[y] ** 2:
                    continue
                x = c * cw + int(rng.integers(cw // 4, 3 * cw // 4))
                length = int(rng.integers(1, 4))
                pale = img[y, x] * 1.18 + 0.03
                img[y, x:min(x + length, (c + 1) * cw)] = pale
    return _to_u8(np.clip(img * ATLAS_GAIN, 0.0, 1.0))


def _sky(rng: np.random.Generator, zenith: tuple, horizon: tuple, cloud: tuple, cover: float,
         ground: tuple = (0.25, 0.26, 0.22)) -> np.ndarray:
    """A sky cube map in the ``SKY_GRID_LAYOUT`` cross: a zenith-to-horizon gradient with clouds of ``cover``."""
    t = 128
    img = np.zeros((3 * t, 4 * t, 3))
    # The four side faces as one panorama, periodic round the horizon: elevation +45 (top) .. -45 deg (bottom).
    el = np.deg2rad(45.0 - 90.0 * (np.arange(t) + 0.5) / t)[:, None]
    up = np.clip(np.sin(el) / np.sin(np.deg2rad(45.0)), -1.0, 1.0)
    grad = np.clip(up, 0.0, 1.0) ** 0.6
    sky = (1 - grad)[..., None] * np.asarray(horizon) + grad[..., None] * np.asarray(zenith)
    pano = np.repeat(sky, 4 * t, axis=1)
    noise = _noise(rng, (t, 4 * t), 1.6, stretch=(0.4, 1.0))
    clouds = np.clip((noise + 1.2 - 2.4 * (1.0 - cover)) / 1.2, 0.0, 1.0) * np.clip(up * 4.0, 0.0, 1.0)
    shade = 1.0 - 0.25 * np.clip(_noise(rng, (t, 4 * t), 1.0), 0.0, 1.0)
    pano = pano * (1 - clouds[..., None]) + clouds[..., None] * np.asarray(cloud) * shade[..., None]
    pano[(up < 0)[:, 0]] = np.asarray(ground) * 0.6 + 0.4 * np.asarray(horizon)
    for k in range(4):
        img[t:2 * t, k * t:(k + 1) * t] = pano[:, k * t:(k + 1) * t]
    top = np.asarray(zenith)[None, None] * np.ones((t, t, 1))
    c2 = np.clip((_noise(rng, (t, t), 1.6) + 1.2 - 2.4 * (1.0 - cover)) / 1.2, 0.0, 1.0)
    img[0:t, t:2 * t] = top * (1 - c2[..., None]) + c2[..., None] * np.asarray(cloud)
    img[2 * t:3 * t, t:2 * t] = np.asarray(ground)
    return _to_u8(img)


def _sky_clear(rng: np.random.Generator) -> np.ndarray:
    return _sky(rng, (0.30, 0.50, 0.86), (0.78, 0.86, 0.95), (0.97, 0.97, 0.98), 0.25)


def _sky_overcast(rng: np.random.Generator) -> np.ndarray:
    return _sky(rng, (0.62, 0.65, 0.70), (0.84, 0.85, 0.87), (0.90, 0.90, 0.91), 0.85)


def _sky_evening(rng: np.random.Generator) -> np.ndarray:
    return _sky(rng, (0.36, 0.48, 0.74), (0.96, 0.78, 0.58), (0.98, 0.86, 0.76), 0.35)


def _wood(rng: np.random.Generator) -> np.ndarray:
    s = (256, 256)
    grain = _noise(rng, s, 1.4, stretch=(20.0, 1.0))
    rings = np.sin(2 * np.pi * (np.arange(256)[None, :] / 256 * 9 + 0.6 * grain))
    v = 0.78 + 0.08 * grain + 0.06 * rings + 0.03 * _noise(rng, s, 0.3)
    img = np.repeat(v[..., None], 3, axis=2) * np.array([1.0, 0.93, 0.82])
    return _to_u8(img)


def _lawn(rng: np.random.Generator) -> np.ndarray:
    s = (512, 512)
    patch = _noise(rng, s, 1.6)
    img = _colourise(0.5 + 0.25 * patch, (0.13, 0.24, 0.07), (0.30, 0.46, 0.14))
    img = img * (0.9 + 0.1 * _noise(rng, s, 0.2))[..., None]
    for _ in range(9000):
        x, y = rng.uniform(0, 512, size=2)
        ang = rng.normal(-np.pi / 2, 0.5)
        length = rng.uniform(4, 12)
        g = rng.uniform(0.6, 1.35)
        col = tuple(float(c) for c in np.clip(np.array([0.22, 0.40, 0.11]) * g + rng.normal(0, 0.02, 3), 0, 1))
        x2, y2 = x + length * np.cos(ang), y + length * np.sin(ang)

        def blade(im: np.ndarray, dx: int, dy: int, x=x, y=y, x2=x2, y2=y2, col=col) -> None:
            cv2.line(im, (int(x + dx), int(y + dy)), (int(x2 + dx), int(y2 + dy)), col, 1, cv2.LINE_AA)

        _wrap_draw(img, blade)
    return _to_u8(img)


def _soil(rng: np.random.Generator) -> np.ndarray:
    s = (512, 512)
    v = 0.5 + 0.2 * _noise(rng, s, 1.4) + 0.1 * _noise(rng, s, 0.4)
    img = _colourise(v, (0.16, 0.11, 0.07), (0.36, 0.27, 0.18))
    for _ in range(700):
        x, y = rng.uniform(0, 512, size=2)
        ax = rng.uniform(1.5, 5.0, size=2)
        ang = rng.uniform(0, 180)
        g = rng.uniform(0.25, 0.55)
        col = (g * 1.05, g * 0.95, g * 0.85)

        def pebble(im: np.ndarray, dx: int, dy: int, x=x, y=y, ax=ax, ang=ang, col=col) -> None:
            cv2.ellipse(im, (int(x + dx), int(y + dy)), (int(ax[0]), int(ax[1])), float(ang), 0, 360, col, -1,
                        cv2.LINE_AA)

        _wrap_draw(img, pebble)
    return _to_u8(img)


def _mulch(rng: np.random.Generator) -> np.ndarray:
    s = (512, 512)
    img = _colourise(0.5 + 0.2 * _noise(rng, s, 1.0), (0.10, 0.06, 0.03), (0.25, 0.15, 0.08))
    for _ in range(2600):
        x, y = rng.uniform(0, 512, size=2)
        ax = (rng.uniform(4, 14), rng.uniform(1.5, 4))
        ang = rng.uniform(0, 180)
        g = rng.uniform(0.6, 1.4)
        col = tuple(float(c) for c in np.clip(np.array([0.36, 0.22, 0.12]) * g, 0, 1))

        def chip(im: np.ndarray, dx: int, dy: int, x=x, y=y, ax=ax, ang=ang, col=col) -> None:
            cv2.ellipse(im, (int(x + dx), int(y + dy)), (int(ax[0]), int(ax[1])), float(ang), 0, 360, col, -1)

        _wrap_draw(img, chip)
    return _to_u8(img)


def _gravel(rng: np.random.Generator) -> np.ndarray:
    s = (512, 512)
    img = _colourise(0.5 + 0.2 * _noise(rng, s, 0.8), (0.24, 0.23, 0.21), (0.40, 0.38, 0.35))
    for _ in range(5000):
        x, y = rng.uniform(0, 512, size=2)
        ax = rng.uniform(2, 6, size=2)
        ang = rng.uniform(0, 180)
        g = rng.uniform(0.32, 0.72)
        tint = rng.uniform(0.93, 1.07, size=3)
        col = tuple(float(c) for c in np.clip(g * tint * np.array([1.0, 0.97, 0.92]), 0, 1))

        def stone(im: np.ndarray, dx: int, dy: int, x=x, y=y, ax=ax, ang=ang, col=col) -> None:
            cv2.ellipse(im, (int(x + dx), int(y + dy)), (int(ax[0]), int(ax[1])), float(ang), 0, 360, col, -1,
                        cv2.LINE_AA)

        _wrap_draw(img, stone)
    return _to_u8(img)


def _hedge(rng: np.random.Generator) -> np.ndarray:
    s = (512, 512)
    depth = 0.5 + 0.25 * _noise(rng, s, 1.5)
    img = _colourise(depth, (0.04, 0.09, 0.03), (0.12, 0.25, 0.08))
    for _ in range(7000):
        x, y = rng.uniform(0, 512, size=2)
        ax = (rng.uniform(4, 9), rng.uniform(2, 4))
        ang = rng.uniform(0, 180)
        lit = float(np.clip(depth[int(y) % 512, int(x) % 512], 0, 1)) * rng.uniform(0.6, 1.5)
        col = tuple(float(c) for c in np.clip(np.array([0.17, 0.38, 0.11]) * lit + rng.normal(0, 0.02, 3), 0, 1))

        def leaf(im: np.ndarray, dx: int, dy: int, x=x, y=y, ax=ax, ang=ang, col=col) -> None:
            cv2.ellipse(im, (int(x + dx), int(y + dy)), (int(ax[0]), int(ax[1])), float(ang), 0, 360, col, -1,
                        cv2.LINE_AA)

        _wrap_draw(img, leaf)
    return _to_u8(img)


def _brick(rng: np.random.Generator) -> np.ndarray:
    """A running-bond wall, 4 bricks x 12 courses (225 x 75 mm with mortar): the tile is 0.9 m square."""
    h = w = 480
    bw, ch = 120, 40
    mortar = np.array([0.62, 0.60, 0.56])
    img = np.empty((h, w, 3))
    img[:] = mortar * (0.92 + 0.05 * _noise(rng, (h, w), 0.5))[..., None]
    grain = _noise(rng, (h, w), 0.9)
    for row in range(h // ch):
        off = (bw // 2) * (row % 2)
        for k in range(w // bw + 1):
            x0 = k * bw + off
            base = np.array([0.55, 0.24, 0.16]) * rng.uniform(0.75, 1.15) + rng.normal(0, 0.025, 3)
            y0, y1 = row * ch + 3, (row + 1) * ch - 3
            for x_a in (x0, x0 - w):
                xa, xb = max(x_a + 3, 0), min(x_a + bw - 3, w)
                if xb <= xa:
                    continue
                patch = base[None, None, :] * (1.0 + 0.10 * grain[y0:y1, xa:xb, None])
                img[y0:y1, xa:xb] = patch
    img *= (1.0 + 0.06 * _noise(rng, (h, w), 1.8))[..., None]
    return _to_u8(img)


#: Texture name -> (seed, generator). The PNG of each is ``assets/textures/<name>.png``.
TEXTURES: dict[str, tuple[int, Callable[[np.random.Generator], np.ndarray]]] = {
    "bark": (11, _bark),
    "bark_dead": (12, _bark_dead),
    "wood": (13, _wood),
    "lawn": (14, _lawn),
    "soil": (15, _soil),
    "mulch": (16, _mulch),
    "gravel": (17, _gravel),
    "hedge": (18, _hedge),
    "brick": (19, _brick),
    "bark_atlas": (20, _bark_atlas),
    "sky_clear": (21, _sky_clear),
    "sky_overcast": (22, _sky_overcast),
    "sky_evening": (23, _sky_evening),
}
#: The textures that are sky cube maps (loaded as MuJoCo skyboxes, ``SKY_GRID_SIZE`` / ``SKY_GRID_LAYOUT``).
SKY_TEXTURES = ("sky_clear", "sky_overcast", "sky_evening")


def make_texture(name: str) -> np.ndarray:
    """Return texture ``name`` as an RGB uint8 image (H, W, 3), drawn from its fixed seed."""
    check_choice("texture", name, sorted(TEXTURES))
    seed, fn = TEXTURES[name]
    return fn(np.random.default_rng(seed))


def texture_dir() -> Path:
    """Return the folder of the shipped texture PNGs (``assets/textures``)."""
    from rosebot.assets import ASSETS_DIR

    return ASSETS_DIR / "textures"


def texture_path(name: str) -> Path:
    """Return the absolute path of texture ``name``'s shipped PNG."""
    check_choice("texture", name, sorted(TEXTURES))
    p = texture_dir() / f"{name}.png"
    if not p.is_file():
        raise SimError(f"texture {name!r} is not shipped at {p}; run `python -m rosebot.sim.world.textures`")
    return p


def write_textures(out: str | Path | None = None, names: list[str] | None = None) -> list[Path]:
    """Return the paths written after drawing every texture (or ``names``) as PNG into ``out``."""
    out = Path(out) if out is not None else texture_dir()
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names if names is not None else sorted(TEXTURES):
        p = out / f"{name}.png"
        img = make_texture(name)
        if not cv2.imwrite(str(p), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
            raise SimError(f"could not write texture {str(p)!r}")
        paths.append(p)
    return paths


if __name__ == "__main__":
    for path in write_textures(sys.argv[1] if len(sys.argv) > 1 else None):
        print(path)
