"""``sdec batch``: parameter studies, one run folder per job, on Dask or serially.

This module owns the batch: the jobs made from ``--grid`` (a Cartesian product) or ``--table``
(one CSV row per job), their validation through the deck schema before anything runs, the
folder name of each job, the batch folder (``batch.toml``, ``jobs.csv``, ``results.csv``,
``batch.log``), the decision which jobs are already finished and the progress lines.

A job is the pure call ``runner.run_deck(deck, job folder, overrides, quiet=True)`` made by
:func:`run_job` inside the worker; it never raises, it reports.  A job is *finished* when its
folder holds ``summary.toml`` and its ``deck.resolved.toml`` is the deck this job resolves to
today (``run.threads`` and the sdec version aside): a rerun skips it, an interrupted or changed
job is run again from the start.  Folder names are unique (case-insensitively) among the jobs
and duplicate jobs are refused, so two jobs never share a folder.

Where the jobs run (and what ``--workers`` means) is :mod:`sdec_cli.commands.executors`, shared with
``sdec calibrate``; without Dask, or with ``--workers 1``, the jobs run one after the other in
this process.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import math
import re
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from sdec_cli.deck import load_deck, parse_override, resolved_dict
from sdec_cli.errors import DeckError, Problem, SdecError, UsageError
from sdec_cli.commands.executors import check_workers, make_executor

MAX_JOBS = 100_000  # jobs of one batch (a grid's product or a table's rows), checked first
MAX_TABLE_BYTES = 64 << 20  # a --table larger than this is refused before it is read
PROGRESS_S = 2.0  # a line at least this often while the jobs are validated
MAX_NAME = 80  # characters of a job folder name before it is shortened with a hash
RUN_COLUMNS = ("steps", "stepping_wall_time_s")  # of the summary's [run], in results.csv
IGNORED_FOR_MATCH = {("sdec_version",), ("run", "threads")}  # do not change the results


@dataclass
class Job:
    """One run of the study: its overrides ``(dotted key, value text)`` and its folder."""

    id: int
    overrides: list[tuple[str, str]]
    folder: str = ""
    resolved: dict = field(default_factory=dict, repr=False)
    status: str = "pending"  # pending, done, failed
    values: dict = field(default_factory=dict, repr=False)  # flattened summary scalars
    message: str = ""

    extra: list[str] = field(default_factory=list)  # run.threads=1 unless the user sets it
    estimate: object = field(default=None, repr=False)  # estimate.Estimate of its deck

    def set_items(self) -> list[str]:
        return [f"{k}={v}" for k, v in self.overrides]


# --------------------------------------------------------------------------------------------
# the jobs: --grid or --table

def grid_jobs(grids: list[str]) -> list[list[tuple[str, str]]]:
    """``KEY=V1,V2,...`` options -> the Cartesian product, the first option varying slowest."""
    axes, problems, seen = [], [], set()
    sizes = [len(item.split("=", 1)[-1].split(",")) for item in grids]
    if math.prod(sizes) > MAX_JOBS:  # said before the product is made
        raise UsageError(f"--grid: {' x '.join(map(str, sizes))} values make "
                         f"{math.prod(sizes):.3g} jobs; expected at most {MAX_JOBS} jobs in one "
                         "batch (split the study into several batches)")
    for item in grids:
        if "=" not in item:
            problems.append(Problem("--grid", f"expected KEY=V1,V2,..., got {item!r}"))
            continue
        name, text = (s.strip() for s in item.split("=", 1))
        values = [v.strip() for v in text.split(",")]
        if not text or any(v == "" for v in values):
            problems.append(Problem("--grid", f"{item!r}: an empty value in the list"))
            continue
        if name in seen:
            problems.append(Problem("--grid", f"{name} is given twice"))
            continue
        seen.add(name)
        axes.append([(name, v) for v in values])
    if problems:
        raise DeckError(problems)
    return [list(combo) for combo in itertools.product(*axes)]


def table_jobs(path: str) -> list[list[tuple[str, str]]]:
    """A CSV whose header names dotted deck keys, one job a row; an empty cell leaves that key
    at the deck's value."""
    try:
        size = Path(path).stat().st_size
        if size > MAX_TABLE_BYTES:
            raise UsageError(f"--table {path}: {size / (1 << 20):.3g} MiB; expected a table of "
                             f"at most {MAX_TABLE_BYTES >> 20} MiB ({MAX_JOBS} jobs)")
        text = Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"--table {path}: cannot read it ({exc})") from None
    rows = [r for r in csv.reader(io.StringIO(text)) if any(c.strip() for c in r)]
    if len(rows) < 2:
        raise UsageError(f"--table {path}: expected a header of deck keys and one row per job")
    if len(rows) - 1 > MAX_JOBS:
        raise UsageError(f"--table {path}: {len(rows) - 1:.3g} rows (jobs); expected at most "
                         f"{MAX_JOBS} jobs in one batch (split the table)")
    header = [h.strip() for h in rows[0]]
    problems = []
    if len(set(header)) != len(header) or "" in header:
        problems.append(Problem("header", "every column needs its own deck key", path))
    out = []
    for n, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            problems.append(Problem(f"line {n}", f"{len(row)} cells for {len(header)} columns",
                                    path))
            continue
        out.append([(k, c.strip()) for k, c in zip(header, row) if c.strip()])
    if problems:
        raise DeckError(problems)
    return out


