"""The process manager with plain dummy child processes (no ROS needed, but the network rule is)."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from arm_description.rosenv import NetworkPolicyError
from arm_supervisor.procman import EXIT_INTERRUPTED, ProcessManager, ProcessSpec

PY = sys.executable
GOOD_ENV = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "42", "PATH": os.environ["PATH"]}

# A daemon: prints, handles SIGINT by writing a marker file and exiting 0. Once its handler is in
# place it writes "<marker>.up": a task that must not end before the daemon can be stopped cleanly
# waits for that file (after_up), since on a loaded machine Python's start can take longer than any
# fixed sleep (a task that exited at once once stopped the daemon before its handler existed).
DAEMON = textwrap.dedent("""
    import signal, sys, time, pathlib
    mark = pathlib.Path(sys.argv[1])
    def stop(signum, frame):
        mark.write_text(signal.Signals(signum).name)
        print("clean stop", flush=True)
        sys.exit(0)
    signal.signal(signal.SIGINT, stop)
    pathlib.Path(sys.argv[1] + ".up").write_text("up")
    print("daemon up", flush=True)
    while True:
        time.sleep(0.05)
""")
# A daemon that ignores SIGINT and SIGTERM (must be SIGKILLed); "<argv[1]>.up" as DAEMON's, if given.
STUBBORN = textwrap.dedent("""
    import pathlib, signal, sys, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if len(sys.argv) > 1:
        pathlib.Path(sys.argv[1] + ".up").write_text("up")
    print("stubborn up", flush=True)
    while True:
        time.sleep(0.05)
