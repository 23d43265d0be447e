"""`dwellcam reproduce`: the paper's three experiments (and those beyond it that need
learning, analysis/learning/experiments.py `EXPERIMENTS`), recorded and evaluated end to end
with the paper-faithful and the improved pipeline, beside the paper's reported figures.

For each experiment: record (or reuse) scripted-expert demonstrations (the experiment's scene
and expert presets) through the full simulated Diagram (diagrams/recorder.py) until the
protocol's 100 training + 25 test candidate viewpoints are covered, run the protocol
(analysis/learning/experiments.py) with both pipelines, draw the learning curves, and evaluate
each model fitted on all of them on a *held-out block*: fresh seeds, new scenes of the same
task with other body counts and lighting (`generalisation_config`), the camera effects of
the preset on, with 95 % intervals. Every table shows chance level and the best single
feature (chosen on the training split) beside the ranker.

Seeds come from analysis/learning/seed_ranges.py's report ranges ("protocol", "held-out"):
no seed that anything was calibrated or designed on is reported.
"""

import collections
import contextlib
import csv
import dataclasses
import io
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from dwellcam.analysis.common.files import write_atomically
from dwellcam.analysis.demonstrations.dataset import open_dataset
from dwellcam.analysis.demonstrations.expert import expert_preset
from dwellcam.analysis.learning.annotate import annotate, write_png
from dwellcam.analysis.learning.experiments import (
    EXPERIMENTS,
    Estimate,
    ProtocolResult,
    evaluate_held_out,
    extract_candidates,
    run_protocol,
)
from dwellcam.analysis.learning.metrics import plot_learning_curve
from dwellcam.analysis.learning.seed_ranges import REPORT_RANGES, check_reportable
from dwellcam.analysis.learning.viewpoint_model import PIPELINES
from dwellcam.analysis.twin.scene_generators import preset
from dwellcam.analysis.twin.task_scenes import generalisation_config
from dwellcam.diagrams.recorder import RecordingConfig, record_dataset

DEMOS = {n: e.demos for n, e in EXPERIMENTS.items()}
"""Demonstrations recorded per experiment: enough for 125 labelled candidates with margin
(experiment 1 has 2-3 bodies per scene, experiment 2 has 2-8, experiment 3 has 2-4)."""


@dataclasses.dataclass
class ReproductionConfig:
    experiments: list[int] = dataclasses.field(default_factory=lambda: [1, 2, 3])
    demos: dict[int, int] = dataclasses.field(default_factory=lambda: dict(DEMOS))
    held_out_demos: int = 20
    """Demonstrations of the held-out block per experiment."""
    image_size: tuple[int, int] = (1920, 1080)
    preset: str | None = None
    """Scene preset for every experiment; None: each experiment's own (`EXPERIMENTS`)."""
    expert: str | None = None
    """Expert preset for every experiment; None: each experiment's own."""
    workers: int = 2
    seed: int = REPORT_RANGES["protocol"].start
    """Seed of the first demonstration (a report range: seed_ranges.py)."""
    held_out_seed: int = REPORT_RANGES["held-out"].start
    """Seed of the held-out block's first demonstration."""
    split_seed: int = 0
    n_splits: int = 10
    """Random train/test splits the protocol is repeated over (the tables show the mean: a
    split's 25 test candidates are only 3-10 demonstrations)."""
    n_train: int = 100
    n_test: int = 25
    """Candidate viewpoints for training and testing (the paper's 100 and 25)."""
    n_resamples: int = 20
    progress: bool = True
    """Progress bars for recording and candidate extraction (the phase lines always print)."""


@dataclasses.dataclass
class ExperimentReport:
    experiment: int
    results: dict[str, ProtocolResult]
    """Pipeline name -> protocol result (over n_splits splits)."""
    held_out: dict[str, dict[str, Estimate]]
    """Pipeline name -> figures (with 95 % intervals) of its model on the held-out block."""
    scenes: str = ""
    """The scene preset recorded (the experiment's own unless the configuration overrode it)."""
    expert: str = ""
    """The expert preset recorded."""
    phase_seconds: dict[str, float] = dataclasses.field(default_factory=dict)
    """Phase name -> wall-clock seconds it took (see `PhaseClock`)."""