def _canonical(pairs: list[tuple[str, str]]) -> str:
    """What a job is, independent of how its values were spelt (5e6 and 5000000.0 agree)."""
    parsed = []
    for k, v in pairs:
        parsed.append(f"{k}={parse_override(f'{k}={v}')[1]!r}")
    return ";".join(sorted(parsed))


def _name_part(key: str, value: str, full_key: bool) -> str:
    label = key if full_key else key.rsplit(".", 1)[-1]
    value = value.strip().strip("\"'")
    return f"{label}-{re.sub(r'[^A-Za-z0-9.+-]+', '_', value).strip('_') or 'empty'}"


def folder_names(jobs: list[list[tuple[str, str]]]) -> list[str]:
    """Readable, filesystem-safe, unique folder names: ``tensile_strength-5e6_seed-2`` (the
    last part of each key; the whole key where two keys end alike).  A name that is too long,
    empty or shared (also when only the letter case differs) gets a hash of its overrides."""
    keys = {k for pairs in jobs for k, _ in pairs}
    short = [k.rsplit(".", 1)[-1] for k in keys]
    clash = {k for k in keys if short.count(k.rsplit(".", 1)[-1]) > 1}
    names = ["_".join(_name_part(k, v, k in clash) for k, v in pairs) for pairs in jobs]
    count: dict[str, int] = {}
    for n in names:
        count[n.lower()] = count.get(n.lower(), 0) + 1
    out = []
    for pairs, n in zip(jobs, names):
        if not n or len(n) > MAX_NAME or count[n.lower()] > 1:
            digest = hashlib.sha1(_canonical(pairs).encode()).hexdigest()[:10]
            n = f"{n[:MAX_NAME - 12]}-{digest}" if n else f"job-{digest}"
        out.append(n)
    return out


