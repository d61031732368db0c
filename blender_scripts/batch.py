"""Batches of the headless job (run_layout.py with several inputs): one Dask task per asset.

Every asset is one task (``run_asset``) that runs the per-asset job as a child ``blender --background`` (the
command run_layout.py builds) into a hidden staging folder next to DIR/<asset> and renames it into place when the
child succeeds, so DIR/<asset>/ holds either a complete result (layout.json, report.txt, result.blend, result.png)
or what an earlier run left. The tasks run on an embedded ``distributed.LocalCluster`` (one single-threaded worker
process per core) or on the cluster of ``--scheduler tcp://HOST:PORT``. Faults:

- a worker that dies (killed, out of memory, its machine gone): the scheduler runs its tasks again on other
  workers (``distributed.scheduler.allowed-failures``, 3 by default: a task that was on 4 dying workers fails with
  KilledWorker); the child Blender of a dead worker is killed with it (PR_SET_PDEATHSIG), so no orphan writes on;
- an exception in the task itself (shared storage unavailable): Dask retries it RETRIES times (``retries=``);
- an asset whose child fails (bad input, stage failure, native crash): a result of the task, not an exception,
  so it is not retried and fails alone, with the tail of the child's stderr as its message.

DIR/batch.json: "results" (input, stages and full stats of each asset laid out or skipped) and "failures"
(labels) as before, and "assets" with status, main stats, seconds, host, worker and error per asset
(docs/batch.md). This module imports neither bpy nor, until a batch runs on Dask, distributed.
"""

import collections
import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
import urllib.parse
import uuid

OUTPUTS = ("layout.json", "report.txt", "result.blend")  # every run writes these
RENDER_OUTPUT = "result.png"  # unless --no-render
PARTIAL = ".partial-"  # staging folders: DIR/.<asset>.partial-<random>
MAIN_STATS = ("vertices", "triangles", "components", "genus", "singularities", "fine_quads", "patches", "t_joints",
              "fit_l2", "fit_linf", "peak_rss_mb")
RETRIES = 2  # Dask retries of a task that raised (not of a failed asset, not of a dead worker)
ERROR_TAIL_LINES = 20
ERROR_TAIL_CHARS = 2000
PR_SET_PDEATHSIG = 1


def label_of(path):
    """The asset's name: the input file's name without extension (its sub-folder of DIR), "sample" for None."""
    return "sample" if path is None else os.path.splitext(os.path.basename(path))[0]


def expected_outputs(render):
    return OUTPUTS + ((RENDER_OUTPUT,) if render else ())


def outputs_complete(out_dir, render):
    """True when every output of a run with these options is in out_dir and not empty."""
    return all(os.path.isfile(p) and os.path.getsize(p) > 0
               for p in (os.path.join(out_dir, name) for name in expected_outputs(render)))


def asset_record(label, path, status, seconds, doc=None, error=None, host=None, worker=None, threads=None):
    """One asset's outcome; ``doc`` (layout.json, or a "results" entry of an earlier batch.json) gives its stages
    and statistics; ``threads``: the library threads its child ran with (TMESH_THREADS; None: every core)."""
    doc = doc or {}
    return {"input": label, "path": path, "status": status, "seconds": seconds, "host": host, "worker": worker,
            "threads": threads, "error": error, "stages": doc.get("stages"), "stats": doc.get("stats"),
            "warnings": len(doc["warnings"]) if isinstance(doc.get("warnings"), list) else None}


def main_stats(stats):
    """The statistics batch.json lists per asset (those present), with the native seconds as "seconds"."""
    if not stats:
        return {}
    main = {key: stats[key] for key in MAIN_STATS if key in stats}
    if isinstance(stats.get("seconds"), dict) and "total" in stats["seconds"]:
        main["seconds"] = stats["seconds"]["total"]
    return main


