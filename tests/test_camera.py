"""Tests of hybridvr.camera: Camera (VTK conventions) and ViewFrame (projections)."""

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hybridvr.camera import Camera, ViewFrame
from hybridvr.errors import InvalidCameraError, InvalidParameterError

UNIT_CUBE = (0.0, 1.0, 0.0, 1.0, 0.0, 1.0)
BOX = (-1.0, 3.0, 0.5, 2.0, -2.0, -0.5)
DIRECTIONS = [(-1, -1, -1), (1, 0, 0), (0, -1, 0), (0.3, 0.2, -1.0), (-2, 5, 0.1)]


def perspective_camera():
    return Camera((4.0, -3.0, 2.5), (0.5, 1.0, -1.0), view_up=(0.1, 0.2, 1.0), view_angle=40.0)


def parallel_camera():
    return Camera((4.0, -3.0, 2.5), (0.5, 1.0, -1.0), view_up=(0.1, 0.2, 1.0),
                  parallel_projection=True, parallel_scale=2.5)


def corners(bounds):
    x, y, z = np.meshgrid(bounds[0:2], bounds[2:4], bounds[4:6], indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=-1).astype(np.float64)


def screen_of(view, points):
    return view.camera_to_screen(view.world_to_camera(points))


# --- ViewFrame projections -------------------------------------------------------------------


@pytest.mark.parametrize("make_camera", [perspective_camera, parallel_camera])
@pytest.mark.parametrize("size", [(37, 23, 51), (8, 64, 5), (1, 1, 1)])
def test_sample_points_project_back_onto_their_indices(make_camera, size):
    width, height, samples = size
    view = make_camera().frame(BOX, width, height, samples)
    rng = np.random.default_rng(1234)
    indices = [rng.integers(0, n, 500) for n in (width, height, samples)]
    screen = screen_of(view, view.sample_points(*indices))
    np.testing.assert_allclose(screen, np.stack(indices, axis=-1), rtol=0, atol=1e-9)
    np.testing.assert_allclose(view.camera_to_world(view.sample_camera_points(*indices)),
                               view.sample_points(*indices), rtol=0, atol=1e-12)


@pytest.mark.parametrize("make_camera", [perspective_camera, parallel_camera])
def test_pixel_zero_is_top_left_and_x_grows_right_y_grows_down(make_camera):
    view = make_camera().frame(BOX, 40, 30, 10)
    np.testing.assert_allclose(screen_of(view, view.sample_points(0, 0, 4)), [0, 0, 4], atol=1e-9)
    top_left, top_right, bottom_left = view.sample_points([0, 39, 0], [0, 0, 29], 4)
    assert np.dot(top_right - top_left, view.right) > 0
    assert np.dot(bottom_left - top_left, view.up) < 0
    # One pixel to the right along `right` raises X by one, one pixel down along -up raises Y.
    screen = screen_of(view, view.sample_points([3, 4, 3], [7, 7, 8], 4))
    np.testing.assert_allclose(screen[1] - screen[0], [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(screen[2] - screen[0], [0, 1, 0], atol=1e-9)


def test_perspective_rays_pass_through_sample_points():
    view = perspective_camera().frame(BOX, 9, 6, 7)
    directions = view.ray_directions()
    assert directions.shape == (6, 9, 3)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=-1), 1.0, atol=1e-14)
    assert np.dot(directions[0, 0], view.right) < 0 < np.dot(directions[0, 0], view.up)
    h, w = np.mgrid[0:6, 0:9]
    offsets = view.sample_points(w, h, 3) - view.ray_origins()
    along = offsets / np.linalg.norm(offsets, axis=-1, keepdims=True)
    np.testing.assert_allclose(along, directions, atol=1e-12)
    np.testing.assert_allclose(view.ray_origins(), np.broadcast_to(view.position, (6, 9, 3)))
    np.testing.assert_allclose(view.cos_theta(), directions @ view.forward, atol=1e-14)
    assert view.cos_theta().max() < 1.0


