"""Guidance lines from configuration and files.

Supported sources (angles in files are degrees, converted here):

* YAML configuration dict (`line_from_config`): ``type: ab|aplus|curve|pivot``
  with ``a``/``b`` ``[lat_deg, lon_deg(, h_m)]``, ``heading_deg``,
  ``points`` (list of ``[lat_deg, lon_deg(, h)]``), ``centre`` + ``radius`` (m) +
  ``clockwise``, ``name``, ``extend`` (default true), ``smooth`` (curve: treat
  the points as a recorded pass and smooth them), or ``file:`` (+ ``select:``
  a name or index) to load from one of the formats below.
* GeoJSON (RFC 7946, coordinates ``[lon, lat(, h)]``): Feature or
  FeatureCollection; LineString (2 points: AB, more: curve; a ``type``
  property ``ab``/``curve`` forces it), Point with property ``heading_deg``
  (A+) or ``radius`` (pivot, ``clockwise`` optional); property ``name``.
* KML: Placemarks with a LineString or a Point, ``<name>``, and
  ``<ExtendedData><Data name="type|heading_deg|radius|clockwise">``.
* ISO 11783-10 task data (TASKDATA.XML): every GPN (GuidancePattern) with
  its LSG/PTN points. GPN attribute C: 1 AB (PTN A=6 and A=7, else the first
  and last point), 2 A+ (PTN A=6 and heading G [deg]), 3 curve (all PTN in
  order), 4 pivot (centre PTN A=8; radius H [mm] or the distance to the PTN
  A=6; option D=2 counter-clockwise). 5 spiral is not supported (error).
  Attribute F=4 (no extension) makes a bounded line; F=1,2,3 extended.

Every malformed input raises `LineLoadError` naming the file and element.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

from canav.guidance.lines import ABLine, APlusLine, CurveLine, GuidanceLine, LineError, PivotLine


class LineLoadError(ValueError):
    """A guidance line source that cannot be read; the message names the element."""


def _deg_point(v, where: str) -> tuple[float, float, float]:
    """[lat_deg, lon_deg(, h)] -> (lat, lon, h) rad."""
    if not isinstance(v, (list, tuple)) or len(v) not in (2, 3):
        raise LineLoadError(f"{where}: expected [lat_deg, lon_deg(, h_m)], got {v!r}")
    try:
        lat, lon = float(v[0]), float(v[1])
        h = float(v[2]) if len(v) == 3 else 0.0
    except (TypeError, ValueError) as exc:
        raise LineLoadError(f"{where}: non-numeric coordinate in {v!r}") from exc
    _check_latlon(lat, lon, where)
    return math.radians(lat), math.radians(lon), h


def _check_latlon(lat: float, lon: float, where: str) -> None:
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise LineLoadError(f"{where}: latitude {lat!r} out of [-90, 90]")
    if not (math.isfinite(lon) and -180.0 <= lon <= 360.0):
        raise LineLoadError(f"{where}: longitude {lon!r} out of range")


def _num(v, where: str) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError) as exc:
        raise LineLoadError(f"{where}: {v!r} is not a number") from exc
    if not math.isfinite(x):
        raise LineLoadError(f"{where}: {v!r} is not finite")
    return x


def _bool(v, where: str) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in ("true", "1", "yes", "cw"):
        return True
    if isinstance(v, str) and v.strip().lower() in ("false", "0", "no", "ccw"):
        return False
    if isinstance(v, (int, float)) and v in (0, 1):
        return bool(v)
    raise LineLoadError(f"{where}: {v!r} is not a boolean")


def _build(kind: str, where: str, name: str, *, a=None, b=None, heading=None, points=None,
           centre=None, radius=None, clockwise=True, extend=True, smooth=False) -> GuidanceLine:
    try:
        if kind == "ab":
            return ABLine(a, b, name=name, extend=extend)
        if kind == "aplus":
            return APlusLine(a, heading, name=name)
        if kind == "curve":
            if smooth:
                return CurveLine.from_recording(points, name=name, extend=extend)
            return CurveLine(points, name=name, extend=extend)
        if kind == "pivot":
            return PivotLine(centre, radius, clockwise=clockwise, name=name)
    except LineError as exc:
        raise LineLoadError(f"{where}: {exc}") from exc
    raise LineLoadError(f"{where}: unknown line type {kind!r} (ab, aplus, curve, pivot)")


# --- YAML / dict ---------------------------------------------------------------

_CFG_KEYS = {"type", "name", "a", "b", "heading_deg", "points", "centre", "center", "radius",
             "clockwise", "extend", "smooth", "file", "select"}


def line_from_config(d: dict, base_dir: str | Path | None = None, where: str = "line") -> GuidanceLine:
    if not isinstance(d, dict):
        raise LineLoadError(f"{where}: expected a mapping, got {type(d).__name__}")
    bad = sorted(set(d) - _CFG_KEYS)
    if bad:
        raise LineLoadError(f"{where}: unknown key(s) {', '.join(bad)}")
    if "file" in d:
        path = Path(d["file"])
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        lines = load_file(path)
        sel = d.get("select", 0)
        if isinstance(sel, int):
            if not 0 <= sel < len(lines):
                raise LineLoadError(f"{where}.select: index {sel} but {path} has {len(lines)} line(s)")
            return lines[sel]
        for ln in lines:
            if ln.name == sel:
                return ln
        raise LineLoadError(f"{where}.select: no line named {sel!r} in {path}")
    kind = str(d.get("type", "")).lower().replace("+", "plus").replace("_", "")
    kind = {"abline": "ab", "aheading": "aplus", "apluses": "aplus", "circle": "pivot"}.get(kind, kind)
    name = str(d.get("name", ""))
    extend = _bool(d.get("extend", True), f"{where}.extend")
    if kind in ("ab", "aplus"):
        if "a" not in d:
            raise LineLoadError(f"{where}.a: missing")
    if kind == "ab":
        if "b" not in d:
            raise LineLoadError(f"{where}.b: missing")
        return _build("ab", where, name, a=_deg_point(d["a"], f"{where}.a"),
                      b=_deg_point(d["b"], f"{where}.b"), extend=extend)
    if kind == "aplus":
        if "heading_deg" not in d:
            raise LineLoadError(f"{where}.heading_deg: missing")
        return _build("aplus", where, name, a=_deg_point(d["a"], f"{where}.a"),
                      heading=math.radians(_num(d["heading_deg"], f"{where}.heading_deg")))
    if kind == "curve":
        pts = d.get("points")
        if not isinstance(pts, list):
            raise LineLoadError(f"{where}.points: missing or not a list")
        return _build("curve", where, name,
                      points=[_deg_point(p, f"{where}.points[{i}]") for i, p in enumerate(pts)],
                      extend=extend, smooth=_bool(d.get("smooth", False), f"{where}.smooth"))
    if kind == "pivot":
        c = d.get("centre", d.get("center"))
        if c is None:
            raise LineLoadError(f"{where}.centre: missing")
        if "radius" not in d:
            raise LineLoadError(f"{where}.radius: missing")
        return _build("pivot", where, name, centre=_deg_point(c, f"{where}.centre"),
                      radius=_num(d["radius"], f"{where}.radius"),
                      clockwise=_bool(d.get("clockwise", True), f"{where}.clockwise"))
    raise LineLoadError(f"{where}.type: unknown line type {d.get('type')!r} (ab, aplus, curve, pivot)")


# --- files ----------------------------------------------------------------------

def load_file(path: str | Path) -> list[GuidanceLine]:
    """All guidance lines of a GeoJSON, KML or ISOXML file (by extension/content)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise LineLoadError(f"{path}: cannot read: {exc}") from exc
    suffix = path.suffix.lower()
    if suffix in (".geojson", ".json"):
        return load_geojson(text, str(path))
    if suffix == ".kml":
        return load_kml(text, str(path))
    if suffix == ".xml":
        return load_isoxml(text, str(path))
    raise LineLoadError(f"{path}: unknown line file type {suffix!r} (.geojson, .json, .kml, .xml)")


