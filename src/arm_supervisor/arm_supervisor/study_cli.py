"""``ros2 run arm_supervisor study``: the FEM-vs-DBM comparison repeated over K seeded rigs.

Usage::

    study [--seeds K] [--first-seed S] [--rig default|nominal|FILE] [--out DIR] [--samples N]

Per seed s (``S .. S+K-1``): ``identify --plant physics --rig R --rig-seed s`` (the section-5
experiment and fit on that rig, models into ``DIR/seed_<s>/models.yaml``), then ``graph`` with the
same rig and those models three times, feedforward ``none``, ``fem`` and ``dbm``
(``DIR/seed_<s>/<feedforward>/``). Each is a real run of the executables (every node its own
process, under the network rule), its output in ``DIR/seed_<s>/<run>.log``. Afterwards
:mod:`arm_supervisor.study` aggregates the runs' ``report/metrics.json`` into ``DIR/report.md``,
``DIR/study.json`` and the figures.

Exit status: 0 when every seed gave its comparison; 1 when a seed's identification or its
feedforward-none run failed to produce a report (the study is still written from the others, if
any); 2 for bad arguments or an environment that breaks the network rule; 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from arm_description.rosenv import network_env_problem

from . import study
from .graph import GraphError, find_executable

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
DEFAULT_SEEDS = 4
#: a graph run that misses its goal tolerance exits 3 but still records the move and its report
GRAPH_OK = (0, 3)


def argument_parser() -> argparse.ArgumentParser:
    """Build the study's option parser."""
    ap = argparse.ArgumentParser(
        prog="study", description="FEM vs DBM over K seeded simulated rigs: per seed, identify the DBM "
        "on the rig, then make the paper's move with feedforward none, fem and dbm; report means and "
        "95 %% intervals.")
    ap.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, metavar="K",
                    help=f"number of seeds (default {DEFAULT_SEEDS})")
    ap.add_argument("--first-seed", type=int, default=1, metavar="S", help="first seed (default 1)")
    ap.add_argument("--rig", default="default",
                    help="simulated rig: default | nominal | a rig file (default: default)")
    ap.add_argument("--out", metavar="DIR", help="output folder (default runs/study_<UTC timestamp>/)")
    ap.add_argument("--samples", type=int, default=2000, metavar="N",
                    help="identification experiment samples (default 2000)")
    return ap


def parse(argv: Sequence[str]) -> argparse.Namespace:
    """Parse and check the arguments; raises SystemExit(2) with a message on bad ones."""
    ap = argument_parser()
    ns = ap.parse_args(list(argv))
    if not 1 <= ns.seeds <= 100:
        ap.error(f"--seeds {ns.seeds}: must be in 1..100")
    if not 0 <= ns.first_seed <= 1_000_000:
        ap.error(f"--first-seed {ns.first_seed}: must be in 0..1000000")
    if not 200 <= ns.samples <= 100_000:
        ap.error(f"--samples {ns.samples}: must be in 200..100000")
    if ns.rig not in ("default", "nominal") and not Path(ns.rig).is_file():
        ap.error(f"--rig {ns.rig}: neither default, nominal nor an existing rig file")
    return ns