def test_parallel_rays_share_forward_and_origins_tile_the_image_plane():
    view = parallel_camera().frame(BOX, 4, 2, 3)
    np.testing.assert_array_equal(view.ray_directions(), np.broadcast_to(view.forward, (2, 4, 3)))
    np.testing.assert_array_equal(view.cos_theta(), np.ones((2, 4)))
    origins = view.world_to_camera(view.ray_origins())
    np.testing.assert_allclose(origins[..., 2], 0.0, atol=1e-12)
    # Pixel centres of a 4-wide image sit at x = (-3/4, -1/4, 1/4, 3/4) * parallel_scale * aspect.
    np.testing.assert_allclose(origins[0, :, 0], np.array([-0.75, -0.25, 0.25, 0.75]) * 2.5 * 2)
    np.testing.assert_allclose(origins[:, 0, 1], np.array([0.5, -0.5]) * 2.5)


@pytest.mark.parametrize("make_camera", [perspective_camera, parallel_camera])
def test_segment_lengths_are_distances_between_consecutive_samples(make_camera):
    view = make_camera().frame(BOX, 5, 4, 20)
    h, w = np.mgrid[0:4, 0:5]
    step = view.sample_points(w, h, 11) - view.sample_points(w, h, 10)
    np.testing.assert_allclose(view.segment_lengths(), np.linalg.norm(step, axis=-1), rtol=1e-9)
    np.testing.assert_allclose(view.slice_depths(), view.near + (np.arange(20) + 0.5) * view.dz)
    assert view.dz == pytest.approx((view.far - view.near) / 20)


def test_world_to_camera_keeps_precision_far_from_the_origin():
    # The same tilted camera and points, once near the origin and once shifted by 1e12
    # (all coordinates stay exactly representable), must give the same camera coordinates.
    shift = np.array([1e12, -1e12, 1e12])
    local = np.array([[0.5, -0.25, 0.125], [1.0, 2.0, -3.0]])
    views = [Camera(origin + (3, 4, 10), origin + (0.5, 0.25, 0), view_up=(0.3, 1, 0.2))
             .frame(tuple(np.repeat(origin, 2) + np.tile([-4.0, 4.0], 3)), 16, 16, 8)
             for origin in (np.zeros(3), shift)]
    np.testing.assert_allclose(views[1].world_to_camera(shift + local),
                               views[0].world_to_camera(local), rtol=0, atol=1e-12)


def test_view_frame_is_frozen_and_its_core_frame_matches():
    view = perspective_camera().frame(BOX, 64, 32, 100)
    with pytest.raises(dataclasses.FrozenInstanceError, match="near"):
        view.near = 1.0
    with pytest.raises(ValueError, match="read-only"):
        view.position[0] = 0.0
    core = view.core
    assert core is view.core  # made once per frame
    for name in ("width", "height", "samples", "near", "far", "dz", "perspective", "tan_half", "aspect",
                 "parallel_scale"):
        assert getattr(core, name) == getattr(view, name), name
    assert core.aspect == 2.0 and core.perspective is True
    assert core.tan_half == pytest.approx(math.tan(math.radians(20.0)))
    with pytest.raises(AttributeError):
        core.width = 3
    assert isinstance(view, ViewFrame)


# --- Camera.fit / Camera.inside / near-far ---------------------------------------------------


def test_fit_matches_vtk_reset_camera_for_the_unit_cube():
    camera = Camera.fit(UNIT_CUBE)
    radius = math.sqrt(3.0) / 2.0
    distance = radius / math.sin(math.radians(15.0))
    np.testing.assert_allclose(camera.focal_point, [0.5, 0.5, 0.5])
    np.testing.assert_allclose(camera.position, 0.5 + distance / math.sqrt(3.0) * np.ones(3))
    assert camera.distance == pytest.approx(distance, rel=1e-14)
    assert camera.parallel_scale == pytest.approx(radius)
    assert camera.view_angle == 30.0 and camera.clipping_range is None
    np.testing.assert_allclose(camera.direction_of_projection, -np.ones(3) / math.sqrt(3.0))


def _inside_image(screen, width, height, tolerance=1e-9):
    return bool(np.all(screen[:, :2] >= -0.5 - tolerance) and np.all(screen[:, 0] <= width - 0.5 + tolerance)
                and np.all(screen[:, 1] <= height - 0.5 + tolerance))