def _lonlat(c, where: str) -> tuple[float, float, float]:
    if not isinstance(c, (list, tuple)) or len(c) not in (2, 3):
        raise LineLoadError(f"{where}: expected [lon, lat(, h)], got {c!r}")
    lon, lat = _num(c[0], where), _num(c[1], where)
    h = _num(c[2], where) if len(c) == 3 else 0.0
    _check_latlon(lat, lon, where)
    return math.radians(lat), math.radians(lon), h


def load_geojson(text: str, src: str = "<geojson>") -> list[GuidanceLine]:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LineLoadError(f"{src}: not JSON: {exc}") from exc
    if not isinstance(doc, dict) or "type" not in doc:
        raise LineLoadError(f"{src}: top level is not a GeoJSON object")
    if doc["type"] == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise LineLoadError(f"{src}: FeatureCollection.features is not a list")
    elif doc["type"] == "Feature":
        feats = [doc]
    else:
        raise LineLoadError(f"{src}: top-level type {doc['type']!r}: expected Feature or FeatureCollection")
    lines = []
    for i, f in enumerate(feats):
        where = f"{src}: features[{i}]"
        if not isinstance(f, dict) or f.get("type") != "Feature":
            raise LineLoadError(f"{where}: not a Feature")
        props = f.get("properties") or {}
        if not isinstance(props, dict):
            raise LineLoadError(f"{where}.properties: not an object")
        geom = f.get("geometry")
        if not isinstance(geom, dict):
            raise LineLoadError(f"{where}.geometry: missing")
        if "name" in props:
            where = f"{where} ({props['name']})"
        lines.append(_from_shape(geom.get("type"), geom.get("coordinates"), props, where,
                                 lambda c, w: _lonlat(c, w)))
    return lines


