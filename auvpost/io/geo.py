"""Places on the Earth: a projected CRS (the UTM zone of the data by default) and the local grid of a site — x east
and y north of that zone's grid, from an origin — with headings between true north and grid north."""

from __future__ import annotations

import numpy as np


def utm_epsg(lon: float, lat: float) -> int:
    """The EPSG code of the WGS 84 UTM zone holding a position (326NN north, 327NN south)."""
    zone = int(np.floor((lon + 180.0) / 6.0)) % 60 + 1
    return (32600 if lat >= 0 else 32700) + zone


class Projection:
    """Geographic (lon, lat, deg) ↔ a projected CRS (m), and true ↔ grid headings (deg clockwise from north)."""

    def __init__(self, crs: str | int) -> None:
        from pyproj import CRS, Geod, Transformer

        self.crs = CRS.from_user_input(crs)
        self._fwd = Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)
        self._inv = Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)
        self._geod = Geod(ellps="WGS84")

    def to_map(self, lon, lat) -> tuple[np.ndarray, np.ndarray]:
        return self._fwd.transform(np.asarray(lon, float), np.asarray(lat, float))

    def to_geographic(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        return self._inv.transform(np.asarray(x, float), np.asarray(y, float))

    def grid_heading(self, lon, lat, true_heading) -> np.ndarray:
        """The heading on the map's grid of a true heading at a position (they differ by the meridian convergence);
        NaN where the position is."""
        lon, lat, heading = (np.atleast_1d(np.asarray(v, float)) for v in (lon, lat, true_heading))
        out = np.full(lon.shape, np.nan)
        ok = np.isfinite(lon) & np.isfinite(lat) & np.isfinite(heading)
        lon2, lat2, _ = self._geod.fwd(lon[ok], lat[ok], heading[ok], np.full(int(ok.sum()), 10.0))
        x1, y1 = self.to_map(lon[ok], lat[ok])
        x2, y2 = self.to_map(lon2, lat2)
        out[ok] = np.rad2deg(np.arctan2(x2 - x1, y2 - y1)) % 360.0
        return out

    def true_heading(self, x, y, grid_heading) -> np.ndarray:
        """The true heading of a heading on the grid at a map position."""
        h = np.deg2rad(np.asarray(grid_heading, float))
        lon1, lat1 = self.to_geographic(x, y)
        lon2, lat2 = self.to_geographic(np.asarray(x) + 10.0 * np.sin(h), np.asarray(y) + 10.0 * np.cos(h))
        azimuth, _, _ = self._geod.inv(lon1, lat1, lon2, lat2)
        return np.asarray(azimuth) % 360.0


class LocalGrid(Projection):
    """A site's local frame: x, y (m) east and north of a projected CRS's grid (its UTM zone by default) from an
    origin, z up."""

    def __init__(self, origin_lon: float, origin_lat: float, *, crs: str | int | None = None) -> None:
        super().__init__(crs if crs is not None else utm_epsg(origin_lon, origin_lat))
        if not self.crs.is_projected:
            raise ValueError(f"{crs} is not a projected CRS")
        self.origin_lon, self.origin_lat = origin_lon, origin_lat
        e, n = self.to_map(origin_lon, origin_lat)
        self.origin = np.array([float(e), float(n)])

    @classmethod
    def at(cls, lon: float, lat: float, *, crs: str | int | None = None, rounded: bool = True) -> LocalGrid:
        """The local grid whose origin is a position (rounded: the grid point to the whole metre nearest it)."""
        from auvpost.io.errors import IngestError

        try:
            first = cls(lon, lat, crs=crs)
        except Exception as err:  # pyproj's CRSError, or not projected
            raise IngestError(f"cannot use the CRS {crs}: {str(err).splitlines()[0]}",
                              hint="give a projected CRS, e.g. --crs EPSG:32631 (UTM 31N) or EPSG:25831 (ETRS89 / UTM 31N)") from None
        if not rounded:
            return first
        origin_lon, origin_lat = first.to_geographic(np.round(first.origin[0]), np.round(first.origin[1]))
        return cls(float(origin_lon), float(origin_lat), crs=crs)

    @property
    def epsg(self) -> int | None:
        return self.crs.to_epsg()

    def as_dict(self) -> dict:
        return {"crs": self.crs.to_string(), "origin_lon": self.origin_lon, "origin_lat": self.origin_lat,
                "origin_easting": float(self.origin[0]), "origin_northing": float(self.origin[1])}
