"""Tests of hybridvr.transfer: evaluation, tables, validation."""

import doctest
import json
import math
import re

import cmap
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hybridvr.transfer
from hybridvr.errors import InvalidParameterError, InvalidTransferFunctionError
from hybridvr.transfer import TransferFunction, TransferTables, default_unit_distance

RGB = [(0.0, (0.0, 0.0, 1.0)), (1.0, (1.0, 0.0, 0.0)), (3.0, (0.0, 1.0, 0.0))]
ALPHA = [(-1.0, 0.1), (1.0, 0.9), (2.0, 0.3)]


def lookup(table, domain, values):
    """The renderer's table look-up: linear between entries, clamped outside."""
    lo, hi = domain
    positions = np.linspace(lo, hi, len(table))
    if table.ndim == 1:
        return np.interp(values, positions, table)
    return np.stack([np.interp(values, positions, table[:, c]) for c in range(3)], axis=-1)


def test_doctests():
    assert doctest.testmod(hybridvr.transfer).failed == 0


# --- evaluation -------------------------------------------------------------

def test_clamped_outside_control_points():
    tf = TransferFunction(colors=RGB, opacity=ALPHA)
    rgb, alpha = tf.evaluate([-100.0, -1.0, 3.0, 1e9, -np.inf, np.inf])
    np.testing.assert_array_equal(rgb[[0, 4]], [[0, 0, 1]] * 2)
    np.testing.assert_array_equal(rgb[[2, 3, 5]], [[0, 1, 0]] * 3)
    np.testing.assert_array_equal(alpha, [0.1, 0.1, 0.3, 0.3, 0.1, 0.3])


def test_linear_between_control_points():
    tf = TransferFunction(colors=RGB, opacity=ALPHA)
    x = np.array([0.25, 0.5, 2.0, 2.5])
    np.testing.assert_allclose(tf.color(x), [[0.25, 0, 0.75], [0.5, 0, 0.5],
                                             [0.5, 0.5, 0], [0.25, 0.75, 0]])
    np.testing.assert_allclose(tf.opacity([0.0, 1.5, 1.0]), [0.5, 0.6, 0.9])
    np.testing.assert_array_equal(tf.color(np.array([0.0, 1.0])), [[0, 0, 1], [1, 0, 0]])


def test_repeated_value_is_a_step_taking_the_last_point():
    tf = TransferFunction(opacity=[(0.0, 0.0), (1.0, 0.2), (1.0, 0.8), (2.0, 1.0)])
    np.testing.assert_allclose(tf.opacity([0.5, 0.999999, 1.0, 1.5]), [0.1, 0.2, 0.8, 0.9], atol=1e-5)
    # A step at the very ends still clamps to the outer points.
    tf = TransferFunction(opacity=[(0.0, 0.3), (0.0, 0.6), (1.0, 0.6), (1.0, 0.1)])
    np.testing.assert_allclose(tf.opacity([-1.0, 0.0, 0.5, 1.0, 2.0]), [0.3, 0.6, 0.6, 0.1, 0.1])


def test_single_control_point_is_constant():
    tf = TransferFunction(colors=[(2.0, (0.2, 0.4, 0.6))], opacity=[(5.0, 0.25)])
    np.testing.assert_allclose(tf.color([-10.0, 2.0, 10.0]), [[0.2, 0.4, 0.6]] * 3)
    np.testing.assert_allclose(tf.opacity([-10.0, 10.0]), [0.25, 0.25])


def test_default_ramp_over_given_or_own_opacity_range():
    ramp = TransferFunction().opacity([-1.0, 2.0, 3.0, 4.5, 6.0, 9.0], (2.0, 6.0))
    np.testing.assert_allclose(ramp, [0.0, 0.0, 0.25, 0.625, 1.0, 1.0])
    tf = TransferFunction(opacity_range=(0.0, 1.0))
    np.testing.assert_allclose(tf.opacity([0.5], (100.0, 200.0)), [0.5])  # its own range wins
    assert tf.to_dict()["opacity"] is None