@pytest.mark.parametrize("size", [(64, 48), (30, 80), (10, 100)])
@pytest.mark.parametrize("parallel_projection", [False, True])
@pytest.mark.parametrize("direction", DIRECTIONS)
def test_fit_shows_every_corner_of_the_box(direction, parallel_projection, size):
    width, height, samples = *size, 32
    camera = Camera.fit(BOX, direction=direction, parallel_projection=parallel_projection, aspect=width / height)
    screen = screen_of(camera.frame(BOX, width, height, samples), corners(BOX))
    assert _inside_image(screen, width, height)
    # Near/far hug the data: corners fill the depth range exactly.
    assert screen[:, 2].min() == pytest.approx(-0.5, abs=1e-9)
    assert screen[:, 2].max() == pytest.approx(samples - 0.5, abs=1e-9)


@pytest.mark.parametrize("aspect", [0.1, 0.375, 1.0, 2.5])
def test_fit_puts_the_bounding_sphere_in_the_narrower_view_angle(aspect):
    # VTK's vtkRenderer::ResetCamera: the sphere's angular radius seen from the camera is
    # half the narrower view angle (vertical 30 degrees, horizontal from the aspect).
    radius = math.sqrt(4.0**2 + 1.5**2 + 1.5**2) / 2.0  # BOX's bounding sphere
    half_vertical = math.radians(15.0)
    half_horizontal = math.atan(math.tan(half_vertical) * aspect)
    camera = Camera.fit(BOX, aspect=aspect)
    assert math.asin(radius / camera.distance) == pytest.approx(min(half_vertical, half_horizontal), rel=1e-12)
    parallel = Camera.fit(BOX, aspect=aspect, parallel_projection=True)
    half_width, half_height = parallel.parallel_scale * aspect, parallel.parallel_scale
    assert min(half_width, half_height) == pytest.approx(radius, rel=1e-12)


def test_the_square_fit_cuts_a_tall_image_and_the_aspect_fit_does_not():
    width, height = 30, 80
    cut = Camera.fit(BOX, direction=(0.3, 0.2, -1.0))  # aspect 1: the old, vertical-only fit
    fitted = Camera.fit(BOX, direction=(0.3, 0.2, -1.0), aspect=width / height)
    assert not _inside_image(screen_of(cut.frame(BOX, width, height, 8), corners(BOX)), width, height)
    assert _inside_image(screen_of(fitted.frame(BOX, width, height, 8), corners(BOX)), width, height)
    assert Camera.fit(BOX, aspect=3.0).distance == Camera.fit(BOX).distance  # wide images: the vertical fit


@pytest.mark.parametrize("name, forward, up", [
    ("+x", (1, 0, 0), (0, 0, 1)), ("-x", (-1, 0, 0), (0, 0, 1)), ("+y", (0, 1, 0), (0, 0, 1)),
    ("-y", (0, -1, 0), (0, 0, 1)), ("+z", (0, 0, 1), (0, 1, 0)), ("-Z", (0, 0, -1), (0, 1, 0)),
])
def test_fit_takes_axis_view_names_as_paraview_s_view_direction_buttons(name, forward, up):
    camera = Camera.fit(BOX, direction=name)
    np.testing.assert_allclose(camera.direction_of_projection, forward, atol=1e-15)
    np.testing.assert_allclose(camera.view_up, up)
    view = camera.frame(BOX, 32, 32, 8)
    np.testing.assert_allclose(view.forward, forward, atol=1e-15)
    # on screen, up is up: the view's up vector is the named one (rows grow downwards)
    np.testing.assert_allclose(view.up, up, atol=1e-15)
    assert Camera.fit(BOX, direction=forward).distance == camera.distance


def test_fit_iso_is_the_default_diagonal_and_unknown_names_are_errors():
    np.testing.assert_array_equal(Camera.fit(BOX, direction="iso").position, Camera.fit(BOX).position)
    with pytest.raises(InvalidParameterError, match=r"^direction = 'up', expected three numbers or one of '\+x', "):
        Camera.fit(BOX, direction="up")


