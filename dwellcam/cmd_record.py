"""Record scripted-expert demonstrations through the full simulated Diagram into a dataset
folder (one sub-folder per demonstration plus index.json; see README "Dataset format").
Demonstration i uses seed S + i, so the same command always records the same data. Each
demonstration is a task: in this process (--workers 1), on a local Dask cluster of --workers
processes, or on a Dask cluster elsewhere (--cluster tcp://scheduler:8786); this process
writes every result."""

import argparse
import contextlib
import dataclasses
from pathlib import Path

from dwellcam.analysis.demonstrations.dataset import DatasetWriter
from dwellcam.analysis.demonstrations.expert import EXPERT_PRESETS, expert_preset
from dwellcam.analysis.learning.experiments import EXPERIMENTS
from dwellcam.analysis.twin.scene_generators import PRESETS, preset
from dwellcam.diagrams.cluster import connect
from dwellcam.diagrams.recorder import RecordingConfig, demonstration_name, record_dataset
from dwellcam.diagrams.scenario import AutocamScenario, SimulatedEndoscope, load_scenario


def image_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT, e.g. 1920x1080, got {text!r}"
        ) from None
    if width < 8 or height < 8:
        raise argparse.ArgumentTypeError(f"image size {text!r} is too small")
    return width, height


def add_cluster_arguments(parser: argparse.ArgumentParser, *, default_workers: int) -> None:
    """--cluster and --workers (shared with `dwellcam reproduce`)."""
    parser.add_argument(
        "--cluster",
        default=None,
        metavar="ADDRESS",
        help="Dask scheduler to record on, e.g. tcp://scheduler:8786, or 'local' for a "
        "LocalCluster of --workers processes (default: local, or this process alone when "
        "--workers is 1)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=default_workers,
        help=f"local worker processes (default {default_workers}; ignored with a scheduler "
        "address)",
    )


def open_cluster(args: argparse.Namespace) -> contextlib.AbstractContextManager:
    """The Dask client the arguments ask for, or None (nothing to connect: record here)."""
    if args.workers < 1:
        raise SystemExit("dwellcam: --workers must be >= 1")
    if args.cluster is None and args.workers == 1:
        return contextlib.nullcontext(None)
    return connect(args.cluster or "local", workers=args.workers)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--experiment",
        type=int,
        choices=sorted(EXPERIMENTS),
        required=True,
        help="1: one blue among yellow; 2: every blue; 3: the circle; 4: the blue disc among "
        "blue rectangles and yellow / orange discs; 5: the largest of same-coloured discs; "
        "6: as 4 (the experiment's expert is the person-like one: use --expert)",
    )
    parser.add_argument("--demos", type=int, required=True, help="number of demonstrations")
    parser.add_argument("--out", type=Path, required=True, help="dataset folder")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first demonstration")
    add_cluster_arguments(parser, default_workers=1)
    parser.add_argument(
        "--image-size",
        type=image_size,
        default=(1920, 1080),
        help="WIDTHxHEIGHT of each eye (default 1920x1080)",
    )
    parser.add_argument(
        "--preset", choices=PRESETS, default="paper", help="scene realism preset (default: paper)"
    )
    parser.add_argument(
        "--expert",
        choices=EXPERT_PRESETS,
        default="ideal",
        help="scripted expert: ideal (clean labels), expert or novice (person-like)",
    )
    parser.add_argument(
        "--stereo",
        action="store_true",
        help="also render and save the right eye (the learning pipeline reads the left only)",
    )
    parser.add_argument(
        "--camera-scenario",
        type=Path,
        default=None,
        metavar="FILE",
        help="record through this scenario's simulated endoscope: its mounting (an "
        "off-nominal lens) and calibration_file (the recordings' pixel mapping, hence their "
        "scoring), e.g. models/scenarios/autocam_offnominal_sim.yaml; --image-size still sets "
        "the size (default: the nominal endoscope)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="YAML",
        help="override --camera-scenario's fields, e.g. "
        "--set 'camera: !SimulatedEndoscope {calibration_file: calibration.yaml}'",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted recording: keep finished demonstrations",
    )


def run(args: argparse.Namespace) -> int:
    if args.demos < 1 or args.seed < 0:
        raise SystemExit("dwellcam record: --demos must be >= 1, --seed >= 0")
    seeds = list(range(args.seed, args.seed + args.demos))
    if not args.resume and args.out.exists():
        writer = DatasetWriter(args.out)
        done = [s for s in seeds if writer.is_complete(demonstration_name(args.experiment, s))]
        if done:
            raise SystemExit(
                f"dwellcam record: {args.out} already holds {len(done)} of these demonstrations;"
                " use --resume to continue, or another --out"
            )
    config = RecordingConfig(
        generation=preset(args.preset), expert=expert_preset(args.expert), stereo=args.stereo
    ).with_image_size(*args.image_size)
    if args.camera_scenario is not None:
        config = with_scenario_camera(config, args.camera_scenario, overrides=args.set)
    elif args.set:
        raise SystemExit("dwellcam record: --set overrides --camera-scenario's fields")
    with open_cluster(args) as client:
        names = record_dataset(
            config, experiment=args.experiment, seeds=seeds, out=args.out, client=client
        )
    print(f"{len(names)} demonstrations of experiment {args.experiment} in {args.out}")
    return 0


def with_scenario_camera(
    config: RecordingConfig, path: Path, *, overrides: list[str]
) -> RecordingConfig:
    """The recording through a scenario's simulated endoscope (its mounting and calibration),
    at the recording's image size."""
    scenario = load_scenario(path, schema=AutocamScenario, overrides=overrides)
    camera = scenario.camera
    if not isinstance(camera, SimulatedEndoscope):
        raise SystemExit(f"dwellcam record: {path} has no simulated endoscope (camera:)")
    return dataclasses.replace(
        config, mounting=camera.mounting, calibration_file=camera.calibration_file
    )