def test_named_colormap_matches_cmap_over_range():
    tf = TransferFunction(colormap="viridis")
    values = np.linspace(-5.0, 15.0, 101)
    expected = cmap.Colormap("viridis")(np.clip((values + 5.0) / 20.0, 0, 1), N=2**16)[:, :3]
    np.testing.assert_allclose(tf.color(values, (-5.0, 15.0)), expected, atol=1e-3)
    own = TransferFunction(colormap="inferno", range=(0.0, 1.0))
    np.testing.assert_allclose(own.color([0.25], (-100.0, 100.0)),
                               cmap.Colormap("inferno")([0.25], N=2**16)[:, :3], atol=1e-3)


def test_colormap_object_and_arrays():
    from_obj = TransferFunction(colormap=cmap.Colormap("gray"))
    np.testing.assert_allclose(from_obj.color([0.25], (0.0, 1.0)), [[0.25] * 3])
    rgba = [[0, 0, 0, 0.0], [1, 0.5, 0, 1.0], [1, 1, 1, 0.5]]
    from_array = TransferFunction(colormap=np.array(rgba))
    np.testing.assert_allclose(from_array.color([0.0, 0.5, 1.0, 2.0], (0.0, 2.0)),
                               [[0, 0, 0], [0.5, 0.25, 0], [1, 0.5, 0], [1, 1, 1]])
    np.testing.assert_allclose(TransferFunction(colormap=[[0.1, 0.2, 0.3]]).color([7.0], (0, 1)),
                               [[0.1, 0.2, 0.3]])


def test_categorical_colormap_keeps_its_bins():
    tf = TransferFunction(colormap="tab10")
    centres = (np.arange(10) + 0.5) / 10
    np.testing.assert_allclose(tf.color(centres, (0.0, 1.0)), cmap.Colormap("tab10")(centres)[:, :3])


def test_explicit_points_ignore_ranges():
    tf = TransferFunction(colors=RGB, opacity=ALPHA, range=(100.0, 200.0), opacity_range=(5.0, 6.0))
    np.testing.assert_allclose(tf.color([0.5]), [[0.5, 0, 0.5]])
    np.testing.assert_allclose(tf.opacity([0.0]), [0.5])


def test_nan_values_are_transparent_black():
    rgb, alpha = TransferFunction(colors=RGB, opacity=ALPHA).evaluate([np.nan, 0.5])
    np.testing.assert_array_equal(rgb[0], [0, 0, 0])
    assert alpha[0] == 0.0 and alpha[1] > 0


def test_shapes_follow_values():
    rgb, alpha = TransferFunction().evaluate(np.zeros((4, 5)), (0, 1), (0, 1))
    assert rgb.shape == (4, 5, 3) and alpha.shape == (4, 5)
    assert rgb.dtype == alpha.dtype == np.float64


def test_degenerate_range_maps_to_the_middle():
    tf = TransferFunction(colormap="gray")
    rgb, alpha = tf.evaluate([-1.0, 3.0, 7.0], (3.0, 3.0), (3.0, 3.0))
    np.testing.assert_allclose(rgb, [[0.5] * 3] * 3)
    np.testing.assert_allclose(alpha, [0.5] * 3)


def test_missing_field_range_is_a_parameter_error():
    with pytest.raises(InvalidParameterError, match=r"color_range = None: .*global \(min, max\)"):
        TransferFunction().color([0.0])
    with pytest.raises(InvalidParameterError, match=r"opacity_range = \(2\.0, 1\.0\): min must"):
        TransferFunction().opacity([0.0], (2.0, 1.0))
    TransferFunction(colors=RGB, opacity=ALPHA).evaluate([0.0])  # needs no range


# --- tables -----------------------------------------------------------------

