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
from .batch import atomic_write_csv, atomic_write_text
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
        atomic_write_csv(table, Path(args.output))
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
    g.add_argument(
        "--spacing", type=_positive_float, metavar="MM", help="pixel size for every image"
    )
    g.add_argument("--spacing-file", metavar="CSV", help="spacing.csv: image, spacing_mm")
    p.add_argument("--no-overlays", action="store_true", help="do not draw overlays/")
    p.add_argument("--resume", action="store_true", help="skip images already measured in OUTDIR")
    p.add_argument(
        "--timeout", type=_positive_float, default=120.0, help="seconds per image (default 120)"
    )
    p.add_argument(
        "--scheduler",
        choices=["pool", "dask"],
        default="pool",
        help="pool: local processes (default); dask: a Dask bag (needs xrayjoints[dask])",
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
        scheduler=args.scheduler,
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
    errors, presence = compare.landmark_errors(detected, truth, spacing)
    table = compare.landmark_summary(errors, presence)
    atomic_write_csv(errors, out / "scores" / "landmark_errors.csv")
    atomic_write_csv(table, out / "scores" / "landmark_summary.csv")
    print("4/4 relative-length statistics", file=sys.stderr)
    long = stats.read_lengths(out / "measured" / "lengths.csv")
    rel = stats.relative_lengths(long, skip_incomplete=True)
    st = stats.summarize(rel)
    atomic_write_csv(st, out / "stats.csv")
    pooled = table[(table.finger == "all") & (table.landmark == "all")].iloc[0]
    print(f"\nxrayjoints demo: {summary.n_measured}/{summary.n_images} phantoms measured")
    print(
        f"landmarks: {int(pooled.n)} matched, {int(pooled.missing)} missed; error median "
        f"{pooled.median_mm:.2f} mm, mean {pooled.mean_mm:.2f} mm, within 2 mm "
        f"{100 * pooled.sdr_2mm:.0f} %, within 4 mm {100 * pooled.sdr_4mm:.0f} %"
    )
    per = table[(table.finger == "all") & (table.landmark != "all")]
    print(
        "  by landmark: "
        + ", ".join(f"{r.landmark} {r.median_mm:.2f} mm" for r in per.itertuples())
    )
    if not st.empty:
        print("\nrelative lengths (mean [min, max]) of the measured phantoms:")
        for r in st[st.segment.isin(["J1", "J2", "J3"])].itertuples():
            print(f"  {r.finger:<7}{r.segment}: {r.mean:.3f} [{r.min:.3f}, {r.max:.3f}]  n={r.n}")
    print(f"\nall outputs in {out}/ (overlays in {out}/measured/overlays/)")
    return EXIT_OK


# --------------------------------------------------------------------------- compare
def _add_compare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="detected vs manual landmarks and lengths: errors, SDR, Bland-Altman, ICC",
        description="Compare detections (a measure output folder or any landmarks source) with "
        "manual annotations (SCHEMA CSV, LabelMe folder, COCO keypoints JSON, CVAT XML, or a "
        "lengths table).",
    )
    p.add_argument("detected", help="measure OUTDIR, landmarks.csv, LabelMe folder, COCO, CVAT")
    p.add_argument("manual", help="the manual annotations (same formats, or a lengths table)")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR")
    p.add_argument("--spacing-file", metavar="CSV", help="spacing.csv (image, spacing_mm)")
    p.add_argument("--map", metavar="NAMES.json", help="label name -> finger_LANDMARK")
    p.add_argument(
        "--tips-are-tuft",
        action="store_true",
        help="the manual fingertip points are bone tips: score them against TUFT",
    )
    p.set_defaults(func=_run_compare)


def _is_lengths_table(path: str) -> bool:
    p = Path(path)
    if p.suffix.lower() != ".csv" or not p.is_file():
        return False
    cols = set(pd.read_csv(p, nrows=0).columns.str.strip())
    return not {"x", "y", "landmark"} <= cols and ("segment" in cols or "J1" in cols)


def _detected_run(path: str) -> tuple[dict[str, float], dict[str, str]]:
    """Spacing and image paths recorded by a measure run, when `path` is one."""
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    spacing: dict[str, float] = {}
    paths: dict[str, str] = {}
    lengths = folder / "lengths.csv"
    if lengths.is_file():
        t = pd.read_csv(lengths, dtype={"image": str}).dropna(subset=["length_mm"])
        t = t[t.length_px > 0]
        for key, g in t.groupby("image"):
            spacing[str(key)] = float((g.length_mm / g.length_px).median())
    run = folder / "run.json"
    if run.is_file():
        try:
            for item in json.loads(run.read_text()).get("inputs", []):
                paths[str(item["image"])] = str(item["path"])
        except (ValueError, KeyError, TypeError):
            pass
    return spacing, paths


