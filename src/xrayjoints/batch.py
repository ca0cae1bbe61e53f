"""Folder walk, process pool, durable per-image results, resume, atomic writes.

A batch maps :func:`process_image` over the files. Each finished image is
saved at once as its own small JSON record under ``OUTDIR/.parts/`` (written
to a temporary file and renamed, so a record is whole or absent); the SCHEMA
tables ``landmarks.csv``, ``lengths.csv`` and ``issues.csv`` are rebuilt from
the records, atomically, every few seconds and at the end, in a
deterministic order. A ``kill -9`` therefore never leaves a broken row, and
``--resume`` skips the images whose record exists.

Workers run in a :class:`pebble.ProcessPool`: an image whose worker hangs
past the timeout, or crashes the process, costs that image only (an
``error`` row) and the pool starts a fresh worker.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, wait
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from . import __version__
from .errors import InputError, XrayJointsError, XrayJointsWarning
from .io import IMAGE_SUFFIXES, sniff_format

__all__ = [
    "BatchSummary",
    "ImageItem",
    "atomic_write_csv",
    "atomic_write_text",
    "find_images",
    "process_image",
    "run_batch",
]

log = logging.getLogger(__name__)

ISSUE_COLUMNS = ["image", "level", "code", "message"]
PARTS = ".parts"
LOCK = ".xrayjoints.lock"


def atomic_write_text(text: str, path: Path) -> None:
    """Write `text` to `path` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        Path(tmp).replace(path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(data: bytes, path: Path) -> None:
    """Write `data` to `path` atomically (temporary file and rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        Path(tmp).replace(path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_csv(table: pd.DataFrame, path: Path) -> None:
    """Write a table as CSV so that `path` is either the old file or the complete new one."""
    atomic_write_text(table.to_csv(index=False, lineterminator="\n"), path)


# --------------------------------------------------------------------------- finding files
@dataclass(frozen=True)
class ImageItem:
    """One file of a batch: where it is and its key in the output tables."""

    path: str
    key: str


def find_images(
    inputs: Iterable[str | os.PathLike[str]],
) -> tuple[list[ImageItem], list[dict[str, str]]]:
    """Image files under the inputs, and the problems met on the way.

    Folders are searched recursively without following symbolic links to
    folders (a link loop cannot trap the walk); files with an image suffix
    are taken, and files without a suffix when their bytes say DICOM. The
    key of a file is its path relative to the input folder, ``/``-separated;
    for a file given directly, its name.

    Returns
    -------
    items : list of ImageItem
        Sorted by key; a key met twice is kept once.
    problems : list of dict
        ``issues.csv`` rows for inputs that do not exist or cannot be read.
    """
    items: dict[str, ImageItem] = {}
    problems: list[dict[str, str]] = []
    for raw in inputs:
        p = Path(raw)
        if p.is_file():
            items.setdefault(p.name, ImageItem(str(p), p.name))
            continue
        if not p.exists():
            raise InputError(f"no such file or folder: {raw}")
        if not p.is_dir():
            raise InputError(f"not a file or folder: {raw}")

        def onerror(err: OSError) -> None:
            problems.append(
                {
                    "image": str(err.filename),
                    "level": "error",
                    "code": "unreadable",
                    "message": f"cannot list folder: {err.strerror}",
                }
            )

        for dirpath, dirnames, filenames in os.walk(p, onerror=onerror, followlinks=False):
            dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
            for name in sorted(filenames):
                if name.startswith("."):
                    continue
                fp = Path(dirpath) / name
                if not _looks_like_image(fp):
                    continue
                key = fp.relative_to(p).as_posix()
                items.setdefault(key, ImageItem(str(fp), key))
    return sorted(items.values(), key=lambda i: i.key), problems


def _looks_like_image(path: Path) -> bool:
    suffix = path.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        return True
    if suffix:
        return False
    try:  # PACS exports often have no suffix at all
        with open(path, "rb") as fh:
            return sniff_format(fh.read(132)) == "dicom"
    except OSError:
        return True  # let the loader report why it cannot be read


# --------------------------------------------------------------------------- one image
@dataclass
class ImageRecord:
    """What the batch keeps of one image (JSON-serialisable)."""

    key: str
    path: str
    sha256: str | None = None
    landmarks: list[dict[str, Any]] = field(default_factory=list)
    lengths: list[dict[str, Any]] = field(default_factory=list)
    issues: list[dict[str, str]] = field(default_factory=list)
    ok: bool = False
    seconds: float = 0.0


def _sha256(path: str) -> str | None:
    try:
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        return h.hexdigest()
    except OSError:
        return None


def process_image(
    item: ImageItem,
    *,
    spacing_mm: float | None = None,
    params: Any = None,
    overlay_dir: str | None = None,
) -> ImageRecord:
    """Load, measure and (optionally) draw one image; never raises for bad input.

    Errors the package knows (unreadable file, no hand, ...) become an
    ``error`` issue with their code; anything else becomes an ``error`` issue
    with code ``internal-error`` naming the exception, so one odd file cannot
    stop the batch.
    """
    import warnings

    from .io import load_radiograph
    from .measure import measure
    from .stats import lengths_from_landmarks

    t0 = time.perf_counter()
    rec = ImageRecord(item.key, item.path)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            # (the file's hash from the same read as its pixels)
            rg = load_radiograph(item.path, spacing_mm=spacing_mm, sha256=True)
            rec.sha256 = rg.meta["sha256"]
            m = measure(rg, params)
        for w in caught:
            if issubclass(w.category, XrayJointsWarning):
                rec.issues.append(_issue(item.key, "warning", "odd-input", str(w.message)))
        if rg.spacing_mm is None:
            rec.issues.append(
                _issue(
                    item.key, "warning", "no-spacing", "no pixel spacing known: lengths in px only"
                )
            )
        table = m.landmarks_table(item.key)
        rec.landmarks = table.to_dict("records")
        rec.lengths = lengths_from_landmarks(table, m.spacing_mm).to_dict("records")
        rec.issues += [_issue(item.key, i.level, i.code, i.message) for i in m.issues]
        rec.ok = bool(rec.landmarks)
        if not rec.ok:
            rec.issues.append(_issue(item.key, "error", "no-landmarks", "no landmark was found"))
        if overlay_dir is not None:
            from .report import draw_overlay, overlay_path

            png = draw_overlay(rg.pixels, m)
            atomic_write_bytes(png, overlay_path(Path(overlay_dir), item.key))
    except XrayJointsError as exc:
        exc.path = None  # the key is in its own column
        rec.issues.append(_issue(item.key, "error", exc.code, str(exc)))
    except MemoryError:
        rec.issues.append(
            _issue(item.key, "error", "too-large", "not enough memory for this image")
        )
    except Exception as exc:  # a bug: report it, keep the batch going
        log.debug("internal error on %s", item.path, exc_info=True)
        where = traceback.extract_tb(exc.__traceback__)[-1]
        rec.issues.append(
            _issue(
                item.key,
                "error",
                "internal-error",
                f"xrayjoints failed on this image ({type(exc).__name__}: {exc} at "
                f"{Path(where.filename).name}:{where.lineno}); please report it",
            )
        )
    if rec.sha256 is None:  # (a file that could not be read as an image: hashed on its own)
        rec.sha256 = _sha256(item.path)
    rec.seconds = time.perf_counter() - t0
    return rec


def _issue(key: str, level: str, code: str, message: str) -> dict[str, str]:
    return {"image": key, "level": level, "code": code, "message": " ".join(str(message).split())}


# --------------------------------------------------------------------------- the batch
@dataclass
class BatchSummary:
    """Counts of a finished batch."""

    n_images: int
    n_measured: int
    n_failed: int
    n_skipped: int
    seconds: float
    outdir: str

    @property
    def ok(self) -> bool:
        """Whether every image was measured."""
        return self.n_failed == 0


def _part_name(key: str) -> str:
    return hashlib.sha1(key.encode("utf-8")).hexdigest()[:20] + ".json"


class _Lock:
    """An exclusive lock file in OUTDIR, so two runs cannot interleave."""

    def __init__(self, outdir: Path):
        self.path = outdir / LOCK
        self.fd: int | None = None

    def __enter__(self) -> _Lock:
        for _ in range(2):
            try:
                self.fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
                os.write(self.fd, f"{os.getpid()}\n".encode())
                return self
            except FileExistsError:
                pid = self._owner()
                if pid is not None and _alive(pid):
                    raise InputError(
                        f"another xrayjoints run (pid {pid}) is writing to {self.path.parent}; "
                        f"wait for it, or remove {self.path} if it is gone"
                    ) from None
                self.path.unlink(missing_ok=True)  # stale lock of a killed run
        raise InputError(f"cannot lock {self.path}")

    def _owner(self) -> int | None:
        try:
            return int(self.path.read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return None

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _load_parts(parts_dir: Path) -> dict[str, ImageRecord]:
    out: dict[str, ImageRecord] = {}
    if not parts_dir.is_dir():
        return out
    for f in parts_dir.glob("*.json"):
        try:
            data = json.loads(f.read_text(encoding="utf-8"))
            out[data["key"]] = ImageRecord(**data)
        except (OSError, ValueError, KeyError, TypeError):
            f.unlink(missing_ok=True)  # a damaged record is measured again
    return out


def _tables(
    records: dict[str, ImageRecord], extra_issues: list[dict[str, str]]
) -> dict[str, pd.DataFrame]:
    from .measure import LANDMARK_COLUMNS
    from .stats import LENGTH_COLUMNS

    keys = sorted(records)
    lm = [r for k in keys for r in records[k].landmarks]
    ln = [r for k in keys for r in records[k].lengths]
    iss = [r for k in keys for r in records[k].issues] + list(extra_issues)
    # the same bytes under two names: measured under each, with a warning naming the other
    by_hash: dict[str, list[str]] = {}
    for k in keys:
        h = records[k].sha256
        if h:
            by_hash.setdefault(h, []).append(k)
    for names in by_hash.values():
        if len(names) > 1:
            for k in names:
                others = ", ".join(n for n in names if n != k)
                iss.append(_issue(k, "warning", "duplicate", f"the same file as {others}"))
    issues = pd.DataFrame(iss, columns=ISSUE_COLUMNS)
    if not issues.empty:
        issues = issues.sort_values(["image", "level", "code"], kind="stable")
    return {
        "landmarks.csv": pd.DataFrame(lm, columns=LANDMARK_COLUMNS),
        "lengths.csv": pd.DataFrame(ln, columns=LENGTH_COLUMNS),
        "issues.csv": issues.reset_index(drop=True),
    }


def _write_tables(
    outdir: Path, records: dict[str, ImageRecord], extra: list[dict[str, str]]
) -> None:
    for name, table in _tables(records, extra).items():
        atomic_write_csv(table, outdir / name)


def run_batch(
    items: list[ImageItem],
    outdir: str | os.PathLike[str],
    *,
    workers: int | None = None,
    spacing: dict[str, float] | float | None = None,
    params: Any = None,
    overlays: bool = True,
    resume: bool = False,
    timeout: float = 120.0,
    progress: bool = True,
    extra_issues: list[dict[str, str]] | None = None,
    run_info: dict[str, Any] | None = None,
    worker: Callable[..., ImageRecord] | None = None,
    scheduler: str = "pool",
) -> BatchSummary:
    """Measure `items` into `outdir`; see the module docstring for the guarantees.

    Parameters
    ----------
    items : list of ImageItem
    outdir : path-like
    workers : int, optional
        Processes; default every core. 1 runs in this process (no timeout).
    spacing : dict or float, optional
        Pixel size per key (a spacing table) or for every image.
    params : MeasureParams, optional
    overlays : bool
        Write ``overlays/<image>.png``.
    resume : bool
        Keep the records already in `outdir` and measure only the rest.
        Without it, earlier records in `outdir` are discarded.
    timeout : float
        Seconds one image may take (with a pool).
    progress : bool
        A progress bar on stderr.
    extra_issues : list of dict, optional
        Issues met before the batch (unlistable folders).
    run_info : dict, optional
        Written into ``run.json``.
    worker : callable, optional
        The per-image function, :func:`process_image` by default (tests put a
        crashing or hanging one here).
    scheduler : {"pool", "dask"}
        ``pool``: a local process pool (per-image timeout, crash isolation).
        ``dask``: the same function mapped over a Dask bag, chunk by chunk, on
        Dask's default scheduler or the ``dask.distributed`` client in use
        (for archives beyond one machine; no per-image timeout).

    Returns
    -------
    BatchSummary
    """
    from .io import spacing_for

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    parts_dir = out / PARTS
    started = time.time()
    with _Lock(out):
        if not resume and parts_dir.is_dir():
            for f in parts_dir.glob("*.json"):
                f.unlink()
        parts_dir.mkdir(exist_ok=True)
        records = _load_parts(parts_dir) if resume else {}
        wanted = {i.key for i in items}
        records = {k: v for k, v in records.items() if k in wanted}
        todo = [i for i in items if i.key not in records]
        skipped = len(items) - len(todo)
        overlay_dir = str(out / "overlays") if overlays else None

        def spacing_of(item: ImageItem) -> float | None:
            if isinstance(spacing, dict):
                return spacing_for(spacing, item.key)
            return spacing

        extra = list(extra_issues or [])
        bar = _progress(len(todo), progress)
        last_write = time.monotonic()
        try:
            execute = _execute_dask if scheduler == "dask" else _execute
            for rec in execute(
                todo, spacing_of, params, overlay_dir, workers, timeout, worker or process_image
            ):
                atomic_write_text(
                    json.dumps(asdict(rec), default=_json_default), parts_dir / _part_name(rec.key)
                )
                records[rec.key] = rec
                for iss in rec.issues:
                    if iss["level"] == "error":
                        print(f"xrayjoints: {rec.key}: {iss['message']}", file=sys.stderr)
                bar.update(1)
                if time.monotonic() - last_write > 5.0:
                    _write_tables(out, records, extra)
                    last_write = time.monotonic()
        finally:
            bar.close()
            _write_tables(out, records, extra)
        n_failed = sum(1 for r in records.values() if not r.ok) + len(extra)
        summary = BatchSummary(
            n_images=len(items),
            n_measured=sum(1 for r in records.values() if r.ok),
            n_failed=n_failed,
            n_skipped=skipped,
            seconds=time.time() - started,
            outdir=str(out),
        )
        info = {
            "xrayjoints": __version__,
            "python": sys.version.split()[0],
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(started)),
            "seconds": round(summary.seconds, 3),
            "parameters": asdict(params)
            if params is not None and hasattr(params, "__dataclass_fields__")
            else {},
            "options": {
                "workers": workers,
                "timeout": timeout,
                "overlays": overlays,
                "resume": resume,
            },
            "counts": {k: v for k, v in asdict(summary).items() if k.startswith("n_")},
            "inputs": [
                {"image": k, "path": records[k].path, "sha256": records[k].sha256}
                for k in sorted(records)
            ],
            **(run_info or {}),
        }
        atomic_write_text(
            json.dumps(info, indent=2, default=_json_default) + "\n", out / "run.json"
        )
    return summary


def _json_default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and obj != obj:
        return None
    return str(obj)


def _progress(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        unit="img",
        disable=not enabled or total == 0,
        file=sys.stderr,
        dynamic_ncols=True,
        desc="measure",
    )


def _dask_one(
    job: tuple[ImageItem, float | None], params: Any, overlay_dir: str | None, func: Any
) -> ImageRecord:
    item, spacing_mm = job
    return func(item, spacing_mm=spacing_mm, params=params, overlay_dir=overlay_dir)


def _execute_dask(
    todo: list[ImageItem],
    spacing_of: Any,
    params: Any,
    overlay_dir: str | None,
    workers: int | None,
    timeout: float,
    func: Callable[..., ImageRecord],
) -> Iterator[ImageRecord]:
    """Yield records, a chunk at a time, from a Dask bag mapped over the items."""
    try:
        import dask.bag as db
    except ImportError:
        raise InputError("--scheduler dask needs Dask: pip install 'xrayjoints[dask]'") from None
    n = workers or os.cpu_count() or 1
    chunk = max(16, 8 * n)
    for start in range(0, len(todo), chunk):
        jobs = [(item, spacing_of(item)) for item in todo[start : start + chunk]]
        bag = db.from_sequence(jobs, npartitions=min(len(jobs), n))
        kwargs = {"num_workers": n} if workers else {}
        yield from bag.map(_dask_one, params, overlay_dir, func).compute(**kwargs)


def _warm_up() -> None:
    """Import and JIT-compile in a fresh worker, so that the per-image timeout measures work."""
    import warnings

    import numpy as np

    from . import measure  # noqa: F401

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # skan's compiled graph code, as the tip finder uses it
        from .axes import branch_types, skeleton_graph, skeletonize, track_axis

        tiny = np.zeros((7, 7), bool)
        tiny[3, 1:6] = True
        tiny[1:6, 3] = True
        graph = skeleton_graph(skeletonize(tiny))  # (the thinning's loop: numba, as the tracker's)
        branch_types(graph), graph.distances  # (compiled on first use)
        # the axis tracker's compiled loop (numba: a few seconds, or loaded from its cache)
        track_axis(
            np.zeros((40, 40), np.float32),
            np.array([5.0, 20.0]),
            np.array([1.0, 0.0]),
            10.0,
            length=20.0,
        )
        # and the profiles' sampler
        from .joints import sample_image

        sample_image(np.zeros((4, 4), np.float32), [1.5], [1.5])


def _execute(
    todo: list[ImageItem],
    spacing_of: Any,
    params: Any,
    overlay_dir: str | None,
    workers: int | None,
    timeout: float,
    func: Callable[..., ImageRecord],
) -> Iterator[ImageRecord]:
    """Yield one record per item, as they finish."""
    n = workers or os.cpu_count() or 1
    if n <= 1:  # in this process: no timeout, but no start-up cost either
        for item in todo:
            yield func(item, spacing_mm=spacing_of(item), params=params, overlay_dir=overlay_dir)
        return
    from pebble import ProcessExpired, ProcessPool

    with ProcessPool(max_workers=min(n, len(todo)), initializer=_warm_up) as pool:
        futures = {
            pool.schedule(
                func,
                args=(item,),
                kwargs={
                    "spacing_mm": spacing_of(item),
                    "params": params,
                    "overlay_dir": overlay_dir,
                },
                timeout=timeout,
            ): item
            for item in todo
        }
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                item = futures[fut]
                try:
                    rec = fut.result()
                except FutureTimeout:
                    rec = _failed(item, "timeout", f"took longer than {timeout:g} s; skipped")
                except ProcessExpired as exc:
                    rec = _failed(
                        item,
                        "worker-crashed",
                        f"the worker measuring this image died (exit code {exc.exitcode})",
                    )
                except Exception as exc:  # pickling trouble and the like
                    rec = _failed(item, "internal-error", f"{type(exc).__name__}: {exc}")
                yield rec


def _failed(item: ImageItem, code: str, message: str) -> ImageRecord:
    """The record of an image whose worker gave no result."""
    rec = ImageRecord(item.key, item.path, _sha256(item.path))
    rec.issues.append(_issue(item.key, "error", code, message))
    return rec