@pytest.mark.parametrize("kw, crange, orange", [
    ({}, (-2.0, 5.0), (-2.0, 5.0)),
    ({"colormap": "coolwarm", "range": (0.0, 1.0), "opacity_range": (0.2, 0.4)}, None, None),
    ({"colormap": "turbo"}, (1e6, 1e6 + 3), (1e6, 1e6 + 3)),
    ({"colors": RGB, "opacity": ALPHA}, None, None),
])
def test_tables_agree_with_evaluate(kw, crange, orange):
    tf = TransferFunction(**kw)
    t = tf.tables(crange, orange)
    assert isinstance(t, TransferTables)
    assert t.color_table.shape == (4096, 3) and t.color_table.dtype == np.float32
    assert t.opacity_table.shape == (4096,) and t.opacity_table.dtype == np.float32
    lo = min(t.color_domain[0], t.opacity_domain[0])
    hi = max(t.color_domain[1], t.opacity_domain[1])
    values = np.random.default_rng(0).uniform(lo - (hi - lo), hi + (hi - lo), 5000)
    rgb, alpha = tf.evaluate(values, crange, orange)
    np.testing.assert_allclose(lookup(t.color_table, t.color_domain, values), rgb, atol=1e-3)
    np.testing.assert_allclose(lookup(t.opacity_table, t.opacity_domain, values), alpha, atol=1e-3)


def test_table_entries_sit_on_the_domain_grid():
    tf = TransferFunction(colors=RGB, opacity=ALPHA)
    t = tf.tables(size=7)
    assert t.color_domain == (0.0, 3.0) and t.opacity_domain == (-1.0, 2.0)
    np.testing.assert_allclose(t.opacity_table, tf.opacity(np.linspace(-1.0, 2.0, 7)), atol=1e-7)
    np.testing.assert_allclose(t.color_table, tf.color(np.linspace(0.0, 3.0, 7)), atol=1e-7)
    with pytest.raises(ValueError):
        t.opacity_table[0] = 1.0  # the tables are shared, so they are read-only


def test_table_domains():
    assert TransferFunction().tables((1.0, 4.0), (2.0, 3.0)).color_domain == (1.0, 4.0)
    t = TransferFunction(range=(0.0, 10.0), opacity_range=(5.0, 6.0)).tables((1.0, 4.0), (2.0, 3.0))
    assert (t.color_domain, t.opacity_domain) == ((0.0, 10.0), (5.0, 6.0))


def test_degenerate_domain_is_widened_and_constant():
    t = TransferFunction().tables((2.0, 2.0), (2.0, 2.0), size=16)
    assert t.color_domain == t.opacity_domain == (1.5, 2.5)
    np.testing.assert_array_equal(t.opacity_table, np.full(16, 0.5, np.float32))
    assert np.ptp(t.color_table, axis=0).max() == 0
    t = TransferFunction(opacity=[(3.0, 0.7)], colors=[(3.0, (1, 0, 0))]).tables()
    assert t.opacity_domain == (2.5, 3.5)
    assert np.all(t.opacity_table == np.float32(0.7))


@pytest.mark.parametrize("size", [1, 0, -3, 2.5, "10", True])
def test_bad_table_size(size):
    with pytest.raises(InvalidParameterError, match=r"size = .*: must be an integer >= 2"):
        TransferFunction().tables((0, 1), (0, 1), size=size)


# --- validation -------------------------------------------------------------

