"""Batches on Dask (blender_scripts/batch.py): an embedded LocalCluster of two workers with one bad input,
--resume, and a dask-scheduler with two dask-worker processes of which one is killed in the middle of a batch.

Each batch runs three small shared meshes to the field stage; every process a test starts runs in its own session
and is killed at the end (helpers.kill_group)."""

import json
import os
import queue
import shutil
import signal
import socket
import subprocess
import threading
import time

import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

from conftest import shared_mesh  # noqa: E402
from helpers import kill_group, run_captured, run_layout_command  # noqa: E402

MESHES = ("cube.obj", "cylinder_open.obj", "torus.obj")
LABELS = ("cube", "cylinder_open", "torus")
CUBE_VERTICES = 1016
FAST = ["--until", "field"]
TIMEOUT = 240  # seconds for one batch (they take about 15)


@pytest.fixture(scope="module")
def distributed():
    try:
        import distributed
    except ImportError:
        pytest.fail("distributed is not installed in Blender's Python: apt-get install python3-distributed")
    return distributed


def _input_list(folder, paths):
    path = folder / "inputs.txt"
    path.write_text("# a batch of the tests\n" + "\n".join(str(p) for p in paths) + "\n")
    return str(path)


def _batch_json(out):
    return json.loads((out / "batch.json").read_text())


def _partials(out):
    return [name for name in os.listdir(out) if ".partial-" in name]


