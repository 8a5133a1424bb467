"""``oomech pipeline | report``: the main job and its HTML report."""
from __future__ import annotations

import json
import logging
from pathlib import Path

from oomech.errors import InputError
from oomech.progress import Progress

log = logging.getLogger("oomech")
DEFAULT_OUT = "out/pipeline"


def cmd_pipeline(args) -> int:
    if args.data:
        return _pipeline_data(args)
    from oomech import pipeline
    from oomech.reports import html

    path, state = pipeline.run(args.preset, args.out, stage=args.stage, workers=args.workers)
    m = html.metrics(state)
    for k, v in m.items():
        if v is not None and not k.startswith("validation."):
            print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    print(f"pipeline ({args.preset}) done in {state['total_seconds']:.0f} s; report: {path}")
    return 0


def _pipeline_data(args) -> int:
    from oomech import experiment

    out = args.out if args.out != DEFAULT_OUT else str(Path(DEFAULT_OUT).parent / "experiment")
    with Progress("pipeline --data: FOM runs", None, "runs") as bar:
        s = experiment.run(args.data, out, workers=args.workers,
                           progress=lambda n, tag: bar.update(n, f"last {tag}"))
    for e in s["estimates"]:
        iv = e.get("interval_95")
        print(f"  {e['name']} = {e['value']:.4g}" + (f"  95 % [{iv[0]:.4g}, {iv[1]:.4g}]  {e.get('status', '')}"
                                                     if iv else ""))
    for tag, q in s["validation"].items():
        print(f"  validation {tag}: force R^2 {q.get('r2_force', float('nan')):.4f}")
    if s["discrepancy"]:
        print(f"  discrepancy: {s['discrepancy']['answer']}")
    print(f"pipeline --data {args.data} done in {s['total_seconds']:.0f} s (route: {s['route']}); report: "
          f"{out}/report.html")
    return 0


def cmd_report(args) -> int:
    from oomech.reports import html

    d = Path(args.dir)
    if not (d / "pipeline.json").is_file():
        raise InputError("dir", f"{d} holds no pipeline.json (run 'oomech pipeline --out {d}' first)")
    state = json.loads((d / "pipeline.json").read_text())
    path = html.write_report(d, state)
    print(f"wrote {path} and {d / 'report.json'}")
    return 0


def add_parsers(sub) -> None:
    """The sub-commands of this group on ``sub``."""
    s = sub.add_parser("pipeline", help="the main job: dataset, surrogate, screening, calibration, verification, report")
    s.add_argument("--preset", choices=["quick", "paper", "smoke", "accurate"], default="quick",
                   help="quick: committed campaign and model, 3 + 3 virtual oocytes (<= 10 min); paper: full campaign; "
                        "smoke: the tests' minimal run; accurate: quick on the gridded campaign, data and FOM on the "
                        "accurate time integration")
    s.add_argument("--data", default=None, metavar="DIR",
                   help="a lab's folder with experiment.toml (docs/tutorial.md): import, calibration, validation, "
                        "discrepancy and report on its files instead of a preset")
    s.add_argument("--out", default=DEFAULT_OUT, help="output folder (with --data: default out/experiment)")
    s.add_argument("--stage", default=None, help="rerun this stage alone (others are reused when up to date)")
    s.add_argument("--workers", type=int, default=2,
                   help="Dask workers when the campaign is generated; with --data, processes for the FOM runs")
    s.set_defaults(func=cmd_pipeline)

    s = sub.add_parser("report", help="(re)write the HTML report of a pipeline folder")
    s.add_argument("dir", nargs="?", default="out/pipeline")
    s.set_defaults(func=cmd_report)