@pytest.mark.parametrize("kw, match", [
    ({"opacity": [(0, 0), (0.2, 0.5), (0.5, 1.3)]},
     re.escape("opacity[2] = (0.5, 1.3): opacity must be in [0, 1]")),
    ({"opacity": [(0, 0), (0.2, -0.1)]}, re.escape("opacity[1] = (0.2, -0.1): opacity must be in")),
    ({"opacity": [(1.0, 0.0), (0.5, 1.0)]},
     re.escape("opacity[1] = (0.5, 1.0): control points must be sorted by value (non-decreasing), "
               "but the previous value is 1.0")),
    ({"colors": [(0, (0, 0, 0)), (2, (0, 0, 0)), (1, (1, 1, 1))]}, r"colors\[2\] = .*sorted"),
    ({"colors": [(0, (0, 1.5, 0))]}, re.escape("colors[0] = (0, (0, 1.5, 0)): colour components must be in [0, 1]")),
    ({"colors": [(0, (0, float("nan"), 0))]}, r"colors\[0\] = .*must not be NaN"),
    ({"opacity": [(0, float("nan"))]}, r"opacity\[0\] = \(0, nan\): opacity must not be NaN"),
    ({"opacity": [(float("nan"), 0.5)]}, r"opacity\[0\] = \(nan, 0\.5\): value must be a finite"),
    ({"colors": [(math.inf, (0, 0, 0))]}, r"colors\[0\] = .*value must be a finite"),
    ({"opacity": [(0, 0.5, 1.0)]}, r"opacity\[0\] = \(0, 0\.5, 1\.0\): expected a \(value, alpha\) pair"),
    ({"opacity": [0.5]}, r"opacity\[0\] = 0\.5: expected a \(value, alpha\)"),
    ({"opacity": [("a", 0.5)]}, r"opacity\[0\] = \('a', 0\.5\): expected"),
    ({"colors": [(0, (1, 0))]}, re.escape("colors[0] = (0, (1, 0)): expected a (value, (r, g, b)) pair")),
    ({"colors": [(0, 0.5)]}, r"colors\[0\] = .*\(r, g, b\)"),
    ({"colors": []}, re.escape("colors = []: need at least one control point")),
    ({"opacity": []}, re.escape("opacity = []: need at least one control point")),
    ({"opacity": 0.5}, r"opacity = 0\.5: expected a list"),
    ({"range": (2.0, 1.0)}, re.escape("range = (2.0, 1.0): min must not exceed max")),
    ({"range": (0.0, math.inf)}, re.escape("range = (0.0, inf): both ends must be finite")),
    ({"opacity_range": (float("nan"), 1)}, r"opacity_range = \(nan, 1\): both ends"),
    ({"opacity_range": (1, 2, 3)}, r"opacity_range = \(1, 2, 3\): expected a \(min, max\) pair"),
    ({"unit_distance": 0.0}, re.escape("unit_distance = 0.0: must be a finite number > 0")),
    ({"unit_distance": -2}, r"unit_distance = -2: must be"),
    ({"unit_distance": math.nan}, r"unit_distance = nan: must be"),
    ({"colormap": "viridiss"}, r"colormap = 'viridiss': unknown colormap name; did you mean 'viridis'.*"
                               r"valid names include 'viridis', 'inferno'"),
    ({"colormap": "no-such-map"}, r"unknown colormap name; valid names include 'viridis'"),
    ({"colormap": [[0, 0, 2.0]]}, re.escape("colormap[0] = (0.0, 0.0, 2.0): colour components must be")),
    ({"colormap": [[0, 0, 0], [0, np.nan, 0]]}, r"colormap\[1\] = \(0\.0, nan, 0\.0\)"),
    ({"colormap": np.zeros((4, 2))}, r"colormap = <array of shape \(4, 2\)>: expected"),
    ({"colormap": 3}, r"colormap = 3: expected a cmap name"),
])
def test_validation_errors(kw, match):
    with pytest.raises(InvalidTransferFunctionError, match=match):
        TransferFunction(**kw)


def test_errors_are_value_errors_and_options_keyword_only():
    assert issubclass(InvalidTransferFunctionError, ValueError)
    with pytest.raises(TypeError):
        TransferFunction("viridis")


