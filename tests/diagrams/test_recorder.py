"""Recording demonstrations through the full Diagram, into the dataset format."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from dwellcam.analysis.demonstrations.dataset import load_demonstration, open_dataset
from dwellcam.analysis.platform.kinematics import StewartGeometry, forward_kinematics
from dwellcam.analysis.twin.scene import PhantomScene
from dwellcam.diagrams import recorder
from dwellcam.diagrams.recorder import RecordingConfig, record_dataset, record_demonstration
from dwellcam.diagrams.scenario import SimulatedEndoscope, TeleopScenario
from dwellcam.diagrams.teleop import build_teleop

pytestmark = pytest.mark.render
SMALL = RecordingConfig().with_image_size(192, 108)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    name = record_demonstration(SMALL, 1, 0, root)
    return load_demonstration(root / name)


def test_recorded_poses_agree_with_the_kinematics(demo):
    geometry = StewartGeometry.sprk()
    for k in range(0, len(demo.times), 25):
        fk = forward_kinematics(geometry, demo.trajectory["servo_angles"][k])
        np.testing.assert_allclose(fk.X_BP, demo.X_BP[k], atol=1e-9)
    assert demo.times[-1] > 5.0  # at least one dwell long
    assert demo.trajectory["engaged"].max() == 1.0


def test_ground_truth_masks_match_the_rendered_bodies(demo):
    scene = PhantomScene.loads(demo.meta["scene_yaml"])
    scenario = TeleopScenario(camera=SimulatedEndoscope(camera=SMALL.camera), scene=scene)
    station = build_teleop(scenario)
    context = Simulator(station.diagram).get_context()
    labels = station.diagram.GetOutputPort("label_image_left").Eval(context).data[..., 0]
    assert len(demo.bodies) == len(scene.bodies)
    for body in demo.bodies:
        rendered = labels == station.labels[body.name]
        iou = (rendered & body.mask).sum() / (rendered | body.mask).sum()
        assert iou > 0.95, (body.name, iou)
    assert sum(b.is_target for b in demo.bodies) == 1  # experiment 1: the blue one


def test_a_demonstration_is_a_pure_function_of_config_and_seed(demo, tmp_path):
    again = load_demonstration(tmp_path / record_demonstration(SMALL, 1, 0, tmp_path))
    np.testing.assert_array_equal(again.left, demo.left)
    np.testing.assert_array_equal(again.X_BP, demo.X_BP)


def test_interrupted_recording_and_resume(tmp_path, monkeypatch):
    out = tmp_path / "data"
    record_dataset(SMALL, experiment=3, seeds=[0, 1], out=out, progress=False)
    first = (out / "exp3_s000000" / "trajectory.npz").stat().st_mtime_ns

    real = recorder.render_demonstration

    def crash_on_seed_3(config, experiment, seed):
        if seed == 3:
            raise KeyboardInterrupt
        return real(config, experiment, seed)

    monkeypatch.setattr(recorder, "render_demonstration", crash_on_seed_3)
    with pytest.raises(KeyboardInterrupt):
        record_dataset(SMALL, experiment=3, seeds=[0, 1, 2, 3, 4], out=out, progress=False)
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith("index")) == [
        "exp3_s000000",
        "exp3_s000001",
        "exp3_s000002",
    ]
    monkeypatch.undo()
    record_dataset(SMALL, experiment=3, seeds=[0, 1, 2, 3, 4], out=out, progress=False)
    assert open_dataset(out).names == [f"exp3_s00000{i}" for i in range(5)]
    assert (out / "exp3_s000000" / "trajectory.npz").stat().st_mtime_ns == first  # skipped


def test_bodies_under_an_instrument_get_the_label_images_masks(tmp_path):
    from dwellcam.analysis.twin.scene import ground_truth
    from dwellcam.analysis.twin.scene_generators import preset

    config = RecordingConfig(generation=preset("hard_phantoms")).with_image_size(192, 108)
    # Experiment 6 seed 5 000 000: the shaft crosses the yellow disc (checked below).
    demo = load_demonstration(tmp_path / record_demonstration(config, 6, 5_000_000, tmp_path))
    scene = PhantomScene.loads(demo.meta["scene_yaml"])
    assert scene.instrument is not None
    X_WC = np.array(demo.meta["camera"]["X_WC_left"])
    analytic = {t.name: t.mask for t in ground_truth(scene, config.camera, X_WC, demo.X_BP[0])}
    hidden = [b for b in demo.bodies if b.mask.sum() < 0.9 * analytic[b.name].sum()]
    assert hidden, "the shaft hides part of a body"
    for body in demo.bodies:  # what is seen lies inside the body's analytic outline
        assert (body.mask & ~analytic[body.name]).sum() <= 0.05 * body.mask.sum()


def test_an_offnominal_lens_records_the_masks_it_renders(tmp_path):
    from dwellcam.analysis.camera.lens import LensMounting

    mounting = LensMounting(
        roll_deg=20.0, tilt_deg=[2.0, -1.5], focal_scale=[1.03, 0.97], distortion=[-0.25, 0.1]
    )
    config = dataclasses.replace(SMALL, mounting=mounting)
    demo = load_demonstration(tmp_path / record_demonstration(config, 1, 0, tmp_path))
    scene = PhantomScene.loads(demo.meta["scene_yaml"])
    camera = SimulatedEndoscope(camera=SMALL.camera, mounting=mounting)
    station = build_teleop(TeleopScenario(camera=camera, scene=scene))
    context = Simulator(station.diagram).get_context()
    labels = station.diagram.GetOutputPort("label_image_left").Eval(context).data[..., 0]
    assert demo.bodies
    for body in demo.bodies:  # the rolled, distorted lens's masks, not the pinhole's
        assert np.array_equal(body.mask, labels == station.labels[body.name]), body.name
