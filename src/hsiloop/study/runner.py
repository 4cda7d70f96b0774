"""Run one or more studies into an output folder: checkpoints, outputs, ``summary.json``, ``report.html``.

Layout of the folder::

    summary.json             every number, schema_version 11 (README "Outputs"; data/summary.schema.json)
    report.html              one page; its figures are the files under <study>/figures/ (linked)
    <study>/tables/*.csv|md  the thesis' tables for this study
    <study>/figures/*.png
    <study>/posteriors/*.nc  ArviZ InferenceData, one per model
    .hsiloop/checkpoints/    one data file (.npz, hashed, no pickle) per completed stage (for --resume)
    .hsiloop/lock            held while a run writes here

All inputs are checked before anything is written; every file is written
atomically (temporary file, then rename).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import time
from collections.abc import Sequence
from pathlib import Path

from ..errors import HsiloopError
from ..io import atomic_write_text
from ..io.lock import folder_lock
from .config import Study, load_study
from .outputs import StudyFiles, write_study_outputs
from .pipeline import Checkpoints, StudyResult, run_pipelines, stage_fingerprints, stage_graph, worker_setup
from .prepare import PreparedStudy, prepare
from .report import render_report
from .schema import file_name
from .summary import SCHEMA_VERSION, software_versions, study_summary, validate_summary
from .summary_types import RunSummary, StudyFilesEntry, StudySummary

__all__ = ["MARKER", "default_workers", "run_studies", "study_folder_name"]

logger = logging.getLogger(__name__)

#: Sub-folder that marks an hsiloop output folder and holds its checkpoints.
MARKER = ".hsiloop"


def study_folder_name(study: Study) -> str:
    """The study's sub-folder: its name with anything but letters, digits, '-', '_' and '.' replaced.

    Parameters
    ----------
    study : Study
        The study.

    Returns
    -------
    str
    """
    return file_name(study.name, "study")


def _check_output_folder(out: Path, resume: bool) -> None:
    if out.exists() and not out.is_dir():
        raise HsiloopError(f"--out {out}: exists and is not a folder")
    marker = out / MARKER
    for inside in (marker, marker / "checkpoints", *(marker / "checkpoints").glob("*"), marker / "lock"):
        if inside.is_symlink():
            raise HsiloopError(
                f"--out {out}: {inside} is a symbolic link; hsiloop never follows links inside its output "
                "folder (it could delete or overwrite what they point to); remove it or choose another folder"
            )
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_dir():
        raise HsiloopError(
            f"--out {out}: the folder is not empty and holds no earlier hsiloop run; choose another folder"
        )
    if resume and not (out / MARKER).is_dir():
        logger.info("--resume: no earlier run in %s; starting from the beginning", out)


def _progress(total: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        desc="hsiloop",
        unit="stage",
        disable=not enabled,
        dynamic_ncols=True,
        bar_format="{desc}: {n}/{total} stages |{bar}| {elapsed} elapsed, ~{remaining} left  {postfix}",
    )


def default_workers() -> int:
    """One worker process per core, at most 4 (stages are single-threaded numpy).

    Returns
    -------
    int
    """
    return max(1, min(4, os.cpu_count() or 1))


def run_studies(
    studies: Sequence[Study | str | os.PathLike],
    out_dir: str | os.PathLike,
    *,
    resume: bool = False,
    progress: bool = True,
    workers: int | None = None,
    scheduler: str | None = None,
) -> RunSummary:
    """Run studies (objects or study-file paths) into ``out_dir`` and return the summary.

    Parameters
    ----------
    studies : sequence of Study or path
    out_dir : path
        Created if needed; must be empty or hold an earlier hsiloop run.
    resume : bool
        Reuse the checkpoints of an earlier, interrupted run of the same
        study files; completed stages are not run again.
    progress : bool
        Show a progress bar on stderr.
    workers : int, optional
        Stages run at a time, each in its own process (default: the number of
        cores, at most 4); 1 runs everything in this process. The numbers do
        not depend on it.
    scheduler : str, optional
        The address of a Dask distributed scheduler (``tcp://host:8786``):
        the stages of every study run on its workers as one graph (``workers``
        then defaults to the cluster's threads); checkpoints and outputs are
        written here. Needs the ``dask`` extra. The numbers are the same.

    Returns
    -------
    RunSummary
        The typed summary; ``summary.json`` is its :meth:`~RunSummary.to_json`.

    Raises
    ------
    HsiloopError
        On bad input (nothing is written), a folder held by another run, or a failed stage's doubts.
    """
    loaded = [s if isinstance(s, Study) else load_study(s) for s in studies]
    names = [s.name for s in loaded]
    if len(set(names)) != len(names) or len({study_folder_name(s) for s in loaded}) != len(loaded):
        raise HsiloopError(f"study names must differ (and give different folder names), received {names}")
    out = Path(out_dir)
    _check_output_folder(out, resume)
    began = time.perf_counter()
    prepared: list[PreparedStudy] = [prepare(s) for s in loaded]  # all input checks, before any output
    phases = {"prepare": time.perf_counter() - began}
    try:
        with _executor(scheduler) as (executor, threads):  # connected before anything is written
            if executor is not None and workers is None:
                workers = threads
            out.mkdir(parents=True, exist_ok=True)
            (out / MARKER).mkdir(exist_ok=True)
            with folder_lock(out / MARKER / "lock", label=f"--out {out}"):
                return _run_locked(
                    prepared,
                    out,
                    resume=resume,
                    progress=progress,
                    workers=workers,
                    began=began,
                    phases=phases,
                    executor=executor,
                )
    except OSError as exc:  # unwritable, inside a file, disk full, over a size limit: one line, never a traceback
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        raise HsiloopError(f"--out {out}: cannot write the results: {exc.strerror or exc}{where}") from None


@contextlib.contextmanager
def _executor(scheduler: str | None):
    """A Dask cluster's executor and its thread count, or (None, 0) without a scheduler."""
    if scheduler is None:
        yield None, 0
        return
    try:
        from distributed import Client
    except ImportError:
        raise HsiloopError('--scheduler: Dask is not installed; pip install "hsiloop[dask]"') from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise HsiloopError(f"--scheduler {scheduler}: cannot connect ({type(exc).__name__}: {exc})") from None
    try:
        yield client.get_executor(), max(1, sum(client.nthreads().values()))
    finally:
        client.close()


def _run_locked(
    prepared: list[PreparedStudy],
    out: Path,
    *,
    resume: bool,
    progress: bool,
    workers: int | None,
    began: float,
    phases: dict,
    executor=None,
) -> RunSummary:
    """The stages and the outputs, with the output folder locked."""
    for stale in _temporaries(out):  # a run killed in the middle of a write leaves its temporary file
        stale.unlink(missing_ok=True)
    started = time.perf_counter()
    folders = [out / MARKER / "checkpoints" / study_folder_name(p.study) for p in prepared]
    for p in prepared:
        folder = out / study_folder_name(p.study)
        for inside in (folder, *(folder / sub for sub in ("tables", "figures", "posteriors"))):
            if inside.is_symlink():
                raise HsiloopError(
                    f"--out {out}: {inside} is a symbolic link; hsiloop never writes through links inside "
                    "its output folder; remove it or choose another folder"
                )
    for folder in folders:
        if not resume and folder.exists():
            shutil.rmtree(folder)  # checked above: neither it nor the folders above it are links
    bar = _progress(sum(len(stage_graph(p)) for p in prepared), progress)

    def tick(study: str, stage: str) -> None:
        bar.set_postfix_str(f"{study}: {stage} done", refresh=False)
        bar.update(1)

    try:
        workers = default_workers() if workers is None else workers
        results: list[StudyResult] = run_pipelines(
            prepared,
            [Checkpoints(f, stage_fingerprints(p), resume) for f, p in zip(folders, prepared)],
            workers=workers,
            progress=tick,
            executor=executor,
        )
    finally:
        bar.close()
    phases["stages"] = time.perf_counter() - started
    writing = time.perf_counter()
    summaries = [study_summary(r) for r in results]
    written = _write_outputs(results, summaries, out, workers)
    files: dict[str, StudyFiles] = {}
    studies: dict[str, StudySummary] = {}
    for r, s, f in zip(results, summaries, written):
        name = r.prepared.study.name
        files[name] = f
        entry = StudyFilesEntry(
            tables=tuple(sorted(x for x in f.written if "/tables/" in x)), figures=f.figures, posteriors=f.posteriors
        )
        studies[name] = s.model_copy(update={"files": entry})
    phases["outputs"] = time.perf_counter() - writing
    summary = RunSummary(
        schema_version=SCHEMA_VERSION,
        studies=studies,
        software=software_versions(),
        phase_times_s=phases,
        workers=workers,
        total_run_time_s=time.perf_counter() - began,
    )
    document = summary.to_json()
    try:
        validate_summary(document)
    except HsiloopError as exc:  # hsiloop's own bug, not the user's input: say so, keep the results
        logger.error("%s; this is a bug in hsiloop (please report it); the file is written as it is", exc)
    atomic_write_text(out / "summary.json", json.dumps(document, indent=2, allow_nan=False))
    atomic_write_text(out / "report.html", render_report(out, summary, files))
    return summary


def _temporaries(out: Path) -> list[Path]:
    """Temporary files of interrupted writes under ``out``, found without following links."""
    found = []
    for root, _, files in os.walk(out, followlinks=False):
        found += [Path(root) / f for f in files if f.startswith(".") and f.endswith(".tmp")]
    return found


def _write_outputs(
    results: list[StudyResult], summaries: list[StudySummary], out: Path, workers: int
) -> list[StudyFiles]:
    """Each study's tables, figures and posteriors; several studies at once in worker processes when allowed."""
    folders = [out / study_folder_name(r.prepared.study) for r in results]
    if workers <= 1 or len(results) < 2:
        return [write_study_outputs(r, s, f, out) for r, s, f in zip(results, summaries, folders)]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(
        max_workers=min(workers, len(results)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=worker_setup,
        initargs=(os.getpid(), logging.getLogger("hsiloop").getEffectiveLevel()),
    ) as pool:
        futures = [pool.submit(write_study_outputs, r, s, f, out) for r, s, f in zip(results, summaries, folders)]
        return [future.result() for future in futures]
