"""``amateur-drawings report SWEEP_DIR --out REPORT.html``: the reproduction report of a finished sweep."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report", help="the reproduction report of a sweep: Tables 1 and 2 beside the paper's, figure, breakdowns",
        description="Static HTML (and the same as markdown beside it, images in REPORT_files/): the paper's Table 1 "
                    "and Table 2 next to the paper's own numbers, the three-panel figure, success by failure reason "
                    "and by synthetic attribute, and a gallery of failures per stage. Table 2 and the breakdowns "
                    "need `amateur-drawings eval success-sweep SWEEP_DIR` first.")
    parser.add_argument("sweep_dir", help="a sweep folder (amateur-drawings sweep)")
    parser.add_argument("--out", default=None, help="report .html (default: SWEEP_DIR/report.html)")
    parser.add_argument("--per-stage", type=int, default=8, help="failures shown per stage (default 8)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from eval.report import build_report

    out = args.out or str(Path(args.sweep_dir) / "report.html")
    paths = build_report(args.sweep_dir, out, per_stage=args.per_stage)
    print(f"report:   {paths['html']}")
    print(f"markdown: {paths['markdown']}")
    return 0