class PhaseClock:
    """Times the phases of a reproduction and prints a line as each one starts and ends
    (elapsed seconds), so a long run is never silent; `seconds` sums them by name."""

    def __init__(self, prefix: str, *, stream=None):
        self.prefix = prefix
        self.stream = stream
        self.seconds: dict[str, float] = collections.defaultdict(float)

    def _print(self, text: str) -> None:
        print(f"{self.prefix} {text}", file=self.stream or sys.stdout, flush=True)

    @contextlib.contextmanager
    def phase(self, name: str, detail: str = ""):
        self._print(f"{name}{f' ({detail})' if detail else ''} ...")
        start = time.perf_counter()
        yield
        elapsed = time.perf_counter() - start
        self.seconds[name] += elapsed
        self._print(f"{name}: {elapsed:.1f} s")


def _record(
    config: ReproductionConfig, recording: RecordingConfig, experiment: int, seeds, out, client
):
    record_dataset(
        recording,
        experiment=experiment,
        seeds=seeds,
        out=out,
        workers=config.workers,
        client=client,
        progress=config.progress,
    )
    return list(open_dataset(out))


def _candidates(demos, pipeline, *, config: ReproductionConfig, what: str, client=None):
    """Every demonstration's candidate regions, features and labels (in demonstration order),
    with a progress bar; on the cluster when there is one (a task per demonstration; `demos`
    then the futures of the demonstrations scattered to it once, for both pipelines), where
    they stay: the list is returned as one future (`_collect`) that the protocol's tasks
    read, never brought to this process."""
    from tqdm import tqdm

    bar = tqdm(total=len(demos), desc=what, unit="demo", disable=not config.progress, leave=False)
    with bar:
        if client is None:
            candidates = []
            for demo in demos:
                candidates.append(extract_candidates(demo, pipeline))
                bar.update(1)
            return candidates
        from distributed import as_completed

        futures = client.map(extract_candidates, demos, pipeline=pipeline, pure=False)
        for _ in as_completed(futures):
            bar.update(1)
        return client.submit(_collect, *futures, pure=False)


def _collect(*items) -> list:
    """The items as one list (a task: the candidates of all demonstrations in one future)."""
    return list(items)


def _submitter(client):
    """`run_protocol`'s `submit`: here (None) or a task on the cluster."""
    if client is None:
        return None

    def submit(function, *args, **kwargs):
        return client.submit(function, *args, pure=False, **kwargs)

    return submit


def _run(client, function, *args):
    """function(*args) here, or as a task on the cluster (its arguments may be futures)."""
    if client is None:
        return function(*args)
    return client.submit(function, *args, pure=False).result()


def reproduce_experiment(
    config: ReproductionConfig, experiment: int, out: Path, *, client=None
) -> ExperimentReport:
    """One experiment end to end (module docstring); `client`: the Dask cluster recording,
    candidate extraction, the protocol's splits and the held-out evaluation run on
    (diagrams/cluster.py; None: recording in this process or on a LocalCluster of
    config.workers, the rest here). Prints a line per phase with its time (`PhaseClock`)."""
    clock = PhaseClock(f"[experiment {experiment}]")
    definition = EXPERIMENTS[experiment]
    scenes, expert = config.preset or definition.scenes, config.expert or definition.expert
    recording = RecordingConfig(
        generation=preset(scenes), expert=expert_preset(expert)
    ).with_image_size(*config.image_size)
    seeds = list(range(config.seed, config.seed + config.demos[experiment]))
    held_out_seeds = list(range(config.held_out_seed, config.held_out_seed + config.held_out_demos))
    check_reportable(seeds, what=f"experiment {experiment}'s protocol")
    check_reportable(held_out_seeds, what=f"experiment {experiment}'s held-out block")
    with clock.phase("record", f"{len(seeds)} demonstrations"):
        demos = _record(
            config, recording, experiment, seeds, out / "data" / f"exp{experiment}", client
        )
    general = dataclasses.replace(
        recording, generation=generalisation_config(experiment, recording.generation)
    )
    with clock.phase("record held-out block", f"{len(held_out_seeds)} demonstrations"):
        held_out_demos = _record(
            config,
            general,
            experiment,
            held_out_seeds,
            out / "data" / f"exp{experiment}_held_out",
            client,
        )

    on_workers = (
        (client.scatter(demos), client.scatter(held_out_demos))
        if client
        else (demos, held_out_demos)
    )
    results, held_out = {}, {}
    for name, make in PIPELINES.items():
        pipeline = make()
        with clock.phase("proposals and features", name):
            candidates = _candidates(
                on_workers[0], pipeline, config=config, what=f"{name} candidates", client=client
            )
        with clock.phase(
            "training, sweep, learning curve",
            f"{name}: {config.n_splits} splits, {config.n_resamples} resamples",
        ):
            result = run_protocol(
                candidates,
                pipeline,
                n_splits=config.n_splits,
                seed=config.split_seed,
                n_resamples=config.n_resamples,
                n_train=config.n_train,
                n_test=config.n_test,
                submit=_submitter(client),
            )
        results[name] = result
        with clock.phase("held-out block", name):
            held_out_candidates = _candidates(
                on_workers[1],
                pipeline,
                config=config,
                what=f"{name} held-out block",
                client=client,
            )
            held_out[name] = _run(
                client, evaluate_held_out, result.model, result.baseline, held_out_candidates
            )
        with clock.phase("figures and models", name):
            if result.curve is not None:
                plot_learning_curve(
                    result.curve,
                    out / f"learning_curve_exp{experiment}_{name}.png",
                    title=f"experiment {experiment}, {name} pipeline",
                    paper_test_mse=definition.paper[2] if definition.paper else None,
                )
            result.model.save(out / f"model_exp{experiment}_{name}.json")
            _annotated_examples(result, demos, out / "examples", experiment, name)
    return ExperimentReport(
        experiment=experiment,
        results=results,
        held_out=held_out,
        phase_seconds=dict(clock.seconds),
        scenes=scenes,
        expert=expert,
    )


