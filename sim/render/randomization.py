"""Per-render randomisation for sim-to-real: light (sun direction, colour, intensity, fill), surface colour, camera.

:class:`AppearanceRandomizer` keeps a scene's base light and colours and, for every render, sets new values
drawn around them (never compounding across renders, so a render depends only on its own generator).
:func:`camera_effects` models the camera: auto-exposure to a drawn target brightness (the exposure
compensation of an outdoor camera), white balance (a colour temperature shift, warm to cool, and a small
tint), a gamma tone curve, a mild optical blur (Gaussian, 0-0.8 px) and sensor noise, applied alike to both
images of the pair (noise drawn per image). Images are RGB uint8 (H, W, 3).
The response is ``(1 - exp(-gain * wb * x)) ** gamma`` for linear input ``x`` in [0, 1]: a film-like
shoulder, so the sky rolls off instead of clipping.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from rosebot.sim.errors import SimError
from rosebot.sim.world.environments import FILL_LIGHTS, LIGHTING
from rosebot.sim.world.scene import Scene

__all__ = ["BRIGHTNESS_RANGE", "AppearanceRandomizer", "CameraEffects", "camera_effects", "mean_brightness"]

#: Mean image brightness (0-255 grey) that auto-exposure aims at, per environment: (low, high). Together
#: they span the paper's outdoor datasets (R-ROSeS 70-201, S-ROSeS 87-193).
BRIGHTNESS_RANGE: dict[str, tuple[float, float]] = {
    "garden": (90.0, 175.0),
    "brick_wall": (70.0, 150.0),
    "fence": (105.0, 200.0),
    "rose_bed": (115.0, 205.0),
}


def mean_brightness(rgb: np.ndarray) -> float:
    """Return the mean grey level (0-255, ITU-R 601 luma) of an RGB uint8 image."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise SimError(f"rgb must be an (H, W, 3) image, got shape {rgb.shape}")
    return float(np.mean(rgb[..., 0] * 0.299 + rgb[..., 1] * 0.587 + rgb[..., 2] * 0.114))


_NOISE_FRAMES = 6
_NOISE_ONE = 16  # fixed point: the bank holds N(0, 1) * 16 as int16
_NOISE_BANK: dict[tuple[int, ...], np.ndarray] = {}