def _run_compare(args: argparse.Namespace) -> int:
    from PIL import Image

    from . import compare
    from .annotations import read_annotations, read_mapping, rescale_to_images
    from .io import read_spacing_table, spacing_for
    from .report import bland_altman_png, error_boxplot_png, summary_markdown
    from .stats import lengths_from_landmarks, read_lengths

    mapping = read_mapping(args.map) if args.map else None
    notes: list[str] = []
    det = read_annotations(args.detected, mapping=mapping)
    run_spacing, run_paths = _detected_run(args.detected)
    spacing: dict[str, float] = dict(run_spacing)
    if args.spacing_file:
        table = read_spacing_table(args.spacing_file)
        keys = set(det.landmarks.image)
        spacing = {k: v for k in keys if (v := spacing_for(table, k)) is not None}
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    det_lm = det.landmarks
    det_keys = sorted(set(det_lm.image))

    if _is_lengths_table(args.manual):
        manual_lengths = read_lengths(args.manual)
        manual_lm = None
        notes.append("the manual table holds lengths, not points: segment lengths compared alone")
    else:
        man = read_annotations(args.manual, mapping=mapping, tips_are_tuft=args.tips_are_tuft)
        if man.warning():
            notes.append(man.warning())
            print(f"xrayjoints compare: warning: {man.warning()}", file=sys.stderr)
        if man.sizes and run_paths:
            actual = {}
            keymap = compare.match_keys(list(run_paths), list(man.sizes))
            for mk, dk in keymap.items():
                try:
                    with Image.open(run_paths[dk]) as im:
                        actual[mk] = im.size
                except OSError:
                    pass
            for k in rescale_to_images(man, actual):
                notes.append(
                    f"{k}: coordinates rescaled from the annotated image size to the file's"
                )
        manual_lm = man.landmarks
        manual_lengths = None
    man_keys = sorted(set(manual_lm.image) if manual_lm is not None else set(manual_lengths.image))
    keymap = compare.match_keys(det_keys, man_keys)
    only_det = sorted(set(det_keys) - set(keymap.values()))
    only_man = sorted(set(man_keys) - set(keymap))
    if only_det:
        notes.append(
            f"{len(only_det)} detected image(s) without annotations: {', '.join(only_det[:10])}"
        )
    if only_man:
        notes.append(f"{len(only_man)} annotated image(s) not detected: {', '.join(only_man[:10])}")
    if not keymap:
        raise InputError("no image is in both tables (keys are matched by path, then file stem)")
    man_spacing = {mk: spacing[dk] for mk, dk in keymap.items() if dk in spacing}
    all_mm = len(man_spacing) == len(keymap)

    summary = pd.DataFrame(columns=compare.SUMMARY_COLUMNS)
    without_cmc = None
    offsets = None
    if manual_lm is not None:
        errors, presence = compare.landmark_errors(det_lm, manual_lm, man_spacing)
        summary = compare.landmark_summary(errors, presence)
        if (errors.landmark == "CMC").any():
            without_cmc = compare.error_stats(errors[errors.landmark != "CMC"])
        atomic_write_csv(errors, out / "landmark_errors.csv")
        atomic_write_csv(summary, out / "landmark_summary.csv")
        # (beyond SCHEMA's tables: the errors split along and across each digit)
        each = compare.landmark_offsets(errors, manual_lm)
        offsets = compare.offset_summary(each)
        atomic_write_csv(each, out / "landmark_offsets.csv")
        atomic_write_csv(offsets, out / "offset_summary.csv")
        error_boxplot_png(errors, "mm" if all_mm else "px", out / "error_by_landmark.png")

    # segment lengths, in mm where every image has a spacing
    inv = {dk: mk for mk, dk in keymap.items()}
    d_len = lengths_from_landmarks(
        det_lm[det_lm.image.isin(inv)].assign(image=lambda t: t.image.map(inv)), man_spacing
    )
    unit = "mm" if all_mm else "px"
    d_long = d_len.assign(length=d_len[f"length_{unit}"])[["image", "finger", "segment", "length"]]
    if manual_lm is not None:
        m_len = lengths_from_landmarks(manual_lm[manual_lm.image.isin(keymap)], man_spacing)
        m_long = m_len.assign(length=m_len[f"length_{unit}"])[
            ["image", "finger", "segment", "length"]
        ]
    else:
        m_long = manual_lengths[manual_lengths.image.isin(keymap)][
            ["image", "finger", "segment", "length"]
        ]
        unit = "mm" if all_mm else "px"
    agreement = compare.length_agreement(d_long, m_long, unit=unit)
    atomic_write_csv(agreement, out / "length_agreement.csv")
    pairs = d_long.merge(
        m_long, on=["image", "finger", "segment"], suffixes=("_detected", "_manual")
    )
    for seg, g in pairs.groupby("segment"):
        if len(g) >= 2:
            bland_altman_png(g, str(seg), unit, out / f"bland_altman_{seg}.png")
    text = summary_markdown(
        summary,
        agreement,
        n_images=len(keymap),
        notes=notes,
        without_cmc=without_cmc,
        offsets=offsets,
    )
    atomic_write_text(text, out / "summary.md")
    print(text)
    return EXIT_OK


