"""Render camera frames of a :class:`~reefscout.world.reef.ReefWorld` through water.

For every pixel the renderer casts the camera ray onto the sea-floor height field, looks up the
habitat class, texture, shading and targets there to get the true colour ``J``, then applies the
underwater image formation model ``I = J A(z) + B(z)`` (Eqs. 4.1.1, 4.1.4, 4.1.5, 4.2.1, 4.2.6;
:class:`~reefscout.water.WaterType`) with ``z`` the range along the ray, adds sensor noise
(Gaussian read noise and signal-dependent shot noise) and quantises to 8 (or 16) bits.

Rays that do not hit the sea floor (pointing up or beyond ``max_range_m``) see open water: their
intensity is the veiling light ``gamma_inf`` (Eq. 4.1.5 at infinite range), ``valid`` is False
and their truth label is -1.
"""

from __future__ import annotations

import copy
import functools
import threading
from dataclasses import dataclass

import cv2
import numpy as np

from .._validate import generator, positive_float
from ..camera import CameraIntrinsics, Pose
from ..errors import ConfigError, ShapeError, ValueRangeError
from ..frame import Frame, FrameTruth
from ..water import WaterType, water_type
from ._kernels import cast_rays, fan_mask, form_and_sense, textured_albedo, wrap_coords
from .reef import ReefWorld
from .textures import make_tile, texture_spec

__all__ = ["Renderer", "SensorNoise"]


@dataclass(frozen=True)
class SensorNoise:
    """Additive sensor noise: ``I + N(0, read_sigma^2 + shot_gain * I)``, then quantisation.

    ``bits``: 8 or 16 (quantisation levels 2**bits - 1); ``bits=0`` disables quantisation.
    """

    read_sigma: float = 0.004
    shot_gain: float = 0.0005
    bits: int = 8

    def __post_init__(self) -> None:
        positive_float(self.read_sigma, "read_sigma", allow_zero=True)
        positive_float(self.shot_gain, "shot_gain", allow_zero=True)
        if self.bits not in (0, 8, 16):
            raise ConfigError(f"bits={self.bits}; expected 8, 16 or 0 (no quantisation)")

    @classmethod
    def none(cls) -> SensorNoise:
        """No noise and no quantisation: the exact model output (clipped to [0, 1])."""
        return cls(0.0, 0.0, 0)


def _cached_tile(spec, rng: np.random.Generator, tile_px: int, pixel_m: float) -> np.ndarray:
    """:func:`make_tile`, remembered by the generator's seed: every robot, served mission and
    pipeline of the same world draws the same tiles (13 of 512 px: ~0.8 s per renderer).
    ``rng`` must be fresh (nothing drawn from it yet; the renderer spawns one per tile), as its
    seed then fixes the tile.  The tile is read-only; it is the one ``make_tile`` returns."""
    seq = rng.bit_generator.seed_seq
    if not isinstance(seq, np.random.SeedSequence):
        return make_tile(spec, rng, tile_px=tile_px, pixel_m=pixel_m)
    ent = seq.entropy
    ent = int(ent) if np.ndim(ent) == 0 else tuple(int(x) for x in ent)
    with _TILE_LOCK:  # threads building renderers of one world at once draw each tile once
        return _tile_by_seed(spec, type(rng.bit_generator), ent, tuple(seq.spawn_key),
                             seq.pool_size, int(tile_px), float(pixel_m))


_TILE_LOCK = threading.Lock()


@functools.lru_cache(maxsize=32)  # 3 MB a tile: two worlds' worth
def _tile_by_seed(spec, bitgen, entropy, spawn_key, pool_size, tile_px, pixel_m):
    seq = np.random.SeedSequence(entropy, spawn_key=spawn_key, pool_size=pool_size)
    tile = make_tile(spec, np.random.Generator(bitgen(seq)), tile_px=tile_px, pixel_m=pixel_m)
    tile.setflags(write=False)
    return tile


