"""The Ray engine against its neighbours: cgda's local Ray takes only its token and listens on the loopback; a Ray
already on the machine is left alone; a dead address is one line; a cluster that loses a node finishes the sweep;
nothing of Ray is left once the command ends, even by SIGKILL.

Ray starts slowly (about 20 s on 2 busy cores): every test that starts one is slow. Each process a test starts
carries a mark in its environment (Ray's processes inherit it), so that what is left behind is found by the mark
and not by name (other Rays may run on the machine).
"""

from __future__ import annotations

import ipaddress
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest

from cgda.cli import main
from cgda.runner.ray_cluster import CONNECT_SECONDS, PROBE_SECONDS
from cgda.runner.sweep import cell_id, load_sweep, sweep_text

ray = pytest.importorskip("ray", reason='Ray is an optional extra: pip install -e ".[ray]"')
import psutil  # noqa: E402  (Ray's own copy, on the path once Ray is imported)

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
CGDA = [sys.executable, "-m", "cgda.cli"]
MARK = "CGDA_RAY_TEST_MARK"


def lab_sweep(folder: Path, seeds: int, evaluations: int = 16) -> Path:
    """A sweep of 2 x ``seeds`` cells over the lab's paint recordings: nothing taught, a short search (4 cells:
    about 6 CPU seconds)."""
    text = sweep_text(
        EXPERIMENTS / "paint_from_lab.toml",
        seeds=list(range(seeds)),
        sections={"execute": {"population": 4, "max_evaluations": evaluations}},
        grid={"select.filter": ["zscore", "robust-zscore"]},
    )
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sweep.toml").write_text(text)
    return folder / "sweep.toml"


@pytest.fixture
def marked(monkeypatch) -> str:
    """A mark in this process's environment, inherited by every process started from here on."""
    mark = uuid.uuid4().hex
    monkeypatch.setenv(MARK, mark)
    return mark


@pytest.fixture
def ray_tmpdir(monkeypatch) -> Path:
    """Ray's default folder (RAY_TMPDIR/ray) in a short temporary folder (Unix socket paths are short), not
    the machine's /tmp/ray: what a test plants or `ray start` leaves there is seen by no one else. It is the
    temporary folder (TMPDIR) of the commands a test starts too, so every Ray of a test has its files in it."""
    with tempfile.TemporaryDirectory(prefix="cgt-") as folder:
        monkeypatch.setenv("RAY_TMPDIR", folder)
        monkeypatch.setenv("TMPDIR", folder)
        (Path(folder) / "ray").mkdir()
        yield Path(folder)


def marked_processes(mark: str, folders: tuple[Path, ...] = ()) -> list[psutil.Process]:
    """The processes, but this one, that carry ``mark`` in their environment or hold a file open in one of
    ``folders`` (a Ray's folder: every one of its processes writes its logs there).

    (Both: a Ray process that retitles itself, ``ray::DashboardAgent``, writes its long title over its
    environment, where /proc then shows only zeros.)"""
    entry = f"{MARK}={mark}".encode()
    prefixes = tuple(f"{folder}/" for folder in folders)
    found = []
    for process in psutil.process_iter():
        if process.pid == os.getpid():
            continue
        try:
            with open(f"/proc/{process.pid}/environ", "rb") as file:
                marked = entry in file.read().split(b"\0")
            if marked or any(_open_in(process.pid, prefixes)):
                found.append(process)
        except OSError:  # gone, or not ours to read
            continue
    return found


def _open_in(pid: int, prefixes: tuple[str, ...]):
    if not prefixes:
        return
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            yield os.readlink(f"/proc/{pid}/fd/{fd}").startswith(prefixes)
        except OSError:
            continue


