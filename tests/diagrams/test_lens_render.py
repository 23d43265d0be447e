"""The twin's distorting lens shows the scene out to its corners, as a real lens does.

A barrel lens (k1 < 0) sees further out than the pinhole of the same intrinsics; a pinhole
render of only the image's size, remapped, leaves black corners. With a scene's camera
effects (blur, noise) those corners became image regions that the learned ranker put first:
the off-nominal `autocam --evaluate` chose them and scored 0/10. One empty phantom at
480 x 270, the off-nominal scenario's lens."""

import numpy as np
import pytest

from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.learning.viewpoint_model import improved_pipeline
from dwellcam.analysis.twin.image_effects import ImageEffects, apply_camera_effects
from dwellcam.analysis.twin.scene import PhantomScene
from dwellcam.diagrams.twin import build_scene_preview
from tests.lens_errors import OFFNOMINAL_MOUNTING

pytestmark = pytest.mark.render

MOUNTING = OFFNOMINAL_MOUNTING
EFFECTS = ImageEffects(blur_sigma_px=2.5, noise_sigma=6.0)
"""The strongest blur and noise of the experiments' held-out scenes."""


@pytest.fixture(scope="module")
def empty_phantom_image(tmp_path_factory):
    preview = build_scene_preview(
        scene=PhantomScene(),
        camera=EndoscopeCamera().with_size(480, 270),
        eyes=("left",),
        cache_dir=tmp_path_factory.mktemp("meshes"),
        mounting=MOUNTING,
    )
    context = preview.diagram.CreateDefaultContext()
    preview.fix_platform_pose(context)
    color = preview.diagram.GetOutputPort("left_color").Eval(context)
    labels = preview.diagram.GetOutputPort("left_label").Eval(context)
    return np.array(color.data)[..., :3], np.array(labels.data)[..., 0]


def test_every_pixel_shows_the_phantom(empty_phantom_image):
    rgb, labels = empty_phantom_image
    assert rgb.shape == (270, 480, 3) and labels.shape == (270, 480)
    assert rgb.sum(axis=-1).min() > 100  # no black pixel, corners included
    assert len(np.unique(labels)) == 1  # the slab's label everywhere


def test_camera_effects_make_no_region_of_an_empty_phantom(empty_phantom_image):
    rgb, _ = empty_phantom_image
    regions = improved_pipeline().propose(apply_camera_effects(rgb, EFFECTS, 7))
    assert regions == []