def _processes_mentioning(text):
    """(start time, pid, parent pid) of the live processes whose command line contains ``text``."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open("/proc/%s/cmdline" % pid, "rb") as f:
                cmdline = f.read().replace(b"\0", b" ").decode(errors="replace")
            with open("/proc/%s/stat" % pid) as f:
                fields = f.read().rsplit(")", 1)[1].split()  # from field 3 (state) on, see proc(5)
        except (OSError, IndexError):
            continue
        if text in cmdline and int(pid) != os.getpid() and fields[0] != "Z":
            found.append((int(fields[19]), int(pid), int(fields[1])))
    return found


def _assert_outputs(out, labels, render):
    names = ["layout.json", "report.txt", "result.blend"] + (["result.png"] if render else [])
    for label in labels:
        for name in names:
            path = out / label / name
            assert path.is_file() and path.stat().st_size > 0, path


@pytest.fixture(scope="module")
def local_batch(tmp_path_factory, distributed):
    """A batch of the three meshes and a garbage file on an embedded LocalCluster of two workers."""
    meshes = [shared_mesh(name) for name in MESHES]
    tmp = tmp_path_factory.mktemp("local_batch")
    garbage = tmp / "garbage.obj"
    garbage.write_bytes(b"this is no OBJ file\n\x00\x01\x02\n")
    inputs = _input_list(tmp, meshes[:1] + [garbage] + meshes[1:])
    out = tmp / "out"
    args = ["--input-list", inputs, "--workers", "2", "--resolution", "64x48", "--out", str(out)] + FAST
    start = time.time()
    proc = run_captured(run_layout_command(args), tmp, TIMEOUT)
    return {"proc": proc, "out": out, "args": args, "tmp": tmp, "seconds": time.time() - start,
            "doc": _batch_json(out) if (out / "batch.json").is_file() else None}


def test_local_cluster_runs_every_asset_and_the_bad_one_fails_alone(local_batch):
    proc, out, doc = local_batch["proc"], local_batch["out"], local_batch["doc"]
    log = proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.returncode == 1, "a failed asset fails the batch\n" + log
    assert doc is not None, log
    _assert_outputs(out, LABELS, render=True)
    assert not (out / "garbage").exists() and not _partials(out), os.listdir(out)
    assert doc["failures"] == ["garbage"]
    assert [r["input"] for r in doc["results"]] == list(LABELS)
    assert doc["results"][0]["stats"]["vertices"] == CUBE_VERTICES
    assert doc["counts"] == {"ok": 3, "failed": 1, "skipped": 0}
    assert doc["cluster"] == "LocalCluster(2 workers)"
    assets = {a["input"]: a for a in doc["assets"]}
    assert [a["input"] for a in doc["assets"]] == ["cube", "garbage", "cylinder_open", "torus"]  # input order
    for label, result in zip(LABELS, doc["results"]):
        a = assets[label]
        assert a["status"] == "ok" and a["error"] is None and a["seconds"] > 0, a
        layout = json.loads((out / label / "layout.json").read_text())
        assert result["stats"] == layout["stats"] and result["stages"] == layout["stages"] == ["info", "field"]
        assert a["stats"]["vertices"] == layout["stats"]["vertices"]
        assert a["stats"]["singularities"] == layout["stats"]["singularities"]
    bad = assets["garbage"]
    assert bad["status"] == "failed" and "the importer made 0" in bad["error"], bad
    assert bad["stats"] == {}
    assert len({a["worker"] for a in doc["assets"]}) == 2, "both workers ran assets"
    # Two workers on this host: each child's library threads are half the cores (unless TMESH_THREADS is set).
    cores = len(os.sched_getaffinity(0))
    expected = int(os.environ["TMESH_THREADS"]) if os.environ.get("TMESH_THREADS") else max(1, cores // 2)
    assert [a["threads"] for a in doc["assets"]] == [expected] * 4, doc["assets"]
    for k in range(1, 5):
        assert "[%d/4] " % k in proc.stdout
    assert "garbage FAILED" in proc.stdout and "ERROR: garbage: " in proc.stderr


def test_resume_skips_complete_assets(local_batch, tmp_path):
    """--resume runs again only the assets whose outputs are incomplete: one without result.png, the failed one."""
    if local_batch["doc"] is None:
        pytest.fail("the batch wrote no batch.json:\n" + local_batch["proc"].stderr[-3000:])
    out = tmp_path / "out"
    shutil.copytree(local_batch["out"], out)
    (out / "torus" / "result.png").unlink()
    kept = {label: (out / label / "result.blend").stat().st_mtime_ns for label in ("cube", "cylinder_open")}
    args = [a if a != str(local_batch["out"]) else str(out) for a in local_batch["args"]] + ["--resume"]
    proc = run_captured(run_layout_command(args), local_batch["tmp"], TIMEOUT)
    log = proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.returncode == 1, log
    assert "2 of 4 assets complete, skipped" in proc.stdout, log
    assert "[2/2] " in proc.stdout and "[3/" not in proc.stdout, log
    doc = _batch_json(out)
    assert [(a["input"], a["status"]) for a in doc["assets"]] == [
        ("cube", "skipped"), ("garbage", "failed"), ("cylinder_open", "skipped"), ("torus", "ok")]
    assert doc["counts"] == {"ok": 1, "failed": 1, "skipped": 2}
    before = {r["input"]: r for r in local_batch["doc"]["results"]}
    assert [r for r in doc["results"] if r["input"] != "torus"] == [before["cube"], before["cylinder_open"]], \
        "the skipped assets keep their statistics"
    _assert_outputs(out, LABELS, render=True)
    for label, mtime in kept.items():
        assert (out / label / "result.blend").stat().st_mtime_ns == mtime, label + " ran again"
    # Without a render nothing but the failed input is incomplete; the statistics come from layout.json when
    # batch.json has none.
    (out / "batch.json").unlink()
    proc = run_captured(run_layout_command(args + ["--no-render"]), local_batch["tmp"], TIMEOUT)
    assert "3 of 4 assets complete, skipped" in proc.stdout and "[1/1] garbage FAILED" in proc.stdout, proc.stdout
    assert _batch_json(out)["results"] == doc["results"]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_cluster(tmp_path, distributed):
    """dask-scheduler and two dask-worker processes (no nanny, one thread each) on 127.0.0.1, random free ports.
    Yields (scheduler address, a client of it, {worker address: its Popen}, the folder of their logs)."""
    for command in ("dask-scheduler", "dask-worker"):
        if shutil.which(command) is None:
            pytest.fail("%s not found: apt-get install python3-distributed" % command)
    logs = tmp_path / "logs"
    logs.mkdir()
    started, client = [], None

    def start(name, cmd):
        with open(logs / (name + ".log"), "w") as log:
            started.append(subprocess.Popen(cmd, cwd=str(tmp_path), stdin=subprocess.DEVNULL, stdout=log,
                                            stderr=subprocess.STDOUT, start_new_session=True))
        return started[-1]

    address = "tcp://127.0.0.1:%d" % _free_port()
    try:
        start("scheduler", ["dask-scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
                            "--no-dashboard"])
        workers = {}
        for i in range(2):
            port = _free_port()
            workers["tcp://127.0.0.1:%d" % port] = start("worker%d" % i, [
                "dask-worker", address, "--host", "127.0.0.1", "--worker-port", str(port), "--nthreads", "1",
                "--no-nanny", "--no-dashboard", "--name", "worker%d" % i])
        client = distributed.Client(address, timeout=60)
        client.wait_for_workers(2, timeout=60)
        assert sorted(client.scheduler_info()["workers"]) == sorted(workers)
        yield address, client, workers, logs
    finally:
        if client is not None:
            client.close()
        for proc in started:
            kill_group(proc)


def _lines(stream, into):
    for line in stream:
        into.put(line)
    into.put(None)


@pytest.mark.filterwarnings("ignore:make_current is deprecated:DeprecationWarning")  # Debian's tornado 6.2
def test_a_killed_worker_loses_no_asset(dask_cluster, tmp_path):
    """SIGKILL to a worker that runs an asset once the first asset is done: the scheduler runs that asset again
    on the other worker, the killed worker's child Blender dies with it, and every asset completes."""
    address, client, workers, logs = dask_cluster
    meshes = [shared_mesh(name) for name in MESHES]
    out = tmp_path / "out"
    args = ["--input-list", _input_list(tmp_path, meshes), "--scheduler", address, "--no-render",
            "--out", str(out)] + FAST
    with open(tmp_path / "driver.err", "w") as err:
        driver = subprocess.Popen(run_layout_command(args), cwd=str(tmp_path), stdin=subprocess.DEVNULL,
                                  stdout=subprocess.PIPE, stderr=err, text=True, start_new_session=True)
    try:
        lines = queue.Queue()
        threading.Thread(target=_lines, args=(driver.stdout, lines), daemon=True).start()
        stdout, deadline = [], time.time() + TIMEOUT
        while not any(line.startswith("[1/3] ") for line in stdout):
            line = lines.get(timeout=max(1.0, deadline - time.time()))
            assert line is not None, "the batch ended before its first asset:\n" + "".join(stdout)
            stdout.append(line)
        assert "[1/3] " in stdout[-1] and " ok " in stdout[-1], "".join(stdout)
        # The victim: the worker whose child Blender started last (the most of its asset is still to run). The child
        # process and the scheduler's view of the worker's task are read at different moments: a child that is just
        # ending (its task done) or just starting (its task not yet listed) is passed over until both agree.
        by_pid = {proc.pid: w for w, proc in workers.items()}
        children, killed_labels = [], set()
        while not killed_labels and time.time() < deadline:
            children = sorted(c for c in _processes_mentioning(str(out)) if c[2] in by_pid)
            if children:
                victim = by_pid[children[-1][2]]
                killed_labels = {key.split("-", 1)[1].rsplit("-", 1)[0] for key in client.processing()[victim]}
            if not killed_labels:
                time.sleep(0.05)
        assert children, "no worker runs a child Blender after the first asset"
        assert killed_labels, "no worker that runs a child Blender has a task"
        orphans = [c[1] for c in children if c[2] == workers[victim].pid]
        os.kill(workers[victim].pid, signal.SIGKILL)
        workers[victim].wait(timeout=30)
        gone = time.time() + 1.0  # PR_SET_PDEATHSIG: at once, not when the child next writes to its closed pipe
        while [pid for _, pid, _ in _processes_mentioning(str(out)) if pid in orphans] and time.time() < gone:
            time.sleep(0.02)
        assert not [pid for _, pid, _ in _processes_mentioning(str(out)) if pid in orphans], \
            "the killed worker's child Blender runs on"
        while True:
            line = lines.get(timeout=max(1.0, deadline - time.time()))
            if line is None:
                break
            stdout.append(line)
        driver.wait(timeout=max(1.0, deadline - time.time()))
    finally:
        kill_group(driver)
    log = "".join(stdout) + (tmp_path / "driver.err").read_text()[-3000:]
    assert driver.returncode == 0, log
    doc = _batch_json(out)
    assert doc["failures"] == [] and doc["counts"] == {"ok": 3, "failed": 0, "skipped": 0}, log
    assert doc["cluster"] == address
    _assert_outputs(out, LABELS, render=False)
    assert not _partials(out), os.listdir(out)
    [survivor] = [w for w in workers if w != victim]
    for a in doc["assets"]:
        if a["input"] in killed_labels:
            assert a["worker"] == survivor, (a, "ran again on the other worker")
    assert not [c for c in _processes_mentioning(str(out))], "a child Blender lives on"
    assert "[3/3] " in log