def test_non_decreasing_and_numpy_inputs_are_accepted():
    tf = TransferFunction(opacity=np.array([[0.0, 0.0], [0.0, 1.0], [np.float32(2), 1.0]]),
                          colors=[(np.int64(0), np.array([0.0, 0.5, 1.0]))], range=[0, 1],
                          unit_distance=np.float64(0.5))
    assert tf.opacity_points == ((0.0, 0.0), (0.0, 1.0), (2.0, 1.0))
    assert tf.colors == ((0.0, (0.0, 0.5, 1.0)),)
    assert tf.range == (0.0, 1.0) and tf.unit_distance == 0.5


# --- presets, repr, to_dict, unit distance ----------------------------------

def test_presets():
    assert TransferFunction.preset("default").to_dict() == TransferFunction().to_dict()
    thermal = TransferFunction.preset("thermal", opacity_range=(0, 1))
    assert thermal.colormap == "inferno" and thermal.opacity_range == (0.0, 1.0)
    assert set(TransferFunction.PRESETS) >= {"default", "thermal"}
    with pytest.raises(InvalidTransferFunctionError, match=r"preset = 'nope': .*'default', 'thermal'"):
        TransferFunction.preset("nope")


def test_to_dict_round_trips_through_json():
    for tf in (TransferFunction(colors=RGB, opacity=ALPHA, unit_distance=0.2),
               TransferFunction(colormap="coolwarm", range=(1, 2), opacity_range=(0, 3)),
               TransferFunction(colormap=[[0, 0, 0], [1, 1, 1]])):
        d = json.loads(json.dumps(tf.to_dict()))
        assert TransferFunction(**d).to_dict() == tf.to_dict()
        np.testing.assert_array_equal(TransferFunction(**d).tables((0, 1), (0, 1)).color_table,
                                      tf.tables((0, 1), (0, 1)).color_table)


def test_repr():
    assert repr(TransferFunction()) == "TransferFunction(colormap='viridis')"
    r = repr(TransferFunction(opacity=[(0, 0), (1, 0.5)], range=(0, 1), unit_distance=0.1))
    assert r == ("TransferFunction(colormap='viridis', opacity=((0.0, 0.0), (1.0, 0.5)), "
                 "range=(0.0, 1.0), unit_distance=0.1)")
    many = TransferFunction(opacity=[(i, 0.1) for i in range(10)], colormap=np.zeros((5, 3)))
    assert repr(many) == "TransferFunction(colormap=<5 colours>, opacity=<10 points from 0.0 to 9.0>)"


def test_default_unit_distance():
    assert default_unit_distance((0, 30, 0, 40, 0, 0)) == pytest.approx(0.5)
    assert default_unit_distance(np.array([[0, 0, 0], [3, 4, 12]])) == pytest.approx(0.13)
    assert default_unit_distance((1, 1, 2, 2, 3, 3)) == 1.0
    for bad in [(0, 1, 0, 1), (1, 0, 0, 1, 0, 1), (0, np.inf, 0, 1, 0, 1), "abc"]:
        with pytest.raises(InvalidParameterError, match="bounds = "):
            default_unit_distance(bad)


# --- properties -------------------------------------------------------------

_finite = st.floats(-1e6, 1e6, allow_nan=False)
_alpha = st.floats(0.0, 1.0)


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(st.lists(st.tuples(_finite, _alpha), min_size=1, max_size=8),
       st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=50))
def test_opacity_always_in_unit_interval(points, values):
    points.sort(key=lambda p: p[0])
    tf = TransferFunction(opacity=points)
    alpha = tf.opacity(np.array(values))
    assert alpha.shape == (len(values),)
    assert np.all((alpha >= 0.0) & (alpha <= 1.0))
    lo, hi = min(a for _, a in points), max(a for _, a in points)
    finite = np.isfinite(values)
    assert np.all((alpha[finite] >= lo - 1e-12) & (alpha[finite] <= hi + 1e-12))
    table = tf.tables((0.0, 1.0), size=64).opacity_table
    assert np.all((table >= 0.0) & (table <= 1.0))
