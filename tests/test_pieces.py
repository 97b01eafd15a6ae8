"""The sampler interface (hybridvr._pieces.PieceSampler): every sampler implements all of
it, and the items a rank receives come back as one type, Received, whatever the sampler."""

import numpy as np
import pytest

import hybridvr
from hybridvr import _pieces, _scheme
from hybridvr.demo import demo_grid, demo_points, demo_tets
from hybridvr.parallel import SimulatedComm

SAMPLERS = (_pieces.MeshPiece, _pieces.GridPiece, _pieces.KernelPiece)


@pytest.mark.parametrize("cls", SAMPLERS)
def test_every_sampler_implements_the_whole_interface(cls):
    assert issubclass(cls, _pieces.PieceSampler)
    assert not cls.__abstractmethods__


def test_a_sampler_without_probe_cannot_be_made():
    methods = {name: (lambda self, *a: None) for name in
               ("all_footprints", "stage1", "footprints", "packet", "unpack", "works")}
    Incomplete = type("Incomplete", (_pieces.PieceSampler,), {"num_items": property(lambda self: 0), **methods})
    with pytest.raises(TypeError, match="abstract method.*probe"):
        Incomplete()


def _tets():
    d = demo_tets(target_tets=2000)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])


@pytest.mark.parametrize("data, sampler", [(_tets, "raster"), (demo_grid, "direct"), (demo_points, "kernel")])
def test_received_items_are_one_type_and_counted(data, sampler, monkeypatch):
    received = []
    original = _scheme.RankFrame.incoming

    def spy(self, messages):
        original(self, messages)
        received.extend(self.received)

    monkeypatch.setattr(_scheme.RankFrame, "incoming", spy)
    data = data()
    kw = dict(width=40, height=32, samples=40, sampler=sampler, large_element_samples=0)
    serial = hybridvr.render(data, "density", **kw)
    result = hybridvr.render(data, "density", comm=SimulatedComm(3), **kw)
    if sampler == "kernel":  # sums of weights in another order (DESIGN: within 1/255)
        assert np.abs(result.rgba - serial.rgba).max() <= 1 / 255
    else:
        assert result.rgba.tobytes() == serial.rgba.tobytes()
    assert received and all(isinstance(items, _pieces.Received) for _, items in received)
    counts = sum(items.count for _, items in received)
    assert counts == result.stats["elements_received"] == result.stats["elements_sent"] > 0
    if sampler == "direct":  # a list of bricks: one core grid each
        assert all(len(items.items) == items.count for _, items in received)