def test_fit_replaces_a_view_up_parallel_to_the_direction():
    camera = Camera.fit(UNIT_CUBE, direction=(0, 0, -2), view_up=(0, 0, 1))
    np.testing.assert_array_equal(camera.view_up, [0.0, 1.0, 0.0])
    camera = Camera.fit(UNIT_CUBE, direction=(0, 1, 0), view_up=(0, 3, 0))
    np.testing.assert_array_equal(camera.view_up, [0.0, 0.0, 1.0])


def test_fit_frames_a_point_as_a_unit_sphere():
    camera = Camera.fit((2, 2, 2, 2, 2, 2), direction=(1, 0, 0))
    assert camera.distance == pytest.approx(1.0 / math.sin(math.radians(15.0)))
    view = camera.frame((2, 2, 2, 2, 2, 2), 8, 8, 4)
    assert view.near < view.far and view.near == pytest.approx(camera.distance, rel=1e-5)


def test_inside_camera_has_positive_near_and_sees_the_data_around_it():
    camera = Camera.inside(BOX, view_angle=60.0)
    np.testing.assert_allclose(camera.position, [1.0, 1.25, -1.25])
    np.testing.assert_allclose(camera.direction_of_projection, [1.0, 0.0, 0.0])
    assert camera.parallel_projection is False
    view = camera.frame(BOX, 16, 16, 64)
    # Corners lie 2 behind and 2 ahead along x; near is clamped to 1e-4 * far, not -2.
    assert view.far == 2.0
    assert 0 < view.near == pytest.approx(2e-4, rel=1e-12)


def test_frame_depth_range_contains_every_corner():
    for camera in (perspective_camera(), parallel_camera(), Camera.fit(BOX, direction=(1, 2, 3))):
        screen = screen_of(camera.frame(BOX, 10, 10, 17), corners(BOX))
        assert np.all(screen[:, 2] >= -0.5 - 1e-9) and np.all(screen[:, 2] <= 17 - 0.5 + 1e-9)


def test_explicit_clipping_range_is_used_as_is():
    camera = perspective_camera()
    camera.clipping_range = (0.5, 20.0)
    view = camera.frame(BOX, 4, 4, 10)
    assert (view.near, view.far, view.dz) == (0.5, 20.0, 1.95)


def test_flat_data_gets_a_thin_symmetric_slab():
    camera = Camera((0, 0, 10), (0, 0, 0), view_up=(0, 1, 0))
    view = camera.frame((-1, 1, -2, 2, 0, 0), 4, 4, 10)
    radius = 0.5 * math.sqrt(4 + 16)
    padding = 1e-6 * 10 + 1e-6 * radius
    assert view.near == pytest.approx(10 - padding, abs=1e-12)
    assert view.far == pytest.approx(10 + padding, abs=1e-12)


def test_data_behind_a_perspective_camera_is_an_error_but_not_for_parallel():
    camera = Camera((0, 0, 10), (0, 0, 20), view_up=(0, 1, 0))
    with pytest.raises(InvalidCameraError, match=r"position = \(0.0, 0.0, 10.0\).*far = -9.0"):
        camera.frame(UNIT_CUBE, 4, 4, 4)
    camera.parallel_projection = True
    view = camera.frame(UNIT_CUBE, 4, 4, 4)
    assert (view.near, view.far) == (-10.0, -9.0)


# --- Camera helpers ----------------------------------------------------------------------------


def test_azimuth_composes_and_a_full_turn_returns_to_start():
    start = Camera.fit(BOX, direction=(1, -2, -0.5))
    twice = start.copy().azimuth(90).azimuth(90)
    np.testing.assert_allclose(twice.position, start.copy().azimuth(180).position, atol=1e-12)
    np.testing.assert_allclose(start.copy().azimuth(360).position, start.position, atol=1e-12)
    quarter = start.copy().azimuth(90)
    # Azimuth circles the view_up axis: height along view_up and distance are unchanged.
    height = np.dot(start.position, start.view_up)
    assert np.dot(quarter.position, quarter.view_up) == pytest.approx(height)
    assert quarter.distance == pytest.approx(start.distance)
    np.testing.assert_array_equal(quarter.focal_point, start.focal_point)