def summary(records, seconds, cluster):
    """batch.json's content from the records in input order."""
    public = ("input", "path", "status", "seconds", "host", "worker", "threads", "error", "warnings")
    return {
        "results": [{"input": r["input"], "stages": r["stages"], "stats": r["stats"]}
                    for r in records if r["status"] != "failed"],
        "failures": [r["input"] for r in records if r["status"] == "failed"],
        "assets": [dict({key: r[key] for key in public}, stats=main_stats(r["stats"])) for r in records],
        "counts": {status: sum(r["status"] == status for r in records) for status in ("ok", "failed", "skipped")},
        "seconds": round(seconds, 3),
        "cluster": cluster,
    }


def write_summary(out, doc):
    """Writes DIR/batch.json (through a temporary file: a reader never sees half of it)."""
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "batch.json")
    tmp = "%s.tmp-%s" % (path, uuid.uuid4().hex[:8])
    with open(tmp, "w") as f:
        json.dump(doc, f, indent=1)
    os.replace(tmp, path)
    return path


def print_progress(k, n, record):
    seconds = " (%.1f s)" % record["seconds"] if record["seconds"] is not None else ""
    print("[%d/%d] %s %s%s" % (k, n, record["input"], "ok" if record["status"] == "ok" else "FAILED", seconds),
          flush=True)
    if record["status"] == "failed":
        print("ERROR: %s: %s" % (record["input"], record["error"]), file=sys.stderr, flush=True)


# ---- the task (runs on a worker; pickled by value, so the workers need not import this file) ----


def _tail(text):
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return "\n".join(lines[-ERROR_TAIL_LINES:])[-ERROR_TAIL_CHARS:]


def _child_error(label, proc):
    """The message of a failed child: what failed, and its stderr's tail (stdout's when stderr is empty) without
    its own "ERROR: <label>: " prefixes and "FAILED: <label>" line."""
    rc = proc.returncode
    if rc < 0 or rc > 128:
        why = "the child Blender crashed (signal %d)" % (-rc if rc < 0 else rc - 128)
    else:
        why = "the child Blender failed (exit code %d)" % rc
    prefix = "ERROR: %s: " % label
    lines = [line[len(prefix):] if line.startswith(prefix) else line
             for line in (proc.stderr or "").splitlines() if line.strip() != "FAILED: " + label]
    tail = _tail("\n".join(lines)) or _tail(proc.stdout or "")
    return why + (": " + tail if tail else "")


def _where():
    """(host, worker address) of the calling task; no worker address outside a Dask worker."""
    import socket

    try:
        from distributed import get_worker

        worker = get_worker().address
    except (ImportError, ValueError):
        worker = None
    return socket.gethostname(), worker


def _replace_dir(new, dest):
    """Renames the folder ``new`` to ``dest``, an existing ``dest`` first moved aside and then removed."""
    old = None
    if os.path.lexists(dest):
        old = os.path.join(os.path.dirname(dest), "." + os.path.basename(dest) + PARTIAL + "old-" + uuid.uuid4().hex)
        os.rename(dest, old)
    os.rename(new, dest)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _die_with_parent_fn():
    """A preexec_fn that has the kernel kill the child when the thread that started it exits (Linux), e.g. with
    its worker process, and exits at once if the worker is gone already; None elsewhere."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes
    import signal

    prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up before fork: the child only calls it
    parent = os.getpid()

    def preexec():
        prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:
            os._exit(1)

    return preexec


def _child_threads(workers_per_host, worker):
    """The library threads of a child on the worker at address ``worker``: TMESH_THREADS when set, else this host's
    cores over the Dask workers on it (``workers_per_host``: host of the address -> workers), at least 1."""
    given = os.environ.get("TMESH_THREADS", "")
    if given.isdigit() and int(given) > 0:
        return int(given)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    workers = (workers_per_host or {}).get(urllib.parse.urlparse(worker).hostname if worker else None, 1)
    return max(1, cores // max(1, workers))


def run_asset(label, path, cmd, out_dir, workers_per_host=None):
    """The Dask task of one asset: runs ``cmd + ["--out", staging]`` (a child Blender) and moves the staging folder
    to ``out_dir`` when it succeeds. Returns the asset's record; a failed child is a record with status "failed".
    The child's library threads are its share of the host's cores (_child_threads): the workers' children run side
    by side, and each using every core would oversubscribe them."""
    start = time.time()
    host, worker = _where()
    threads = _child_threads(workers_per_host, worker)
    parent = os.path.dirname(out_dir)
    os.makedirs(parent, exist_ok=True)
    staging = os.path.join(parent, "." + os.path.basename(out_dir) + PARTIAL + uuid.uuid4().hex)
    os.mkdir(staging)  # the permissions of os.makedirs (the umask's), unlike tempfile.mkdtemp's 0700
    try:
        # A session of its own: a Ctrl+C in the terminal of a worker reaches the worker, which ends (and the
        # child with it), not the child.
        proc = subprocess.run(cmd + ["--out", staging], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, errors="replace", start_new_session=True,
                              preexec_fn=_die_with_parent_fn(), env=dict(os.environ, TMESH_THREADS=str(threads)))
        if proc.returncode != 0:
            return asset_record(label, path, "failed", time.time() - start, error=_child_error(label, proc),
                                host=host, worker=worker, threads=threads)
        with open(os.path.join(staging, "layout.json")) as f:
            doc = json.load(f)
        _replace_dir(staging, out_dir)
        return asset_record(label, path, "ok", time.time() - start, doc=doc, host=host, worker=worker,
                            threads=threads)
    finally:
        shutil.rmtree(staging, ignore_errors=True)  # gone already after a success


# ---- the driver (the client; runs in the Blender that runs run_layout.py) ----


def _python_executable():
    """The Python that Blender embeds: Blender's sys.executable is whatever python3.X comes first on PATH (a
    pyenv shim, say), which need not have Blender's modules nor distributed."""
    candidate = os.path.join(sys.base_exec_prefix, "bin", "python%d.%d" % sys.version_info[:2])
    return candidate if os.access(candidate, os.X_OK) else sys.executable


