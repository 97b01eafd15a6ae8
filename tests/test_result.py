"""Tests of hybridvr.RenderResult: the image formula and atomic output."""

import io
import os

import numpy as np
import pytest
from PIL import Image

import hybridvr
import hybridvr.result
from hybridvr import RenderResult
from hybridvr.demo import demo_tets
from hybridvr.errors import HybridVRError, OutputError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def random_rgba(shape=(6, 8), seed=0):
    rng = np.random.default_rng(seed)
    rgba = rng.uniform(0.0, 1.0, shape + (4,)).astype(np.float32)
    rgba[0, 0] = (0.0, 0.0, 0.0, 0.0)  # transparent (renders put colour 0 there)
    rgba[0, 1] = (1.0, 1.0, 1.0, 1.0)
    return rgba


@pytest.fixture(scope="module")
def rendered():
    d = demo_tets(4)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    return hybridvr.render(mesh, width=16, height=12, samples=32, background=(0.1, 0.2, 0.3))


def expected_image(rgba, under):
    rgba = rgba.astype(np.float64)
    composed = rgba[..., :3] * rgba[..., 3:] + (1.0 - rgba[..., 3:]) * np.asarray(under, np.float64)
    return np.round(np.clip(composed, 0.0, 1.0) * 255.0).astype(np.uint8)


# --- image() ---------------------------------------------------------------------------------


def test_image_formula_over_a_colour():
    rgba = random_rgba()
    result = RenderResult(rgba, {}, background=(0.25, 0.5, 0.75))
    image = result.image()
    assert image.dtype == np.uint8 and image.shape == (6, 8, 3)
    np.testing.assert_array_equal(image, expected_image(rgba, (0.25, 0.5, 0.75)))
    np.testing.assert_array_equal(image[0, 0], [64, 128, 191])  # A = 0: the background
    np.testing.assert_array_equal(image[0, 1], [255, 255, 255])  # A = 1: the volume alone


def test_image_formula_hand_values():
    rgba = np.array([[[0.5, 0.3, 1.0, 0.5], [0.0, 0.0, 0.0, 0.0], [0.2, 0.6, 0.6, 0.2]]], np.float32)
    result = RenderResult(rgba, {}, background=(1.0, 0.0, 0.2))
    # C = rgb * A, then C + (1 - A) * background, no gamma.
    np.testing.assert_array_equal(result.image()[0], [[191, 38, 153], [255, 0, 51], [214, 31, 71]])


def test_image_formula_over_a_background_image():
    rng = np.random.default_rng(4)
    rgba = random_rgba(seed=1)
    under = rng.uniform(0.0, 1.0, (6, 8, 3))
    result = RenderResult(rgba, {}, background=(0.0, 0.0, 0.0), background_image=under)
    np.testing.assert_array_equal(result.image(), expected_image(rgba, under))


def test_image_clips():
    rgba = np.array([[[1.5, -0.5, 1.0, 1.0]]], np.float32)
    np.testing.assert_array_equal(RenderResult(rgba, {}, background=(0, 0, 0)).image(), [[[255, 0, 255]]])


def test_render_image_uses_background(rendered):
    np.testing.assert_array_equal(rendered.image(), expected_image(rendered.rgba, (0.1, 0.2, 0.3)))
    d = demo_tets(4)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    under = np.random.default_rng(2).integers(0, 256, (12, 16, 3), dtype=np.uint8)
    result = hybridvr.render(mesh, width=16, height=12, samples=32, background_image=under)
    assert result.rgba.tobytes() == rendered.rgba.tobytes()  # the background is not in rgba
    np.testing.assert_array_equal(result.image(), expected_image(result.rgba, under / 255.0))
    assert np.array_equal(result.image()[result.rgba[..., 3] == 0], under[result.rgba[..., 3] == 0])


# --- save() ----------------------------------------------------------------------------------


def test_save_png_rgb(rendered, tmp_path):
    path = rendered.save(tmp_path / "out.png")
    assert path == tmp_path / "out.png"
    with Image.open(path) as image:
        assert image.format == "PNG" and image.mode == "RGB" and image.size == (16, 12)
        np.testing.assert_array_equal(np.asarray(image), rendered.image())
    assert os.listdir(tmp_path) == ["out.png"]


def test_save_png_rgba(rendered, tmp_path):
    path = rendered.save(str(tmp_path / "out.png"), transparent=True)
    with Image.open(path) as image:
        assert image.mode == "RGBA"
        pixels = np.asarray(image)
    # Straight (not premultiplied) alpha: the volume alone.
    np.testing.assert_array_equal(pixels, np.round(np.clip(rendered.rgba, 0, 1) * 255).astype(np.uint8))
    assert pixels[..., 3].max() > 0 and pixels[..., 3].min() < 255


def test_save_npy_round_trip(rendered, tmp_path):
    path = rendered.save(tmp_path / "out.NPY")
    loaded = np.load(path)
    assert loaded.dtype == np.float32 and loaded.shape == (12, 16, 4)
    assert loaded.tobytes() == rendered.rgba.tobytes()


