"""A small process manager for the ROS graph (launch/launch_ros are not installable here).

Each node runs as its own child process (its own session, so a terminal Ctrl-C reaches only the
manager, which then stops the children in order). The manager

* refuses to start anything unless the environment meets the network rule
  (:func:`arm_description.rosenv.require_network_env`);
* prefixes every line a child prints with ``[name]`` and forwards it (and keeps a log file per
  child when ``log_dir`` is given; a log file that cannot be written, e.g. on a full disk, is
  said once and skipped, and forwarding goes on);
* watches the children: a *daemon* (bridge, model nodes, servo, recorder) must keep running until
  the *tasks* (the supervisor) are done; a task must exit 0. When a daemon dies or a task fails, the
  remaining tasks get ``task_grace`` seconds to notice on their own (the supervisor's watchdog),
  then everything is torn down;
* once every task has exited 0, waits ``drain_time`` seconds (the daemons deliver what the tasks'
  last messages caused, e.g. to the recorder), then tears down;
* tears down in reverse start order (the recorder, started first, stops last so it records
  everything): SIGINT to each, wait ``sigint_timeout``; SIGTERM, wait ``sigterm_timeout``; SIGKILL;
* returns 0 only when every task exited 0 and no daemon failed before the end.

Without :meth:`ProcessManager.run` (a caller that does its own work beside the children, as
``identify``): :meth:`ProcessManager.start` starts the children one by one, :meth:`ProcessManager.stop`
stops them one after another in the order asked (each SIGINT, SIGTERM, SIGKILL), and
:meth:`ProcessManager.tail` reads the end of a child's log; ``console=False`` keeps the children's
output in their log files only.

This module knows nothing of ROS.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from arm_description.rosenv import require_network_env

EXIT_INTERRUPTED = 130


@dataclass(frozen=True)
class ProcessSpec:
    """One child process: ``kind`` is ``"daemon"`` (runs until torn down) or ``"task"`` (must exit 0)."""

    name: str
    argv: tuple[str, ...]
    kind: str = "daemon"
    env: Mapping[str, str] | None = None  # extra environment on top of the manager's
    cwd: str | None = None
    start_delay: float = 0.0  # seconds to wait after starting the previous process
    #: start only once this event is set (e.g. a check running beside the children started before)
    gate: threading.Event | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        """Validate the kind and the command line."""
        if self.kind not in ("daemon", "task"):
            raise ValueError(f"process {self.name!r}: kind must be 'daemon' or 'task', got {self.kind!r}")
        if not self.argv:
            raise ValueError(f"process {self.name!r}: empty command line")


@dataclass
class ChildResult:
    """What became of one child."""

    name: str
    kind: str
    pid: int | None = None
    returncode: int | None = None
    stopped_by_manager: bool = False  # the manager signalled it during teardown
    signal_used: str | None = None  # the strongest signal the manager had to send

    @property
    def failed(self) -> bool:
        """Tell whether this task did not exit 0, or this daemon died before the manager stopped it."""
        if self.kind == "task":
            return self.returncode != 0
        return not self.stopped_by_manager


@dataclass
class RunResult:
    """The outcome of :meth:`ProcessManager.run`."""

    returncode: int
    children: list[ChildResult] = field(default_factory=list)
    reason: str = ""
    interrupted: bool = False

    def child(self, name: str) -> ChildResult:
        """Return the result of the child called ``name``."""
        for c in self.children:
            if c.name == name:
                return c
        raise KeyError(name)


class _Child:
    def __init__(self, spec: ProcessSpec) -> None:
        self.spec = spec
        self.proc: subprocess.Popen[bytes] | None = None
        self.result = ChildResult(spec.name, spec.kind)
        self.reader: threading.Thread | None = None


class ProcessManager:
    """Start, watch and tear down a list of :class:`ProcessSpec` (see the module docstring)."""

    def __init__(self, specs: Sequence[ProcessSpec], *, env: Mapping[str, str] | None = None,
                 out: IO[str] | None = None, log_dir: str | Path | None = None,
                 sigint_timeout: float = 8.0, sigterm_timeout: float = 4.0, task_grace: float = 3.0,
                 poll_interval: float = 0.05, check_network: bool = True, drain_time: float = 0.0,
                 console: bool = True, fresh_logs: bool = False) -> None:
        """Prepare the children; nothing starts before :meth:`run` (or :meth:`start`).

        ``console``: forward the children's lines (and the manager's) to ``out``; ``fresh_logs``:
        a child's log file is truncated when it starts (else appended to).
        """
        names = [s.name for s in specs]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"duplicate process names: {sorted(dup)}")
        self.specs = list(specs)
        self.env = dict(os.environ if env is None else env)
        self.out = out if out is not None else sys.stdout
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.sigint_timeout = sigint_timeout
        self.sigterm_timeout = sigterm_timeout
        self.task_grace = task_grace
        self.poll_interval = poll_interval
        self.check_network = check_network
        self.drain_time = drain_time
        self.console = console
        self.fresh_logs = fresh_logs
        self._lock = threading.Lock()
        self._children = [_Child(s) for s in self.specs]
        self._stop_requested = threading.Event()
        self._stop_signal: int | None = None
        self.on_start: Callable[[str, int], None] | None = None

    # ------------------------------------------------------------------ output
    def say(self, text: str) -> None:
        """Print one manager line, prefixed ``[graph]``."""
        self._emit("graph", text)

    def _emit(self, name: str, line: str) -> None:
        if not self.console:
            return
        with self._lock:
            try:
                self.out.write(f"[{name}] {line}\n")
                self.out.flush()
            except (ValueError, OSError):  # closed output: keep managing regardless
                pass

    def _forward(self, child: _Child) -> None:
        """Forward one child's output line by line, and append it to its log file.

        A log file that cannot be written (a full disk) is said once and then skipped; the output
        is still forwarded and the pipe keeps draining, so the child never blocks on it.
        """
        assert child.proc is not None and child.proc.stdout is not None
        log: IO[bytes] | None = None
        name = child.spec.name
        path = self.log_dir / f"{name}.log" if self.log_dir is not None else None
        if path is not None:
            try:
                log = open(path, "wb" if self.fresh_logs else "ab")  # noqa: SIM115
            except OSError as exc:
                self._emit("graph", f"cannot open {path} ({exc}); {name}'s output goes to the console only")
        try:
            for raw in iter(child.proc.stdout.readline, b""):
                if log is not None:
                    try:
                        log.write(raw)
                        log.flush()
                    except OSError as exc:
                        self._emit("graph", f"cannot write {path} ({exc}); the log "
                                   f"file is incomplete from here, {name}'s output goes to the console only")
                        with contextlib.suppress(OSError):
                            log.close()
                        log = None
                self._emit(name, raw.decode("utf-8", "replace").rstrip("\n"))
        finally:
            if log is not None:
                with contextlib.suppress(OSError):
                    log.close()

    # ------------------------------------------------------------------ control
    def request_stop(self, signum: int = signal.SIGINT) -> None:
        """Ask :meth:`run` to tear everything down (safe from a signal handler)."""
        self._stop_signal = signum
        self._stop_requested.set()

    def pids(self) -> dict[str, int]:
        """Pids of the children started so far."""
        return {c.spec.name: c.proc.pid for c in self._children if c.proc is not None}

    def _start(self, child: _Child) -> None:
        env = dict(self.env)
        if child.spec.env:
            env.update(child.spec.env)
        if self.check_network:
            require_network_env(env)
        env.setdefault("PYTHONUNBUFFERED", "1")
        child.proc = subprocess.Popen(
            list(child.spec.argv), env=env, cwd=child.spec.cwd, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True,
        )
        child.result.pid = child.proc.pid
        child.reader = threading.Thread(target=self._forward, args=(child,), daemon=True,
                                        name=f"procman-{child.spec.name}")
        child.reader.start()
        self.say(f"started {child.spec.name} (pid {child.proc.pid}): {' '.join(child.spec.argv)}")
        if self.on_start is not None:
            self.on_start(child.spec.name, child.proc.pid)

    def _signal(self, child: _Child, sig: int) -> None:
        if child.proc is None or child.proc.poll() is not None:
            return
        try:
            os.killpg(child.proc.pid, sig)
        except ProcessLookupError:
            return
        child.result.stopped_by_manager = True
        child.result.signal_used = signal.Signals(sig).name

    def _wait_all(self, children: Sequence[_Child], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(c.proc is None or c.proc.poll() is not None for c in children):
                return True
            time.sleep(self.poll_interval)
        return all(c.proc is None or c.proc.poll() is not None for c in children)

    def teardown(self) -> None:
        """Stop every running child in reverse start order: SIGINT, then SIGTERM, then SIGKILL."""
        order = [c for c in reversed(self._children) if c.proc is not None]
        for sig, timeout in ((signal.SIGINT, self.sigint_timeout), (signal.SIGTERM, self.sigterm_timeout),
                             (signal.SIGKILL, 5.0)):
            alive = [c for c in order if c.proc is not None and c.proc.poll() is None]
            if not alive:
                break
            if sig != signal.SIGINT:
                self.say(f"{', '.join(c.spec.name for c in alive)} still running: sending "
                         f"{signal.Signals(sig).name}")
            first = self._children[0] if self._children else None
            # SIGINT: every child but the first at once, then the first (the graph starts the recorder
            # first: it still sees the others' last messages); later signals go to all at once.
            for c in alive:
                if sig != signal.SIGINT or c is not first:
                    self._signal(c, sig)
            if sig == signal.SIGINT and first in alive:
                self._wait_all([c for c in alive if c is not first], min(2.0, timeout))
                self._signal(first, sig)
            self._wait_all(alive, timeout)
        for c in order:
            if c.reader is not None:
                c.reader.join(timeout=2.0)
            assert c.proc is not None
            if c.proc.poll() is not None:
                c.result.returncode = c.proc.returncode

    # ------------------------------------------------------------------ without run()
    def log_path(self, name: str) -> Path | None:
        """Return the log file of the child ``name`` (None without ``log_dir``)."""
        return self.log_dir / f"{name}.log" if self.log_dir is not None else None

    def start(self, name: str) -> int:
        """Start the child ``name`` now (the network rule checked first); return its pid.

        Raises OSError when it cannot start, NetworkPolicyError on a bad environment, KeyError for
        an unknown name, RuntimeError when it was started already.
        """
        child = self._child(name)
        if child.proc is not None:
            raise RuntimeError(f"process {name!r} was started already")
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        self._start(child)
        assert child.proc is not None
        return int(child.proc.pid)

    def alive(self, name: str) -> bool:
        """Tell whether the child ``name`` was started and still runs."""
        proc = self._child(name).proc
        return proc is not None and proc.poll() is None

    def stop(self, names: Sequence[str] | None = None) -> dict[str, int | None]:
        """Stop the started children one after another in the order of ``names`` (default all, reversed).

        Each gets SIGINT (``sigint_timeout``), then SIGTERM (``sigterm_timeout``), then SIGKILL; its
        output is read to the end. Returns name -> exit status (None: never started).
        """
        order = [self._child(n) for n in names] if names is not None else list(reversed(self._children))
        codes: dict[str, int | None] = {}
        for child in order:
            for sig, timeout in ((signal.SIGINT, self.sigint_timeout), (signal.SIGTERM, self.sigterm_timeout),
                                 (signal.SIGKILL, 5.0)):
                if child.proc is None or child.proc.poll() is not None:
                    break
                self._signal(child, sig)
                self._wait_all([child], timeout)
            if child.proc is not None:
                child.proc.wait()
                child.result.returncode = child.proc.returncode
            if child.reader is not None:
                child.reader.join(timeout=2.0)
            codes[child.spec.name] = child.result.returncode
        return codes

    def tail(self, name: str, lines: int = 8) -> str:
        """Return the last ``lines`` lines of the child's log file ('' without one)."""
        path = self.log_path(name)
        try:
            text = path.read_text(encoding="utf-8", errors="replace") if path is not None else ""
        except OSError:
            return ""
        return "\n".join(text.strip().splitlines()[-lines:])

    def _child(self, name: str) -> _Child:
        for c in self._children:
            if c.spec.name == name:
                return c
        raise KeyError(name)

    # ------------------------------------------------------------------ main loop
    def run(self, install_signal_handlers: bool = True) -> RunResult:
        """Start every child, watch them, tear down; the manager's exit status in the result."""
        if self.check_network:
            require_network_env(self.env)  # raises NetworkPolicyError before anything starts
        if self.log_dir is not None:
            try:
                self.log_dir.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                self.say(f"cannot create {self.log_dir} ({exc}); no log files, output to the console only")
                self.log_dir = None
        previous: dict[int, Any] = {}
        if install_signal_handlers and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, lambda s, _f: self.request_stop(s))
        reason = ""
        failed = False
        try:
            for child in self._children:
                if self._stop_requested.is_set():
                    break
                if child.spec.start_delay > 0:
                    self._stop_requested.wait(child.spec.start_delay)
                    if self._stop_requested.is_set():
                        break
                early = ""
                while child.spec.gate is not None and not child.spec.gate.is_set():
                    early = self._first_failure()  # the children started so far keep being watched
                    if early or self._stop_requested.wait(self.poll_interval):
                        break
                if early:
                    reason, failed = early, True
                    break
                if self._stop_requested.is_set():
                    break
                try:
                    self._start(child)
                except OSError as exc:
                    reason = f"cannot start {child.spec.name}: {exc}"
                    failed = True
                    break
                early = self._first_failure()
                if early:
                    reason, failed = early, True
                    break
            if not failed and not self._stop_requested.is_set():
                reason, failed = self._watch()
        finally:
            if self._stop_requested.is_set() and not reason:
                name = signal.Signals(self._stop_signal or signal.SIGINT).name
                reason = f"{name} received: stopping the graph"
            if reason:
                self.say(reason)
            self.teardown()
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        results = [c.result for c in self._children]
        interrupted = self._stop_requested.is_set() and not failed
        for r in results:
            if r.pid is None:
                continue
            status = "not started" if r.pid is None else f"exit {r.returncode}"
            how = f" after {r.signal_used}" if r.signal_used else ""
            self.say(f"{r.name}: {status}{how}" + ("  <- FAILED" if r.failed and not interrupted else ""))
        if interrupted:
            code = EXIT_INTERRUPTED
        elif failed or any(r.failed or r.pid is None for r in results):
            code = 1
        else:
            code = 0
        return RunResult(code, results, reason, interrupted)

    def _first_failure(self) -> str:
        for c in self._children:
            if c.proc is None:
                continue
            rc = c.proc.poll()
            if rc is None:
                continue
            c.result.returncode = rc
            if c.spec.kind == "daemon":
                return f"{c.spec.name} exited with status {rc} while the graph was running"
            if rc != 0:
                return f"{c.spec.name} failed with exit status {rc}"
        return ""

    def _tasks_done(self) -> bool:
        tasks = [c for c in self._children if c.spec.kind == "task"]
        return bool(tasks) and all(c.proc is not None and c.proc.poll() is not None for c in tasks)

    def _watch(self) -> tuple[str, bool]:
        """Block until the tasks are done, a child fails, or a stop is requested."""
        while not self._stop_requested.is_set():
            failure = self._first_failure()
            if failure:
                self._grace_for_tasks()
                return failure, True
            if self._tasks_done():
                # let the daemons deliver what the tasks' last messages caused before teardown
                self._stop_requested.wait(self.drain_time)
                return "", False
            time.sleep(self.poll_interval)
        return "", False

    def _grace_for_tasks(self) -> None:
        """Let running tasks notice a failure by themselves (their own watchdog) before teardown."""
        tasks = [c for c in self._children if c.spec.kind == "task" and c.proc is not None
                 and c.proc.poll() is None]
        if tasks:
            self._wait_all(tasks, self.task_grace)
