"""render_margin: how far the pinhole render must reach for a distorting lens's image."""

from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.camera.lens import distortion_maps, render_margin

CAMERA = EndoscopeCamera().with_size(320, 180)


def test_a_barrel_lens_needs_a_margin_that_covers_every_pixel():
    K, barrel = CAMERA.intrinsics, [-0.25, 0.1, 0.0, 0.0, 0.0]
    left, top, right, bottom = render_margin(320, 180, K=K, distortion=barrel)
    assert min(left, top, right, bottom) > 0
    map_x, map_y = distortion_maps(320, 180, K=K, distortion=barrel, margin=(left, top))
    # every output pixel reads inside the widened render, bilinear neighbours included
    assert map_x.min() >= 0 and map_x.max() <= 320 + left + right - 1
    assert map_y.min() >= 0 and map_y.max() <= 180 + top + bottom - 1
    unpadded_x, _ = distortion_maps(320, 180, K=K, distortion=barrel)
    assert unpadded_x.min() < 0  # without it the corners would read outside: black


def test_a_pincushion_lens_needs_none():
    pincushion = [0.25, 0.0, 0.0, 0.0, 0.0]
    assert render_margin(320, 180, K=CAMERA.intrinsics, distortion=pincushion) == (0, 0, 0, 0)