""")


def py(code: str, *args: str) -> tuple[str, ...]:
    return (PY, "-c", code, *args)


def after_up(marks: list[Path], then: str) -> str:
    """Return a task's code: wait (at most 60 s) for every daemon's "<mark>.up", then run ``then``."""
    ups = [str(m) + ".up" for m in marks]
    return textwrap.dedent(f"""
        import os, time
        deadline = time.monotonic() + 60
        while not all(os.path.exists(u) for u in {ups!r}) and time.monotonic() < deadline:
            time.sleep(0.01)
    """) + then


def manager(specs: list[ProcessSpec], **kw: object) -> tuple[ProcessManager, io.StringIO]:
    out = io.StringIO()
    kw.setdefault("env", GOOD_ENV)
    pm = ProcessManager(specs, out=out, sigint_timeout=3.0, sigterm_timeout=2.0, task_grace=0.5,
                        **kw)  # type: ignore[arg-type]
    return pm, out


def test_task_success_tears_down_daemons_cleanly(tmp_path: Path) -> None:
    mark = tmp_path / "daemon.stopped"
    pm, out = manager([
        ProcessSpec("d", py(DAEMON, str(mark))),
        ProcessSpec("t", py(after_up([mark], "time.sleep(0.2); print('task done')")), kind="task"),
    ], log_dir=tmp_path / "logs")
    result = pm.run(install_signal_handlers=False)
    text = out.getvalue()
    assert result.returncode == 0, text
    assert mark.read_text() == "SIGINT"
    assert "[d] daemon up" in text and "[t] task done" in text and "[d] clean stop" in text
    assert result.child("d").returncode == 0 and not result.child("d").failed
    assert "task done" in (tmp_path / "logs" / "t.log").read_text()


def test_a_failing_daemon_tears_down_the_rest_and_fails(tmp_path: Path) -> None:
    mark = tmp_path / "other.stopped"
    pm, out = manager([
        ProcessSpec("other", py(DAEMON, str(mark))),
        ProcessSpec("crash", py(after_up([mark], "import sys; print('boom'); sys.exit(3)"))),
        ProcessSpec("task", py("import time; time.sleep(30)"), kind="task"),
    ])
    t0 = time.monotonic()
    result = pm.run(install_signal_handlers=False)
    text = out.getvalue()
    assert result.returncode == 1, text
    assert time.monotonic() - t0 < 15
    assert "crash exited with status 3" in result.reason
    assert mark.read_text() == "SIGINT"  # the other daemon was stopped cleanly
    assert result.child("crash").failed and result.child("task").failed
    assert "FAILED" in text


def test_a_failing_task_fails_the_run(tmp_path: Path) -> None:
    mark = tmp_path / "d.stopped"
    pm, _ = manager([
        ProcessSpec("d", py(DAEMON, str(mark))),
        ProcessSpec("t", py(after_up([mark], "import sys; sys.exit(2)")), kind="task"),
    ])
    result = pm.run(install_signal_handlers=False)
    assert result.returncode == 1 and "t failed with exit status 2" in result.reason
    assert mark.exists()


def test_task_gets_a_grace_period_to_notice_a_daemon_failure() -> None:
    # the task exits by itself 0.3 s after the daemon died (like move's watchdog); grace is 2 s
    task = "import time, sys\ntime.sleep(1.0)\nprint('noticed', flush=True)\nsys.exit(1)"
    pm, out = manager([
        ProcessSpec("bridge", py("import time; time.sleep(0.7)")),
        ProcessSpec("move", py(task), kind="task"),
    ])
    pm.task_grace = 2.0
    result = pm.run(install_signal_handlers=False)
    assert result.child("move").returncode == 1
    assert not result.child("move").stopped_by_manager
    assert "[move] noticed" in out.getvalue()


def test_stubborn_child_gets_sigterm_then_sigkill(tmp_path: Path) -> None:
    up = tmp_path / "stubborn"
    pm, out = manager([
        ProcessSpec("stubborn", py(STUBBORN, str(up))),
        ProcessSpec("t", py(after_up([up], "pass")), kind="task"),
    ])
    pm.sigint_timeout, pm.sigterm_timeout = 0.5, 0.5
    result = pm.run(install_signal_handlers=False)
    assert result.child("stubborn").signal_used == "SIGKILL"
    assert result.child("stubborn").returncode == -signal.SIGKILL
    assert "sending SIGTERM" in out.getvalue() and "sending SIGKILL" in out.getvalue()


def test_teardown_is_in_reverse_start_order(tmp_path: Path) -> None:
    stops = tmp_path / "order.txt"
    code = textwrap.dedent(f"""
        import signal, sys, time
        def stop(s, f):
            with open({str(stops)!r}, 'a') as fh:
                fh.write(sys.argv[1] + '\\n')
            sys.exit(0)
        signal.signal(signal.SIGINT, stop)
        open({str(tmp_path)!r} + '/' + sys.argv[1] + '.up', 'w').write('up')
        print('up', flush=True)
        while True:
            time.sleep(0.02)
    """)
    pm, _ = manager([ProcessSpec("first", py(code, "first")), ProcessSpec("second", py(code, "second")),
                     ProcessSpec("t", py(after_up([tmp_path / "first", tmp_path / "second"], "pass")),
                                 kind="task")])
    assert pm.run(install_signal_handlers=False).returncode == 0
    assert stops.read_text().split() == ["second", "first"]


@pytest.mark.parametrize("env", [
    {"ROS_DOMAIN_ID": "42"},
    {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": "42"},
    {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
    {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "0"},
])
def test_refuses_to_start_anything_without_the_network_rule(tmp_path: Path, env: dict[str, str]) -> None:
    mark = tmp_path / "started"
    pm, _ = manager([ProcessSpec("d", py(f"open({str(mark)!r}, 'w').write('x')"))],
                    env={"PATH": os.environ["PATH"], **env})
    with pytest.raises(NetworkPolicyError, match="refusing to start"):
        pm.run(install_signal_handlers=False)
    time.sleep(0.2)
    assert not mark.exists()


def test_a_child_env_that_breaks_the_rule_is_refused() -> None:
    pm, _ = manager([ProcessSpec("d", py("pass"), env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})])
    with pytest.raises(NetworkPolicyError):
        pm.run(install_signal_handlers=False)


def test_spec_validation() -> None:
    with pytest.raises(ValueError, match="kind"):
        ProcessSpec("x", ("true",), kind="service")
    with pytest.raises(ValueError, match="empty command"):
        ProcessSpec("x", ())
    with pytest.raises(ValueError, match="duplicate"):
        ProcessManager([ProcessSpec("a", ("true",)), ProcessSpec("a", ("true",))])


def test_missing_executable_fails_cleanly(tmp_path: Path) -> None:
    mark = tmp_path / "d.stopped"
    gate = threading.Event()
    waiter = threading.Thread(target=lambda: (_wait_for(Path(str(mark) + ".up"), "up", 60), gate.set()))
    waiter.start()
    pm, _ = manager([ProcessSpec("d", py(DAEMON, str(mark))),
                     ProcessSpec("nope", (str(tmp_path / "no-such-exe"),), kind="task", gate=gate)])
    result = pm.run(install_signal_handlers=False)
    waiter.join()
    assert result.returncode == 1 and "cannot start nope" in result.reason
    assert mark.exists()


def test_ctrl_c_tears_everything_down_cleanly(tmp_path: Path) -> None:
    """SIGINT to a manager process (as a terminal's Ctrl-C would): children stop cleanly, exit 130."""
    marks = [tmp_path / "a.stopped", tmp_path / "b.stopped"]
    script = textwrap.dedent(f"""
        import sys
        sys.path[:0] = {sys.path!r}
        from arm_supervisor.procman import ProcessManager, ProcessSpec
        daemon = {DAEMON!r}
        specs = [ProcessSpec("a", (sys.executable, "-c", daemon, {str(marks[0])!r})),
                 ProcessSpec("b", (sys.executable, "-c", daemon, {str(marks[1])!r})),
                 ProcessSpec("move", (sys.executable, "-c", "import time; time.sleep(60)"), kind="task")]
        sys.exit(ProcessManager(specs).run().returncode)
    """)
    proc = subprocess.Popen([PY, "-c", script], env=GOOD_ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    assert proc.stdout is not None
    seen = []
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        seen.append(line)
        if "started move" in line:
            break
    for m in marks:
        _wait_for(Path(str(m) + ".up"), "up", 60)
    os.killpg(proc.pid, signal.SIGINT)  # the whole foreground group, like a terminal
    rest, _ = proc.communicate(timeout=30)
    text = "".join(seen) + rest
    assert proc.returncode == EXIT_INTERRUPTED, text
    assert all(m.read_text() == "SIGINT" for m in marks), text
    assert "SIGINT received" in text


def test_a_full_disk_under_the_logs_does_not_stop_the_forwarding(tmp_path: Path) -> None:
    """Log files on a full device (/dev/full, every write ENOSPC): said once, output still forwarded.

    The pipes keep draining: a child printing far more than a pipe holds still finishes.
    """
    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("talker", "daemon"):
        (logs / f"{name}.log").symlink_to("/dev/full")
    lines = 5000  # ~400 kB: a child blocks on a full pipe (64 kB) once nobody reads it
    talker = f"import sys\nfor i in range({lines}):\n    print(f'line {{i}} ' + 'x' * 64)\n"
    pm, out = manager([ProcessSpec("daemon", py(DAEMON, str(tmp_path / "d"))),
                       ProcessSpec("talker", py(after_up([tmp_path / "d"], talker)), kind="task")],
                      log_dir=logs)
    results = []
    runner = threading.Thread(target=lambda: results.append(pm.run(install_signal_handlers=False)))
    runner.start()
    runner.join(60)
    if runner.is_alive():  # the former forwarder died on the first write: the talker blocks for ever
        pm.request_stop()
        runner.join(30)
        pytest.fail("the run did not finish in 60 s: the log forwarder stopped draining the pipe")
    text = out.getvalue()
    assert results[0].returncode == 0, text[-2000:]
    got = [ln for ln in text.splitlines() if ln.startswith("[talker] line ")]
    assert len(got) == lines and got[-1].startswith(f"[talker] line {lines - 1} ")
    warnings = [ln for ln in text.splitlines() if "cannot write" in ln]
    assert len(warnings) == 2, warnings  # once per log file, not once per line
    assert all("No space left on device" in w and "console only" in w for w in warnings)
    assert "[daemon] clean stop" in text


def test_a_log_folder_that_cannot_be_made_is_said_and_skipped(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    pm, out = manager([ProcessSpec("task", py("print('hello')"), kind="task")],
                      log_dir=tmp_path / "file" / "logs")
    assert pm.run(install_signal_handlers=False).returncode == 0
    assert "cannot create" in out.getvalue() and "[task] hello" in out.getvalue()


# ------------------------------------------------------------------ without run(): identify's use

ORDERED = textwrap.dedent("""
    import pathlib, signal, sys, time
    order, name = pathlib.Path(sys.argv[1]), sys.argv[2]
    def stop(signum, frame):
        with order.open("a") as f:
            f.write(f"{name} {signal.Signals(signum).name}\\n")
        print(name, "bye", flush=True)
        sys.exit(int(sys.argv[3]))
    signal.signal(signal.SIGINT, stop)
    print(name, "up", flush=True)
    while True:
        time.sleep(0.02)
""")


def _wait_for(path: Path, text: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not (path.is_file() and text in path.read_text()):
        assert time.monotonic() < deadline, f"{text!r} never appeared in {path}"
        time.sleep(0.02)


def test_start_one_by_one_and_stop_in_the_order_asked(tmp_path: Path) -> None:
    order, logs = tmp_path / "order.txt", tmp_path / "logs"
    (logs).mkdir()
    (logs / "a.log").write_text("an old run's log\n")
    pm, out = manager([ProcessSpec("a", py(ORDERED, str(order), "a", "0")),
                       ProcessSpec("b", py(ORDERED, str(order), "b", "4")),
                       ProcessSpec("c", py(STUBBORN))],
                      log_dir=logs, console=False, fresh_logs=True)
    pids = [pm.start(n) for n in ("a", "b", "c")]
    assert len(set(pids)) == 3 and all(pm.alive(n) for n in ("a", "b", "c"))
    with pytest.raises(RuntimeError, match="started already"):
        pm.start("a")
    for n in ("a", "b"):
        _wait_for(logs / f"{n}.log", f"{n} up")
    _wait_for(logs / "c.log", "stubborn up")
    codes = pm.stop(["a", "c", "b"])
    assert codes == {"a": 0, "c": -signal.SIGKILL, "b": 4}
    assert order.read_text().split("\n")[:2] == ["a SIGINT", "b SIGINT"]  # a first, then b (after c)
    assert not any(pm.alive(n) for n in ("a", "b", "c"))
    assert (logs / "a.log").read_text() == "a up\na bye\n"  # fresh: the old log is gone
    assert pm.tail("b") == "b up\nb bye" and pm.tail("b", 1) == "b bye"
    assert out.getvalue() == ""  # console off: nothing forwarded, not even the manager's lines


def test_stop_of_nothing_started_and_the_default_order(tmp_path: Path) -> None:
    order = tmp_path / "order.txt"
    pm, out = manager([ProcessSpec("x", py(ORDERED, str(order), "x", "0")),
                       ProcessSpec("y", py(ORDERED, str(order), "y", "0")),
                       ProcessSpec("z", py(ORDERED, str(order), "z", "0"))])
    assert pm.stop(["x"]) == {"x": None} and pm.tail("x") == ""
    pm.start("x")
    pm.start("y")
    deadline = time.monotonic() + 10
    while out.getvalue().count(" up") < 2:
        assert time.monotonic() < deadline, out.getvalue()
        time.sleep(0.02)
    assert pm.stop() == {"z": None, "y": 0, "x": 0}  # reverse start order
    assert order.read_text().split() == ["y", "SIGINT", "x", "SIGINT"]
    assert "[x] x up" in out.getvalue() and "[graph] started x" in out.getvalue()
    with pytest.raises(KeyError):
        pm.start("w")