class Runner:
    """Runs one executable to completion, its output into a log file; prints progress."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = env
        self.current: subprocess.Popen[bytes] | None = None

    def run(self, label: str, argv: list[str], log: Path) -> tuple[int, float]:
        log.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.monotonic()
        print(f"[study] {label} ...", flush=True)
        with open(log, "wb") as fh:
            self.current = subprocess.Popen(argv, env=self.env, stdout=fh, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL)
            try:
                code = self.current.wait()
            finally:
                self.current = None
        dt = time.monotonic() - t0
        print(f"[study] {label}: exit {code} in {dt:.1f} s" + ("" if code in GRAPH_OK else f" (see {log})"),
              flush=True)
        return code, dt

    def interrupt(self) -> None:
        if self.current is not None and self.current.poll() is None:
            self.current.send_signal(signal.SIGINT)


def run_seed(runner: Runner, exe: dict[str, str], ns: argparse.Namespace, seed: int, out: Path
             ) -> study.SeedResult:
    """Identify on seed ``seed``'s rig, then the three moves; return what they measured."""
    sdir = out / f"seed_{seed}"
    rig = ["--rig", str(ns.rig), "--rig-seed", str(seed)]
    models = sdir / "models.yaml"
    notes: list[str] = []
    codes: dict[str, int] = {}
    code, _ = runner.run(f"seed {seed}: identify ({ns.samples} samples)",
                         [exe["identify"], "--plant", "physics", *rig, "--seed", str(seed),
                          "--bridge-seed", str(seed), "--samples", str(ns.samples),
                          "--out", str(sdir / "identify"), "--models-out", str(models)],
                         sdir / "identify.log")
    codes["identify"] = code
    metrics: dict[str, dict[str, Any] | None] = {}
    if code != 0 or not models.is_file():
        notes.append(f"identify exited {code}; no models")
        return study.seed_result(seed, {}, codes, notes)
    for ff in study.FEEDFORWARDS:
        code, _ = runner.run(f"seed {seed}: move, feedforward {ff}",
                             [exe["graph"], "--plant", "physics", *rig, "--seed", str(seed),
                              "--feedforward", ff, "--models", str(models), "--out", str(sdir / ff)],
                             sdir / f"{ff}.log")
        codes[ff] = code
        try:
            metrics[ff] = study.read_metrics(sdir / ff / "report" / "metrics.json")
        except study.StudyError as exc:
            metrics[ff] = None
            notes.append(f"{ff}: {exc}")
        if code == 3:
            notes.append(f"{ff}: goal missed (exit 3)")
    return study.seed_result(seed, metrics, codes, notes)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``study``."""
    argv = list(sys.argv[1:] if args is None else args)
    if "--ros-args" in argv:
        argv = argv[:argv.index("--ros-args")]
    try:
        ns = parse(argv)
    except SystemExit as exc:
        return _exit(int(exc.code or 0), args)
    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        print(f"error: study: refusing to start ROS processes: {problem}", file=sys.stderr)
        return _exit(EXIT_USAGE, args)
    try:
        exe = {name: find_executable("arm_supervisor", name, env) for name in ("identify", "graph")}
    except GraphError as exc:
        print(f"error: study: {exc}", file=sys.stderr)
        return _exit(EXIT_USAGE, args)
    stamp = _dt.datetime.now(_dt.UTC).strftime("study_%Y%m%dT%H%M%SZ")
    out = Path(ns.out) if ns.out else Path("runs") / stamp
    if (out / "study.json").exists():
        print(f"error: study: {out / 'study.json'} already exists; choose another --out", file=sys.stderr)
        return _exit(EXIT_USAGE, args)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"error: study: cannot create {out}: {exc.strerror or exc}", file=sys.stderr)
        return _exit(EXIT_USAGE, args)
    runner = Runner(env)
    interrupted = False

    def on_signal(signum: int, _frame: object) -> None:
        nonlocal interrupted
        interrupted = True
        runner.interrupt()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    seeds = list(range(ns.first_seed, ns.first_seed + ns.seeds))
    config = {"rig": ns.rig, "plant": "physics", "seeds": seeds, "samples": ns.samples,
              "started": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    t0 = time.monotonic()
    results: list[study.SeedResult] = []
    try:
        for i, seed in enumerate(seeds):
            if interrupted:
                break
            print(f"[study] seed {seed} ({i + 1}/{len(seeds)}), {time.monotonic() - t0:.0f} s so far",
                  flush=True)
            results.append(run_seed(runner, exe, ns, seed, out))
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    config["wall_time_s"] = round(time.monotonic() - t0, 1)
    usable = [r for r in results if any(v is not None for v in r.input_rmse["measured"]["fem"].values())]
    if not usable:
        print("error: study: no seed produced a comparison; see the logs under " + str(out), file=sys.stderr)
        return _exit(EXIT_INTERRUPTED if interrupted else EXIT_FAILED, args)
    agg = study.aggregate(usable)
    figures = study.plot(agg, out)
    (out / "study.json").write_text(json.dumps(study.study_json(config, results, agg), indent=2,
                                               allow_nan=False) + "\n", encoding="utf-8")
    (out / "report.md").write_text(study.report_markdown(config, usable, agg, figures), encoding="utf-8")
    for m in study.METHODS:
        print(f"[study] {study.conclusion(agg, m)}")
    print(f"[study] report: {out / 'report.md'} ({config['wall_time_s']} s for {len(results)} seeds)")
    if interrupted:
        return _exit(EXIT_INTERRUPTED, args)
    return _exit(EXIT_OK if len(usable) == len(seeds) else EXIT_FAILED, args)


def _exit(code: int, args: Sequence[str] | None) -> int:
    if args is None:
        sys.exit(code)
    return code


if __name__ == "__main__":
    main()