class Renderer:
    """Renders frames of one world for one camera and water type.

    Parameters
    ----------
    world : the world to look at
    water : a :class:`WaterType` or preset name (default ``"coastal"``)
    intrinsics : camera model (default 640 x 480, 60 degree horizontal field of view)
    noise : :class:`SensorNoise` (default: 8-bit with mild noise)
    texture_m : size of one texture pixel in metres (default 5 mm)
    max_range_m : rays longer than this see open water
    rng : Generator for the texture tiles (default: derived from the world's seed)
    tolerance_m : ray casting stops when the ray is this close above the sea floor (m)
    textures : the class texture tiles ``(K + 1, n, n, 3)`` float32 in [0, 1] (one per class,
        then the targets'; each wraps around) instead of the procedural ones, e.g. quilted from
        real labelled imagery (:mod:`reefscout.world.texture_bank`); each pixel is
        ``texture_m`` metres
    """

    def __init__(self, world: ReefWorld, water: WaterType | str = "coastal",
                 intrinsics: CameraIntrinsics | None = None, noise: SensorNoise | None = None,
                 *, texture_m: float = 0.005, tile_px: int = 512, max_range_m: float = 40.0,
                 rng: np.random.Generator | None = None, tolerance_m: float = 2e-4,
                 textures: np.ndarray | None = None) -> None:
        self.world = world
        self.water = water_type(water)
        self.intrinsics = intrinsics or CameraIntrinsics.from_fov(640, 480, 60.0)
        self.noise = noise if noise is not None else SensorNoise()
        self.texture_m = positive_float(texture_m, "texture_m")
        self.max_range_m = positive_float(max_range_m, "max_range_m")
        self.tolerance_m = positive_float(tolerance_m, "tolerance_m")
        self._slope = _slope_bound(world.elevation_m, world.config.fine_m)
        if rng is None:
            rng = np.random.default_rng([world.seed or 0, 7])
        # what the renderer is made from, for pickling (everything below follows from it)
        self._made_from = {"water": self.water, "intrinsics": self.intrinsics,
                           "noise": self.noise, "texture_m": texture_m, "tile_px": tile_px,
                           "max_range_m": max_range_m, "rng": copy.deepcopy(rng),
                           "tolerance_m": tolerance_m, "textures": textures}
        specs = [texture_spec(c.texture) for c in world.config.classes] + [texture_spec("fan")]
        tile_rngs = rng.spawn(len(specs))  # spawned either way: the warp below draws after them
        if textures is None:
            self.tiles = [_cached_tile(s, g, tile_px, self.texture_m)
                          for s, g in zip(specs, tile_rngs, strict=True)]
        else:
            t = np.asarray(textures, np.float32)
            k = len(world.config.classes) + 1
            if t.ndim != 4 or t.shape[0] != k or t.shape[1] != t.shape[2] or t.shape[3] != 3:
                raise ShapeError(f"textures have shape {t.shape}; expected ({k}, n, n, 3): one "
                                 "square tile per class and one for the targets")
            if not np.isfinite(t).all() or t.min() < 0 or t.max() > 1:
                raise ValueRangeError("textures must be finite reflectances in [0, 1]")
            self.tiles = list(t)
        self._tiles = np.stack(self.tiles)
        self._rays = self.intrinsics.rays(np.float32)
        self._shade = _hillshade(world.elevation_m, world.config.fine_m)
        # domain warp of the label lookup: smooth noise of ~0.6 raster cells, 2 cm pixels
        self._warp_m = 4 * self.texture_m
        warp_rng = rng.spawn(1)[0]
        self._warp = np.stack([_smooth_tile(warp_rng, 256, 2.5) for _ in range(2)], axis=-1
                              ) * np.float32(0.6)
        self._params = {k: np.asarray(v, np.float32) for k, v in self.water.to_dict().items()
                        if k != "name"}
        self._albedo = None  # a photo-textured world's mosaic as float, made at first use

    # pickling (a mission's checkpoint): the tiles, rays and warp (~40 MB) are made again from
    # what they were made from instead of being copied; the result is bit-identical
    def __getstate__(self) -> dict:
        return {"world": self.world, "made_from": self._made_from}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["world"], **state["made_from"])

    # ------------------------------------------------------------------------------------------
    def render(self, pose: Pose, rng: np.random.Generator, timestamp_s: float = 0.0) -> Frame:
        """Render one frame from camera ``pose``; ``rng`` draws the sensor noise."""
        rng = generator(rng)
        J, rng_m, valid, labels, fan = self.true_scene(pose)
        nz = self.noise
        seed = np.uint64(rng.integers(0, 2**63))
        p = self._params
        zv = rng_m[valid]
        z0, z1 = (float(zv.min()), float(zv.max())) if zv.size else (0.0, 1.0)
        I = form_and_sense(J, rng_m, valid, z0, z1, p["gamma_inf"], p["beta"], p["eta"], p["alpha"],
                           p["w"], p["v"], p["y"], p["x"], seed,
                           np.float32(nz.read_sigma**2), np.float32(nz.shot_gain),
                           np.float32(2**nz.bits - 1 if nz.bits else 0))
        truth = FrameTruth(J=J, labels=labels, target_mask=fan, water=self.water.to_dict())
        return Frame(I, rng_m, valid, pose, self.intrinsics, float(timestamp_s), truth)

    def true_scene(self, pose: Pose) -> tuple[np.ndarray, ...]:
        """``(J, range_m, valid, labels, target_mask)`` seen from ``pose`` before the water."""
        w = self.world
        fg = w.fine_grid
        x0, y0 = fg.origin_xy
        s = fg.cell_m
        d = self._rays @ pose.rotation.T.astype(np.float32)  # (H, W, 3) world ray directions
        cx, cy, cz = (float(v) for v in pose.translation)
        z_top, slope_max = self._local_bounds(d, cx, cy, cz)
        t, px, py, valid = cast_rays(d, cx, cy, cz, w.elevation_m, x0, y0, s, z_top,
                                     slope_max, self.max_range_m, self.tolerance_m)
        # habitat labels, with a sub-raster domain warp so that boundaries are not staircases
        wu, wv = wrap_coords(px, py, self._warp_m, self._warp.shape[0])
        warp = cv2.remap(self._warp, wu, wv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        mx = (px - x0) / s - 0.5
        my = (py - y0) / s - 0.5
        lab = cv2.remap(w.fine_labels, mx + warp[..., 0], my + warp[..., 1], cv2.INTER_NEAREST,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=255)
        shade = cv2.remap(self._shade, mx, my, cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
        cs = w.config.cell_m
        tint = cv2.remap(w.tint, (px - x0) / cs - 0.5, (py - y0) / cs - 0.5, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
        fan = fan_mask(px, py, valid, self._fans_near(px[valid], py[valid]))
        outside = lab == 255
        if w.albedo is not None:  # a real orthomosaic: its colour, shaded by the relief
            if self._albedo is None:
                self._albedo = w.albedo.astype(np.float32) / np.float32(255)
            a = np.float32(w.albedo_m)
            J = cv2.remap(self._albedo, (px - x0) / a - 0.5, (py - y0) / a - 0.5,
                          cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            J = np.clip(J * shade[..., None], 0, 1) * valid[..., None]
            J = np.where(fan[..., None], self._tiles[-1, 0, 0], J).astype(np.float32)
        else:
            J = textured_albedo(self._tiles, np.where(outside, np.uint8(0), lab), fan, valid,
                                px, py, self.texture_m, tint, shade)
        labels = np.where(valid & ~outside, lab.astype(np.int16), np.int16(-1))
        tc = w.meta.get("target_class")
        if tc is not None:  # targets are a human-labelled class (world from-mosaic)
            fan = labels == int(tc)
        return J, t, valid, labels, fan

    def _local_bounds(self, d: np.ndarray, cx: float, cy: float, cz: float
                      ) -> tuple[float, float]:
        """Highest sea floor and steepest slope within reach of this frame's rays."""
        w = self.world
        elev = w.elevation_m
        dz = d[..., 2]
        down = dz < -1e-4
        if not down.any():
            return float(elev.max()), 0.0
        tan_max = float(np.max(np.hypot(d[..., 0], d[..., 1])[down] / -dz[down]))
        reach = min(max(0.0, cz - float(elev.min())) * tan_max, self.max_range_m) + 1.0
        g = w.fine_grid
        (r0, c0), (r1, c1) = g.world_to_cell(np.array([[cx - reach, cy - reach],
                                                       [cx + reach, cy + reach]]))
        r0, c0 = max(0, r0 - 1), max(0, c0 - 1)
        r1, c1 = min(g.rows, r1 + 2), min(g.cols, c1 + 2)
        if r0 >= r1 or c0 >= c1:  # looking at the replicated border outside the world
            return float(elev.max()), float(self._slope.max())
        # outside the raster the floor is edge-replicated: include the edges that are reached
        return (float(elev[r0:r1, c0:c1].max()) + 1e-3,
                float(self._slope[r0:r1, c0:c1].max()) + 1e-6)

    def _fans_near(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """``(n, 4)`` rows ``(x, y, radius, phase)`` of the targets near the seen points."""
        w = self.world
        r = w.config.fan_radius_m
        if px.size == 0 or len(w.fan_xy) == 0 or r <= 0:
            return np.zeros((0, 4), np.float32)
        xy = w.fan_xy
        near = ((xy[:, 0] >= px.min() - r) & (xy[:, 0] <= px.max() + r)
                & (xy[:, 1] >= py.min() - r) & (xy[:, 1] <= py.max() + r))
        out = np.empty((int(near.sum()), 4), np.float32)
        out[:, :2] = xy[near]
        out[:, 2] = r
        out[:, 3] = w.fan_phase[near]
        return out

    def form(self, J: np.ndarray, range_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Noise-free sensor image ``I = J A + B`` (Eq. 4.1.1); open water where not ``valid``."""
        p = self._params
        z = range_m[..., None]
        a = p["w"] * np.exp(-p["v"] * z) + p["y"] * np.exp(-p["x"] * z)  # Eq. (4.2.6)
        A = np.exp(-a * z)  # Eq. (4.1.4)
        B = p["gamma_inf"] * (1 - np.exp(-p["beta"] * z)) + p["eta"] * np.exp(-p["alpha"] * z)
        I = J * A + B  # Eq. (4.1.1) with B from Eq. (4.2.1)
        I[~valid] = p["gamma_inf"]
        return I

    def sense(self, I: np.ndarray, normals: np.ndarray | None) -> np.ndarray:
        """Reference sensor model (numpy): noise from standard ``normals``, clip, quantise."""
        nz = self.noise
        if normals is not None and (nz.read_sigma > 0 or nz.shot_gain > 0):
            sigma = np.sqrt(nz.read_sigma**2 + nz.shot_gain * np.maximum(I, 0))
            I = I + sigma * normals
        np.clip(I, 0.0, 1.0, out=I)
        if nz.bits:
            levels = float(2**nz.bits - 1)
            I = np.round(I * levels) / levels
        return I.astype(np.float32)


def _slope_bound(elevation: np.ndarray, spacing_m: float) -> np.ndarray:
    """Per-pixel bound on the gradient norm of the bilinear interpolant of ``elevation``
    around each raster pixel: sqrt(max|dh/dx|^2 + max|dh/dy|^2) over the adjacent cells."""
    e = elevation.astype(np.float64)
    dx = np.abs(np.diff(e, axis=1)) / spacing_m
    dy = np.abs(np.diff(e, axis=0)) / spacing_m
    lx = np.zeros_like(e)
    ly = np.zeros_like(e)
    lx[:, :-1] = dx
    lx[:, 1:] = np.maximum(lx[:, 1:], dx)
    ly[:-1, :] = dy
    ly[1:, :] = np.maximum(ly[1:, :], dy)
    # a cell's interpolant uses both rows/columns of its corners: spread by one pixel
    lx = np.maximum(lx, np.roll(lx, 1, axis=0))
    ly = np.maximum(ly, np.roll(ly, 1, axis=1))
    return np.sqrt(lx**2 + ly**2).astype(np.float32)


def _smooth_tile(rng: np.random.Generator, n: int, feature_px: float) -> np.ndarray:
    """Periodic unit-variance smooth noise tile (n, n) float32 with features of ``feature_px``."""
    f = np.fft.fftfreq(n)
    k2 = f[:, None] ** 2 + f[None, :] ** 2
    gain = np.exp(-2 * (np.pi * feature_px) ** 2 * k2)
    tile = np.fft.ifft2(np.fft.fft2(rng.standard_normal((n, n))) * gain).real
    return (tile / (tile.std() + 1e-12)).astype(np.float32)


def _hillshade(elevation: np.ndarray, spacing_m: float) -> np.ndarray:
    """Lambertian shading in [0.35, 1] of the height field under light from a high sun."""
    gy, gx = np.gradient(elevation.astype(np.float32), spacing_m)
    n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    light = np.array([0.3, 0.4, 0.866], np.float32)
    light /= np.linalg.norm(light)
    return (0.35 + 0.65 * np.clip(n @ light, 0, 1) / float(light[2])).clip(0, 1).astype(
        np.float32)