def make_jobs(deck_path: str, specs: list[list[tuple[str, str]]], base: list[str],
              say=None) -> list[Job]:
    """Validate every job's deck (all problems at once, DeckError) and name its folder;
    ``say`` (a line) hears how far the validation is, every ``PROGRESS_S``.  Each job's
    estimate is kept in ``job.estimate``."""
    from sdec_cli.estimate import check_fits
    from sdec_cli.programmes import check_available, validate_inputs

    if not specs:
        raise UsageError("the batch has no jobs")
    last = time.monotonic()
    base_keys = {parse_override(s)[0] for s in base}
    problems: list[Problem] = []
    seen: dict[str, int] = {}
    jobs = []
    for idx, pairs in enumerate(specs, start=1):
        if say is not None and time.monotonic() - last >= PROGRESS_S:
            last = time.monotonic()
            say(f"batch: validating the jobs: {idx - 1} of {len(specs)} checked")
        job = Job(idx, pairs)
        jobs.append(job)
        where = f"job {idx} ({' '.join(job.set_items()) or 'no overrides'})"
        given = {k for k, _ in pairs}
        for k in sorted(given & base_keys):
            problems.append(Problem(k, "is set by --set and varied by the batch", where))
        job.extra = [] if "run.threads" in given | base_keys else ["run.threads=1"]
        try:
            deck = load_deck(deck_path, base + job.set_items() + job.extra)
            check_available(deck.loading.programme)
            validate_inputs(deck)
            job.estimate = check_fits(deck)  # one at a time: what cannot fit is refused now
        except DeckError as exc:
            problems += [Problem(p.key, p.message, where if p.file in ("--set", "") else p.file)
                         for p in exc.problems]
            continue
        job.resolved = resolved_dict(deck)
        canon = _canonical(pairs)
        if canon in seen:
            problems.append(Problem("", f"the same overrides as job {seen[canon]}", where))
        seen.setdefault(canon, idx)
    unique = list(dict.fromkeys(problems))  # a problem of the deck itself is said once
    if unique:
        raise DeckError(unique)
    for job, name in zip(jobs, folder_names(specs)):
        job.folder = name
    return jobs


# --------------------------------------------------------------------------------------------
# one job: a pure function of its inputs, run in the worker

def flat_summary(summary: dict) -> dict:
    """The scalars of ``[result]`` as ``result.<key>`` and a few of ``[run]``."""
    out = {f"result.{k}": v for k, v in summary.get("result", {}).items()
           if isinstance(v, (int, float, str, bool))}
    run = summary.get("run", {})
    out.update({f"run.{k}": run[k] for k in RUN_COLUMNS if k in run})
    return out


def read_summary(folder: Path) -> dict:
    return flat_summary(tomllib.loads((folder / "summary.toml").read_text()))


def run_job(deck_path: str, folder: str, overrides: list[str]) -> dict:
    """Run one job into ``folder``: continued from its ``state.h5`` when an interrupted run of
    the same deck left one, else from the start (replacing what sdec wrote there); report,
    never raise (except KeyboardInterrupt).  The summary scalars come back with the report, so
    the caller needs no access to the worker's files."""
    from sdec_cli.commands import runner

    t0 = time.perf_counter()
    report = {"ok": False, "exit_code": 1, "message": "", "values": {}}
    try:
        out = None
        if Path(folder).is_symlink():  # a link could point at a run the batch did not make
            raise UsageError(f"the job folder {folder} is a symbolic link; the batch writes only "
                             "in folders it made: remove the link to rerun the job")
        if (Path(folder) / "state.h5").is_file():
            try:
                out = runner.run_deck(deck_path, folder, list(overrides), resume=True,
                                      quiet=True)
            except SdecError as exc:  # another deck, a finished or damaged run: start again
                if not (isinstance(exc, (DeckError, UsageError))
                        or str(exc).startswith("--resume")):
                    raise
        if out is None:
            out = runner.run_deck(deck_path, folder, list(overrides),
                                  force=Path(folder).exists(), quiet=True)
        report.update(ok=True, exit_code=0, values=read_summary(Path(out)))
    except SdecError as exc:
        report.update(exit_code=exc.exit_code, message=str(exc))
    except Exception as exc:  # noqa: BLE001 - a job's bug is that job's failure, reported
        report["message"] = f"{type(exc).__name__}: {exc}"
    report["wall_s"] = time.perf_counter() - t0
    return report


