"""`rigd study`: run a study's rows that have no result yet, each result stored as it arrives
(store.py), with a progress bar and its ETA; then the table, the report and the plots from
every stored result. Interrupted (SIGINT/SIGTERM), it stops the runs in flight and keeps what
finished: the same command resumes."""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator

from . import plan
from .executors import DaskPool, LocalPool
from .store import Store
from .worker import run_row


def tasks(study: plan.Study, rows: list[plan.Row], store: Store | None = None
          ) -> Iterator[tuple[int, tuple[Any, ...]]]:
    """(row id, run_row's arguments) of each row; a per-run MCAP log when the study asks."""
    for r in rows:
        log = None
        if store is not None and study.spec.study.logs:
            log = store.log_path(r.id)
            Path(log).unlink(missing_ok=True)  # a run killed mid-way left it; never appended
        yield r.id, (study.base_text, str(study.base_path), r.sets, log)


def progress_bar(total: int, initial: int, enabled: bool, desc: str = "rigd study"):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="run", file=sys.stderr,
                disable=not enabled, smoothing=0.05, dynamic_ncols=True, mininterval=0.5)


def execute(study: plan.Study, out: Path, pool: LocalPool | DaskPool, fresh: bool = False,
            progress: bool = True, say: Callable[[str], None] | None = None
            ) -> dict[int, dict[str, Any]]:
    """Run what is not done yet; every record by row id (the finished ones, if interrupted:
    KeyboardInterrupt propagates after the pool is stopped)."""
    say = say or (lambda m: print(m, file=sys.stderr, flush=True))
    store = Store(study, out)
    done = store.open(fresh)
    todo = [r for r in study.rows if r.id not in done]
    say(f"rigd study: {study.path}: {len(study.rows)} runs, {len(done)} already done, "
        f"{len(todo)} to run on {pool.describe()}; results in {out}")
    bar = progress_bar(len(study.rows), len(done), progress)
    failed = 0
    try:
        for rid, rec in pool.run(run_row, tasks(study, todo, store)):
            store.put(rid, rec)
            done[rid] = rec
            failed += rec["status"] != "ok"
            bar.update(1)
            if failed:
                bar.set_postfix(failed=failed, refresh=False)
    except BaseException:
        pool.close(cancel=True)
        raise
    finally:
        bar.close()
    pool.close()
    return done


def finish(study: plan.Study, out: Path, records: dict[int, dict[str, Any]], how: str
           ) -> list[Path]:
    """Table (Parquet + CSV), REPORT.md and, with matplotlib installed, the plots."""
    from . import report, table
    from .store import write_atomic

    cols = table.columns(study, records)
    paths = list(table.write(cols, out))
    write_atomic(out / "REPORT.md", report.render(study, cols, how))
    paths.append(out / "REPORT.md")
    try:
        from . import plots

        paths += plots.write(study, cols, out)
    except ImportError as exc:
        print(f"rigd study: no plots: {exc.name} is not installed (pip install "
              f"'rigd[tools]')", file=sys.stderr)
    return paths


def on_sigterm_interrupt():
    """SIGTERM as Ctrl-C (KeyboardInterrupt), so the pool is stopped and its runs kept; the
    handler it replaces, to put back."""
    def term(signum, frame):
        raise KeyboardInterrupt
    return signal.signal(signal.SIGTERM, term)


def main(args) -> int:
    from ..errors import EXIT_INTERRUPTED

    old = on_sigterm_interrupt()
    try:
        return _main(args)
    except KeyboardInterrupt:  # outside the runs (checking a large study's rows, the table)
        print("rigd study: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, old)


def _main(args) -> int:
    from ..errors import EXIT_ERROR, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE
    from .executors import AddressError, SchedulerError, executor

    try:
        study = plan.load(args.config, say=_say)
    except plan.StudyError as exc:
        print(f"rigd study: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out) if args.out else Path("studies") / study.name
    if args.jobs is not None and args.jobs < 1:
        print("rigd study: --jobs must be >= 1", file=sys.stderr)
        return EXIT_USAGE
    try:
        pool = executor(args.scheduler, args.jobs)
    except (AddressError, SchedulerError) as exc:
        print(f"rigd study: {exc}", file=sys.stderr)
        return exc.exit_code

    t0 = time.perf_counter()
    try:
        records = execute(study, out, pool, fresh=args.fresh, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"rigd study: interrupted; the finished runs are kept in {out}: the same command "
              f"resumes", file=sys.stderr)
        return EXIT_INTERRUPTED
    except plan.StudyError as exc:
        pool.close()
        print(f"rigd study: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"rigd study: {exc}", file=sys.stderr)
        return EXIT_ERROR
    wall = time.perf_counter() - t0
    how = f"{pool.describe()}"
    paths = finish(study, out, records, how)
    bad = sum(r["status"] != "ok" for r in records.values())
    print(f"rigd study: {len(records)} runs in {out} ({wall:.1f} s this time"
          + (f"; {bad} failed, see REPORT.md" if bad else "") + "): "
          + ", ".join(p.name for p in paths), file=sys.stderr)
    print((out / "REPORT.md").read_text(encoding="utf-8"))
    return EXIT_OK


def _say(message: str) -> None:
    print(f"rigd study: {message}", file=sys.stderr, flush=True)
