#!/usr/bin/env python3
"""Run every benchmark (bench/bench_*.py) in one go and write docs/PERFORMANCE.md.

Usage (README): ``make bench`` — or ``make bench ARGS="--only fem dbm"``. Each benchmark prints
its own figures and ratios measured side by side in the same run; this collects their output
with the command, the date and the machine.
"""
from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f", {kb / 2**20:.0f} GiB RAM"
    except (OSError, ValueError, IndexError):
        pass
    return f"{platform.platform()}, {os.cpu_count()} cores ({cpu}){mem}, Python {platform.python_version()}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--only", nargs="*", help="benchmark names (bench_<name>.py)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "PERFORMANCE.md"))
    args = ap.parse_args(argv)
    scripts = sorted((ROOT / "bench").glob("bench_*.py"))
    if args.only:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in args.only]
    sections: dict[str, str] = {}
    out = Path(args.out)
    if args.only and out.exists():  # keep the other benchmarks' sections of the last full run
        text = out.read_text()
        old = re.search(r"on (\d{4}-\d\d-\d\d \d\d:\d\d UTC)", text.split("## bench_", 1)[0])
        for chunk in re.split(r"(?m)^(?=## bench_)", text)[1:]:
            if old and ", run " not in chunk.split("\n", 3)[2]:  # a section of the older format
                chunk = re.sub(r"(exit -?\d+)\)", rf"\1, run {old.group(1)})", chunk, count=1)
            sections[chunk.split("\n", 1)[0].removeprefix("## ").strip()] = chunk.rstrip() + "\n"
    failed = 0
    for script in scripts:
        cmd = [sys.executable, str(script.relative_to(ROOT))]
        print(f"== {script.name}", flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        print(proc.stdout, end="")
        if proc.returncode != 0:
            failed += 1
            print(proc.stderr[-4000:], file=sys.stderr)
        when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        sections[script.stem] = (
            f"## {script.stem}\n\nCommand: `.venv/bin/python {script.relative_to(ROOT)}` "
            f"({dt:.0f} s, exit {proc.returncode}, run {when})\n\n```\n{proc.stdout.strip()}\n```\n"
        )
    header = (
        "# Performance\n\n"
        "Written by `make bench` (bench/run_all.py; `make bench ARGS=\"--only dbm\"` reruns one"
        " section and keeps the others).\n\n"
        f"Machine: {machine()}.\n\n"
        "Every figure below was printed by the command named above it, in the run whose time it"
        " gives.\n\n"
    )
    out.write_text(header + "\n".join(sections[k] for k in sorted(sections)))
    print(f"wrote {args.out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