def test_azimuth_turns_counterclockwise_about_view_up():
    camera = Camera((0, -5, 0), (0, 0, 0), view_up=(0, 0, 1)).azimuth(90)
    np.testing.assert_allclose(camera.position, [5, 0, 0], atol=1e-12)


def test_elevation_raises_the_camera_and_keeps_view_up_perpendicular():
    camera = Camera((3, -4, 0), (0, 0, 0), view_up=(0.3, 0.1, 1.0)).elevation(30)
    assert camera.position[2] > 0  # positive elevation looks down from above, as in VTK
    assert camera.distance == pytest.approx(5.0)
    assert abs(np.dot(camera.view_up, camera.direction_of_projection)) < 1e-14
    assert np.linalg.norm(camera.view_up) == pytest.approx(1.0)
    over_the_pole = camera.copy().elevation(90).elevation(90)
    assert abs(np.dot(over_the_pole.view_up, over_the_pole.direction_of_projection)) < 1e-14
    np.testing.assert_allclose(over_the_pole.position, camera.copy().elevation(180).position,
                               atol=1e-12)


def test_zoom_divides_the_view_angle_or_the_parallel_scale():
    assert perspective_camera().zoom(2).view_angle == 20.0
    camera = parallel_camera().zoom(2)
    assert camera.parallel_scale == 1.25 and camera.view_angle == 30.0


def test_dolly_divides_the_distance():
    camera = perspective_camera()
    before = camera.distance
    direction = camera.direction_of_projection
    camera.dolly(2)
    assert camera.distance == pytest.approx(before / 2, rel=1e-14)
    np.testing.assert_allclose(camera.direction_of_projection, direction, atol=1e-14)
    assert camera.dolly(0.25).distance == pytest.approx(before * 2, rel=1e-14)


def test_helpers_return_self_and_copy_is_independent():
    camera = perspective_camera()
    assert camera.azimuth(1) is camera and camera.elevation(1) is camera
    assert camera.zoom(1.5) is camera and camera.dolly(1.5) is camera
    duplicate = camera.copy()
    duplicate.position[0] += 1.0
    assert duplicate.position[0] == camera.position[0] + 1.0


def test_to_dict_survives_json_and_repr_evaluates_back():
    camera = parallel_camera()
    camera.clipping_range = (-1.0, 9.0)
    data = json.loads(json.dumps(camera.to_dict()))
    assert Camera.from_dict(data).to_dict() == camera.to_dict()
    assert eval(repr(camera), {"Camera": Camera}).to_dict() == camera.to_dict()  # noqa: S307
    assert repr(camera).startswith("Camera(position=(4.0, -3.0, 2.5), focal_point=")


# --- Validation ---------------------------------------------------------------------------------


GOOD = {"position": (0.0, 0.0, 5.0), "focal_point": (0.0, 0.0, 0.0), "view_up": (0.0, 1.0, 0.0)}