def _from_shape(gtype, coords, props: dict, where: str, conv) -> GuidanceLine:
    name = str(props.get("name", ""))
    kind = str(props.get("type", "")).lower().replace("+", "plus")
    extend = _bool(props.get("extend", True), f"{where}.extend")
    if gtype == "LineString":
        if not isinstance(coords, list) or len(coords) < 2:
            raise LineLoadError(f"{where}: LineString needs >= 2 coordinates")
        pts = [conv(c, f"{where}.coordinates[{j}]") for j, c in enumerate(coords)]
        kind = kind or ("ab" if len(pts) == 2 else "curve")
        if kind == "ab":
            if len(pts) != 2:
                raise LineLoadError(f"{where}: an AB line has 2 points, got {len(pts)}")
            return _build("ab", where, name, a=pts[0], b=pts[1], extend=extend)
        if kind == "curve":
            return _build("curve", where, name, points=pts, extend=extend,
                          smooth=_bool(props.get("smooth", False), f"{where}.smooth"))
        raise LineLoadError(f"{where}: property type {kind!r} does not fit a LineString (ab, curve)")
    if gtype == "Point":
        p = conv(coords, f"{where}.coordinates")
        if kind in ("", "aplus") and "heading_deg" in props:
            return _build("aplus", where, name, a=p,
                          heading=math.radians(_num(props["heading_deg"], f"{where}.heading_deg")))
        if kind in ("", "pivot") and "radius" in props:
            return _build("pivot", where, name, centre=p, radius=_num(props["radius"], f"{where}.radius"),
                          clockwise=_bool(props.get("clockwise", True), f"{where}.clockwise"))
        raise LineLoadError(f"{where}: a Point needs a heading_deg (A+) or radius (pivot) property")
    raise LineLoadError(f"{where}: geometry type {gtype!r} not supported (LineString, Point)")


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def load_kml(text: str, src: str = "<kml>") -> list[GuidanceLine]:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise LineLoadError(f"{src}: not well-formed XML: {exc}") from exc
    lines = []
    marks = [e for e in root.iter() if _local(e.tag) == "Placemark"]
    if not marks:
        raise LineLoadError(f"{src}: no Placemark element")
    for i, pm in enumerate(marks):
        props: dict = {}
        geom = None
        for ch in pm.iter():
            t = _local(ch.tag)
            if t == "name" and ch is not pm and "name" not in props:
                props["name"] = (ch.text or "").strip()
            elif t == "Data":
                key = ch.get("name")
                val = next((v.text for v in ch if _local(v.tag) == "value"), None)
                if key:
                    props[key] = (val or "").strip()
            elif t in ("LineString", "Point", "Polygon", "LinearRing", "MultiGeometry") and geom is None:
                geom = ch
        where = f"{src}: Placemark[{i}]" + (f" ({props['name']})" if props.get("name") else "")
        if geom is None:
            raise LineLoadError(f"{where}: no LineString or Point")
        gtype = _local(geom.tag)
        if gtype not in ("LineString", "Point"):
            raise LineLoadError(f"{where}: {gtype} not supported (LineString, Point)")
        c_el = next((e for e in geom.iter() if _local(e.tag) == "coordinates"), None)
        if c_el is None or not (c_el.text or "").strip():
            raise LineLoadError(f"{where}.{gtype}.coordinates: missing")
        tuples = []
        for tok in c_el.text.split():
            parts = tok.split(",")
            tuples.append(parts)
        coords = tuples if gtype == "LineString" else tuples[0]
        if gtype == "Point" and len(tuples) != 1:
            raise LineLoadError(f"{where}.Point.coordinates: expected one coordinate tuple")
        lines.append(_from_shape(gtype, coords, props, f"{where}.{gtype}", lambda c, w: _lonlat(c, w)))
    return lines


_GPN_TYPES = {"1": "ab", "2": "aplus", "3": "curve", "4": "pivot"}


