"""The ``xrayjoints`` command line: parse, call, write, set the exit code.

Exit codes: 0 everything done, 1 some images failed (each has an ``error``
row in ``issues.csv``), 2 a usage error (bad option, unreadable table).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import pandas as pd

from . import __version__
from .errors import InputError, XrayJointsError

__all__ = ["build_parser", "main"]

log = logging.getLogger("xrayjoints")

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text!r}")
    return value


# --------------------------------------------------------------------------- stats / place
def _add_stats(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "stats",
        help="relative segment-length statistics (paper Eq. 5, 7, 9)",
        description="Relative values Jk/J per finger and segment: n, mean, sample std, "
        "min, max, range and the 95%% CI of the mean, optionally grouped.",
    )
    p.add_argument(
        "lengths", nargs="?", help="lengths table, long (lengths.csv) or wide (J1,J2,J3)"
    )
    p.add_argument("--paper", action="store_true", help="use the source paper's Table 1 (bundled)")
    p.add_argument("-o", "--output", help="write stats.csv here")
    p.add_argument("--by", nargs="+", default=[], metavar="COLUMN", help="group by these columns")
    p.add_argument(
        "--skip-incomplete",
        action="store_true",
        help="leave out fingers that lack a segment instead of stopping",
    )
    p.set_defaults(func=_run_stats)


def _load_relative(args: argparse.Namespace) -> pd.DataFrame:
    from . import stats

    if getattr(args, "paper", False) and args.lengths:
        raise InputError("give either a lengths table or --paper, not both")
    if args.lengths:
        long = stats.read_lengths(args.lengths)
        where = args.lengths
    else:
        long = stats.tidy_lengths(stats.paper_table())
        where = "the paper's Table 1"
    try:
        return stats.relative_lengths(long, skip_incomplete=args.skip_incomplete)
    except InputError as exc:
        raise exc.with_path(where) from None


def _run_stats(args: argparse.Namespace) -> int:
    from . import stats

    if not args.lengths and not args.paper:
        raise InputError("give a lengths table (LENGTHS.csv) or --paper")
    rel = _load_relative(args)
    table = stats.summarize(rel, by=args.by)
    with pd.option_context("display.width", 140, "display.max_rows", 500):
        print(table.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    if args.output:
        write_csv_atomic(table, Path(args.output))
        print(f"wrote {args.output}", file=sys.stderr)
    return EXIT_OK


def _add_place(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "place",
        help="joint positions for a finger model of a given length",
        description="Segment lengths and joint positions (from the MCP) for a finger model "
        "of total length LENGTH: mean, min and max over the measured fingers.",
    )
    p.add_argument("finger", help="thumb, index (grooming), middle, ring, little or 1-5")
    p.add_argument("length", type=_positive_float, help="the model's total finger length")
    p.add_argument("--lengths", help="lengths table (default: the paper's Table 1)")
    p.add_argument("--json", action="store_true", help="print JSON for a rigging script")
    p.set_defaults(func=_run_place)


def _run_place(args: argparse.Namespace) -> int:
    from .stats import place

    # place uses every complete finger of the table; incomplete ones cannot be placed
    rel = _load_relative(argparse.Namespace(lengths=args.lengths, skip_incomplete=True))
    result = place(rel, args.finger, args.length)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
        return EXIT_OK
    print(f"{result.finger} finger model, total length {result.length:g} (n = {result.n})")
    print(f"{'segment':<10}{'mean':>10}{'min':>10}{'max':>10}{'range':>10}")
    for name, s in result.segments.items():
        print(f"{name:<10}{s['mean']:>10.2f}{s['min']:>10.2f}{s['max']:>10.2f}{s['range']:>10.2f}")
    print(f"{'joint':<10}{'mean':>10}{'min':>10}{'max':>10}   (distance from the MCP)")
    for name, j in result.joints.items():
        print(f"{name:<10}{j['mean']:>10.2f}{j['min']:>10.2f}{j['max']:>10.2f}")
    return EXIT_OK


# --------------------------------------------------------------------------- synth
def _add_synth(sub: argparse._SubParsersAction) -> None:
    from .synth import FORMATS, PRESETS

    p = sub.add_parser(
        "synth",
        help="phantom hand radiographs with ground truth",
        description="Write phantom radiographs with their truth landmarks.csv, lengths.csv, "
        "spacing.csv and manifest.json.",
    )
    p.add_argument("outdir", help="output folder")
    p.add_argument("-n", type=_positive_int, default=10, help="number of images (default 10)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--preset", choices=PRESETS, default="realistic")
    p.add_argument("--format", choices=[*FORMATS, "mixed"], default="png16", dest="fmt")
    p.set_defaults(func=_run_synth)


def _run_synth(args: argparse.Namespace) -> int:
    from .synth import write_phantoms

    truth = write_phantoms(args.outdir, args.n, seed=args.seed, preset=args.preset, fmt=args.fmt)
    print(
        f"wrote {args.n} {args.preset} phantoms ({args.fmt}) and {len(truth)} truth landmarks "
        f"to {args.outdir}",
        file=sys.stderr,
    )
    return EXIT_OK


# --------------------------------------------------------------------------- measure
def _add_measure(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "measure",
        help="measure a folder of hand radiographs",
        description="Find the joints on every radiograph under INPUT (files and folders, searched "
        "recursively) and write landmarks.csv, lengths.csv, issues.csv, run.json and overlays/.",
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="image files or folders")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="output folder")
    p.add_argument("--workers", type=_positive_int, help="processes (default: every core)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--spacing", type=_positive_float, metavar="MM", help="pixel size for every image")
    g.add_argument("--spacing-file", metavar="CSV", help="spacing.csv: image, spacing_mm")
    p.add_argument("--no-overlays", action="store_true", help="do not draw overlays/")
    p.add_argument("--resume", action="store_true", help="skip images already measured in OUTDIR")
    p.add_argument(
        "--timeout", type=_positive_float, default=120.0, help="seconds per image (default 120)"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_measure)


def _run_measure(args: argparse.Namespace) -> int:
    from .batch import find_images, run_batch
    from .io import read_spacing_table

    spacing: dict[str, float] | float | None = args.spacing
    if args.spacing_file:
        spacing = read_spacing_table(args.spacing_file)
    items, problems = find_images(args.inputs)
    if not items and not problems:
        raise InputError(f"no image files under {', '.join(args.inputs)}")
    summary = run_batch(
        items,
        args.output,
        workers=args.workers,
        spacing=spacing,
        overlays=not args.no_overlays,
        resume=args.resume,
        timeout=args.timeout,
        progress=not args.quiet,
        extra_issues=problems,
        run_info={"command": ["xrayjoints", *sys.argv[1:]]},
    )
    print(
        f"measured {summary.n_measured} of {summary.n_images} images "
        f"({summary.n_failed} failed, {summary.n_skipped} already done) in "
        f"{summary.seconds:.1f} s -> {summary.outdir}",
        file=sys.stderr,
    )
    return EXIT_OK if summary.ok else EXIT_FAILED


# --------------------------------------------------------------------------- demo
def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="phantoms -> measure -> score -> statistics, in one go",
        description="Make a small set of realistic phantom radiographs, measure them, score the "
        "detections against the phantoms' truth and compute the relative-length statistics.",
    )
    p.add_argument("outdir", nargs="?", default="xrayjoints-demo", help="output folder")
    p.add_argument("-n", type=_positive_int, default=6, help="phantoms (default 6)")
    p.add_argument("--seed", type=int, default=2024)
    p.add_argument("--workers", type=_positive_int)
    p.set_defaults(func=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from . import compare, stats
    from .batch import find_images, run_batch
    from .io import read_spacing_table
    from .synth import write_phantoms

    out = Path(args.outdir)
    data = out / "phantoms"
    print(f"1/4 drawing {args.n} realistic phantoms into {data}", file=sys.stderr)
    write_phantoms(data, args.n, seed=args.seed, preset="realistic", fmt="mixed")
    print("2/4 measuring them", file=sys.stderr)
    items, _ = find_images([data / "images"])
    items = [type(i)(i.path, "images/" + i.key) for i in items]
    spacing = read_spacing_table(data / "spacing.csv")
    summary = run_batch(items, out / "measured", workers=args.workers, spacing=spacing)
    print("3/4 scoring against the truth", file=sys.stderr)
    detected = pd.read_csv(out / "measured" / "landmarks.csv")
    truth = pd.read_csv(data / "landmarks.csv")
    truth = truth[truth.landmark != "CMC"]
    errors, presence = compare.landmark_errors(detected, truth, spacing)
    table = compare.landmark_summary(errors, presence)
    write_csv_atomic(errors, out / "scores" / "landmark_errors.csv")
    write_csv_atomic(table, out / "scores" / "landmark_summary.csv")
    print("4/4 relative-length statistics", file=sys.stderr)
    long = stats.read_lengths(out / "measured" / "lengths.csv")
    rel = stats.relative_lengths(long, skip_incomplete=True)
    st = stats.summarize(rel)
    write_csv_atomic(st, out / "stats.csv")
    pooled = table[(table.finger == "all") & (table.landmark == "all")].iloc[0]
    print(f"\nxrayjoints demo: {summary.n_measured}/{summary.n_images} phantoms measured")
    print(
        f"landmarks: {int(pooled.n)} matched, {int(pooled.missing)} missed; error median "
        f"{pooled.median_mm:.2f} mm, mean {pooled.mean_mm:.2f} mm, within 2 mm "
        f"{100 * pooled.sdr_2mm:.0f} %, within 4 mm {100 * pooled.sdr_4mm:.0f} %"
    )
    per = table[(table.finger == "all") & (table.landmark != "all")]
    print("  by landmark: " + ", ".join(f"{r.landmark} {r.median_mm:.2f} mm" for r in per.itertuples()))
    if not st.empty:
        print("\nrelative lengths (mean [min, max]) of the measured phantoms:")
        for r in st[st.segment.isin(["J1", "J2", "J3"])].itertuples():
            print(f"  {r.finger:<7}{r.segment}: {r.mean:.3f} [{r.min:.3f}, {r.max:.3f}]  n={r.n}")
    print(f"\nall outputs in {out}/ (overlays in {out}/measured/overlays/)")
    return EXIT_OK


# --------------------------------------------------------------------------- helpers
def write_csv_atomic(table: pd.DataFrame, path: Path) -> None:
    """Write a CSV through a temporary file and a rename, so it is never half written."""
    from .batch import atomic_write_csv

    atomic_write_csv(table, path)


_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_measure,
    _add_demo,
    _add_stats,
    _add_place,
    _add_synth,
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``xrayjoints`` command."""
    parser = argparse.ArgumentParser(
        prog="xrayjoints",
        description="Measure finger joints on hand radiographs; relative joint positions for rigs.",
    )
    parser.add_argument("--version", action="version", version=f"xrayjoints {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for adder in _COMMANDS:
        adder(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="xrayjoints: %(message)s",
        stream=sys.stderr,
    )
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return int(args.func(args))
    except InputError as exc:
        print(f"xrayjoints {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except XrayJointsError as exc:
        print(f"xrayjoints {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("xrayjoints: interrupted", file=sys.stderr)
        return 130
