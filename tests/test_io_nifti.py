"""Tests of hybridvr.io.nifti: NIfTI images written with nibabel read back exactly (after
nibabel's scaling), placed by their affine (flips reversed, permutations transposed,
oblique affines as curvilinear grids), render like the equivalent in-memory grid, and
damaged or mislabelled files are ReadErrors naming the file."""

import gzip
import sys

import nibabel as nib
import numpy as np
import pytest

import hybridvr
from hybridvr import io as hio
from hybridvr.curvilinear import CurvilinearGrid
from hybridvr.errors import FieldError, MissingDependencyError, ReadError
from hybridvr.rectilinear import RectilinearGrid


RENDER = dict(width=64, height=64, samples=64)


def phantom(shape=(14, 12, 10), dtype=np.float32):
    """A smooth blob, not symmetric along any axis (so flips and transposes show)."""
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, n) for n in shape], indexing="ij")
    values = np.exp(-3.0 * ((x - 0.3) ** 2 + 2 * (y + 0.2) ** 2 + 0.5 * z ** 2)) + 0.2 * x * z
    return values.astype(dtype)


def save(path, values, affine, **header):
    image = nib.Nifti1Image(values, affine)
    if "slope" in header:
        image.header.set_slope_inter(header["slope"], header.get("inter", 0.0))
    if "intent" in header:
        image.header.set_intent(header["intent"])
    nib.save(image, path)
    return path


def affine_of(steps, origin):
    affine = np.diag([*steps, 1.0])
    affine[:3, 3] = origin
    return affine


def assert_same_image(got, want, field=None):
    a = hybridvr.render(got, field, **RENDER).rgba
    b = hybridvr.render(want, field, **RENDER).rgba
    assert a[..., 3].max() > 0
    assert np.array_equal(a, b)


def is_mapped(array):
    while array is not None:
        if isinstance(array, np.memmap):
            return True
        array = getattr(array, "base", None)
    return False


def test_float32_round_trip_is_a_mapped_uniform_grid(tmp_path):
    values = phantom()
    path = save(tmp_path / "head.nii", values, affine_of((0.5, 0.75, 1.25), (-3.0, 4.0, 10.0)))
    grid = hio.load(path)
    assert isinstance(grid, RectilinearGrid) and grid.dims == (14, 12, 10)
    np.testing.assert_array_equal(grid.point_data["head"], values)
    assert grid.point_data["head"].dtype == np.float32 and is_mapped(grid.point_data["head"])
    assert grid.bounds == (-3.0, -3.0 + 13 * 0.5, 4.0, 4.0 + 11 * 0.75, 10.0, 10.0 + 9 * 1.25)
    np.testing.assert_array_equal(np.diff(grid.axes[1]), 0.75)
    assert grid.read_notes == ["world coordinates from the sform (aligned)"]
    want = RectilinearGrid.uniform((14, 12, 10), origin=(-3, 4, 10), spacing=(0.5, 0.75, 1.25),
                                   point_data={"head": values})
    assert_same_image(grid, want)
    assert list(hio.load(path, field="density").point_data) == ["density"]
    assert list(hio.load(path, field=["head:x"]).point_data) == ["head"]  # as the CLI asks
    with pytest.raises(FieldError, match=r"head\.nii: field 'rho' not found; the file has 'head'"):
        hio.load(path, field=["rho"])


def test_int16_with_scl_slope_is_scaled_as_nibabel_does(tmp_path):
    stored = np.round(phantom() * 1000).astype(np.int16)
    path = save(tmp_path / "ct.nii", stored, np.eye(4), slope=0.5, inter=-20.0)
    grid = hio.load(path)
    expected = stored.astype(np.float64) * 0.5 - 20.0
    np.testing.assert_array_equal(grid.point_data["ct"], expected)
    np.testing.assert_array_equal(grid.point_data["ct"], np.asanyarray(nib.load(path).dataobj))
    assert "values scaled as nibabel does: stored int16 x scl_slope 0.5 + scl_inter -20, as float64" in grid.read_notes
    assert_same_image(grid, RectilinearGrid.uniform((14, 12, 10), point_data={"ct": expected}))
    plain = hio.load(save(tmp_path / "raw.nii", stored, np.eye(4)))  # no scaling: converted by the grid
    assert "int16 values are converted to float64 in memory" in plain.read_notes
    np.testing.assert_array_equal(plain.point_data["raw"], stored)