def test_save_to_missing_folder(rendered, tmp_path):
    target = tmp_path / "missing" / "out.png"
    with pytest.raises(OutputError, match=r"out\.png: folder .*missing does not exist$") as info:
        rendered.save(target)
    assert isinstance(info.value, HybridVRError) and isinstance(info.value, OSError)
    assert not (tmp_path / "missing").exists()
    assert os.listdir(tmp_path) == []


def test_save_replaces_an_existing_file(rendered, tmp_path):
    path = tmp_path / "out.png"
    path.write_bytes(b"old contents")
    rendered.save(path)
    assert path.read_bytes().startswith(PNG_SIGNATURE)
    rendered.save(path, transparent=True)
    with Image.open(path) as image:
        assert image.mode == "RGBA"
    assert os.listdir(tmp_path) == ["out.png"]


def test_failed_save_keeps_the_old_file(rendered, tmp_path, monkeypatch):
    path = tmp_path / "out.png"
    path.write_bytes(b"old contents")

    def broken_replace(src, dst):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(hybridvr.result.os, "replace", broken_replace)
    with pytest.raises(OSError, match=r"disk full \(simulated\)"):
        rendered.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == b"old contents"
    assert os.listdir(tmp_path) == ["out.png"]


def test_save_onto_a_folder(rendered, tmp_path):
    (tmp_path / "out.png").mkdir()
    try:
        rendered.save(tmp_path / "out.png")
    except OutputError as error:
        assert "out.png" in str(error)
    except OSError as error:
        raise AssertionError(f"{type(error).__name__} is not an OutputError: {error}") from None
    else:
        raise AssertionError("no error")
    finally:
        assert sorted(os.listdir(tmp_path)) == ["out.png"]


def test_repr_png(rendered):
    data = rendered._repr_png_()
    assert isinstance(data, bytes) and data.startswith(PNG_SIGNATURE)
    with Image.open(io.BytesIO(data)) as image:
        assert image.mode == "RGB"
        np.testing.assert_array_equal(np.asarray(image), rendered.image())


def test_repr(rendered):
    assert repr(rendered).startswith("RenderResult(16x12, ")


def test_saved_file_has_the_usual_permissions(tmp_path):
    import os
    import stat

    result = hybridvr.RenderResult(np.zeros((2, 3, 4), np.float32), {}, background=(0, 0, 0))
    path = result.save(tmp_path / "p.png")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o666 & ~umask


@pytest.mark.parametrize("name, fmt", [("out.tif", "TIFF"), ("out.TIFF", "TIFF"), ("out.png", "PNG")])
@pytest.mark.parametrize("transparent", [False, True])
def test_save_lossless_formats_from_the_extension(rendered, tmp_path, name, fmt, transparent):
    path = rendered.save(tmp_path / name, transparent=transparent)
    with Image.open(path) as image:
        assert image.format == fmt and image.mode == ("RGBA" if transparent else "RGB")
        np.testing.assert_array_equal(np.asarray(image), rendered.rgba8() if transparent else rendered.image())


@pytest.mark.parametrize("name", ["out.jpg", "out.jpeg", "out.JPG"])
def test_save_jpeg_from_the_extension(tmp_path, name):
    # A smooth picture, so that JPEG at quality 95 is close to it pixel by pixel.
    y, x = np.mgrid[0:48, 0:64] / 64.0
    rgba = np.stack([x, y, 0.5 * (x + y), np.full_like(x, 1.0)], axis=-1).astype(np.float32)
    result = RenderResult(rgba, {}, background=(0.0, 0.0, 0.0))
    path = result.save(tmp_path / name)
    assert path.read_bytes()[:3] == b"\xff\xd8\xff"  # not PNG bytes under a .jpg name
    with Image.open(path) as image:
        assert image.format == "JPEG" and image.mode == "RGB"
        error = np.abs(np.asarray(image).astype(int) - result.image().astype(int))
    assert error.mean() < 1.5 and error.max() <= 8


@pytest.mark.parametrize("name, message", [
    ("out.bmp", r"out\.bmp: unknown output extension \.bmp; hybridvr writes \.png, \.jpg, \.jpeg, \.tif, \.tiff, \.npy$"),
    ("out", r"out: no file extension; hybridvr writes \.png, \.jpg, \.jpeg, \.tif, \.tiff, \.npy$"),
    ("out.png.gz", r"unknown output extension \.gz"),
])
def test_save_to_an_unknown_extension_writes_nothing(rendered, tmp_path, name, message):
    with pytest.raises(OutputError, match=message):
        rendered.save(tmp_path / name)
    with pytest.raises(OutputError, match=message):
        hybridvr.result.output_format(tmp_path / name)  # the check a caller makes before rendering
    assert os.listdir(tmp_path) == []


def test_a_transparent_jpeg_is_refused(rendered, tmp_path):
    with pytest.raises(OutputError, match=r"out\.jpg: JPEG has no alpha channel .*; use \.png or \.tif$"):
        rendered.save(tmp_path / "out.jpg", transparent=True)
    assert os.listdir(tmp_path) == []