def format_phases(reports: list[ExperimentReport], total_seconds: float) -> str:
    """The summary of where the time went: each phase's seconds per experiment and in all."""
    names = list(dict.fromkeys(n for r in reports for n in r.phase_seconds))
    header = "".join(f"{f'exp {r.experiment}':>9s}" for r in reports)
    lines = [f"time per phase (s)  {'':24s}{header}{'all':>9s}"]
    for name in names:
        values = [r.phase_seconds.get(name, 0.0) for r in reports]
        cells = "".join(f"{v:9.1f}" for v in values)
        lines.append(f"  {name:42s}{cells}{sum(values):9.1f}")
    lines.append(f"  {'total (wall clock)':42s}{'':{9 * len(reports)}s}{total_seconds:9.1f}")
    return "\n".join(lines)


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


def _mean_std(result: ProtocolResult, field: str, *, percent: bool) -> str:
    mean, std = result.mean(field), result.std(field)
    if percent:
        return f"{100 * mean:5.1f}% +-{100 * std:4.1f}"
    return f"{mean:6.3f} +-{std:5.3f}"


def _most_chosen(result: ProtocolResult, width: int = 17) -> str:
    """The single feature chosen on most splits (all of them: results.json)."""
    text = result.best_features.split(", ")[0]
    return text if len(text) <= width else text[: width - 1] + "~"


HELD_OUT_ROWS = (
    ("rank accuracy", "rank_accuracy", True),
    ("  best single feature", "best_feature_rank_accuracy", True),
    ("  chance level", "chance_rank_accuracy", True),
    ("box accuracy", "box_accuracy", True),
    ("test MSE", "mse", False),
)
"""The held-out block's rows: (label, key of `evaluate_held_out`, percent)."""


def _estimate(estimate: Estimate | None, *, percent: bool) -> str:
    """A value with its 95 % interval, e.g. "90.0 [74-97]%"."""
    if estimate is None or not math.isfinite(estimate.value):
        return "n/a"
    if percent:
        return f"{100 * estimate.value:.1f} [{100 * estimate.low:.0f}-{100 * estimate.high:.0f}]%"
    return f"{estimate.value:.3f} [{estimate.low:.3f}-{estimate.high:.3f}]"


