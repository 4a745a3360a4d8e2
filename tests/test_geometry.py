"""Domain, regions, boundary segments and interfaces (sphpetsc.geometry)."""

import numpy as np
import pytest
from shapely.geometry import Polygon

from sphpetsc.errors import InputError
from sphpetsc.scene.geometry import Domain, GeometryError

L_SHAPE = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]


def test_rectangle_sides_and_orientation():
    d = Domain.rectangle(0, 0, 2, 1)
    assert d.area == pytest.approx(2.0)
    assert d.is_convex
    assert d.boundary_names == ("bottom", "right", "top", "left")
    # outward normal (t_y, -t_x) of the bottom side points down
    (a, b) = np.asarray(d.boundary("bottom").lines[0].coords)
    t = b - a
    assert np.allclose(np.array([t[1], -t[0]]) / np.hypot(*t), [0, -1])


def test_non_convex_domain_and_regions():
    d = Domain(L_SHAPE, regions={"low": [(0, 0), (2, 0), (2, 0.5), (0, 0.5)],
                                 "rest": lambda x, y: y >= 0.5})
    assert not d.is_convex
    assert d.area == pytest.approx(3.0)
    pts = np.array([[0.5, 0.25], [0.5, 1.5], [1.5, 0.75], [1.5, 1.5]])
    assert d.contains(pts).tolist() == [True, True, True, False]
    assert d.region_ids(pts[:3]).tolist() == [0, 1, 1]
    assert d.region_area("low") == pytest.approx(1.0)
    assert d.region_area("rest") == pytest.approx(2.0, rel=1e-2)


def test_boundary_by_polyline_and_predicate():
    d = Domain(L_SHAPE, boundaries={"notch": [(2, 1), (1, 1), (1, 2)],
                                    "bottom": lambda x, y: y < 1e-12})
    assert d.boundary("notch").length == pytest.approx(2.0)
    assert d.boundary("bottom").length == pytest.approx(2.0)
    # the notch polyline was given in boundary order; reversing it gives the same segment
    r = Domain(L_SHAPE, boundaries={"notch": [(1, 2), (1, 1), (2, 1)]})
    assert np.allclose(r.boundary("notch").lines[0].coords, d.boundary("notch").lines[0].coords)
    tags = d.boundary_tags(np.array([[1.5, 0.95], [0.5, 0.05], [0.5, 0.5]]), 0.1)
    assert tags.tolist() == [1, 2, 0]


def test_interface_cuts_pairs():
    d = Domain.rectangle(0, 0, 2, 1, interfaces={"pile": [(1, 0.2), (1, 1)]})
    xi = np.array([[0.9, 0.5], [0.9, 0.1], [0.2, 0.5]])
    xj = np.array([[1.1, 0.5], [1.1, 0.1], [0.4, 0.5]])
    assert d.pair_crosses_interface(xi, xj).tolist() == [True, False, False]


def test_distance_to_boundary():
    d = Domain(L_SHAPE)
    pts = np.array([[0.5, 0.5], [1.5, 0.9], [0.9, 1.5]])
    assert np.allclose(d.distance_to_boundary(pts), [0.5, 0.1, 0.1])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"polygons": [(0, 0), (1, 1), (1, 0), (0, 1)]}, "domain polygon 0: invalid"),
        ({"polygons": [(0, 0), (1, 0), (2, 0)]}, "empty"),
        ({"polygons": []}, "no polygons"),
        ({"polygons": L_SHAPE, "regions": {"far": [(5, 5), (6, 5), (6, 6)]}},
         "region 'far' lies outside"),
        ({"polygons": L_SHAPE, "regions": {"bow": [(0, 0), (1, 1), (1, 0), (0, 1)]}},
         "region 'bow': invalid"),
        ({"polygons": L_SHAPE, "boundaries": {"sky": lambda x, y: y > 5}},
         "boundary 'sky': the predicate selects no"),
        ({"polygons": L_SHAPE, "boundaries": {"diag": [(0, 0), (1, 1)]}},
         "boundary 'diag': the polyline does not lie"),
        ({"polygons": L_SHAPE, "interfaces": {"pile": [(5, 0), (5, 1)]}},
         "interface 'pile' lies outside"),
    ],
)
def test_bad_input_names_the_offender(kwargs, match):
    polygons = kwargs.pop("polygons")
    with pytest.raises(GeometryError, match=match):
        Domain(polygons, **kwargs)
    assert issubclass(GeometryError, InputError) and issubclass(GeometryError, ValueError)


def test_unknown_names_list_valid_ones():
    d = Domain.rectangle(0, 0, 1, 1)
    with pytest.raises(GeometryError, match="bottom, right, top, left"):
        d.boundary("bottm")
    with pytest.raises(GeometryError, match="regions of this domain: domain"):
        d.region("clay")


def test_multipolygon_with_hole():
    outer = Polygon([(0, 0), (4, 0), (4, 4), (0, 4)], holes=[[(1, 1), (2, 1), (2, 2), (1, 2)]])
    d = Domain([outer, [(5, 0), (6, 0), (6, 1), (5, 1)]])
    assert d.area == pytest.approx(16 - 1 + 1)
    assert d.contains(np.array([[1.5, 1.5], [5.5, 0.5], [4.5, 0.5]])).tolist() == [False, True,
                                                                                   False]
