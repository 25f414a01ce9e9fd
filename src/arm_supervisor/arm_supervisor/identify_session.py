"""What ``identify`` does around the experiment, without ROS: its child processes, the fit, the record.

Steps 1, 4 and 5 of :mod:`arm_supervisor.identify_node`: :class:`IdentifySession` starts the
recorder and the simulated bridge (:func:`process_specs`, one
:class:`arm_supervisor.procman.ProcessManager`, output in ``OUT/logs/<name>.log``), stops them
after the run (the recorder first: the bridge is inactive by then, nothing new is applied),
checks that the bag was finalised, runs the fit (:func:`arm_supervisor.identify_fit.fit_experiment`)
and writes ``OUT/identify.json``.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict
from typing import Any

from arm_description.interfaces import clock_topic
from arm_description.params import ArmParams

from .bridge_client import EXIT_FAILED, EXIT_OK, RunFailure
from .experiment import ExperimentConfig
from .graph import GraphError, find_executable
from .identify_config import IdentifyConfig
from .identify_fit import FitSettings, fit_experiment
from .identify_run import IdentifyRun, say
from .namespaces import child_ros_args
from .procman import ProcessManager, ProcessSpec


def executable(pkg: str, exe: str, env: dict[str, str] | None = None) -> str:
    """``<prefix>/lib/<pkg>/<exe>`` on AMENT_PREFIX_PATH (graph's lookup); RunFailure if missing."""
    try:
        return find_executable(pkg, exe, env)
    except GraphError as exc:
        raise RunFailure(str(exc)) from None


def process_specs(cfg: IdentifyConfig, env: dict[str, str] | None = None,
                  namespace: str = "/") -> list[ProcessSpec]:
    """Return the children of one run in start order: the recorder (unless ``--no-record``), the bridge.

    The bridge only with ``--plant`` (sim backend, lockstep, direct input, the rig if given; then both
    children run on its ``/clock``, ``use_sim_time``, like identify itself). Both run
    in ``namespace``, identify's own (``--ros-args -r __ns:=/arm1``), with ``/clock`` remapped to
    ``/arm1/clock`` exactly as ``graph --namespace`` does it
    (:func:`arm_supervisor.namespaces.child_ros_args`): the bag then holds ``/arm1/...`` names.
    """
    ns = child_ros_args(namespace)
    # the started bridge runs in lockstep: both children on its /clock, as in graph (docs/RECORDING.md)
    sim_time = ["-p", "use_sim_time:=true"] if cfg.plant is not None else []
    specs = []
    if cfg.record:
        specs.append(ProcessSpec("recorder", (executable("arm_supervisor", "recorder", env), "--ros-args",
                                              "-r", "__node:=recorder", *ns, *sim_time,
                                              "-p", f"output:={cfg.out / 'bag'}")))
    if cfg.plant is not None:
        rig = ["-p", f"rig:={cfg.rig}", "-p", f"rig_seed:={cfg.rig_seed}"] if cfg.rig else []
        specs.append(ProcessSpec("daq_bridge", (
            executable("arm_daq_bridge", "daq_bridge", env), "--ros-args", "-r", "__node:=daq_bridge", *ns,
            "-p", "backend:=sim", "-p", f"plant:={cfg.plant}", "-p", "timing:=lockstep",
            "-p", f"seed:={cfg.bridge_seed}", "-p", "control:=direct", *sim_time, *rig)))
    return specs


def jsonable_config(exp: ExperimentConfig) -> dict[str, Any]:
    """Return the experiment's configuration as JSON values."""
    return asdict(exp)


class IdentifySession:
    """One identify run's children, record and fit (see the module docstring)."""

    def __init__(self, cfg: IdentifyConfig, arm: ArmParams) -> None:
        """Nothing starts yet."""
        self.cfg = cfg
        self.arm = arm
        self.info: dict[str, Any] = {"format": "armlab-identify/1", "plant": cfg.plant or "external bridge",
                                     "experiment": jsonable_config(cfg.experiment)}
        self.started = False  # the output folder exists: finish() writes identify.json
        self.pm: ProcessManager | None = None
        self.runner: IdentifyRun | None = None
        self.ran = False  # the run ended by itself (done or failed), not by an interrupt
        self.t_start = time.monotonic()

    def start_children(self, namespace: str = "/") -> None:
        """Create OUT, start the recorder and the bridge one by one; RunFailure if one cannot start.

        ``namespace`` is identify's own (its node's): the children run in it (:func:`process_specs`).
        """
        cfg = self.cfg
        cfg.out.mkdir(parents=True, exist_ok=True)
        self.started = True
        self.t_start = time.monotonic()
        self.info["namespace"] = namespace
        if namespace != "/":
            say(f"namespace {namespace}: the recorder and the bridge run in it "
                f"(clock {clock_topic(namespace)})")
        try:
            specs = process_specs(cfg, namespace=namespace)
            self.pm = ProcessManager(specs, log_dir=cfg.out / "logs", console=False, fresh_logs=True,
                                     sigint_timeout=10.0, sigterm_timeout=3.0, check_network=True)
            for spec in specs:
                self.pm.start(spec.name)
                if spec.name == "recorder":
                    say(f"recording to {cfg.out / 'bag'}")
                else:
                    if cfg.rig:
                        (cfg.out / "rig.yaml").write_text(cfg.rig_yaml, encoding="utf-8")
                        say(f"rig {cfg.rig} seed {cfg.rig_seed} ({cfg.out / 'rig.yaml'})")
                    say(f"started daq_bridge (sim, plant {cfg.plant}, lockstep, seed {cfg.bridge_seed})")
        except (RunFailure, OSError) as exc:
            self.info["failure"] = str(exc)
            raise RunFailure(str(exc)) from None

    def run(self, runner: IdentifyRun) -> int:
        """Run the experiment (the node's spin): 0, or 1 after saying the RunFailure."""
        self.runner = runner
        try:
            try:
                runner.run()
            finally:
                self.record(runner)
        except RunFailure as exc:
            print(f"error: identify: {exc}", file=sys.stderr, flush=True)
            self.info["failure"] = str(exc)
            self.ran = True
            return EXIT_FAILED
        self.ran = True
        say(f"{runner.exp.k} samples in {self.info['wall_time_s']} s")
        for name, s in runner.exp.summary().items():
            assert isinstance(s, dict)
            say(f"  {name:<9} θ {s['theta_min_deg']:7.1f} .. {s['theta_max_deg']:6.1f} deg (band "
                f"{s['band_deg'][0]:.0f} .. {s['band_deg'][1]:.0f}), u {s['u_min']:6.1f} .. "
                f"{s['u_max']:5.1f}, "
                f"guard {100 * s['guard_fraction']:.1f} %")
        return EXIT_OK

    def record(self, runner: IdentifyRun) -> None:
        """Put what the experiment did into identify.json's record."""
        self.info["summary"] = runner.exp.summary()
        self.info["samples_done"] = runner.exp.k
        self.info["first_stamp_ns"] = runner.first_stamp
        self.info["last_stamp_ns"] = runner.final_stamp
        self.info["wall_time_s"] = round(time.monotonic() - self.t_start, 2)

    def interrupted(self) -> None:
        """Handle an interrupt before the run ended: say, record, deactivate the bridge (best effort)."""
        print("identify: interrupted", file=sys.stderr, flush=True)
        self.info["failure"] = "interrupted"
        if self.runner is not None:
            try:
                self.runner.deactivate_bridge()
            except Exception as exc:  # the context may be gone already
                print(f"identify: could not deactivate the bridge ({exc})", file=sys.stderr, flush=True)

    def stop_children(self, code: int) -> int:
        """Stop the recorder first, then the other children in reverse start order; the new status."""
        if self.pm is None:
            return code
        names = [s.name for s in self.pm.specs]
        order = ([n for n in names if n == "recorder"]
                 + [n for n in reversed(names) if n != "recorder"])
        for name in order:
            rc = self.pm.stop([name])[name]
            if name == "recorder" and rc is not None and rc != 0 and code == EXIT_OK:
                print(f"error: identify: the recorder exited with {rc}:\n{self.pm.tail(name)}",
                      file=sys.stderr)
                code = EXIT_FAILED
        return code

    def finish(self, code: int) -> int:
        """After the ROS part: children stopped, bag checked, fit, identify.json; the exit status."""
        cfg = self.cfg
        code = self.stop_children(code)
        bag = cfg.out / "bag"
        if cfg.record:
            self.info["bag"] = str(bag)
            if (bag / "metadata.yaml").is_file():
                say(f"bag: {bag}")
            elif code == EXIT_OK:
                print(f"error: identify: the recorder did not finalise {bag}", file=sys.stderr)
                code = EXIT_FAILED
        runner = self.runner
        if code == EXIT_OK and cfg.fit and runner is not None and runner.first_stamp is not None:
            code = self.fit(runner)
        (cfg.out / "identify.json").write_text(json.dumps(self.info, indent=2, default=str) + "\n",
                                               encoding="utf-8")
        say("done" if code == EXIT_OK else f"FAILED (exit {code})")
        return code

    def fit(self, runner: IdentifyRun) -> int:
        """Load the experiment's samples from the bag and identify the models; the exit status."""
        cfg = self.cfg
        assert runner.first_stamp is not None and runner.final_stamp is not None
        try:
            from .runio import load_identification

            u, y = load_identification(cfg.out / "bag", runner.first_stamp, runner.final_stamp)
            if u.shape[0] != runner.exp.k:
                log = cfg.out / "logs" / "recorder.log"
                raise ValueError(f"the recording holds {u.shape[0]} of the experiment's {runner.exp.k} "
                                 f"samples (the recorder missed some; see {log})")
            settings = FitSettings(out=cfg.out, models_out=cfg.models_out, sample_time=self.arm.sample_time,
                                   sdp=cfg.sdp, coordinates=cfg.coordinates,
                                   gravity_joints=cfg.gravity_joints, arm_file=cfg.arm_file)
            fit_experiment(u, y, settings, runner.exp.fit_start() if cfg.fit_from_band else 0,
                           runner.exp.trimmed_offset, self.info, say)
        except (ValueError, OSError) as exc:
            print(f"error: identify: {exc}", file=sys.stderr)
            return EXIT_FAILED
        return EXIT_OK
