"""Ray for the ``ray`` engine: a local Ray of cgda's own that nobody else can use, or a cluster's address checked
before Ray is asked to connect to it.

A local Ray (no ``--address``, no ``RAY_ADDRESS``) is always a new one (Ray's ``address="local"``), never one
already running on the machine, nor the one whose address a dead cluster left in ``/tmp/ray/ray_current_cluster``.
It is started

- with token authentication (``RAY_AUTH_MODE=token``, whatever the environment said; Ray's token, made in
  ``~/.ray/auth_token`` if there is none yet): every request to its GCS, raylet and workers carries the token;
- on the loopback: its node's address is 127.0.0.1, so its GCS, raylet, object manager, runtime-environment agent
  and workers listen on 127.0.0.1 only (Ray binds them to the node's address when it is the loopback, and to
  every interface otherwise), and without the dashboard;
- in a temporary folder of its own (mode 0700; Ray's folder inside it), not the world-writable ``/tmp/ray``: its
  Unix sockets (the object store's, the raylet's) and logs are this user's alone. The folder is removed when the
  Ray stops.

Whoever else is on the machine or the network cannot reach it: the loopback keeps the network out, the token and
the folder's mode other users of the machine.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import sys
import tempfile

from cgda.errors import SettingsError

RAY_MISSING = 'Ray is not installed; install the extra: pip install -e ".[ray]"'
# The first Ray with token authentication (RAY_AUTH_MODE): older ones serve anyone who reaches their ports.
RAY_FLOOR = "2.52"
# How long an --address may take to accept a connection before cgda gives up on it [s]. Ray itself retries a
# dead address for minutes (printing a warning every few seconds).
PROBE_SECONDS = 5.0
# Then how long Ray may try to reach the GCS there [s]: about one attempt a second (Ray's default is 20 attempts,
# or RAY_gcs_server_port_wait_time_s when set), for a port that accepts connections but is no GCS.
CONNECT_SECONDS = 10
LOOPBACK = "127.0.0.1"
GCS_WAIT = "RAY_gcs_server_port_wait_time_s"


def import_ray():
    """The ``ray`` module, or a one-line error saying how to install it."""
    try:
        import ray
    except ImportError:
        raise SettingsError(RAY_MISSING) from None
    return ray


def start_local_ray(workers: int) -> str:
    """Start a Ray of ``workers`` CPUs on this machine, for this process only, as :class:`RayEngine` does
    without an address; return its temporary folder (give it to :func:`stop_local_ray`)."""
    ray = import_ray()
    require_token_auth()
    folder = tempfile.mkdtemp(prefix="cgda-ray-")
    # Ray turns a node address of 127.0.0.1 into the machine's network address (so that other nodes can join),
    # unless clusters are off, as they are on Windows and macOS (where it keeps to the loopback to avoid the
    # firewall's prompts). A Ray of cgda's own has one node: clusters off while it starts.
    from ray._private import ray_constants

    clusters = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        # Ray runs its workers at niceness +15, below its own processes and everything else on the machine: on
        # a cluster's nodes, there for Ray alone, that keeps its control plane responsive; on the machine a sweep
        # runs on, every job yielded to whatever else ran (bench_sweep, 2 cores, under load: jobs took 1.5-1.7
        # times as long as in the local engine's workers). A Ray of ours runs its workers as the local engine's
        # run: at this process's priority. (A new dict at every start: ray.init adds keys of its own to it.)
        ray.init(
            address="local",
            num_cpus=workers,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.WARNING,
            _node_ip_address=LOOPBACK,
            # Ray makes its folder readable and writable by all (0777): inside one of this user's alone
            _temp_dir=os.path.join(folder, "ray"),
            _system_config={"worker_niceness": 0},
        )
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = clusters
    return folder


def stop_local_ray(folder: str) -> None:
    """Stop the Ray :func:`start_local_ray` started, and remove its folder."""
    ray = import_ray()
    if ray.is_initialized():
        ray.shutdown()
    shutil.rmtree(folder, ignore_errors=True)


def require_token_auth() -> None:
    """Token authentication on for the Ray this process starts (and its processes, which inherit the
    environment), or a one-line error for a Ray without it."""
    try:
        from ray._private.authentication.authentication_utils import is_token_auth_enabled
    except ImportError:
        raise SettingsError(
            f"Ray {import_ray().__version__} has no token authentication: a local Ray of it would run code for "
            f"anyone who reaches its ports; install ray>={RAY_FLOOR}"
        ) from None
    os.environ["RAY_AUTH_MODE"] = "token"
    if not is_token_auth_enabled():
        # Ray read RAY_AUTH_MODE (disabled) when it was imported; read it again, as Ray's own test clusters do.
        from ray._private.authentication_test_utils import reset_auth_token_state

        reset_auth_token_state()
    if not is_token_auth_enabled():
        raise SettingsError("Ray does not take RAY_AUTH_MODE=token: cgda starts no Ray without authentication")


def check_address(address: str) -> None:
    """A one-line error, within :data:`PROBE_SECONDS`, unless something accepts connections at ``address``
    (``HOST:PORT``, ``ray://HOST:PORT``, or ``auto``: the address the last ``ray start`` here left)."""
    target = address.split("://", 1)[-1]
    if target == "auto":
        target = _last_started(address)
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise SettingsError(f"--address {address}: expected HOST:PORT (the head node's), ray://HOST:PORT or auto")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=PROBE_SECONDS).close()
    except OSError as error:
        reason = "no answer" if isinstance(error, TimeoutError) else (error.strerror or str(error))
        raise SettingsError(
            f"--address {address}: no Ray there ({reason} within {PROBE_SECONDS:g} s); is the cluster running?"
        ) from None


def _last_started(address: str) -> str:
    """The address in Ray's ``ray_current_cluster`` file (``--address auto``)."""
    from ray._common.utils import get_ray_address_file

    path = get_ray_address_file(None)
    try:
        with open(path) as file:
            return file.read().strip()
    except OSError as error:
        raise SettingsError(f"--address {address}: {path}: {error.strerror}; no Ray was started here") from None


def connect(address: str) -> None:
    """Connect this process to the cluster at ``address`` (checked first: :func:`check_address`)."""
    check_address(address)
    given = os.environ.get(GCS_WAIT)
    os.environ.setdefault(GCS_WAIT, str(CONNECT_SECONDS))
    try:
        import_ray().init(address=address, log_to_driver=False, logging_level=logging.WARNING)
    except (ConnectionError, ValueError, RuntimeError) as error:
        # Ray's own word for an address it cannot use (another authentication mode, a wrong token, a version
        # that differs, no GCS there), on one line
        raise SettingsError(f"--address {address}: {type(error).__name__}: {error}".splitlines()[0]) from None
    finally:
        # Only for connecting: a Ray started later in this process waits for its GCS as long as Ray's default.
        if given is None:
            os.environ.pop(GCS_WAIT, None)


def say(line: str) -> None:
    """Which Ray the command uses: one line on standard error."""
    print(f"cgda: {line}", file=sys.stderr, flush=True)
