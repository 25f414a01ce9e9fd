"""Test harness shared by every package's tests.

The network rule (docs/DESIGN.md section 3) is enforced here: no test may start a ROS process or an
rclpy context unless ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID`` of its
own are set. Tests that need ROS use the fixtures below, which refuse otherwise:

* ``ros_env``: the checked environment (dict) for child processes.
* ``ros_process``: start a child process (``Popen``) with that environment; every child is
  terminated (SIGINT, then SIGKILL) at the end of the test.
* ``rclpy_context``: an initialised rclpy context for in-process nodes, shut down afterwards.
* ``ros2_exe``: path of an installed executable (ament index), like ``ros2 run`` would find it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT / "src" / "arm_description"))

from arm_description.rosenv import network_env_problem  # noqa: E402


def _worker_domain() -> None:
    """Give each pytest-xdist worker a ROS domain of its own (before any rclpy context exists).

    ``make test`` runs the suite in two worker processes (``-n 2``); both are in the same network
    namespace, so with one domain a bridge started by one worker's test would be "another arm" to
    the other's. The run's domain (tools/run_tests.sh) is spread over 1..101 by worker index; the
    network rule (a domain of its own, LOCALHOST) still holds for each worker.
    """
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    base = os.environ.get("ROS_DOMAIN_ID", "")
    if not (worker.startswith("gw") and worker[2:].isdigit() and base.isdigit()):
        return
    count = max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1))
    stride = max(1, 101 // count)
    os.environ["ROS_DOMAIN_ID"] = str((int(base) - 1 + int(worker[2:]) * stride) % 101 + 1)


_worker_domain()


def _checked_env() -> dict[str, str]:
    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    return env


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for ROS child processes; fails the test if the network rule is broken."""
    return _checked_env()


@pytest.fixture
def ros2_exe() -> Callable[[str, str], str]:
    """Resolve ``<pkg> <exe>`` through AMENT_PREFIX_PATH exactly like ``ros2 run``."""
    from systest import exe

    return exe


@pytest.fixture
def ros_process(ros_env: dict[str, str]) -> Iterator[Callable[..., subprocess.Popen[Any]]]:
    """Start ROS child processes under the network rule; all are stopped after the test."""
    procs: list[subprocess.Popen[Any]] = []

    def start(args: list[str], env: dict[str, str] | None = None, **kw: Any) -> subprocess.Popen[Any]:
        full = dict(ros_env)
        if env:
            full.update(env)
        problem = network_env_problem(full)
        if problem is not None:
            pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
        kw.setdefault("stdout", subprocess.PIPE)
        kw.setdefault("stderr", subprocess.STDOUT)
        kw.setdefault("text", True)
        proc = subprocess.Popen(args, env=full, start_new_session=True, **kw)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


@pytest.fixture(autouse=True)
def _machine_share(request: pytest.FixtureRequest,
                   tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Under xdist, a test marked ``quiet_machine`` runs alone; the others share the machine.

    A real-time bridge (25 Hz, sample deadlines of T/2) e-stops after three consecutive overruns, as
    it must on a real arm; beside another worker's lockstep graph (six busy processes on two cores)
    that happened to a real-time fault test in one full run of three. Every test holds a shared
    lock, a ``quiet_machine`` test the exclusive one, so it waits for the other workers' current
    tests and they wait for it (its module fixtures, started before, are idle processes).
    """
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        yield
        return
    import fcntl

    lock = tmp_path_factory.getbasetemp().parent / "armlab-machine.lock"
    exclusive = request.node.get_closest_marker("quiet_machine") is not None
    with open(lock, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@pytest.fixture(scope="module")
def netns_lock(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Hold the run's network-namespace lock for a module: modules that add interfaces take turns.

    The xdist workers share one private network namespace; a test that adds a veth pair first
    checks that only loopback is there (a guard against touching a real host's network), and a
    second such test running at the same time in another worker would see the first one's pair.
    """
    import fcntl

    base = tmp_path_factory.getbasetemp()
    lock = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "armlab-netns.lock"
    with open(lock, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@pytest.fixture
def rclpy_context() -> Iterator[Any]:
    """An rclpy context for in-process nodes (network rule checked first)."""
    _checked_env()
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        with contextlib.suppress(Exception):  # already shut down by the test
            rclpy.shutdown(context=ctx)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Deselect ``@pytest.mark.slow`` tests unless a marker expression (``-m``) is given.

    ``make test`` passes ``-m "not slow"``; this makes the same the default of every run, e.g.
    ``make test ARGS="test/test_doc_commands.py"``; ``-m slow`` runs only the slow ones.
    """
    if config.getoption("markexpr", ""):
        return
    slow = [item for item in items if item.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item.get_closest_marker("slow") is None]


def pytest_report_header(config: pytest.Config) -> list[str]:
    problem = network_env_problem(dict(os.environ))
    netns = os.environ.get("ARMLAB_IN_NETNS") == "1"
    return [
        f"armlab: ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '<unset>')} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '<unset>')} "
        f"private-netns={'yes' if netns else 'no'}"
        + (f" (ROS tests will refuse: {problem})" if problem else ""),
        f"armlab: colcon={'found' if shutil.which('colcon') else 'missing'}",
    ]