def none_left(mark: str, folders: tuple[Path, ...] = (), seconds: float = 180.0) -> str:
    """Wait until no process is of ``mark`` or ``folders`` (:func:`marked_processes`); the `ps` lines of those
    left (empty when none is). What is there when the wait starts, and how long it took, is printed (-s) for
    the record."""
    start = time.monotonic()
    print(f"\nprocesses of the test's Ray at first:\n{ps(marked_processes(mark, folders))}")
    while marked_processes(mark, folders) and time.monotonic() < start + seconds:
        time.sleep(1.0)
    left = ps(marked_processes(mark, folders))
    print(f"after {time.monotonic() - start:.0f} s:\n{left or 'none left'}")
    return left


def ps(processes: list[psutil.Process]) -> str:
    if not processes:
        return ""
    pids = ",".join(str(p.pid) for p in processes)
    return subprocess.run(["ps", "-o", "pid,ppid,etime,args", "-p", pids], **TEXT).stdout.strip()


TEXT = {"capture_output": True, "text": True}


def wait_for(condition, seconds: float, what: str):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.5)
    raise AssertionError(f"{what}: not within {seconds:g} s")


def running_a_job(processes) -> bool:
    """Whether one of ``processes`` is a Ray worker running one of cgda's jobs (Ray titles it ray::run_job)."""
    for process in processes:
        try:
            if "ray::run_job" in " ".join(process.cmdline()):
                return True
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            continue
    return False


def listening(pids: set[int]) -> list[tuple[int, str, str, int]]:
    """The TCP sockets listening in processes ``pids``: (pid, process name, address, port)."""
    return [
        (c.pid, psutil.Process(c.pid).name(), c.laddr.ip, c.laddr.port)
        for c in psutil.net_connections("tcp")
        if c.status == psutil.CONN_LISTEN and c.pid in pids
    ]


def is_loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address)
    return ip.is_loopback or (ip.version == 6 and ip.ipv4_mapped is not None and ip.ipv4_mapped.is_loopback)


def records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


# ------------------------------------------------------------------------------------ a local Ray of cgda's own


@pytest.mark.slow
def test_cgdas_local_ray_takes_only_its_token_and_listens_on_the_loopback(ray_tmpdir, capsys, monkeypatch):
    from ray._private.authentication_test_utils import reset_auth_token_state
    from ray._raylet import AuthenticationMode, get_authentication_mode

    from cgda.runner.engines import RayEngine

    # Ray imported with authentication off: cgda's Ray has it on all the same.
    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
    reset_auth_token_state()
    assert get_authentication_mode() == AuthenticationMode.DISABLED
    # A dead cluster's address where Ray looks for the last one started: a new Ray must not care.
    (ray_tmpdir / "ray" / "ray_current_cluster").write_text("127.0.0.1:9")
    with RayEngine(1) as engine:
        gcs = ray.get_runtime_context().gcs_address
        assert engine.submit(os.getpid).result()[0]
        assert get_authentication_mode() == AuthenticationMode.TOKEN
        folder = Path(engine._folder)
        assert folder.stat().st_mode & 0o777 == 0o700 and ray.get_runtime_context().get_node_id()
        assert list(folder.iterdir()) == [folder / "ray"] and any((folder / "ray").glob("session_*/sockets"))
        pids = {os.getpid()} | {p.pid for p in psutil.Process().children(recursive=True)}
        sockets = listening(pids)
        with capsys.disabled():  # for the record (-s)
            print("\nlistening:", *sorted(sockets, key=lambda s: s[1]), sep="\n  ")
        # Ray's own: its GCS at the address it gave, its raylet, and this driver's and its worker's servers
        assert ("gcs_server", int(gcs.rsplit(":", 1)[1])) in {(name, port) for _, name, _, port in sockets}
        assert "raylet" in {name for _, name, _, _ in sockets} and gcs.startswith("127.0.0.1:")
        assert [s for s in sockets if not is_loopback(s[2])] == []
        # A client without the token, or with another, is refused by the GCS.
        refused = [client_refused(gcs, env) for env in ({"RAY_AUTH_MODE": "disabled"}, {"RAY_AUTH_TOKEN": "0" * 64})]
    assert refused == [True, True]
    assert not folder.exists() and not ray.is_initialized()
    line = capsys.readouterr().err
    assert line.count("\n") == 1 and f"a new local Ray of 1 CPU for this command alone, at {gcs}" in line, line


