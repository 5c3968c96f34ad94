"""Runs a study's samples on dask.distributed and keeps its rows on disk as they arrive.

The engine knows nothing of what a sample is: it hands out batches of sample indices to
a task function (:func:`spm_mechanism.studies.study.evaluate_batch` for a tolerance study) and
writes each batch's rows as they come back.  With no scheduler address it starts a
``dask.distributed.LocalCluster`` of one single-threaded worker process per core; with
one it joins a running cluster (``dask scheduler`` and ``dask worker`` processes, a
dask-jobqueue or Kubernetes cluster).  A worker that dies has its tasks re-run by the
scheduler; the rows do not depend on where or in which batch a sample ran.

Output folder
-------------
``study.json``
    What the study is (kind, seed, samples, settings); written first, checked by ``--resume``.
``parts/rows-FIRST-LAST.parquet``
    One file per finished batch, written atomically while the study runs.
``samples.parquet`` (or ``samples.csv``)
    Every row so far, sorted by sample: written at the end, and on Ctrl-C, from the parts
    (which are then removed).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

STUDY_FORMAT = "spm-study"
STUDY_VERSION = 1
PARTS = "parts"
#: Row columns that hold whole numbers and text; every other column is a float.
INT_COLUMNS = frozenset({"sample", "design", "replicate"})
STR_COLUMNS = frozenset({"layup"})


class EngineError(RuntimeError):
    """The cluster cannot be reached or a task failed (one line)."""


@dataclass(frozen=True, slots=True)
class Outcome:
    """What :func:`run` did."""

    rows: list[dict[str, Any]]
    complete: bool
    engine: dict[str, Any]


# --------------------------------------------------------------------------- rows on disk


def _put(path: Path, data: bytes) -> None:
    """``path`` (a file of the study's own folder) replaced whole by ``data``, through the one writer."""
    from spm_mechanism.files import write_into

    write_into(path.parent, path.name, data)


def _table(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> Any:
    import pyarrow as pa

    arrays = []
    for c in columns:
        vals = [r[c] for r in rows]
        kind = pa.int64() if c in INT_COLUMNS else pa.string() if c in STR_COLUMNS else pa.float64()
        arrays.append(pa.array(vals, type=kind))
    return pa.Table.from_arrays(arrays, names=list(columns))


def write_rows(path: Path, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> None:
    """Write ``rows`` (sorted by sample) as Parquet, or CSV when ``path`` ends in ``.csv``; atomically."""
    rows = sorted(rows, key=lambda r: r["sample"])
    if path.suffix == ".csv":
        lines = [",".join(columns)]
        lines += [",".join(_cell(c, r[c]) for c in columns) for r in rows]
        _put(path, ("\n".join(lines) + "\n").encode("utf-8"))
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()  # in memory: the bytes reach the disk through the one writer
    pq.write_table(_table(rows, columns), sink, compression="zstd")
    _put(path, sink.getvalue().to_pybytes())


def _cell(column: str, v: Any) -> str:
    if column in INT_COLUMNS:
        return str(int(v))
    if column in STR_COLUMNS:
        return str(v)  # preset names: [a-z0-9-], nothing to quote
    return repr(float(v))


def _parse(column: str, v: str) -> Any:
    return int(v) if column in INT_COLUMNS else v if column in STR_COLUMNS else float(v)


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Rows of a file written by :func:`write_rows`."""
    from spm_mechanism.files import read_bytes

    raw = read_bytes(path, "rows_bytes")
    if path.suffix == ".csv":
        import csv
        import io

        return [{k: _parse(k, v) for k, v in r.items()} for r in csv.DictReader(io.StringIO(raw.decode("utf-8"), newline=""))]
    import pyarrow as pa
    import pyarrow.parquet as pq

    # One file read on this thread, not pq.read_table's dataset scanner on Arrow's thread
    # pool: a pool thread still alive when the interpreter exits (a Ctrl-C's exit 130 under
    # load) makes Arrow's C++ teardown call std::terminate, and the study ends in SIGABRT
    # (apache/arrow#34314).
    return pq.ParquetFile(pa.BufferReader(raw)).read(use_threads=False).to_pylist()


def samples_path(out: Path, csv: bool) -> Path:
    """``OUT/samples.parquet`` or ``OUT/samples.csv``."""
    return out / ("samples.csv" if csv else "samples.parquet")


def rows_on_disk(out: Path, csv: bool) -> dict[int, dict[str, Any]]:
    """Every row a (possibly interrupted) study in ``out`` has written, by sample."""
    found: dict[int, dict[str, Any]] = {}
    main = samples_path(out, csv)
    if main.exists():
        for r in read_rows(main):
            found[int(r["sample"])] = r
    for p in _parts(out):
        for r in read_rows(p):
            found[int(r["sample"])] = r
    return found


def _parts(out: Path) -> list[Path]:
    """The part files of ``out`` (the names only this engine gives, ``rows-FIRST-LAST.parquet``)."""
    import re

    parts = out / PARTS
    if parts.is_symlink() or not parts.is_dir():
        return []
    return sorted(p for p in parts.iterdir() if re.fullmatch(r"rows-[0-9]{8,}-[0-9]{8,}\.parquet", p.name))


def consolidate(out: Path, rows: dict[int, dict[str, Any]], columns: Sequence[str], csv: bool) -> Path:
    """Write every row into the samples file, then remove the part files this engine wrote."""
    from spm_mechanism.files import remove_empty_folder, remove_file

    path = samples_path(out, csv)
    write_rows(path, list(rows.values()), columns)
    for p in _parts(out):
        remove_file(p.parent, p.name)
    remove_empty_folder(out / PARTS)  # something else lives there: it stays
    return path


def study_header(kind: str, seed: int, samples: int, settings: dict[str, Any], csv: bool) -> dict[str, Any]:
    """The ``study.json`` record."""
    return {"format": STUDY_FORMAT, "version": STUDY_VERSION, "kind": kind, "seed": seed, "samples": samples,
            "rows_file": samples_path(Path("."), csv).name, "settings": settings}  # fmt: skip


def _old_header(meta: Path) -> dict[str, Any]:
    from spm_mechanism.files import read_bytes

    try:
        old = json.loads(read_bytes(meta))
    except OSError as exc:
        raise ValueError(f"--resume: {meta}: cannot read ({exc.strerror or exc})") from None
    except (ValueError, RecursionError) as exc:
        raise ValueError(f"--resume: {meta} is not valid JSON ({' '.join(str(exc).split())[:120]})") from None
    if not isinstance(old, dict) or old.get("format") != STUDY_FORMAT:
        raise ValueError(f"--resume: {meta} is not a study's ({STUDY_FORMAT!r}) record")
    return old


def check_out(out: Path, header: dict[str, Any], resume: bool) -> dict[str, Any]:
    """Refuse, before anything is written or started, an ``out`` that cannot hold this study;
    the header to write (a resumed study keeps its larger sample count).

    A new study needs ``out`` missing or an empty folder; ``--resume`` needs the
    ``study.json`` of the same study there.  Raises :class:`ValueError` (one line).
    """
    if out.is_symlink():
        raise ValueError(f"{out}: is a symbolic link; choose another --out")
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a folder; choose another --out")
    meta = out / "study.json"
    if resume:
        if meta.is_symlink() or not meta.is_file():
            raise ValueError(f"--resume: {out} holds no study (no study.json)")
        old = _old_header(meta)
        for key in ("format", "version", "kind", "seed", "rows_file", "settings"):
            if old.get(key) != header.get(key):
                raise ValueError(f"--resume: {meta} has {key} = {json.dumps(old.get(key))[:80]}, this run {json.dumps(header.get(key))[:80]}")
        samples = old.get("samples", 0)
        if isinstance(samples, int) and header["samples"] < samples:
            header = {**header, "samples": samples}
        return header
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"{out} exists and is not empty: give another --out, or --resume to continue the study there")
    return header


def prepare(out: Path, header: dict[str, Any], resume: bool) -> dict[int, dict[str, Any]]:
    """Check (:func:`check_out`) or create the output folder and write ``study.json``; the
    rows already there when resuming.

    Raises :class:`ValueError` (one line) for a folder that is not this study's.
    """
    from spm_mechanism.files import make_folder

    header = check_out(out, header, resume)
    done = rows_on_disk(out, header["rows_file"].endswith(".csv")) if resume else {}
    make_folder(out)
    _put(out / "study.json", (json.dumps(header, indent=2, sort_keys=True) + "\n").encode("utf-8"))
    return done


# --------------------------------------------------------------------------- the cluster


def _probe(scheduler: str, timeout: float = 5.0) -> None:
    """Refuse at once a TCP scheduler address nothing listens on (distributed's client retries a
    refused connection until its 10 s timeout); other protocols are left to the client."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(scheduler)
    if parts.scheme not in ("tcp", "tls") or not parts.hostname:
        return
    try:
        port = parts.port or 8786
    except ValueError:
        raise EngineError(f"--scheduler {scheduler!r}: the port is not a number from 0 to 65535") from None
    try:
        with socket.create_connection((parts.hostname, port), timeout=timeout):
            pass
    except (OSError, UnicodeError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise EngineError(f"cannot reach the dask scheduler at {scheduler} ({reason})") from None


def _client(scheduler: str | None, workers: int | None, stack: Any) -> tuple[Any, str]:
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client = stack.enter_context(Client(scheduler, timeout="10s"))
        except (OSError, TimeoutError) as exc:
            raise EngineError(f"cannot reach the dask scheduler at {scheduler} ({' '.join(str(exc).split())[:160]})") from None
        return client, scheduler
    import signal
    import threading

    n = workers or os.cpu_count() or 1
    # A terminal's Ctrl-C goes to the whole process group: the worker processes inherit an
    # ignored SIGINT, so only this process handles it (cancels, writes rows, closes the cluster).
    main = threading.current_thread() is threading.main_thread()
    # dask's nannies start workers with MALLOC_TRIM_THRESHOLD_=65536, which fixes glibc's mmap
    # threshold at 128 KiB: every temporary array of a sample is then mapped and unmapped, and a
    # sample costs twice the CPU (page faults). Unset it for our workers (None = not set).
    import dask

    stack.enter_context(dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                                         # the workers' own logging, set before they import distributed (see below)
                                         "distributed.nanny.pre-spawn-environ.DASK_LOGGING__DISTRIBUTED": "critical"}))
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        # Logs at CRITICAL only, here and in the workers: what goes wrong in a task comes back with
        # its future (EngineError), a dead worker's tasks are re-run, and a loaded machine tearing
        # the cluster down after a Ctrl-C has workers whose heartbeat finds the scheduler gone
        # first, which distributed logs with a traceback at ERROR (silence_logs sets only the
        # nanny's logger in a worker process, hence DASK_LOGGING__DISTRIBUTED above).
        cluster = stack.enter_context(LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.CRITICAL,
            # no dashboard, and the scheduler's health/metrics server on a free port, not 8787
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}, host="127.0.0.1",
        ))  # fmt: skip
    finally:
        if main:
            signal.signal(signal.SIGINT, old)
    client = stack.enter_context(Client(cluster))
    return client, f"LocalCluster({n} worker{'' if n == 1 else 's'})"


