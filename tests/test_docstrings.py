"""The Examples in every public module's docstrings run and give what they show."""

import doctest
import importlib

import pytest

MODULES = ["hybridvr.camera", "hybridvr.mesh", "hybridvr.render", "hybridvr._memory", "hybridvr.transfer", "hybridvr.npz",
           "hybridvr.points", "hybridvr.curvilinear", "hybridvr.rectilinear", "hybridvr._kernel",
           "hybridvr.result", "hybridvr.demo", "hybridvr.parallel.simulated", "hybridvr.parallel.partition",
           "hybridvr._scheme", "hybridvr.io", "hybridvr.io.meshes", "hybridvr.io.arrays", "hybridvr.io.hdf5",
           "hybridvr.io.lammps", "hybridvr.io.text", "hybridvr.io.pieces", "hybridvr.io.nifti", "hybridvr.io.exodus",
           "hybridvr.cli.info", "hybridvr.clip", "hybridvr.overlay", "hybridvr.categories", "hybridvr.nearest",
           "hybridvr.cli.category_legend"]


@pytest.mark.parametrize("name", MODULES)
def test_examples(name):
    module = importlib.import_module(name)
    failures, attempted = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert failures == 0
    if name not in ("hybridvr.result", "hybridvr.demo"):
        assert attempted > 0, f"{name} has no examples"
