"""`dwellcam reproduce`: the paper's three experiments, recorded and evaluated end to end with
the paper-faithful and the improved pipeline, beside the paper's reported figures.

For each experiment: record (or reuse) scripted-expert demonstrations through the full
simulated Diagram (diagrams/recorder.py) until the protocol's 100 training + 25 test candidate
viewpoints are covered, run the protocol (analysis/experiments.py) with both pipelines, draw
the learning curves, and test generalisation: the improved model trained on the experiment's
scenes is evaluated on new scenes of the same task with other body counts, placements and
lighting (`generalisation_config`).
"""

import csv
import dataclasses
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from dwellcam.analysis.annotate import annotate, write_png
from dwellcam.analysis.dataset import open_dataset
from dwellcam.analysis.experiments import (
    PAPER_RESULTS,
    ExperimentResult,
    evaluate_model,
    extract_candidates,
    run_experiment,
)
from dwellcam.analysis.metrics import plot_learning_curve
from dwellcam.analysis.scene_generators import SceneGenerationConfig, preset
from dwellcam.analysis.viewpoint_model import PIPELINES
from dwellcam.diagrams.recorder import RecordingConfig, record_dataset

DEMOS = {1: 56, 2: 32, 3: 48}
"""Demonstrations recorded per experiment: enough for 125 labelled candidates with margin
(experiment 1 has 2-3 bodies per scene, experiment 2 has 2-8, experiment 3 has 2-4)."""


@dataclasses.dataclass
class ReproductionConfig:
    experiments: list[int] = dataclasses.field(default_factory=lambda: [1, 2, 3])
    demos: dict[int, int] = dataclasses.field(default_factory=lambda: dict(DEMOS))
    generalisation_demos: int = 20
    image_size: tuple[int, int] = (1920, 1080)
    preset: str = "paper"
    workers: int = 2
    seed: int = 0
    """Seed of the first demonstration; generalisation scenes use seeds from 100000 on."""
    split_seed: int = 0
    n_resamples: int = 20


def generalisation_config(experiment: int, base: SceneGenerationConfig) -> SceneGenerationConfig:
    """New scenes of the same task: other counts, and a brighter / dimmer light with more
    room light than the training scenes (placements differ by seed anyway)."""
    config = dataclasses.replace(base)
    if experiment == 1:
        config.experiment1_distractors = [3, 4]
    elif experiment == 2:
        config.experiment2_targets = [2, 5]
        config.experiment2_distractors = [2, 3]
    else:
        config.experiment3_rectangles = [3, 4]
    randomization = dataclasses.replace(base.randomization)
    randomization.light_intensity = [3.2, 5.0]
    randomization.fill_intensity = [0.2, 0.6]
    config.randomization = randomization
    return config.validate(source=f"generalisation scenes of experiment {experiment}")


@dataclasses.dataclass
class ExperimentReport:
    experiment: int
    results: dict[str, ExperimentResult]
    """Pipeline name -> protocol result."""
    generalisation: dict[str, dict]
    """Pipeline name -> metrics of its model on the generalisation scenes."""


def _record(config: ReproductionConfig, recording: RecordingConfig, experiment: int, seeds, out):
    record_dataset(recording, experiment=experiment, seeds=seeds, out=out, workers=config.workers)
    return list(open_dataset(out))


def reproduce_experiment(
    config: ReproductionConfig, experiment: int, out: Path
) -> ExperimentReport:
    recording = RecordingConfig(generation=preset(config.preset)).with_image_size(
        *config.image_size
    )
    seeds = list(range(config.seed, config.seed + config.demos[experiment]))
    demos = _record(config, recording, experiment, seeds, out / "data" / f"exp{experiment}")
    general = dataclasses.replace(
        recording, generation=generalisation_config(experiment, recording.generation)
    )
    gen_seeds = list(range(100000, 100000 + config.generalisation_demos))
    gen_demos = _record(
        config, general, experiment, gen_seeds, out / "data" / f"exp{experiment}_new"
    )

    results, generalisation = {}, {}
    for name, make in PIPELINES.items():
        pipeline = make()
        result = run_experiment(
            demos, pipeline, seed=config.split_seed, n_resamples=config.n_resamples
        )
        results[name] = result
        candidates = [extract_candidates(d, pipeline) for d in gen_demos]
        generalisation[name] = evaluate_model(result.model, candidates)
        generalisation[name]["n_demonstrations"] = len(candidates)
        if result.curve is not None:
            plot_learning_curve(
                result.curve,
                out / f"learning_curve_exp{experiment}_{name}.png",
                title=f"experiment {experiment}, {name} pipeline",
                paper_test_mse=PAPER_RESULTS[experiment][2],
            )
        result.model.save(out / f"model_exp{experiment}_{name}.json")
        _annotated_examples(result, demos, out / "examples", experiment, name)
    return ExperimentReport(experiment=experiment, results=results, generalisation=generalisation)