def test_4d_frames(tmp_path):
    series = np.stack([phantom() * (t + 1) for t in range(3)], axis=-1)
    image = nib.Nifti1Image(series, np.eye(4))
    image.header.set_xyzt_units("mm", "sec")
    image.header["pixdim"][4] = 2.0
    nib.save(image, tmp_path / "bold.nii")
    path = tmp_path / "bold.nii"
    np.testing.assert_array_equal(hio.load(path).point_data["bold"], series[..., 0])
    last = hio.load(path, frame=-1)
    np.testing.assert_array_equal(last.point_data["bold"], series[..., 2])
    assert last.read_notes[0] == "frame 2 of 3 (t = 4 sec)"
    assert "world coordinates from the sform (aligned), in mm" in last.read_notes
    with pytest.raises(ReadError, match=r"bold\.nii: frame 3 out of range; the file has 3 frames \(0\.\.2\)"):
        hio.load(path, frame=3)
    with pytest.raises(ReadError, match=r"head\.nii: frame 1 out of range; the file has 1 frame"):
        hio.load(save(tmp_path / "head.nii", phantom(), np.eye(4)), frame=1)


def test_5d_vector_intent_is_a_vector_field(tmp_path):
    vectors = np.stack([phantom(), -phantom(), 2 * phantom()], axis=-1)[:, :, :, None, :]
    path = save(tmp_path / "flow.nii", vectors, np.eye(4), intent="vector")
    grid = hio.load(path)
    assert grid.point_data["flow"].shape == (14, 12, 10, 3)
    np.testing.assert_array_equal(grid.point_data["flow"], vectors[:, :, :, 0, :])
    assert "5-D image (intent vector): 3 components per voxel, read as a vector field" in grid.read_notes
    assert_same_image(grid, RectilinearGrid.uniform((14, 12, 10), point_data={"flow": vectors[:, :, :, 0, :]}),
                      "flow:magnitude")


def test_flipped_affine_is_reversed_to_increasing_axes(tmp_path):
    values = phantom()
    path = save(tmp_path / "lps.nii", values, affine_of((-2.0, 1.0, -0.5), (30.0, -5.0, 4.0)))
    grid = hio.load(path)
    np.testing.assert_array_equal(grid.point_data["lps"], values[::-1, :, ::-1])
    assert is_mapped(grid.point_data["lps"])  # reversing is a view
    assert grid.bounds == (30.0 - 13 * 2.0, 30.0, -5.0, 6.0, 4.0 - 9 * 0.5, 4.0)
    assert "voxel axis i runs towards -x (affine step -2): reversed so that x increases" in grid.read_notes
    assert "voxel axis k runs towards -z (affine step -0.5): reversed so that z increases" in grid.read_notes
    # voxel (i, j, k) is the node at its affine's world position
    i, j, k = 3, 7, 2
    world = affine_of((-2.0, 1.0, -0.5), (30.0, -5.0, 4.0)) @ [i, j, k, 1]
    node = [int(np.flatnonzero(np.isclose(a, w))[0]) for a, w in zip(grid.axes, world[:3])]
    assert grid.point_data["lps"][tuple(node)] == values[i, j, k]
    want = RectilinearGrid(*grid.axes, point_data={"lps": np.ascontiguousarray(values[::-1, :, ::-1])})
    assert_same_image(grid, want)


def test_permuted_affine_is_transposed(tmp_path):
    values = phantom()
    affine = np.array([[0.0, 0.0, 1.5, 1.0], [2.0, 0.0, 0.0, 2.0], [0.0, -1.0, 0.0, 3.0], [0, 0, 0, 1]])
    grid = hio.load(save(tmp_path / "sag.nii", values, affine))
    assert grid.dims == (10, 14, 12)  # x along k, y along i, z along j (reversed)
    np.testing.assert_array_equal(grid.point_data["sag"], values[:, ::-1, :].transpose(2, 0, 1))
    assert "voxel axes i, j, k lie along world y, z, x: transposed so the grid's axes are x, y, z" in grid.read_notes


