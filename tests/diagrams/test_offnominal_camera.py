"""The off-nominal endoscope on the twin: `dwellcam calibrate` recovers it (lens poses,
focal lengths, printed), and the autocam centres the chosen body within 10 px at 1080p with
the fitted calibration but not with the nominal camera (A/B).

The camera is rolled 20 deg about its axis, tilted (2, -1.5) deg, offset (0.8, -0.5, 0.7) mm,
its focal lengths 3 % over and 3 % under nominal, with barrel distortion (k1 = -0.25,
k2 = 0.1). The calibration runs at 960 x 540 (half the size: the same camera, scaled exactly,
at a quarter of the render cost) and is used at 1080p."""

import numpy as np
import pytest

from dwellcam.analysis.camera.calibration import CameraCalibration
from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.common.yaml_files import dump_yaml
from dwellcam.analysis.control.viewpoint_planning import PlannerConfig
from dwellcam.analysis.learning.features import feature_names
from dwellcam.analysis.learning.ranker import Ranker
from dwellcam.analysis.learning.viewpoint_model import ViewpointModel, improved_pipeline
from dwellcam.analysis.twin.scene import ForeignBody, PhantomScene
from dwellcam.cli import main
from dwellcam.diagrams.autocam import CENTRING_TOLERANCE_PX_1080P, build_autocam, run_autocam
from dwellcam.diagrams.scenario import AutocamScenario, SimulatedEndoscope
from tests.lens_errors import OFFNOMINAL_MOUNTING, lens_errors

pytestmark = pytest.mark.render

MOUNTING = OFFNOMINAL_MOUNTING


def true_lenses(camera: EndoscopeCamera, plane_height_W: float):
    X_left = MOUNTING.X_WC(camera.X_WC(plane_height_W))
    X_right = X_left.copy()
    X_right[:3, 3] += camera.baseline * X_left[:3, 0]
    return {"left": X_left, "right": X_right}, MOUNTING.K(camera.intrinsics)


@pytest.fixture(scope="module")
def calibration_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("calibrate")
    camera = EndoscopeCamera().with_size(960, 540)
    scenario = AutocamScenario(
        camera=SimulatedEndoscope(camera=camera, mounting=MOUNTING), scene=PhantomScene()
    )
    path = folder / "offnominal.yaml"
    dump_yaml(scenario, path)
    out = folder / "calibration.yaml"
    assert main(["calibrate", "--scenario", str(path), "--out", str(out)]) == 0
    return out, camera


def test_calibrate_recovers_the_offnominal_lens(calibration_file, capsys):
    out, camera = calibration_file
    calibration = CameraCalibration.load(out)
    plane = PhantomScene().plane_height_W_at_home()
    X_true, K_true = true_lenses(camera, plane)
    print()
    for eye in ("left", "right"):
        lens = calibration.lens(eye)
        position, angle, focal = lens_errors(lens, X_true[eye], K_true)
        print(
            f"calibration error, {eye} eye: lens position {1e3 * position:.4f} mm, "
            f"orientation {angle:.4f} deg, focal lengths {100 * focal:.3f} %"
        )
        assert position < 1e-4 and angle < 0.1 and focal < 0.005
    print(f"plane height error {1e6 * abs(calibration.plane_height_W - plane):.1f} um")
    assert calibration.residual_rms_px < 0.2


def one_body_model() -> ViewpointModel:
    """A ranker on the improved pipeline's features (any scores: the scene has one body, so
    this tests the centring, not the choice)."""
    pipeline = improved_pipeline()
    names = feature_names(pipeline.features)
    rng = np.random.default_rng(0)
    X = rng.standard_normal((40, len(names)))
    ranker = Ranker.fit(
        X,
        X[:, 0],
        feature_names=names,
        feature_set=pipeline.features,
        lambda_l2=1.0,
        alpha_l1=0.0,
    )
    return ViewpointModel(pipeline=pipeline, ranker=ranker, meta={})


def centring_error(calibration: str) -> float:
    body = ForeignBody(name="blue", color="blue", position=[0.0045, -0.003], size=[0.003])
    scene = PhantomScene(bodies=[body])
    camera = SimulatedEndoscope(mounting=MOUNTING, calibration_file=calibration)
    scenario = AutocamScenario(
        scene=scene, camera=camera, planner=PlannerConfig(mode="best", dwell_time=0.5)
    )
    station = build_autocam(scenario, model=one_body_model())
    run = run_autocam(station, scenario)
    assert run.status.phase == "done"
    v, u = np.nonzero(run.final_label_image == station.labels["blue"])
    h, w = run.final_label_image.shape
    return float(np.hypot(u.mean() + 0.5 - w / 2, v.mean() + 0.5 - h / 2))


def test_autocam_centres_with_the_calibration_and_not_without(calibration_file):
    out, _ = calibration_file
    with_calibration = centring_error(str(out))
    nominal = centring_error("")
    print(
        f"\nautocam centring error at 1080p on the off-nominal camera: with the calibration "
        f"{with_calibration:.1f} px, with the nominal camera {nominal:.1f} px"
    )
    assert with_calibration <= CENTRING_TOLERANCE_PX_1080P < nominal