@contextlib.contextmanager
def cluster(scheduler: str | None = None, workers: int | None = None) -> Iterator[tuple[Any, str]]:
    """``(client, where)`` of a running cluster with at least one worker: the scheduler at
    ``scheduler``, or a ``LocalCluster`` of ``workers`` processes; closed at the end.

    Raises :class:`EngineError` (one line) when the scheduler cannot be reached or no
    worker joins, before a study writes anything.
    """
    if scheduler:
        _probe(scheduler)  # before dask is imported: a refused address is one line at once
    with contextlib.ExitStack() as stack:
        stack.enter_context(_quiet_sync_cancel())
        client, where = _client(scheduler, workers, stack)
        wait = 60 if scheduler is None else 900  # batch-queued workers (SLURM) may take a while to start
        try:
            client.wait_for_workers(1, timeout=wait)
        except (TimeoutError, OSError) as exc:
            raise EngineError(f"no dask worker joined {where} within {wait} s ({exc})") from None
        yield client, where


def run(
    task: Callable[..., dict[str, Any]],
    task_args: tuple[Any, ...],
    todo: Sequence[int],
    *,
    on_rows: Callable[[list[dict[str, Any]]], None],
    scheduler: str | None = None,
    workers: int | None = None,
    batch_seconds: float = 3.0,
    max_batch: int = 64,
    on_progress: Callable[[int], None] | None = None,
    record: dict[str, Any] | None = None,
    engine: tuple[Any, str] | None = None,
) -> dict[str, Any]:
    """Run ``task(*task_args, samples)`` over ``todo`` in batches; ``on_rows`` gets each batch's rows.

    The first batches hold one sample each; later ones are sized from the measured
    time per sample to about ``batch_seconds``.  At most two batches per worker thread
    are in flight, so rows stream back and a cancelled study leaves little undone.
    Returns the engine record for ``summary.json`` (timings, hosts), kept up to date in
    ``record`` when one is given (so an interrupted run still has it).  On
    ``KeyboardInterrupt`` the outstanding futures are cancelled and the interrupt
    re-raised after the rows received so far went to ``on_rows``; while batches run, a
    Ctrl-C (SIGINT, in the main thread) is taken between batches, within 20 ms
    (:func:`_sigint_as_flag`).  ``engine`` is a :func:`cluster` already running
    (else one is started for the run).
    """
    import contextlib
    import statistics

    from dask.distributed import as_completed

    queue = list(todo)
    t0 = time.perf_counter()
    record = {} if record is None else record
    record |= {"batches": 0, "samples": 0, "task_seconds": 0.0, "task_cpu_seconds": 0.0, "steps": {}, "hosts": {}}
    per_sample: list[float] = []
    with contextlib.ExitStack() as stack:
        stack.enter_context(_quiet_sync_cancel())
        client, where = engine if engine is not None else stack.enter_context(cluster(scheduler, workers))
        threads = max(1, sum(client.nthreads().values()))
        record.update(scheduler=where, worker_threads_at_start=threads, worker_threads_max=threads)
        checked = time.monotonic()
        t_ready = time.perf_counter()  # cluster up: what follows is the study itself

        def next_batch() -> list[int]:
            if not per_sample:
                size = 1
            else:
                est = statistics.median(per_sample[-50:])
                size = max(1, min(max_batch, round(batch_seconds / max(est, 1e-6))))
                size = min(size, max(1, math.ceil(len(queue) / (2 * threads))))  # a balanced tail
            batch, queue[:] = queue[:size], queue[size:]
            return batch

        def submit() -> Any:
            batch = next_batch()
            key = f"spm-study-{batch[0]}-{batch[-1]}-{os.getpid()}"
            return client.submit(task, *task_args, tuple(batch), key=key, pure=False)

        live = [submit() for _ in range(min(2 * threads, len(queue))) if queue]
        done_samples = 0
        ac = as_completed(live, with_results=False)
        try:
            with _sigint_as_flag() as interrupted:
                while live:
                    if interrupted[0]:
                        raise KeyboardInterrupt
                    if not ac.has_ready():
                        time.sleep(0.02)
                        continue
                    fut = next(ac)
                    try:
                        res = fut.result()
                    except Exception as exc:
                        raise EngineError(f"study task {fut.key} failed: {exc.__class__.__name__}: {' '.join(str(exc).split())[:200]}") from None
                    finally:
                        live.remove(fut)
                    rows = res["rows"]
                    on_rows(rows)
                    done_samples += len(rows)
                    per_sample.append(res["seconds"] / max(1, len(rows)))
                    record["batches"] += 1
                    record["samples"] += len(rows)
                    record["task_seconds"] += res["seconds"]
                    record["task_cpu_seconds"] += res.get("cpu_seconds", 0.0)
                    for k, v in res["steps"].items():
                        record["steps"][k] = record["steps"].get(k, 0.0) + v
                    host = f"{res['host']}:{res['pid']}"
                    record["hosts"][host] = record["hosts"].get(host, 0) + len(rows)
                    if res.get("malloc_trim_threshold") is not None:  # a nanny-started remote worker: slow, say so
                        record.setdefault("hosts_with_malloc_trim_threshold", {})[host] = res["malloc_trim_threshold"]
                    if on_progress is not None:
                        on_progress(done_samples)
                    if time.monotonic() - checked > 2.0:  # workers come and go: keep two batches per thread in flight
                        threads = max(1, sum(client.nthreads().values()))
                        record["worker_threads_max"] = max(record["worker_threads_max"], threads)
                        checked = time.monotonic()
                    for _ in range(max(1, 2 * threads - len(live))):
                        if not queue:
                            break
                        f = submit()
                        live.append(f)
                        ac.add(f)
            if interrupted[0]:  # it came with the last batch: every row is in, say so anyway
                raise KeyboardInterrupt
        except BaseException:
            if live:
                client.cancel(live, force=True)
            raise
        finally:
            record["wall_seconds"] = time.perf_counter() - t0
            record["run_seconds"] = time.perf_counter() - t_ready
    return record


