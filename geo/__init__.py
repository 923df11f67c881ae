"""Georeferencing: the local structure frame <-> WGS84 (pyproj only lives here).

>>> from geo import GeoAnchor, LocalFrame
>>> frame = LocalFrame.from_anchor(GeoAnchor(lat_deg=47.0, lon_deg=8.0, alt_amsl_m=400.0, heading_deg=90.0))
>>> [round(float(v), 7) for v in frame.to_wgs84([[0.0, 0.0, 0.0]])[0]]
[47.0, 8.0, 400.0]
"""

from geo.anchor import GeoAnchor
from geo.errors import GeoreferenceError
from geo.transform import LocalFrame, pipeline_string

__all__ = ["GeoAnchor", "GeoreferenceError", "LocalFrame", "pipeline_string"]