def format_report(report: ExperimentReport) -> str:
    """One table: the paper's figures | paper-faithful here | improved here (means +- std over
    the random splits; box accuracy also over every recorded demonstration), then the
    held-out block with 95 % intervals."""
    definition = EXPERIMENTS[report.experiment]
    box, rank, test_mse, train_mse = definition.paper or (math.nan,) * 4
    paper, improved = report.results["paper"], report.results["improved"]
    n_splits = len(paper.splits)

    def both(field, percent):
        return _mean_std(paper, field, percent=percent), _mean_std(improved, field, percent=percent)

    def number(value):
        return "" if not math.isfinite(value) else f"{value:6.3f}"

    def reported(value):
        return "" if not math.isfinite(value) else _percent(value)

    first_p, first_i = paper.splits[0], improved.splits[0]
    rows = [
        ("box accuracy (test demos)", reported(box), *both("box_accuracy", True)),
        (
            "box accuracy (all demos)",
            "",
            _percent(paper.box_accuracy_all),
            _percent(improved.box_accuracy_all),
        ),
        ("rank accuracy", reported(rank), *both("rank_accuracy", True)),
        ("  best single feature", "", *both("best_feature_rank_accuracy", True)),
        ("  (chosen on training)", "", _most_chosen(paper), _most_chosen(improved)),
        ("  chance level", "", *both("chance_rank_accuracy", True)),
        ("test MSE", number(test_mse), *both("mse_test", False)),
        ("train MSE", number(train_mse), *both("mse_train", False)),
        (
            "lambda, alpha (split 1)",
            "",
            f"{first_p.lambda_l2:g}, {first_p.alpha_l1:g}",
            f"{first_i.lambda_l2:g}, {first_i.alpha_l1:g}",
        ),
        (
            "train / test candidates",
            "100 / 25" if definition.paper else "",
            f"{first_p.n_train} / {first_p.n_test}",
            f"{first_i.n_train} / {first_i.n_test}",
        ),
        (
            "test demonstrations",
            "",
            f"{first_p.n_test_demonstrations}",
            f"{first_i.n_test_demonstrations}",
        ),
    ]
    n_held_out = report.held_out["improved"]["rank_accuracy"].n
    rows.append((f"held-out ({n_held_out} demos, 95% CI)", "", "", ""))
    for label, key, percent in HELD_OUT_ROWS:
        rows.append(
            (
                f"  {label}",
                "",
                _estimate(report.held_out["paper"].get(key), percent=percent),
                _estimate(report.held_out["improved"].get(key), percent=percent),
            )
        )
    lines = [
        f"Experiment {report.experiment}: {definition.title} "
        f"(scenes {report.scenes or definition.scenes!r}, "
        f"expert {report.expert or definition.expert!r}; "
        f"{paper.splits[0].n_demonstrations} demonstrations; means +- std over {n_splits} "
        f"random splits)",
        f"  {'':30s} {'paper (reported)':>16s} {'paper-faithful':>19s} {'improved':>19s}",
    ]
    lines += [f"  {a:30s} {b:>16s} {c:>19s} {d:>19s}" for a, b, c, d in rows]
    return "\n".join(lines)


def report_rows(reports: list[ExperimentReport]) -> list[dict]:
    rows = []
    for report in reports:
        paper = EXPERIMENTS[report.experiment].paper
        if paper is not None:
            box, rank, test_mse, train_mse = paper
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
            for key, estimate in report.held_out[name].items():
                for part, value in estimate.row().items():
                    row[f"held_out_{key}_{part}"] = value
            rows.append(row)
    return rows


def write_reports(reports: list[ExperimentReport], out: Path) -> None:
    rows = report_rows(reports)
    write_atomically(out / "results.json", json.dumps(rows, indent=1))
    buffer = io.StringIO()
    fields = sorted(
        {key for row in rows for key in row}, key=lambda k: (k != "experiment", k != "pipeline", k)
    )
    writer = csv.DictWriter(buffer, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    write_atomically(out / "results.csv", buffer.getvalue())


def label_noise_report(experiment: int, count: int) -> str:
    """The label noise of every expert preset on `count` scenes of an experiment (its scene
    preset; seeds from the "label-noise" report range): analysis/learning/label_noise.py."""
    from dwellcam.analysis.demonstrations.expert import EXPERT_PRESETS
    from dwellcam.analysis.learning.label_noise import expert_labels, format_summaries, summarise
    from dwellcam.analysis.twin.task_scenes import generate_task_scene

    definition = EXPERIMENTS[experiment]
    generation = preset(definition.scenes)
    seeds = REPORT_RANGES["label-noise"].seeds(count)
    summaries = {}
    for name in EXPERT_PRESETS:
        expert = expert_preset(name)
        rows = [
            expert_labels(
                generate_task_scene(experiment, s, config=generation), expert=expert, seed=s
            )
            for s in seeds
        ]
        summaries[name] = summarise(rows)
    return format_summaries(
        summaries,
        title=f"Label noise, experiment {experiment} (scenes {definition.scenes!r}; seeds "
        f"{seeds[0]}-{seeds[-1]}; bodies' true centres as candidates)",
    )
