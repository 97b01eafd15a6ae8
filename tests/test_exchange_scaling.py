"""The exchange's per-rank work follows what a rank sends, not the number of ranks (the
4,096-rank issue): each rank visits only the ranks it holds samples or items for."""
import numpy as np

import hybridvr
from hybridvr._scheme import ImageUnits, RankFrame
from hybridvr.demo import demo_tets
from hybridvr.parallel import SimulatedComm

RANKS = 48


def test_each_rank_visits_only_the_ranks_it_sends_to(monkeypatch):
    d = demo_tets(target_tets=20000, seed=2)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    kw = dict(width=160, height=128, samples=120)
    serial = hybridvr.render(mesh, "density", **kw)
    visits, per_rank = [0], []
    tiles_with_masks, outgoing = ImageUnits.tiles_with_masks, RankFrame.outgoing

    def counted_tiles_with_masks(self, units):
        visits[0] += 1
        return tiles_with_masks(self, units)

    def recorded_outgoing(self, *args, **kwargs):
        before = visits[0]
        messages = outgoing(self, *args, **kwargs)
        per_rank.append((visits[0] - before, sum(m is not None for m in messages)))
        return messages

    monkeypatch.setattr(ImageUnits, "tiles_with_masks", counted_tiles_with_masks)
    monkeypatch.setattr(RankFrame, "outgoing", recorded_outgoing)
    parallel = hybridvr.render(mesh, "density", comm=SimulatedComm(RANKS), **kw)
    np.testing.assert_array_equal(parallel.rgba.view(np.uint32), serial.rgba.view(np.uint32))
    assert len(per_rank) == RANKS
    assert sum(sent for _, sent in per_rank) > RANKS  # the ranks do exchange
    # One visit for the rank's own units, then one per rank it sends to; visiting every
    # rank with image units would be about RANKS each.
    assert [visited for visited, _ in per_rank] == [1 + sent for _, sent in per_rank]
    assert max(sent for _, sent in per_rank) < RANKS - 1