@pytest.mark.parametrize("changes, message", [
    ({"view_angle": 190.0}, r"^view_angle = 190.0, expected 0 < view_angle < 180$"),
    ({"view_angle": 0.0}, r"^view_angle = 0.0, expected 0 < view_angle < 180$"),
    ({"view_angle": math.nan}, r"^view_angle = nan, expected a finite number$"),
    ({"position": (0.0, math.inf, 1.0)}, r"^position = \(0.0, inf, 1.0\), expected 3 finite"),
    ({"focal_point": (1.0, 2.0)}, r"^focal_point = \(1.0, 2.0\), expected 3 finite"),
    ({"focal_point": (0.0, 0.0, 5.0)}, r"^position = \(0.0, 0.0, 5.0\) equals focal_point"),
    ({"view_up": (0.0, 0.0, -3.0)}, r"^view_up = \(0.0, 0.0, -3.0\) is parallel"),
    ({"view_up": (1e-13, 0.0, 1.0)}, r"^view_up = \(1e-13, 0.0, 1.0\) is parallel"),
    ({"view_up": (0.0, 0.0, 0.0)}, r"^view_up = \(0.0, 0.0, 0.0\), expected a non-zero"),
    ({"parallel_scale": 0.0}, r"^parallel_scale = 0.0, expected parallel_scale > 0$"),
    ({"parallel_scale": -2.0, "parallel_projection": True}, r"^parallel_scale = -2.0"),
    ({"parallel_projection": "yes"}, r"^parallel_projection = 'yes', expected True or False"),
    ({"clipping_range": (5.0, 5.0)}, r"^clipping_range = \(5.0, 5.0\), expected near < far$"),
    ({"clipping_range": (0.0, 5.0)}, r"^clipping_range = \(0.0, 5.0\), expected near > 0"),
    ({"clipping_range": (1.0, math.nan)}, r"^clipping_range = \(1.0, nan\), expected None or 2"),
])
def test_invalid_camera_is_rejected_at_construction_and_in_frame(changes, message):
    with pytest.raises(InvalidCameraError, match=message):
        Camera(**{**GOOD, **changes})
    camera = Camera(**GOOD)
    for name, value in changes.items():
        setattr(camera, name, value)
    with pytest.raises(InvalidCameraError, match=message):
        camera.frame(UNIT_CUBE, 4, 4, 4)


def test_negative_near_is_allowed_under_parallel_projection():
    camera = Camera(**GOOD, clipping_range=(-1.0, 5.0), parallel_projection=True)
    assert camera.frame(UNIT_CUBE, 2, 2, 6).dz == 1.0


@pytest.mark.parametrize("arguments, message", [
    ((UNIT_CUBE, 0, 4, 4), r"^width = 0, expected an integer with 1 <= width <= 32768$"),
    ((UNIT_CUBE, 4, 32769, 4), r"^height = 32769, expected an integer with 1 <= height"),
    ((UNIT_CUBE, 4, 4.0, 4), r"^height = 4.0, expected an integer"),
    ((UNIT_CUBE, 4, 4, True), r"^samples = True, expected an integer"),
    ((UNIT_CUBE, 4, 4, 100001), r"^samples = 100001, expected an integer with 1 <= samples"),
    (((0, 1, 0, 1, 0), 4, 4, 4), r"^bounds = \(0.0, 1.0, 0.0, 1.0, 0.0\), expected 6 finite"),
    (((0, 1, 0, 1, 0, math.nan), 4, 4, 4), r"^bounds = .*nan\), expected 6 finite"),
    (((0, 1, 3, 2, 0, 1), 4, 4, 4), r"^bounds\[3\] = 2.0 < bounds\[2\] = 3.0, expected ymin"),
])
def test_invalid_frame_arguments_are_rejected(arguments, message):
    with pytest.raises(InvalidParameterError, match=message):
        Camera(**GOOD).frame(*arguments)


@pytest.mark.parametrize("method", ["zoom", "dolly"])
@pytest.mark.parametrize("factor, message", [
    (0.0, r"^factor = 0.0, expected factor > 0$"),
    (-2.0, r"^factor = -2.0, expected factor > 0$"),
    (math.inf, r"^factor = inf, expected a finite number$"),
])
def test_invalid_factors_are_rejected(method, factor, message):
    with pytest.raises(InvalidParameterError, match=message):
        getattr(Camera(**GOOD), method)(factor)


def test_helpers_reject_results_and_angles_out_of_range():
    with pytest.raises(InvalidParameterError, match=r"^factor = 0.1 gives view_angle = 300.0"):
        Camera(**GOOD).zoom(0.1)
    with pytest.raises(InvalidParameterError, match=r"^degrees = nan, expected a finite number"):
        Camera(**GOOD).azimuth(math.nan)
    with pytest.raises(InvalidParameterError, match=r"^degrees = inf, expected a finite number"):
        Camera(**GOOD).elevation(math.inf)
    # Far from the origin, a huge factor rounds the new position onto the focal point.
    camera = Camera((0, 0, 1e6 + 5), (0, 0, 1e6), view_up=(0, 1, 0))
    with pytest.raises(InvalidParameterError, match=r"^factor = 1e\+300 moves position"):
        camera.dolly(1e300)


