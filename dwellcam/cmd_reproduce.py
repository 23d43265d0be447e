"""Reproduce the paper's three experiments end to end: record scripted-expert demonstrations
through the simulated rig (or reuse them), run the paper's protocol (100 training / 25 test
candidate viewpoints, hyper-parameter sweep, learning curves) with the paper-faithful and the
improved pipeline, and print one table per experiment beside the paper's figures. Writes
results.csv / results.json, the learning curves and annotated examples (PNG) and the models."""

import argparse
import time
from pathlib import Path

from dwellcam.diagrams.reproduction import (
    ReproductionConfig,
    format_report,
    reproduce_experiment,
    write_reports,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--experiments", type=int, nargs="+", choices=(1, 2, 3), default=[1, 2, 3])
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("reproduction"),
        help="output folder (default ./reproduction; data is reused from it)",
    )
    parser.add_argument("--workers", type=int, default=2, help="recording worker processes")


def run(args: argparse.Namespace) -> int:
    config = ReproductionConfig(experiments=args.experiments, workers=args.workers)
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    reports = []
    for experiment in args.experiments:
        report = reproduce_experiment(config, experiment, args.out)
        reports.append(report)
        print(format_report(report), flush=True)
        write_reports(reports, args.out)
    print(f"\nresults in {args.out} ({time.perf_counter() - start:.0f} s)")
    return 0