def _annotated_examples(result, demos, folder: Path, experiment: int, name: str, count: int = 3):
    folder.mkdir(parents=True, exist_ok=True)
    for demo in demos[:count]:
        regions, scores = result.model.score(demo.left)
        choice = int(np.argmax(scores)) if len(scores) else None
        image = annotate(
            demo.left,
            regions,
            scores,
            target_masks=[b.mask for b in demo.bodies if b.is_target and b.mask is not None],
            choice=choice,
            title=f"experiment {experiment}, {name}: {demo.name}",
        )
        write_png(folder / f"exp{experiment}_{name}_{demo.name}.png", image)


def _percent(value: float) -> str:
    return "   n/a" if value is None or not math.isfinite(value) else f"{100 * value:5.1f}%"


def format_report(report: ExperimentReport) -> str:
    """One table: the paper's figures | paper-faithful here | improved here."""
    box, rank, test_mse, train_mse = PAPER_RESULTS[report.experiment]
    paper, improved = report.results["paper"], report.results["improved"]
    rows = [
        (
            "box accuracy",
            _percent(box),
            _percent(paper.box_accuracy),
            _percent(improved.box_accuracy),
        ),
        (
            "rank accuracy",
            _percent(rank),
            _percent(paper.rank_accuracy),
            _percent(improved.rank_accuracy),
        ),
        ("test MSE", f"{test_mse:6.3f}", f"{paper.mse_test:6.3f}", f"{improved.mse_test:6.3f}"),
        ("train MSE", f"{train_mse:6.3f}", f"{paper.mse_train:6.3f}", f"{improved.mse_train:6.3f}"),
        (
            "lambda, alpha",
            "",
            f"{paper.lambda_l2:g}, {paper.alpha_l1:g}",
            f"{improved.lambda_l2:g}, {improved.alpha_l1:g}",
        ),
        (
            "train / test candidates",
            "100 / 25",
            f"{paper.n_train} / {paper.n_test}",
            f"{improved.n_train} / {improved.n_test}",
        ),
        (
            "test demonstrations",
            "",
            f"{paper.n_test_demonstrations}",
            f"{improved.n_test_demonstrations}",
        ),
        (
            "new scenes: rank accuracy",
            "",
            _percent(report.generalisation["paper"]["rank_accuracy"]),
            _percent(report.generalisation["improved"]["rank_accuracy"]),
        ),
        (
            "new scenes: box accuracy",
            "",
            _percent(report.generalisation["paper"]["box_accuracy"]),
            _percent(report.generalisation["improved"]["box_accuracy"]),
        ),
    ]
    lines = [
        f"Experiment {report.experiment}",
        f"  {'':27s} {'paper (reported)':>18s} {'paper-faithful':>16s} {'improved':>12s}",
    ]
    lines += [f"  {a:27s} {b:>18s} {c:>16s} {d:>12s}" for a, b, c, d in rows]
    return "\n".join(lines)


def report_rows(reports: list[ExperimentReport]) -> list[dict]:
    rows = []
    for report in reports:
        box, rank, test_mse, train_mse = PAPER_RESULTS[report.experiment]
        rows.append(
            {
                "experiment": report.experiment,
                "pipeline": "paper (reported)",
                "box_accuracy": box,
                "rank_accuracy": rank,
                "mse_test": test_mse,
                "mse_train": train_mse,
            }
        )
        for name, result in report.results.items():
            row = {"experiment": report.experiment, **result.row()}
            row["new_scenes_rank_accuracy"] = report.generalisation[name]["rank_accuracy"]
            row["new_scenes_box_accuracy"] = report.generalisation[name]["box_accuracy"]
            rows.append(row)
    return rows


def write_reports(reports: list[ExperimentReport], out: Path) -> None:
    rows = report_rows(reports)
    _atomic_write(out / "results.json", json.dumps(rows, indent=1))
    buffer = io.StringIO()
    fields = sorted(
        {key for row in rows for key in row}, key=lambda k: (k != "experiment", k != "pipeline", k)
    )
    writer = csv.DictWriter(buffer, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    _atomic_write(out / "results.csv", buffer.getvalue())


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