def test_fit_and_inside_and_from_dict_reject_bad_arguments():
    with pytest.raises(InvalidParameterError, match=r"^direction = \(0.0, 0.0, 0.0\), expected a"):
        Camera.fit(UNIT_CUBE, direction=(0, 0, 0))
    with pytest.raises(InvalidCameraError, match=r"^view_angle = 180.0, expected 0 < view_angle"):
        Camera.fit(UNIT_CUBE, view_angle=180)
    with pytest.raises(InvalidParameterError, match=r"^aspect = 0.0, expected aspect > 0"):
        Camera.fit(UNIT_CUBE, aspect=0)
    with pytest.raises(InvalidParameterError, match=r"^aspect = nan, expected a finite number"):
        Camera.fit(UNIT_CUBE, aspect=float("nan"))
    with pytest.raises(InvalidCameraError, match=r"^view_up = \(0.0, 0.0, 0.0\), expected a non"):
        Camera.inside(UNIT_CUBE, view_up=(0, 0, 0))
    with pytest.raises(InvalidParameterError, match=r"^bounds\[1\] = -1.0 < bounds\[0\] = 0.0"):
        Camera.inside((0, -1, 0, 1, 0, 1))
    with pytest.raises(InvalidParameterError, match=r"^data = \{'position'.*expected a mapping"):
        Camera.from_dict({"position": (1, 2, 3), "focal": (0, 0, 0)})


# --- Property-based -------------------------------------------------------------------------------


coordinates = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
vectors = st.tuples(coordinates, coordinates, coordinates)


@settings(derandomize=True, database=None, max_examples=200, deadline=None)
@given(position=vectors, focal_point=vectors, view_up=vectors,
       view_angle=st.floats(min_value=1.0, max_value=170.0),
       parallel_projection=st.booleans(), points=st.lists(vectors, min_size=2, max_size=8))
def test_world_to_camera_is_a_rigid_transform(position, focal_point, view_up, view_angle,
                                              parallel_projection, points):
    direction, up = np.subtract(focal_point, position), np.asarray(view_up)
    assume(np.linalg.norm(direction) > 1e-3 and np.linalg.norm(up) > 1e-3)
    lengths = np.linalg.norm(direction) * np.linalg.norm(up)
    assume(np.linalg.norm(np.cross(direction, up)) > 1e-6 * lengths)
    camera = Camera(position, focal_point, view_up=view_up, view_angle=view_angle,
                    parallel_projection=parallel_projection)
    view = camera.frame((-1e3, 1e3, -1e3, 1e3, -1e3, 1e3), 8, 8, 8)
    basis = np.stack([view.right, view.up, view.forward])
    np.testing.assert_allclose(basis @ basis.T, np.eye(3), atol=1e-12)
    # x right, y up, z forward is a left-handed frame (VTK views look down -z instead).
    assert np.linalg.det(basis) == pytest.approx(-1.0)
    world = np.array(points)
    cam = view.world_to_camera(world)
    world_distances = np.linalg.norm(world[:, None] - world[None], axis=-1)
    camera_distances = np.linalg.norm(cam[:, None] - cam[None], axis=-1)
    np.testing.assert_allclose(camera_distances, world_distances, rtol=0, atol=1e-9)
    np.testing.assert_allclose(view.camera_to_world(cam), world, rtol=0, atol=1e-9)


def test_world_to_camera_does_not_depend_on_the_batch():
    # A node shared by two pieces of a distributed mesh must map to the same bits in both.
    rng = np.random.default_rng(11)
    points = rng.normal(size=(5000, 3)) * 1e3 + 1e6
    frame = Camera.fit((0, 1, 0, 1, 0, 1), direction=(-0.3, -1.7, 0.4)).frame((0, 1, 0, 1, 0, 1), 64, 48, 32)
    whole = frame.world_to_camera(points)
    for start, stop in [(0, 1), (17, 18), (100, 2100), (4999, 5000)]:
        assert frame.world_to_camera(points[start:stop]).tobytes() == whole[start:stop].tobytes()
    assert frame.world_to_camera(points[::7]).tobytes() == whole[::7].tobytes()
