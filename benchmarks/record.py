"""`dwellcam bench record`: demonstrations per minute at the default image size (1920x1080),
with 1 and with 2 worker processes (the ratio is the parallel speed-up), and the time a
paper-scale dataset of each experiment takes at the 2-worker rate (as many demonstrations as
`dwellcam reproduce` records: enough for 100 + 25 labelled candidate viewpoints)."""

import tempfile
import time

from dwellcam.diagrams.recorder import RecordingConfig, record_dataset
from dwellcam.diagrams.reproduction import DEMOS

GOALS = {"paper_scale_minutes_experiment_1": "<= 5"}


def _rate(config, *, experiment: int, seeds: list[int], workers: int) -> float:
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        record_dataset(
            config, experiment=experiment, seeds=seeds, out=folder, workers=workers, progress=False
        )
        return len(seeds) / (time.perf_counter() - start) * 60.0


def run(*, demos: int = 6) -> dict:
    config = RecordingConfig()
    figures = {}
    one = _rate(config, experiment=1, seeds=list(range(900, 900 + demos)), workers=1)
    two = _rate(config, experiment=1, seeds=list(range(950, 950 + demos)), workers=2)
    figures["demos_per_minute_1_worker"] = one
    figures["demos_per_minute_2_workers"] = two
    figures["speedup_2_workers"] = two / one
    for experiment, count in DEMOS.items():
        rate = (
            two
            if experiment == 1
            else _rate(
                config, experiment=experiment, seeds=list(range(980, 980 + demos)), workers=2
            )
        )
        figures[f"paper_scale_demonstrations_experiment_{experiment}"] = count
        figures[f"paper_scale_minutes_experiment_{experiment}"] = count / rate
    return figures