def test_oblique_affine_is_curvilinear_in_world_coordinates(tmp_path):
    values = phantom()
    angle = np.radians(20.0)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    affine = np.eye(4)
    affine[:3, :3] = rotation @ np.diag([0.5, 0.75, 1.25])
    affine[:3, 3] = [1.0, 2.0, 3.0]
    grid = hio.load(save(tmp_path / "tilt.nii", values, affine))
    assert isinstance(grid, CurvilinearGrid) and grid.dims == (14, 12, 10)
    ijk = np.stack(np.meshgrid(*[np.arange(n, dtype=float) for n in (14, 12, 10)], indexing="ij"), axis=-1)
    stored = nib.load(tmp_path / "tilt.nii").affine  # as stored (float32 sform)
    np.testing.assert_allclose(grid.points, ijk @ stored[:3, :3].T + stored[:3, 3], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(grid.point_data["tilt"], values.ravel())
    assert any("rotates or shears" in n for n in grid.read_notes)
    assert_same_image(grid, CurvilinearGrid(grid.points, point_data={"tilt": values}))


def test_gz_and_nifti2_read_the_same(tmp_path):
    stored = np.round(phantom() * 100).astype(np.int16)
    affine = affine_of((-1.0, 1.0, 2.0), (5.0, 0.0, 0.0))
    plain = hio.load(save(tmp_path / "a.nii", stored, affine, slope=2.0, inter=1.0))
    packed = hio.load(save(tmp_path / "a.nii.gz", stored, affine, slope=2.0, inter=1.0))
    with gzip.open(tmp_path / "a.nii.gz", "rb") as stream:
        assert stream.read(348)[344:348] == b"n+1\x00"
    np.testing.assert_array_equal(packed.point_data["a"], plain.point_data["a"])
    assert packed.bounds == plain.bounds and packed.read_notes == plain.read_notes
    image = nib.Nifti2Image(stored, affine)
    image.header.set_slope_inter(2.0, 1.0)
    nib.save(image, tmp_path / "b.nii")
    np.testing.assert_array_equal(hio.load(tmp_path / "b.nii").point_data["b"], plain.point_data["a"])
    assert hio.format_of("scan.NII.GZ").name == "nifti" and hio.FORMATS["nifti"].extra == "medical"


def test_truncated_and_garbage_files_are_read_errors(tmp_path):
    path = save(tmp_path / "good.nii", phantom((20, 20, 20)), np.eye(4))
    data = path.read_bytes()
    (tmp_path / "cut.nii").write_bytes(data[:len(data) // 2])
    with pytest.raises(ReadError, match=r"cut\.nii: \d+ bytes, but the header's 20 x 20 x 20 float32 image from "
                                         r"byte 352 needs 32352: the file is cut short"):
        hio.load(tmp_path / "cut.nii")
    (tmp_path / "header.nii").write_bytes(data[:200])
    with pytest.raises(ReadError, match=r"header\.nii: not a NIfTI-1 or NIfTI-2 file: the content is binary data"):
        hio.load(tmp_path / "header.nii")
    packed = gzip.compress(data)
    (tmp_path / "cut.nii.gz").write_bytes(packed[:len(packed) // 2])
    with pytest.raises(ReadError, match=r"cut\.nii\.gz: "):
        hio.load(tmp_path / "cut.nii.gz")
    rng = np.random.default_rng(3)
    for name in ("garbage.nii", "garbage.nii.gz"):
        (tmp_path / name).write_bytes(rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
        with pytest.raises(ReadError, match=rf"{name.replace('.', '[.]')}: "):
            hio.load(tmp_path / name)
    (tmp_path / "packed.nii").write_bytes(packed)
    with pytest.raises(ReadError, match=r"packed\.nii: not a NIfTI-1 or NIfTI-2 file: the content is gzip-compressed "
                                        r"data \(a NIfTI image inside\); .*name it \*\.nii\.gz$"):
        hio.load(tmp_path / "packed.nii")


def test_wrong_extensions_are_read_errors(tmp_path):
    data = save(tmp_path / "good.nii", phantom(), np.eye(4)).read_bytes()
    (tmp_path / "scan.nia").write_bytes(data)
    with pytest.raises(ReadError, match=r"scan\.nia: unknown file extension \.nia"):
        hio.load(tmp_path / "scan.nia")
    (tmp_path / "scan.h5").write_bytes(data)
    with pytest.raises(ReadError, match=r"scan\.h5: not an HDF5 file"):
        hio.load(tmp_path / "scan.h5")
    np.save(tmp_path / "array.npy", phantom())
    (tmp_path / "array.nii").write_bytes((tmp_path / "array.npy").read_bytes())
    with pytest.raises(ReadError, match=r"array\.nii: not a NIfTI-1 or NIfTI-2 file: the content is a NumPy \.npy "
                                        r"array; read it with --format npy"):
        hio.load(tmp_path / "array.nii")
    assert hio.load(tmp_path / "scan.nia", format="nifti").dims == (14, 12, 10)


def test_images_that_are_not_volumes(tmp_path):
    with pytest.raises(ReadError, match=r"flat\.nii: image of shape \(14, 12, 1\); expected a volume"):
        hio.load(save(tmp_path / "flat.nii", phantom()[:, :, :1], np.eye(4)))
    with pytest.raises(ReadError, match=r"cplx\.nii: voxel type complex64, expected real numbers"):
        hio.load(save(tmp_path / "cplx.nii", phantom().astype(np.complex64), np.eye(4)))
    with pytest.raises(ReadError, match=r"wide\.nii: 5-D image of shape \(3, 3, 3, 1, 20\) has 20 components"):
        hio.load(save(tmp_path / "wide.nii", np.zeros((3, 3, 3, 1, 20), np.float32), np.eye(4)))


def test_missing_nibabel_names_the_extra(tmp_path, monkeypatch):
    path = save(tmp_path / "head.nii", phantom(), np.eye(4))
    monkeypatch.setitem(sys.modules, "nibabel", None)
    with pytest.raises(MissingDependencyError, match=r'NIfTI files needs the nibabel package.*"hybridvr\[medical\]"'):
        hio.load(path)
