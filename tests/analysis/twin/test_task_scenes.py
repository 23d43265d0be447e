"""Scenes of the experiments beyond the paper's: what decides the target, and nothing else."""

import numpy as np
import pytest

from dwellcam.analysis.twin.scene_generators import generate_scene, preset
from dwellcam.analysis.twin.task_scenes import generate_task_scene, task_of


def test_paper_experiments_are_the_generator_s():
    assert generate_task_scene(2, 4) == generate_scene(2, 4)
    with pytest.raises(ValueError, match="experiment must be one of"):
        task_of(7)


@pytest.mark.parametrize("experiment", [4, 6])
def test_conjunction_scenes_need_both_colour_and_shape(experiment):
    for seed in range(6):
        g = generate_task_scene(experiment, seed)
        (target,) = [g.scene.body(t) for t in g.targets]
        others = [b for b in g.scene.bodies if b.name not in g.targets]
        assert (target.color, target.shape) == ("blue", "disc")
        assert any(b.color == "blue" and b.shape == "rectangle" for b in others)
        assert any(b.color != "blue" and b.shape == "disc" for b in others)
        assert all(b.color == "blue" or b.shape == "disc" for b in others)  # each shares one
        assert {b.size[0] for b in g.scene.bodies if b.shape == "disc"} == {target.size[0]}
        assert g.task == "centre the blue disc" and g.experiment == experiment
    assert generate_task_scene(4, 1).scene != generate_task_scene(6, 1).scene


def test_size_scenes_differ_only_in_size():
    for seed in range(6):
        g = generate_task_scene(5, seed, config=preset("paper"))
        (target,) = [g.scene.body(t) for t in g.targets]
        assert len({b.color for b in g.scene.bodies}) == 1
        assert all(b.shape == "disc" for b in g.scene.bodies)
        for b in g.scene.bodies:
            if b is not target:
                assert 0.6 * target.size[0] - 1e-12 <= b.size[0] <= 0.8 * target.size[0] + 1e-12


def test_scenes_in_an_offnominal_lens_view_keep_every_body_whole_in_it():
    from dwellcam.analysis.camera.camera_model import EndoscopeCamera, plane_to_pixels
    from dwellcam.analysis.camera.lens import distort_pixels
    from dwellcam.analysis.platform.kinematics import StewartGeometry
    from dwellcam.analysis.twin.scene import body_outline_points_P
    from tests.lens_errors import OFFNOMINAL_MOUNTING

    mounting = OFFNOMINAL_MOUNTING
    from dwellcam.analysis.learning.experiments import EXPERIMENTS
    from dwellcam.analysis.twin.task_scenes import generalisation_config

    camera, geometry = EndoscopeCamera(), StewartGeometry.sprk()
    K = mounting.K(camera.intrinsics)
    held_out = generalisation_config(1, preset(EXPERIMENTS[1].scenes))  # autocam --evaluate's
    cut = {True: 0, False: 0}
    for seed in (3_000_001, 3_000_002, 3_000_006):  # autocam --evaluate scenes that were cut
        for in_view in (True, False):
            mount = mounting if in_view else None
            scene = generate_task_scene(1, seed, config=held_out, mounting=mount).scene
            X_WC = mounting.X_WC(camera.X_WC(scene.plane_height_W_at_home(geometry)))
            for body in scene.bodies:
                points = body_outline_points_P(body, scene.plane_height_P) + [
                    0,
                    0,
                    geometry.home_height,
                ]
                uv = distort_pixels(
                    plane_to_pixels(points, K=K, X_WC=X_WC), K=K, distortion=mounting.distortion
                )
                whole = np.all(uv >= 0) and np.all(uv <= [camera.width_px, camera.height_px])
                cut[in_view] += not whole
    assert cut[True] == 0
    assert cut[False] > 0  # placed in the nominal view, the rolled lens cuts some