def _sensor_noise(shape: tuple[int, ...], sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Return int16 Gaussian noise of std ``sigma`` (grey levels): a bank frame, randomly shifted and flipped.

    Drawing 2 x 1M normals per sample costs ~25 ms; the bank (fixed seed, drawn once per process) gives
    the same statistics for ~2 ms, and the shift and flip come from ``rng``, so samples stay deterministic.
    """
    bank = _NOISE_BANK.get(tuple(shape))
    if bank is None:
        normals = np.random.default_rng(20240521).standard_normal((_NOISE_FRAMES, *shape), dtype=np.float32)
        bank = np.clip(np.rint(normals * _NOISE_ONE), -127, 127).astype(np.int16)
        _NOISE_BANK[tuple(shape)] = bank
    k = int(rng.integers(_NOISE_FRAMES))
    dy, dx = int(rng.integers(shape[0])), int(rng.integers(shape[1]))
    frame = np.roll(bank[k], (dy, dx), axis=(0, 1))
    if rng.random() < 0.5:
        frame = frame[::-1]
    scale = int(round(sigma * _NOISE_ONE))
    return ((frame.astype(np.int32) * scale) // (_NOISE_ONE * _NOISE_ONE)).astype(np.int16)


class AppearanceRandomizer:
    """Draws the light and colours of one render of ``scene`` around their base values."""

    def __init__(self, scene: Scene, strength: float = 1.0) -> None:
        if not (np.isfinite(strength) and strength >= 0):
            raise SimError(f"strength must be >= 0 (0 = no randomisation), got {strength!r}")
        self.scene = scene
        self.strength = float(strength)
        model = scene.model
        self._sun = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "sun")
        self._fills = [i for i in (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, n) for n in FILL_LIGHTS)
                       if i >= 0]
        self._lighting = LIGHTING.get(scene.env)
        self._base_light = (model.light_dir.copy(), model.light_pos.copy(), model.light_diffuse.copy(),
                            model.light_ambient.copy())
        self._base_head = np.array(model.vis.headlight.diffuse, dtype=float)
        self._branch_geoms = np.flatnonzero(scene.geom_label > 0)
        self._base_geom_rgba = model.geom_rgba.copy()
        self._base_mat_rgba = model.mat_rgba.copy()

    def reset(self) -> None:
        """Return None; restore the scene's base light and colours."""
        m = self.scene.model
        m.light_dir[:], m.light_pos[:], m.light_diffuse[:], m.light_ambient[:] = (a.copy() for a in self._base_light)
        m.vis.headlight.diffuse[:] = self._base_head
        m.geom_rgba[:] = self._base_geom_rgba
        m.mat_rgba[:] = self._base_mat_rgba

    def apply(self, rng: np.random.Generator) -> dict:
        """Return the drawn values (sun azimuth/elevation deg, gains) after setting them in the scene's model."""
        if not isinstance(rng, np.random.Generator):
            raise SimError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.reset()
        m, k = self.scene.model, self.strength
        info: dict = {}
        if self._sun >= 0 and self._lighting is not None:
            L = self._lighting
            az = L.sun_azimuth + k * rng.uniform(-45, 45)
            el = float(np.clip(L.sun_elevation + k * rng.uniform(-12, 12), 8.0, 85.0))
            a, e = np.deg2rad(az), np.deg2rad(el)
            d = -np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
            m.light_dir[self._sun] = d
            m.light_pos[self._sun] = self._base_light[1][self._sun] - 3.0 * (d - self._base_light[0][self._sun])
            warm = k * rng.uniform(-0.08, 0.08)
            sun_gain = 1.0 + k * rng.uniform(-0.4, 0.25)
            amb_gain = 1.0 + k * rng.uniform(-0.3, 0.3)
            tint = np.array([1 + warm, 1.0, 1 - warm])
            m.light_diffuse[self._sun] = np.clip(self._base_light[2][self._sun] * sun_gain * tint, 0, 1)
            m.light_ambient[self._sun] = np.clip(self._base_light[3][self._sun] * amb_gain, 0, 1)
            info.update(sun_azimuth_deg=float(az), sun_elevation_deg=el, sun_gain=float(sun_gain),
                        ambient_gain=float(amb_gain), warmth=float(warm))
            if self._fills:  # the sky's fill follows the ambient, bluer when the sun is warmer
                fill_gain = 1.0 + k * rng.uniform(-0.35, 0.35)
                sky_tint = np.array([1 - 0.5 * warm, 1.0, 1 + 0.5 * warm])
                for i in self._fills:
                    m.light_diffuse[i] = np.clip(self._base_light[2][i] * fill_gain * sky_tint, 0, 1)
                info["fill_gain"] = float(fill_gain)
        head = 1.0 + k * rng.uniform(-0.5, 0.5)
        m.vis.headlight.diffuse[:] = np.clip(self._base_head * head, 0, 1)
        info["headlight_gain"] = float(head)
        # Bark colours of every branch, and the tint of every textured surface, vary a little.
        g = self._branch_geoms
        m.geom_rgba[g, :3] = np.clip(self._base_geom_rgba[g, :3] * (1 + k * rng.uniform(-0.1, 0.1, (len(g), 3))), 0, 1)
        if m.nmat:
            m.mat_rgba[:, :3] = np.clip(self._base_mat_rgba[:, :3] * (1 + k * rng.uniform(-0.08, 0.08, (m.nmat, 3))),
                                        0, 1)
        return info


@dataclass(frozen=True)
class CameraEffects:
    """What :func:`camera_effects` applied: exposure gain, white balance (r, g, b), gamma, noise sigma (0-255).

    ``blur_sigma`` is the optical blur's Gaussian sigma (px; 0: none).
    """

    gain: float
    white_balance: tuple[float, float, float]
    gamma: float
    noise_sigma: float
    target_brightness: float
    blur_sigma: float = 0.0


def camera_effects(left: np.ndarray, right: np.ndarray, rng: np.random.Generator,
                   brightness: tuple[float, float] = (70.0, 200.0), strength: float = 1.0
                   ) -> tuple[np.ndarray, np.ndarray, CameraEffects]:
    """Return (left, right, effects): both RGB uint8 images exposed to a brightness drawn in ``brightness``."""
    if not isinstance(rng, np.random.Generator):
        raise SimError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    lo, hi = brightness
    if not (0 <= lo <= hi <= 255):
        raise SimError(f"brightness must be (low, high) with 0 <= low <= high <= 255, got {brightness!r}")
    k = float(strength)
    target = float(rng.uniform(lo, hi))
    temperature = k * rng.uniform(-0.12, 0.12)  # > 0: warm (more red, less blue), as a white balance gone off
    wb = np.clip(np.array([1 + temperature, 1.0, 1 - temperature]) * (1.0 + k * rng.uniform(-0.03, 0.03, 3)),
                 0.75, 1.25)
    gamma = float(1.0 + k * rng.uniform(-0.12, 0.12)) / 1.15  # a mild display curve that lifts midtones
    sigma = float(k * rng.uniform(0.5, 3.0))
    blur = float(k * rng.uniform(0.0, 0.8))
    x = np.arange(256, dtype=np.float64) / 255.0
    hist = [np.bincount(left[::2, ::2, c].ravel(), minlength=256) for c in range(3)]
    n_px = float(hist[0].sum())
    luma = (0.299, 0.587, 0.114)

    def luts(gain: float) -> list[np.ndarray]:
        # A soft-shoulder response (1 - exp(-g x)), so bright sky and highlights roll off instead of clipping.
        return [255.0 * (1.0 - np.exp(-gain * wb[c] * x)) ** gamma for c in range(3)]

    def brightness_at(gain: float) -> float:
        return sum(luma[c] * float(hist[c] @ lut) for c, lut in enumerate(luts(gain))) / n_px

    # Auto-exposure: the gain that brings the left image's mean grey to the target (monotone: bisection).
    lo_g, hi_g = 0.2, 20.0
    for _ in range(30):
        mid = float(np.sqrt(lo_g * hi_g))
        if brightness_at(mid) < target:
            lo_g = mid
        else:
            hi_g = mid
    gain = float(np.sqrt(lo_g * hi_g))
    tables = np.stack([np.clip(np.rint(t), 0, 255) for t in luts(gain)], axis=1).astype(np.uint8)[None]
    out = []
    for img in (left, right):
        e = cv2.LUT(np.ascontiguousarray(img), tables)
        if blur >= 0.2:  # the lens: a mild Gaussian blur before the sensor's noise
            e = cv2.GaussianBlur(e, (0, 0), blur)
        if sigma > 0:
            e = cv2.add(e.astype(np.int16), _sensor_noise(img.shape, sigma, rng), dtype=cv2.CV_8U)
        out.append(e)
    return out[0], out[1], CameraEffects(gain=gain, white_balance=(float(wb[0]), float(wb[1]), float(wb[2])),
                                         gamma=gamma, noise_sigma=sigma, target_brightness=target,
                                         blur_sigma=blur if blur >= 0.2 else 0.0)