def is_finished(job: Job, folder: Path) -> bool:
    """``summary.toml`` present and the run's resolved deck is this job's (threads aside)."""
    import tomli_w

    if not (folder / "summary.toml").is_file():
        return False
    try:
        old = tomllib.loads((folder / "deck.resolved.toml").read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return False
    new = tomllib.loads(tomli_w.dumps(job.resolved))
    return _strip(old) == _strip(new)


def _strip(d: dict) -> dict:
    d = {s: (dict(v) if isinstance(v, dict) else v) for s, v in d.items()}
    for path in IGNORED_FOR_MATCH:
        holder = d if len(path) == 1 else d.get(path[0], {})
        holder.pop(path[-1], None)
    return d


# --------------------------------------------------------------------------------------------
# the batch folder

def _csv(header: list[str], rows: list[list]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def _cell(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def write_results(out: Path, jobs: list[Job], keys: list[str]) -> None:
    """``results.csv``: a row a job, its override columns, then the summary scalars."""
    from sdec_cli.io.writers import write_text_atomic

    values: list[str] = []
    for job in jobs:
        values += [k for k in job.values if k not in values]
    values.sort(key=lambda k: not k.startswith("result."))  # result.* first, then run.*
    rows = []
    for job in jobs:
        given = dict(job.overrides)
        rows.append([job.id, job.folder, job.status] + [given.get(k, "") for k in keys]
                    + [_cell(job.values[k]) if k in job.values else "" for k in values]
                    + [job.message])
    header = ["job", "folder", "status"] + keys + values + ["message"]
    write_text_atomic(out / "results.csv", _csv(header, rows))


def _write_index(out: Path, deck_path: str, jobs: list[Job], keys: list[str],
                 base: list[str]) -> None:
    import tomli_w

    from sdec_cli.io.writers import write_text_atomic

    write_text_atomic(out / "jobs.csv", _csv(["job", "folder", "overrides"], [
        [j.id, j.folder, " ".join(j.set_items())] for j in jobs]))
    write_text_atomic(out / "batch.toml", tomli_w.dumps(
        {"deck": str(deck_path), "keys": keys, "set": list(base), "jobs": len(jobs)}))


def _check_disk(out: Path, jobs: list[Job]) -> None:
    """Refuse a batch whose jobs' checkpoints alone (``state.h5``, about the estimated memory
    of each run) cannot fit on the disk of its folder."""
    import shutil

    need = sum(j.estimate.memory_bytes for j in jobs if j.estimate is not None)
    where = out
    while not where.exists() and where != where.parent:
        where = where.parent
    try:
        free = shutil.disk_usage(where).free
    except OSError:
        return
    if need > free:
        raise UsageError(f"the batch's {len(jobs)} jobs need ~{need / (1 << 20):.3g} MiB for their "
                         f"checkpoints alone, more than the {free / (1 << 20):.3g} MiB free on "
                         f"the disk of {out}; expected fewer or smaller jobs")


def _interrupted(jobs: list[Job], out: Path) -> SdecError:
    from sdec_cli.io.runlog import last_signal

    done = sum(j.status == "done" for j in jobs)
    return SdecError(f"batch stopped by {last_signal() or 'SIGINT'}: {done} of {len(jobs)} jobs "
                     f"done (results in {out / 'results.csv'}); run the same `sdec batch` "
                     "command again to continue: finished jobs are skipped, an interrupted "
                     "one continues from its last checkpoint (if it made one)")


def batch_job(deck_path: str, grids: list[str] = (), table: str | None = None,
              overrides: list[str] = (), outdir: str | None = None,
              workers: int | None = None, scheduler: str | None = None,
              quiet: bool = False) -> Path:
    """``sdec batch``: validate every job, skip the finished ones, run the others, keep
    ``results.csv`` current.  Raises SdecError (exit 1) if a job failed or the batch was
    stopped by a signal; returns the folder."""
    from sdec_cli.io import folders
    from sdec_cli.io.runlog import RunLog

    if bool(grids) == bool(table):
        raise UsageError("give either --grid KEY=V1,V2,... (one or more) or --table FILE.csv")
    check_workers(workers)
    base = list(overrides)
    out = Path(outdir or Path("runs") / f"{Path(deck_path).stem}-batch")
    folders.batch_folder(out, table)  # before the (maybe long) validation
    folders.check_writable(out)
    log = RunLog(None, quiet)
    specs = grid_jobs(list(grids)) if grids else table_jobs(table)
    jobs = make_jobs(deck_path, specs, base, log if len(specs) > 1 else None)
    _check_disk(out, jobs)
    keys = list(dict.fromkeys(k for pairs in specs for k, _ in pairs))
    todo = []
    for job in jobs:
        if is_finished(job, out / job.folder):
            job.status, job.values = "done", read_summary(out / job.folder)
        else:
            todo.append(job)
    left = len(todo)
    failed: list[Job] = []
    pool = make_executor(workers, scheduler, len(todo), log, "jobs")
    try:
        folders.batch_folder(out, table)  # again: the folder may have changed meanwhile
        lock = folders.open_batch_folder(out)  # one batch per folder, held to the end
    except BaseException:
        pool.close()
        raise

    def finished(job: Job, report: dict) -> None:
        nonlocal left
        left -= 1
        job.values = report["values"]
        job.status = "done" if report["ok"] else "failed"
        line = (f"batch: {job.status:<6} {job.folder}  {report['wall_s']:.1f} s  "
                f"({left} left)")
        if report.get("stopped"):  # the batch stops with one message; the job's is kept
            job.status, job.message = "stopped", report["message"].splitlines()[0]
            log.file_only(f"batch: stopped {job.folder}: {job.message}")
            write_results(out, jobs, keys)
            return
        if not report["ok"]:
            first = report["message"].splitlines()[0] if report["message"] else ""
            job.message = f"exit {report['exit_code']}: {first}"
            failed.append(job)
            line += f": {job.message}"
        if quiet and not report["ok"]:
            log.file_only(line)
            print(line, file=sys.stderr)  # a failure is said even with --quiet
        else:
            log(line)
        write_results(out, jobs, keys)

    def done(index: int, report: dict) -> None:
        stopped = pool.in_process and report["message"].startswith("stopped by SIG")
        report["stopped"] = stopped  # a signal inside this process's step loop
        finished(todo[index], report)
        if stopped:
            raise KeyboardInterrupt

    def lost(index: int, attempt: int, exc: BaseException) -> bool:
        finished(todo[index], {"ok": False, "exit_code": 1, "values": {}, "wall_s": math.nan,
                               "message": f"the Dask task failed: {type(exc).__name__}: {exc}"})
        return False  # a job is not retried: its folder tells the rerun where it stopped

    try:
        log.attach(out / "batch.log")
        deck_abs = str(Path(deck_path).resolve())
        _write_index(out, deck_path, jobs, keys, base)
        write_results(out, jobs, keys)
        log(f"batch {deck_path} -> {out}: {len(jobs)} jobs, {len(jobs) - len(todo)} finished "
            f"before, {len(todo)} to run ({pool.description})")
        for job in jobs:
            if job.status == "done":
                log(f"batch: skipped {job.folder} (finished)")
        pool.map(run_job, [(f"batch-job{j.id}", (deck_abs, str((out / j.folder).resolve()),
                                                 base + j.set_items() + j.extra))
                           for j in todo], done, lost)
    except KeyboardInterrupt:
        error = _interrupted(jobs, out)
        log.file_only(f"error: {error}")
        raise error from None
    finally:
        pool.close()
        log.close()
        folders.record(out, "batch")
        lock.release()
    done = sum(j.status == "done" for j in jobs)
    summary = f"{done} of {len(jobs)} jobs done, {len(failed)} failed; results in " \
              f"{out / 'results.csv'}"
    if failed:
        names = ", ".join(j.folder for j in failed[:5]) + (" ..." if len(failed) > 5 else "")
        raise SdecError(f"{summary} (failed: {names})")
    print(summary, flush=True)
    return out