def _add_export_labelme(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export-labelme",
        help="one LabelMe JSON per image, to correct the detections by hand",
        description="Write a LabelMe JSON per image with a point per landmark "
        "(label <finger>_<LANDMARK>), so the detections can be corrected in LabelMe.",
    )
    p.add_argument("landmarks", help="landmarks.csv (or a measure OUTDIR)")
    p.add_argument("images", help="the folder the images were measured from")
    p.add_argument("-o", "--output", required=True, metavar="DIR")
    p.set_defaults(func=_run_export_labelme)


def _run_export_labelme(args: argparse.Namespace) -> int:
    from .annotations import export_labelme, read_annotations
    from .batch import find_images

    lm = read_annotations(args.landmarks).landmarks
    items, _ = find_images([args.images])
    images = {i.key: Path(i.path) for i in items}
    written = export_labelme(lm, images, args.output)
    print(f"wrote {len(written)} LabelMe files to {args.output}", file=sys.stderr)
    return EXIT_OK


def _add_lengths(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "lengths",
        help="segment lengths (lengths.csv) from any landmarks table or annotation folder",
    )
    p.add_argument("landmarks", help="landmarks.csv, LabelMe folder, COCO JSON or CVAT XML")
    p.add_argument("-o", "--output", help="write lengths.csv here (default: print)")
    p.add_argument("--spacing-file", metavar="CSV")
    p.add_argument("--spacing", type=_positive_float, metavar="MM")
    p.add_argument("--map", metavar="NAMES.json")
    p.set_defaults(func=_run_lengths)


def _run_lengths(args: argparse.Namespace) -> int:
    from .annotations import read_annotations, read_mapping
    from .io import read_spacing_table, spacing_for
    from .stats import lengths_from_landmarks

    mapping = read_mapping(args.map) if args.map else None
    ann = read_annotations(args.landmarks, mapping=mapping)
    if ann.warning():
        print(f"xrayjoints lengths: warning: {ann.warning()}", file=sys.stderr)
    spacing: dict[str, float] | float | None = args.spacing
    if args.spacing_file:
        table = read_spacing_table(args.spacing_file)
        spacing = {
            k: v for k in set(ann.landmarks.image) if (v := spacing_for(table, k)) is not None
        }
    lengths = lengths_from_landmarks(ann.landmarks, spacing)
    if args.output:
        atomic_write_csv(lengths, Path(args.output))
        print(f"wrote {len(lengths)} segment lengths to {args.output}", file=sys.stderr)
    else:
        print(lengths.to_csv(index=False), end="")
    return EXIT_OK


# --------------------------------------------------------------------------- registry
_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_measure,
    _add_demo,
    _add_stats,
    _add_place,
    _add_synth,
    _add_compare,
    _add_export_labelme,
    _add_lengths,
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


def _not_pydicom(record: logging.LogRecord) -> bool:
    """Whether a log record comes from anywhere but pydicom."""
    return record.name != "pydicom" and not record.name.startswith("pydicom.")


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
    if args.verbose < 2:
        # pydicom logs every failed decoding attempt with its traceback (and sets its own
        # logger's level when imported); the reader reports the failure itself, in one line.
        # (A filter on the handler: forked workers inherit it.)
        for handler in logging.getLogger().handlers:
            handler.addFilter(_not_pydicom)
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
