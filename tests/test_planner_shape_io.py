"""Shape input: formats, orientation, SVG flattening and y flip, every refusal."""
import json

import numpy as np
import pytest
from shapely.geometry import Polygon

from host_planner import shape_io
from host_planner.shape_io import (
    ShapeError,
    builtin_shape,
    builtin_shape_names,
    load_shape,
    parse_shape_text,
)

SQ_CW = [[0, 0], [0, 2], [3, 2], [3, 0], [0, 0]]  # clockwise on purpose
POLY = {"type": "Polygon", "coordinates": [SQ_CW]}


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "obj",
    [
        POLY,
        {"type": "Feature", "properties": {}, "geometry": POLY},
        {"type": "FeatureCollection",
         "features": [{"type": "Feature", "properties": {}, "geometry": POLY}]},
        {"type": "MultiPolygon", "coordinates": [[SQ_CW]]},
    ],
)
def test_geojson_variants_give_ccw_polygon(tmp_path, obj):
    p = load_shape(_write(tmp_path, "s.geojson", json.dumps(obj)))
    assert isinstance(p, Polygon)
    assert p.exterior.is_ccw
    assert p.area == pytest.approx(6.0)


def test_wkt_file_and_text_and_sniffing(tmp_path):
    wkt = "POLYGON ((0 0, 0 2, 3 2, 3 0, 0 0))"
    assert load_shape(_write(tmp_path, "s.wkt", wkt)).area == pytest.approx(6)
    assert load_shape(_write(tmp_path, "s.txt", wkt)).exterior.is_ccw  # sniffed
    assert parse_shape_text(wkt).area == pytest.approx(6)
    assert load_shape(_write(tmp_path, "noext", json.dumps(POLY))).area == pytest.approx(6)


def test_svg_circle_path_flattened_within_tolerance(tmp_path):
    svg = (
        '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 200 200">'
        '<path d="M 150 100 A 50 50 0 0 1 50 100 A 50 50 0 0 1 150 100 Z"/></svg>'
    )
    p = load_shape(_write(tmp_path, "c.svg", svg))
    assert p.exterior.is_ccw
    assert p.area == pytest.approx(np.pi * 50**2, rel=1e-3)
    radii = np.hypot(*(np.asarray(p.exterior.coords) - [100, -100]).T)
    assert np.abs(radii - 50).max() < 0.05  # on the circle, centre flipped to y = -100
    assert len(p.exterior.coords) > 40


def test_svg_y_axis_flipped_not_mirrored(tmp_path):
    # on screen: right angle at the top-left corner (0,0); legs to the right and down
    svg = ('<svg xmlns="http://www.w3.org/2000/svg"><g transform="translate(5,7)">'
           '<polygon points="0,0 10,0 0,5"/></g></svg>')
    p = load_shape(_write(tmp_path, "t.svg", svg))
    c = np.asarray(p.exterior.coords)[:-1]
    top_left = c[np.lexsort((-c[:, 1], c[:, 0]))][0]
    assert tuple(top_left) == (5.0, -7.0)  # the right angle stays at the top-left
    assert c[:, 1].max() == -7.0 and c[:, 1].min() == -12.0


def test_svg_cubic_and_rect(tmp_path):
    svg = '<svg xmlns="http://www.w3.org/2000/svg"><rect x="1" y="2" width="4" height="3"/></svg>'
    assert load_shape(_write(tmp_path, "r.svg", svg)).area == pytest.approx(12)
    svg = ('<svg xmlns="http://www.w3.org/2000/svg">'
           '<path d="M0 0 C 10 -10 20 10 30 0 L 30 20 L 0 20 Z"/></svg>')
    p = load_shape(_write(tmp_path, "b.svg", svg))
    assert p.is_valid and p.exterior.is_ccw and len(p.exterior.coords) > 10


SVG = '<svg xmlns="http://www.w3.org/2000/svg">'
BAD = [
    ("missing", None, "no such file"),
    ("bad.geojson", '{"type": "Polygon", "coordinates": [[[0,0],[1,0]', "bad JSON"),
    ("empty.geojson", "", "empty"),
    ("empty.wkt", "POLYGON EMPTY", "empty"),
    ("emptyfc.geojson", json.dumps({"type": "FeatureCollection", "features": []}), "empty"),
    ("multi.geojson", json.dumps({"type": "MultiPolygon",
                                  "coordinates": [[SQ_CW], [[[5, 5], [6, 5], [6, 6], [5, 5]]]]}),
     "multi-part"),
    ("two.geojson", json.dumps({"type": "FeatureCollection",
                                "features": [{"type": "Feature", "geometry": POLY}] * 2}),
     "multi-part"),
    ("bowtie.wkt", "POLYGON ((0 0, 2 2, 2 0, 0 2, 0 0))", "Self-intersection"),
    ("line.wkt", "LINESTRING (0 0, 1 1)", "not a polygon"),
    ("point.geojson", json.dumps({"type": "Point", "coordinates": [0, 0]}), "not a polygon"),
    ("garbage.txt", "hello world", "unknown shape format"),
    ("badwkt.wkt", "POLYGON ((0 0, 1 1", "bad WKT"),
    ("open.svg", SVG + '<path d="M0 0 L 10 0 L 10 10"/></svg>', "not closed"),
    ("twopaths.svg", SVG + '<path d="M0 0 L1 0 L1 1 Z"/><path d="M5 5 L6 5 L6 6 Z"/></svg>',
     "2 shapes"),
    ("nopath.svg", SVG + '</svg>', "empty"),
    ("svgmulti.svg", SVG + '<path d="M0 0 L1 0 L1 1 Z M5 5 L6 5 L6 6 Z"/></svg>', "multi-part"),
]


@pytest.mark.parametrize("name,text,needle", BAD, ids=[b[0] for b in BAD])
def test_refusals_are_one_line_shape_errors(tmp_path, name, text, needle):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(ShapeError) as ei:
        load_shape(path)
    msg = str(ei.value)
    assert needle in msg
    assert "\n" not in msg


def test_holes_are_read_and_can_be_refused(tmp_path, monkeypatch):
    wkt = "POLYGON ((0 0, 10 0, 10 10, 0 10, 0 0), (2 2, 2 4, 4 4, 4 2, 2 2))"
    p = parse_shape_text(wkt)
    assert len(p.interiors) == 1 and p.exterior.is_ccw and not p.interiors[0].is_ccw
    svg = tmp_path / "hole.svg"
    svg.write_text('<svg xmlns="http://www.w3.org/2000/svg">'
                   '<path d="M0 0 L10 0 L10 10 L0 10 Z M2 2 L4 2 L4 4 L2 4 Z"/></svg>')
    q = load_shape(svg)
    assert len(q.interiors) == 1 and abs(q.area - 96.0) < 1e-9
    with pytest.raises(ShapeError, match=r"1 hole\(s\); holes are not allowed here"):
        parse_shape_text(wkt, allow_holes=False)
    monkeypatch.setattr(shape_io, "HOLES_SUPPORTED", False)
    with pytest.raises(ShapeError, match="hole"):
        parse_shape_text(wkt)


def test_builtin_shapes():
    names = builtin_shape_names()
    assert {"default", "disc", "crescent", "ell", "annulus"} <= set(names)
    for n in names:
        p = builtin_shape(n)
        assert p.is_valid and p.exterior.is_ccw
        assert len(p.interiors) == (n == "annulus") and all(not r.is_ccw for r in p.interiors)
    d = builtin_shape("default")
    assert d.convex_hull.area > d.area * 1.015  # concave
    with pytest.raises(ShapeError, match="no built-in shape"):
        builtin_shape("nope")