def client_refused(gcs: str, env: dict) -> bool:
    """Whether a driver in another process, with ``env``, is refused by the GCS at ``gcs`` for its token.

    (Clusters off, so that Ray takes 127.0.0.1 as it is given rather than as the machine's network address.)"""
    code = "import ray, sys; ray.init(address=sys.argv[1]); print('connected')"
    environment = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", **env}
    client = subprocess.run([sys.executable, "-c", code, gcs], env=environment, timeout=120, **TEXT)
    return client.returncode != 0 and "InvalidAuthToken" in client.stderr and "connected" not in client.stdout


# ------------------------------------------------------------------------------------- another Ray on the machine


@pytest.mark.slow
def test_a_sweep_starts_a_ray_of_its_own_beside_one_started_by_ray_start(ray_tmpdir, marked, tmp_path):
    port = free_port()
    other = subprocess.Popen(
        [str(Path(sys.executable).with_name("ray")), "start", "--head", "--block", f"--port={port}", "--num-cpus=1",
         "--include-dashboard=false", "--disable-usage-stats"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        # `ray start` leaves its address where a bare ray.init() looks for a cluster to join.
        address_file = ray_tmpdir / "ray" / "ray_current_cluster"
        address = wait_for(lambda: address_file.exists() and address_file.read_text().strip(), 120, "ray start")
        assert address.endswith(f":{port}")
        out = tmp_path / "out"
        sweep = subprocess.run(
            [*CGDA, "sweep", str(lab_sweep(tmp_path, 1)), "--engine", "ray", "--workers", "1", "--out", str(out),
             "--quiet"],
            timeout=600, **TEXT,
        )  # fmt: skip
    finally:
        other.terminate()  # `ray start --block` stops its Ray when it is stopped
        other.wait(timeout=60)
    assert sweep.returncode == 0, sweep.stderr
    # One line says which Ray the sweep used: a new one, on the loopback, not the one at `address`.
    lines = [line for line in sweep.stderr.splitlines() if line.startswith("cgda: Ray:")]
    assert len(lines) == 1 and "a new local Ray of 1 CPU for this command alone, at 127.0.0.1:" in lines[0]
    assert address not in sweep.stderr and f":{port} " not in lines[0]
    assert [r["error"] for r in records(out)] == [None, None]
    assert none_left(marked, (ray_tmpdir,)) == ""


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# ----------------------------------------------------------------------------------------- a dead --address


@pytest.mark.parametrize(
    "address, reason",
    [
        ("127.0.0.1:{port}", "Connection refused"),  # nothing listens there
        # TEST-NET-3: unreachable (no route, or no answer), or a proxy's answer that is no GCS (as here)
        ("203.0.113.1:6379", ""),
        ("ray://127.0.0.1:{port}", "Connection refused"),
        ("head-node", "expected HOST:PORT"),
    ],
)
def test_a_dead_or_unreachable_address_is_one_line_and_exit_2_within_the_probes_wait(tmp_path, capsys, address, reason):
    address = address.format(port=free_port())
    out = tmp_path / "out"
    start = time.monotonic()
    status = main(["sweep", str(lab_sweep(tmp_path, 1)), "--engine", "ray", "--address", address, "--out", str(out)])
    seconds = time.monotonic() - start
    error = capsys.readouterr().err
    assert status == 2 and error.count("\n") == 1, error
    assert error.startswith(f"cgda sweep: error: --address {address}: ") and reason in error, error
    assert seconds < PROBE_SECONDS + CONNECT_SECONDS + 5
    # Refused or malformed: found before the sweep's folder is made. (A port that answers, but not as a GCS, is
    # found only when Ray tries to connect, once the folder is there.)
    assert not out.exists() or not reason


def test_ray_address_auto_with_no_ray_started_here_is_one_line(ray_tmpdir, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("RAY_ADDRESS", "auto")
    assert main(["sweep", str(lab_sweep(tmp_path, 1)), "--engine", "ray", "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "--address auto: " in error and "no Ray was started here" in error, error


# ------------------------------------------------------------------------------------------ a node lost, a kill


@pytest.mark.slow
def test_a_sweep_on_a_cluster_that_loses_a_node_finishes_every_cell_once(ray_tmpdir, marked, tmp_path):
    from ray._private import ray_constants
    from ray.cluster_utils import Cluster

    # A cluster started apart: a head and a second node, both on this machine, 1 CPU each.
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        second = cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        raylet = psutil.Process(second.all_processes[ray_constants.PROCESS_TYPE_RAYLET][0].process.pid)
        path, out, address = lab_sweep(tmp_path, 4, evaluations=40), tmp_path / "out", cluster.address
        command = [*CGDA, "sweep", str(path), "--engine", "ray", "--address", address, "--out", str(out)]
        sweep = subprocess.Popen([*command, "--workers", "2", "--quiet"], stderr=subprocess.PIPE, text=True)
        # The second node dies while it runs one of the sweep's jobs.
        wait_for(lambda: running_a_job(raylet.children(recursive=True)), 300, "a job on the second node")
        cluster.remove_node(second, allow_graceful=False)
        _, stderr = sweep.communicate(timeout=900)
        # cgda killed while its job runs on the cluster: Ray ends the job's tasks, and the cluster stays.
        killed = tmp_path / "killed"
        kill_while_running([*CGDA, "sweep", str(lab_sweep(killed, 4, 400)), "--engine", "ray", "--address", address,
                            "--workers", "1", "--out", str(killed / "out"), "--quiet"], marked)  # fmt: skip
        wait_for(lambda: not running_a_job(marked_processes(marked, (ray_tmpdir,))), 60, "the killed sweep's job ended")
        assert cluster.head_node.remaining_processes_alive()
    finally:
        cluster.shutdown()
    assert sweep.returncode == 0, stderr
    assert stderr.splitlines() == [f"cgda: Ray: the cluster at {address}"]
    done = records(out)
    cells = [cell_id(settings, seed) for settings, seed, _ in load_sweep(path).cells()]
    assert sorted(cell_id(r["settings"], r["seed"]) for r in done) == sorted(cells) and len(done) == 8
    # The lost job was sent again, to the head: every cell ran (a cell that failed would say why).
    assert [r["error"] for r in done] == [None] * 8
    left = none_left(marked, (ray_tmpdir,))
    print("ps after the cluster's shutdown:", left or "no process of the test's Ray left")
    assert left == ""


@pytest.mark.slow
def test_a_killed_sweep_takes_its_local_ray_along(ray_tmpdir, marked, tmp_path):
    before = kill_while_running(
        [*CGDA, "sweep", str(lab_sweep(tmp_path, 4, evaluations=400)), "--engine", "ray", "--workers", "1",
         "--out", str(tmp_path / "out"), "--quiet"],
        marked,
    )  # fmt: skip
    left = none_left(marked, (ray_tmpdir,))
    print(f"{before} processes (cgda and its Ray) before the kill; left after it:", left or "none")
    assert left == ""
    # What a killed cgda cannot remove: its Ray's folder (logs, a few hundred kB), not in use any more.
    assert len(list(ray_tmpdir.glob("cgda-ray-*/ray/session_2*"))) == 1


def kill_while_running(command: list[str], mark: str) -> int:
    """Start ``command``, SIGKILL it once a Ray worker of ``mark`` runs one of its jobs; the number of processes
    of ``mark`` just before."""
    process = subprocess.Popen(command, stderr=subprocess.DEVNULL)
    try:
        folders = (Path(os.environ["TMPDIR"]),)  # the test's (ray_tmpdir)
        wait_for(lambda: running_a_job(marked_processes(mark, folders)), 300, "a job running on Ray")
        before = len(marked_processes(mark, folders))
    finally:
        process.kill()  # SIGKILL: cgda has no say in what follows
        process.wait()
    assert process.returncode == -signal.SIGKILL
    return before