@contextlib.contextmanager
def _spawnable_from_blender():
    """Lets multiprocessing's spawn (LocalCluster's worker processes) start from inside Blender: the embedded
    Python as the executable, and no main module for the children to run again (run_layout.py imports bpy)."""
    import __main__
    import multiprocessing.spawn

    executable = multiprocessing.spawn.get_executable()
    multiprocessing.spawn.set_executable(_python_executable())
    main_file = __main__.__dict__.pop("__file__", None)
    try:
        yield
    finally:
        multiprocessing.spawn.set_executable(executable)
        if main_file is not None:
            __main__.__file__ = main_file


@contextlib.contextmanager
def _client(scheduler, workers):
    """A distributed.Client of the scheduler at ``scheduler`` (an address, or the file of ``dask-scheduler
    --scheduler-file``), or of a LocalCluster of ``workers`` processes."""
    import cloudpickle
    import distributed

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers need not import this file
    try:
        if scheduler:
            where = {"scheduler_file": scheduler} if os.path.isfile(scheduler) else {"address": scheduler}
            with distributed.Client(**where) as client:
                yield client
            return
        with _spawnable_from_blender(), distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster, distributed.Client(cluster) as client:
            yield client
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def default_workers(n_assets):
    """One worker per core (the cores this process may use), no more than there are assets."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, min(cores, n_assets))


def _on_dask(todo, out, scheduler, workers):
    """Runs the jobs as Dask tasks; yields their records as they finish."""
    import distributed

    token = uuid.uuid4().hex[:8]  # keys unique to this batch: another client's keys on the scheduler differ
    with _client(scheduler, workers) as client:
        addresses = list(client.scheduler_info()["workers"])
        print("batch: %s on %s (%s)" % (_count(len(todo), "asset"), client.scheduler.address,
                                        _count(len(addresses), "worker")), flush=True)
        per_host = collections.Counter(urllib.parse.urlparse(a).hostname for a in addresses)
        futures = {}
        for label, path, cmd in todo:
            fut = client.submit(run_asset, label, path, cmd, os.path.join(out, label), dict(per_host),
                                key="tmesh-%s-%s" % (label, token), retries=RETRIES, pure=False)
            futures[fut] = (label, path)
        for fut in distributed.as_completed(futures):
            label, path = futures[fut]
            try:
                yield fut.result()
            except Exception as exc:  # KilledWorker, or the task raised RETRIES + 1 times
                yield asset_record(label, path, "failed", None, error="%s: %s" % (type(exc).__name__, exc))
            fut.release()


def _count(n, noun):
    return "%d %s%s" % (n, noun, "" if n == 1 else "s")


def _here(todo, out, run):
    """Runs the jobs one after the other with ``run(path, out_dir)`` (returns stages and stats, or raises)."""
    for label, path, _cmd in todo:
        start = time.time()
        try:
            doc = run(path, os.path.join(out, label))
        except Exception as exc:  # noqa: BLE001 (each asset fails alone)
            known = isinstance(exc, (ValueError, RuntimeError, OSError, KeyError))  # the native errors among them
            error = str(exc) if known else "%s: %s" % (type(exc).__name__, exc)
            yield asset_record(label, path, "failed", time.time() - start, error=error)
            continue
        yield asset_record(label, path, "ok", time.time() - start, doc=doc)


def _read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _complete(jobs, out, render):
    """--resume: the records of the assets whose outputs are complete (status "skipped") and the other jobs."""
    try:
        earlier = {r["input"]: r for r in _read_json(os.path.join(out, "batch.json"))["results"]}
    except (TypeError, KeyError):  # none, or not a batch.json
        earlier = {}
    records, todo = {}, []
    for label, path, cmd in jobs:
        out_dir = os.path.join(out, label)
        doc = None
        if outputs_complete(out_dir, render):
            doc = earlier.get(label) or _read_json(os.path.join(out_dir, "layout.json"))
        if doc is None:
            todo.append((label, path, cmd))
        else:
            records[label] = asset_record(label, path, "skipped", None, doc=doc)
    return records, todo


def _interrupt_with_keyboardinterrupt():
    """Ctrl+C (SIGINT) raises KeyboardInterrupt in the main thread from now on: Blender's own handler of it only
    counts the presses and quits at the second. (Blender's handler is C, not restorable from Python: the script
    ends soon after the batch.)"""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _remove_partials(out):
    if not os.path.isdir(out):
        return
    for name in os.listdir(out):
        if name.startswith(".") and PARTIAL in name and os.path.isdir(os.path.join(out, name)):
            shutil.rmtree(os.path.join(out, name), ignore_errors=True)


def run_batch(jobs, out, render, resume=False, scheduler=None, workers=None, in_process=None):
    """Runs ``jobs`` ((label, absolute input path, child command without --out) each) into DIR/<label>/ and writes
    DIR/batch.json; returns its content. On Dask (a LocalCluster, or ``scheduler``'s cluster), or with
    ``in_process`` (a function (path, out_dir) -> layout doc) one after the other in this process. Staging folders
    that killed runs left in DIR are removed: two batches must not write into one DIR at the same time."""
    start = time.time()
    out = os.path.abspath(out)
    os.makedirs(out, exist_ok=True)
    _remove_partials(out)
    records, todo = _complete(jobs, out, render) if resume else ({}, list(jobs))
    if records:
        print("batch: %d of %d assets complete, skipped (--resume)" % (len(records), len(jobs)), flush=True)
    if in_process is not None:
        cluster, done = "in-process", _here(todo, out, in_process)
    else:
        workers = workers or default_workers(len(todo))
        cluster = scheduler or "LocalCluster(%s)" % _count(workers, "worker")
        done = _on_dask(todo, out, scheduler, workers) if todo else iter(())
    k = 0
    try:
        if in_process is None:  # in-process, Blender's own handler stays: the second Ctrl+C quits
            _interrupt_with_keyboardinterrupt()
        for k, record in enumerate(done, 1):
            records[record["input"]] = record
            print_progress(k, len(todo), record)
    except KeyboardInterrupt:
        print("batch: interrupted after %d of %d assets; run it again with --resume" % (k, len(todo)),
              file=sys.stderr, flush=True)
        raise SystemExit(130) from None
    finally:
        if hasattr(done, "close"):
            done.close()  # stops the cluster now, also when the interrupt came between two assets
    _remove_partials(out)
    doc = summary([records[label] for label, _path, _cmd in jobs], time.time() - start, cluster)
    write_summary(out, doc)
    return doc