@contextlib.contextmanager
def _sigint_as_flag() -> Iterator[list[bool]]:
    """While the study waits for batches, SIGINT sets ``flag[0]``, which the loop checks.

    A ``KeyboardInterrupt`` raised wherever the main thread happens to be can land inside
    distributed's code: between taking a lock and the ``with`` that releases it (the
    ``as_completed`` lock its event-loop callbacks need: the loop stalls and so does the
    cancel), in a finaliser (printed as "Exception ignored" and lost), in ``sync``.  The
    loop raises it itself, at one known point.  Elsewhere (another thread; SIGINT
    ignored, as under ``nohup``) nothing changes.
    """
    import signal
    import threading

    flag = [False]
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield flag
        return

    def note(_signum: int, _frame: Any) -> None:
        flag[0] = True

    old = signal.signal(signal.SIGINT, note)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, old)


class _SyncCancelNoise(logging.Filter):
    """Drops the error distributed's ``sync`` logs through tornado when Ctrl-C lands
    while it waits (its ``cancel`` callback fails with a NameError of its own): the
    study handles the interrupt, and the user should read one line, not a traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "function sync.<locals>.cancel" not in record.getMessage()


@contextlib.contextmanager
def _quiet_sync_cancel() -> Iterator[None]:
    log = logging.getLogger("tornado.application")
    noise = _SyncCancelNoise()
    log.addFilter(noise)
    try:
        yield
    finally:
        log.removeFilter(noise)


# --------------------------------------------------------------------------- a whole study


def run_study(
    *,
    kind: str,
    task: Callable[..., dict[str, Any]],
    task_args: tuple[Any, ...],
    columns: Sequence[str],
    samples: int,
    seed: int,
    settings: dict[str, Any],
    out: Path,
    title: str,
    csv: bool = False,
    resume: bool = False,
    scheduler: str | None = None,
    workers: int | None = None,
    batch_seconds: float = 3.0,
    on_start: Callable[[int, int], None] | None = None,
    on_progress: Callable[[int], None] | None = None,
) -> Outcome:
    """Prepare ``out``, run the samples not yet there, write rows, ``summary.json`` and ``report.md``.

    The rows, summary and report are written however the run ends (done, Ctrl-C, a
    failed task); a ``KeyboardInterrupt`` is re-raised after that.  ``on_start(done,
    total)`` is told how many rows were already there.
    """
    header = check_out(out, study_header(kind, seed, samples, settings, csv), resume)  # before the cluster starts
    samples = int(header["samples"])
    created = not out.exists()
    done: dict[int, dict[str, Any]] = {}
    record: dict[str, Any] = {}
    started = False

    def on_rows(rows: list[dict[str, Any]]) -> None:
        s = sorted(r["sample"] for r in rows)
        write_rows(out / PARTS / f"rows-{s[0]:08d}-{s[-1]:08d}.parquet", rows, columns)
        for r in rows:
            done[int(r["sample"])] = r

    try:
        with cluster(scheduler, workers) as engine:  # reached (or refused) before anything is written
            done.update(prepare(out, header, resume))
            started = True
            todo = [i for i in range(samples) if i not in done]
            if on_start is not None:
                on_start(len(done), samples)
            base = len(done)
            if todo:
                run(task, task_args, todo, on_rows=on_rows, batch_seconds=batch_seconds, record=record, engine=engine,
                    on_progress=None if on_progress is None else (lambda k: on_progress(base + k)))  # fmt: skip
    except EngineError:
        if not started:  # the cluster was never reached: nothing was written
            raise
        if not resume and not done:  # nothing ran: leave behind only what was there (the folder, if it was)
            _unstart(out, created)
            raise
        _finish(out, done, columns, csv, seed, samples, record, settings, title)
        raise
    except BaseException:
        if started:
            _finish(out, done, columns, csv, seed, samples, record, settings, title)
        raise
    rows = _finish(out, done, columns, csv, seed, samples, record, settings, title)
    return Outcome(rows, len(rows) >= samples, record)


def _unstart(out: Path, created: bool) -> None:
    """Remove what :func:`prepare` wrote into ``out`` (and ``out`` itself only if this run created it)."""
    from spm_mechanism.files import remove_empty_folder, remove_file

    remove_file(out, "study.json")
    remove_empty_folder(out / PARTS)
    if created:
        remove_empty_folder(out)


def _finish(out: Path, done: dict[int, dict[str, Any]], columns: Sequence[str], csv: bool, seed: int, samples: int,
            record: dict[str, Any], settings: dict[str, Any], title: str) -> list[dict[str, Any]]:  # fmt: skip
    """Rows into the samples file, then ``summary.json`` and ``report.md``; the rows, sorted."""
    from spm_mechanism.studies import study_report

    consolidate(out, done, columns, csv)
    rows = [done[k] for k in sorted(done)]
    summary = study_report.summarize(rows, seed=seed, requested=samples, engine=record or None, settings=settings)
    study_report.write_summary(out, summary)
    study_report.write_report(out, rows, summary, title=title)
    return rows
