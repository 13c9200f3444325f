"""Geographic reference of a survey: latitude/longitude <-> the local metric frame.

reefscout works in a local frame, x east and y north in metres (:mod:`reefscout.grid`).  A
survey navigated in latitude/longitude is projected to the UTM zone its data lie in (chosen by
:func:`pyproj.database.query_utm_crs_info` from the data's centre) and shifted so that the local
origin is a round UTM coordinate near the first fix: ``x = easting - e0``, ``y = northing - n0``.
The CRS and the shift are kept (:meth:`GeoFrame.to_dict`) so that exports (GeoTIFF, GeoJSON,
vehicle missions) go back to the map projection and to WGS 84 exactly.  A survey in metres
without a CRS gets a :meth:`GeoFrame.local` frame: exports then carry a local engineering CRS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError, ValueRangeError

__all__ = ["GeoFrame"]


@dataclass(frozen=True)
class GeoFrame:
    """``crs``: the projected CRS as ``EPSG:NNNN`` (or ``None`` for a local frame);
    ``origin_en``: the easting/northing (m) of the local frame's origin."""

    crs: str | None = None
    origin_en: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        o = tuple(float(v) for v in self.origin_en)
        if len(o) != 2 or not all(math.isfinite(v) for v in o):
            raise ConfigError(f"origin_en={self.origin_en!r}; expected two finite numbers")
        object.__setattr__(self, "origin_en", o)

    @classmethod
    def local(cls) -> GeoFrame:
        return cls(None, (0.0, 0.0))

    @property
    def is_geographic(self) -> bool:
        return self.crs is not None

    @classmethod
    def for_latlon(cls, lat_deg: Any, lon_deg: Any) -> GeoFrame:
        """The UTM frame for fixes at ``lat_deg``, ``lon_deg`` (arrays, degrees), its origin the
        first fix rounded down to 100 m."""
        from pyproj.aoi import AreaOfInterest
        from pyproj.database import query_utm_crs_info

        lat, lon = check_latlon(lat_deg, lon_deg)
        clat, clon = float(np.median(lat)), float(np.median(lon))
        infos = query_utm_crs_info(datum_name="WGS 84", area_of_interest=AreaOfInterest(
            clon, clat, clon, clat))
        if not infos:
            raise ValueRangeError(f"no UTM zone for latitude {clat:.5f}, longitude {clon:.5f}")
        crs = f"{infos[0].auth_name}:{infos[0].code}"
        e, n = cls(crs)._to_proj(lat[:1], lon[:1])
        return cls(crs, (math.floor(e[0] / 100) * 100.0, math.floor(n[0] / 100) * 100.0))

    @classmethod
    def at_origin(cls, lat_deg: float, lon_deg: float) -> GeoFrame:
        """The UTM frame whose local origin ``(0, 0)`` is exactly at ``lat_deg``, ``lon_deg``:
        for a survey navigated in local metres from a known start point."""
        zone = cls.for_latlon([lat_deg], [lon_deg])
        e, n = zone._to_proj(np.array([lat_deg]), np.array([lon_deg]))
        return cls(zone.crs, (float(e[0]), float(n[0])))

    @classmethod
    def from_fixes(cls, lat_deg: Any, lon_deg: Any, xy_m: Any) -> tuple[GeoFrame, float]:
        """``(frame, rms_m)``: the UTM frame in which local positions ``xy_m (N, 2)`` (an
        east/north-aligned frame, metres) lie at the fixes ``lat_deg``, ``lon_deg`` (N,), the
        origin their median offset (robust to a few bad fixes), and the RMS of what is left
        (m): small when the local frame is the fixes' up to a shift, large when it is rotated
        or drifts."""
        lat, lon = check_latlon(lat_deg, lon_deg)
        xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        if len(xy) != len(lat):
            raise ValueRangeError(f"{len(lat)} fixes for {len(xy)} positions; expected one each")
        zone = cls.for_latlon(lat, lon)
        e, n = zone._to_proj(lat, lon)
        d = np.stack([e, n], axis=-1) - xy
        off = np.median(d, axis=0)
        rms = float(np.sqrt(np.mean(np.sum((d - off) ** 2, axis=-1))))
        return cls(zone.crs, (float(off[0]), float(off[1]))), rms

    def _to_proj(self, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from pyproj import Transformer

        tr = Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)
        e, n = tr.transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.asarray(e), np.asarray(n)

    def to_local(self, lat_deg: Any, lon_deg: Any) -> np.ndarray:
        """``(N, 2)`` local x, y in metres of WGS 84 fixes."""
        self._need_crs()
        lat, lon = check_latlon(lat_deg, lon_deg)
        e, n = self._to_proj(lat, lon)
        return np.stack([e - self.origin_en[0], n - self.origin_en[1]], axis=-1)

    def to_latlon(self, xy: Any) -> np.ndarray:
        """``(N, 2)`` latitude, longitude (degrees, WGS 84) of local points ``(N, 2)``."""
        from pyproj import Transformer

        self._need_crs()
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        tr = Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)
        lon, lat = tr.transform(xy[:, 0] + self.origin_en[0], xy[:, 1] + self.origin_en[1])
        return np.stack([np.asarray(lat), np.asarray(lon)], axis=-1)

    def to_projected(self, xy: Any) -> np.ndarray:
        """``(N, 2)`` map-projection coordinates (easting, northing) of local points."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return xy + np.asarray(self.origin_en)

    def _need_crs(self) -> None:
        if self.crs is None:
            raise ConfigError("this survey has no geographic reference (it was navigated in "
                              "local metres); expected latitude/longitude navigation or a CRS")

    def to_dict(self) -> dict[str, Any]:
        return {"crs": self.crs, "origin_en": list(self.origin_en)}

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> GeoFrame:
        if not d:
            return cls.local()
        return cls(d.get("crs"), tuple(d.get("origin_en", (0.0, 0.0))))


def check_latlon(lat_deg: Any, lon_deg: Any) -> tuple[np.ndarray, np.ndarray]:
    """Validate latitude/longitude columns; a latitude beyond +-90 degrees means the columns
    are swapped (or are not degrees), and says so."""
    lat = np.asarray(lat_deg, dtype=np.float64).reshape(-1)
    lon = np.asarray(lon_deg, dtype=np.float64).reshape(-1)
    if lat.shape != lon.shape or lat.size == 0:
        raise ValueRangeError(f"{lat.size} latitudes and {lon.size} longitudes; expected equal, "
                              "non-empty columns")
    if not (np.all(np.isfinite(lat)) and np.all(np.isfinite(lon))):
        raise ValueRangeError("latitude/longitude contain NaN/inf; expected a fix in every row")
    if np.any(np.abs(lat) > 90):
        swapped = np.all(np.abs(lon) <= 90)
        raise ValueRangeError(
            f"latitude {float(lat[np.abs(lat) > 90][0]):g} is outside [-90, 90] degrees"
            + ("; the latitude and longitude columns look swapped" if swapped else
               "; expected decimal degrees"))
    if np.any(np.abs(lon) > 180):
        raise ValueRangeError(f"longitude {float(lon[np.abs(lon) > 180][0]):g} is outside "
                              "[-180, 180] "
                              "degrees; expected decimal degrees")
    return lat, lon