def load_isoxml(text: str, src: str = "TASKDATA.XML") -> list[GuidanceLine]:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise LineLoadError(f"{src}: not well-formed XML: {exc}") from exc
    if root.tag != "ISO11783_TaskData":
        raise LineLoadError(f"{src}: root element {root.tag!r}, expected ISO11783_TaskData")
    gpns = list(root.iter("GPN"))
    if not gpns:
        raise LineLoadError(f"{src}: no GPN (GuidancePattern) element")
    return [_gpn(g, f"{src}: GPN[A={g.get('A')!r}]") for g in gpns]


def _gpn(g: ET.Element, where: str) -> GuidanceLine:
    c = g.get("C")
    if c is None:
        raise LineLoadError(f"{where}: attribute C (GuidancePatternType) missing")
    if c == "5":
        raise LineLoadError(f"{where}: attribute C=5 (spiral) is not supported")
    kind = _GPN_TYPES.get(c)
    if kind is None:
        raise LineLoadError(f"{where}: attribute C={c!r} is not a GuidancePatternType (1-5)")
    name = g.get("B") or g.get("A") or ""
    ext = g.get("F")
    if ext is not None and ext not in ("1", "2", "3", "4"):
        raise LineLoadError(f"{where}: attribute F={ext!r} is not a GuidancePatternExtension (1-4)")
    extend = ext != "4"
    lsgs = [e for e in g if e.tag == "LSG"]
    if not lsgs:
        raise LineLoadError(f"{where}: no LSG (LineString) child")
    lsg = next((e for e in lsgs if e.get("A") == "5"), lsgs[0])
    lwhere = f"{where}/LSG[A={lsg.get('A')!r}]"
    if lsg.get("A") not in ("5", None):
        raise LineLoadError(f"{lwhere}: LineStringType {lsg.get('A')!r}, expected 5 (guidance pattern)")
    pts: list[tuple[int, tuple[float, float, float]]] = []
    for j, p in enumerate(e for e in lsg if e.tag == "PTN"):
        pw = f"{lwhere}/PTN[{j}]"
        try:
            ptype = int(p.get("A", "2"))
        except ValueError as exc:
            raise LineLoadError(f"{pw}: attribute A={p.get('A')!r} is not a PointType") from exc
        if p.get("C") is None or p.get("D") is None:
            raise LineLoadError(f"{pw}: attributes C (north) and D (east) are required")
        lat = _num(p.get("C"), f"{pw}@C")
        lon = _num(p.get("D"), f"{pw}@D")
        _check_latlon(lat, lon, pw)
        h = _num(p.get("E"), f"{pw}@E") / 1000.0 if p.get("E") is not None else 0.0
        pts.append((ptype, (math.radians(lat), math.radians(lon), h)))
    if not pts:
        raise LineLoadError(f"{lwhere}: no PTN (Point) element")

    def of_type(t):
        return [q for tt, q in pts if tt == t]

    if kind == "ab":
        a, b = of_type(6), of_type(7)
        if a and b:
            pa, pb = a[0], b[0]
        elif len(pts) >= 2:
            pa, pb = pts[0][1], pts[-1][1]
        else:
            raise LineLoadError(f"{lwhere}: an AB pattern needs two PTN points")
        return _build("ab", where, name, a=pa, b=pb, extend=extend)
    if kind == "aplus":
        a = of_type(6) or [pts[0][1]]
        if g.get("G") is None:
            raise LineLoadError(f"{where}: attribute G (heading) is required for an A+ pattern")
        return _build("aplus", where, name, a=a[0], heading=math.radians(_num(g.get("G"), f"{where}@G")))
    if kind == "curve":
        if len(pts) < 2:
            raise LineLoadError(f"{lwhere}: a curve pattern needs >= 2 PTN points")
        return _build("curve", where, name, points=[q for _, q in pts], extend=extend)
    # pivot
    centre = of_type(8)
    if not centre:
        raise LineLoadError(f"{lwhere}: a pivot pattern needs a PTN with A=8 (centre)")
    opt = g.get("D")
    if opt is not None and opt not in ("1", "2", "3"):
        raise LineLoadError(f"{where}: attribute D={opt!r} is not a GuidancePatternOptions (1-3)")
    if g.get("H") is not None:
        radius = _num(g.get("H"), f"{where}@H") / 1000.0
    else:
        a = of_type(6)
        if not a:
            raise LineLoadError(f"{where}: a pivot pattern needs attribute H (radius) or a PTN A=6 on the circle")
        try:
            line0 = PivotLine(centre[0], 1.0)
        except LineError as exc:
            raise LineLoadError(f"{lwhere}: {exc}") from exc
        pa = line0.to_plane(a[0][0], a[0][1])
        radius = float(math.hypot(pa[0], pa[1]))
    return _build("pivot", where, name, centre=centre[0], radius=radius, clockwise=opt != "2")
