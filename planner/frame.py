"""Map frames: from a site's map coordinates to the metric plane of Section II, and back.

The method (Williams & Burdick, ICRA 2006, Section II) works in a Euclidean
plane: offsets at r_min and r_max, straight connectivity segments, lengths.
A site drawn on a map is in WGS84 (lon, lat), or in a projected CRS such as
UTM, whose grid metres differ from ground metres by the scale factor (0.9996 at
a UTM central meridian).  Every site therefore goes to WGS84 first and then to
a *local transverse Mercator* centred on the site: true to scale at its origin,
with a scale error of x^2 / (2 R^2) at x metres from it (5e-6 at 20 km), so
metres in the mission are ground metres for any site a robot team covers.
``Frame`` is that mapping as a value; ``to_local`` and ``to_wgs84`` apply it.
"""

from __future__ import annotations

import functools
from typing import Sequence

import msgspec
import numpy as np

from planner.errors import MissionError

__all__ = ["Frame", "WGS84", "site_frame", "source_crs", "is_geographic", "to_local", "to_wgs84", "source_to_wgs84"]

WGS84 = "OGC:CRS84"
"""WGS84 with (lon, lat) axis order: the CRS of RFC 7946 GeoJSON."""

_DIGITS = 7
"""The origin is rounded to 1e-7 degree (1.1 cm), so a frame is short to write down."""


class Frame(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The local metric frame of a site: x east, y north, metres, (0, 0) at ``origin``."""

    origin: tuple[float, float]
    """(lon, lat) in WGS84 degrees of the local origin."""
    crs: str = WGS84
    """The CRS the site file's coordinates were given in (results are given back in WGS84)."""

    @property
    def proj(self) -> str:
        """The PROJ definition of the local transverse Mercator."""
        lon, lat = self.origin
        return f"+proj=tmerc +lat_0={lat!r} +lon_0={lon!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"


@functools.lru_cache(maxsize=16)
def _crs(name: str):
    import pyproj

    return pyproj.CRS.from_user_input(name)


@functools.lru_cache(maxsize=32)
def _transformer(src: str, dst: str):
    import pyproj

    return pyproj.Transformer.from_crs(_crs(src), _crs(dst), always_xy=True)


def source_crs(name: str, source: str = "<site>") -> str:
    """Check that ``name`` is a 2-D geographic or projected CRS pyproj can take to WGS84.

    Returns the name unchanged.  Raises ``MissionError`` (naming ``source``)
    for an unknown CRS, or one that cannot be projected onto a map plane
    (geocentric, vertical, engineering, 3-D)."""
    import pyproj

    try:
        crs = _crs(name)
    except pyproj.exceptions.CRSError:
        raise MissionError(f"{source}: crs {name!r}: unknown coordinate reference system") from None
    if not (crs.is_geographic or crs.is_projected) or len(crs.axis_info) != 2:
        kind = crs.type_name
        raise MissionError(
            f"{source}: crs {name!r} ({kind}) cannot be projected to a map plane; "
            f"give WGS84 lon/lat (no crs member) or a 2-D projected CRS such as EPSG:32633"
        )
    try:
        _transformer(name, WGS84)
    except pyproj.exceptions.ProjError as exc:
        raise MissionError(f"{source}: crs {name!r}: no transformation to WGS84 ({exc})") from None
    return name


def is_geographic(crs: str) -> bool:
    """Coordinates in ``crs`` are (lon, lat) degrees (checked against their range on load)."""
    return crs == WGS84 or bool(_crs(crs).is_geographic)


def source_to_wgs84(crs: str, points: Sequence[Sequence[float]]) -> np.ndarray:
    """Points (x, y) in ``crs`` as an (N, 2) array of WGS84 (lon, lat); inf where not transformable."""
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    if crs == WGS84:
        return P.copy()
    lon, lat = _transformer(crs, WGS84).transform(P[:, 0], P[:, 1], errcheck=False)
    return np.column_stack((lon, lat))


def site_frame(lonlat: np.ndarray, crs: str = WGS84) -> Frame:
    """The frame centred on the bounding box of the WGS84 points ``lonlat`` (N, 2)."""
    lo, hi = lonlat.min(axis=0), lonlat.max(axis=0)
    lon, lat = (lo + hi) / 2.0
    return Frame(origin=(round(float(lon), _DIGITS), round(float(lat), _DIGITS)), crs=crs)


def to_local(frame: Frame, lonlat: Sequence[Sequence[float]]) -> np.ndarray:
    """WGS84 (lon, lat) points to local (x, y) metres, as an (N, 2) array."""
    P = np.asarray(lonlat, dtype=float).reshape(-1, 2)
    x, y = _transformer(WGS84, frame.proj).transform(P[:, 0], P[:, 1], errcheck=False)
    return np.column_stack((x, y))


def to_wgs84(frame: Frame, xy: Sequence[Sequence[float]]) -> np.ndarray:
    """Local (x, y) metres to WGS84 (lon, lat), as an (N, 2) array (the inverse of ``to_local``)."""
    P = np.asarray(xy, dtype=float).reshape(-1, 2)
    lon, lat = _transformer(frame.proj, WGS84).transform(P[:, 0], P[:, 1], errcheck=False)
    return np.column_stack((lon, lat))

