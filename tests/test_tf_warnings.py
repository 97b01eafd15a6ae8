"""Warnings when the transfer function misses the data (hybridvr.transfer.misses_the_data,
and render()'s TransferFunctionWarning)."""

import re
import warnings

import numpy as np
import pytest

import hybridvr
from hybridvr import TransferFunction
from hybridvr.demo import demo_tets
from hybridvr.errors import TransferFunctionWarning
from hybridvr.parallel import SimulatedComm
from hybridvr.transfer import misses_the_data

DATA = (2.0, 5.0)


@pytest.mark.parametrize("tf, expected", [
    (TransferFunction(range=(10, 20)), r"^the colour range 10 \.\. 20 misses field 'T' \(range 2 \.\. 5\): every sample "
                                       r"gets the colour of its low end$"),
    (TransferFunction(range=(-3, 1)), r"^the colour range -3 \.\. 1 misses .*colour of its high end$"),
    (TransferFunction(colors=[(6, (1, 0, 0)), (7, (0, 0, 1))]), r"^the colour range 6 \.\. 7 misses field 'T'"),
    (TransferFunction(opacity=[(0.0, 0.2), (1.0, 0.7)]), r"^the opacity points 0 \.\. 1 miss field 'T' \(range 2 \.\. 5\): "
                                                         r"the opacity is 0\.7 everywhere$"),
    (TransferFunction(opacity=[(0.0, 0.0), (5.5, 0.0), (6.0, 1.0)]), r"^the opacity is 0 over all of field 'T' "
                                                                     r"\(range 2 \.\. 5\): nothing will show$"),
    (TransferFunction(opacity=[(0.0, 1.0), (10.0, 1.0)]), r"^the opacity is 1 over all of field 'T' .*outer surface"),
    (TransferFunction(opacity_range=(8, 9)), r"^the opacity is 0 over all of field 'T'"),  # the default ramp placed above
])
def test_each_miss_is_one_message(tf, expected):
    messages = misses_the_data(tf, DATA, field="T")
    assert len(messages) == 1
    assert re.match(expected, messages[0]), messages


@pytest.mark.parametrize("tf", [
    TransferFunction(),  # the default: viridis and a ramp over the data
    TransferFunction(range=(0, 100)),  # wider than the data, but overlapping it
    TransferFunction(range=(4, 10), opacity=[(4.9, 0.0), (6.0, 1.0)]),  # overlaps at the high end
    TransferFunction(opacity=[(0.0, 0.0), (2.5, 0.0), (3.0, 1.0), (4.0, 1.0), (4.5, 0.0)]),  # a band inside
    TransferFunction(opacity=[(-1.0, 1.0), (4.0, 1.0), (4.0, 0.0)]),  # opaque below 4, clear above
])
def test_a_function_that_shows_the_data_gives_no_message(tf):
    assert misses_the_data(tf, DATA, field="T") == []


def test_the_verdict_matches_the_opacity_over_the_whole_range():
    # Independent check: opacity evaluated densely over the data range.
    rng = np.random.default_rng(5)
    for _ in range(200):
        xs = np.sort(rng.uniform(0, 8, 3))
        alphas = rng.choice([0.0, 0.0, 1.0, 0.4], 3)
        tf = TransferFunction(opacity=list(zip(xs, alphas)))
        dense = tf.opacity(np.concatenate([np.linspace(*DATA, 4001), xs[(xs >= 2) & (xs <= 5)]]))
        messages = misses_the_data(tf, DATA, field="T")
        missed_sides = xs[-1] < DATA[0] or xs[0] > DATA[1]
        assert any("nothing will show" in m for m in messages) == (dense.max() == 0 and not missed_sides)
        assert any("outer surface" in m for m in messages) == (dense.min() == 1 and not missed_sides)
        assert any("opacity points" in m for m in messages) == missed_sides


def test_the_opacity_field_is_named_and_its_range_used():
    tf = TransferFunction(opacity=[(0.0, 0.0), (1.0, 1.0)])
    messages = misses_the_data(tf, (0.0, 1.0), (3.0, 4.0), field="T", opacity_field="rho")
    assert messages == ["the opacity points 0 .. 1 miss field 'rho' (range 3 .. 4): the opacity is 1 everywhere"]


def test_render_warns_once_per_job_at_the_callers_line():
    d = demo_tets(n=3)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    tf = TransferFunction(range=(10, 20))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        hybridvr.render(mesh, "density", transfer_function=tf, comm=SimulatedComm(3), width=16, height=12, samples=8)
        hybridvr.render(mesh, "density", width=16, height=12, samples=8)  # the default: no warning
    assert len(caught) == 1 and caught[0].category is TransferFunctionWarning
    assert str(caught[0].message).startswith("the colour range 10 .. 20 misses field 'density' (range ")
    assert caught[0].filename == __file__
