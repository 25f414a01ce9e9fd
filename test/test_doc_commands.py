"""Every command block of README.md, CONTRIBUTING.md and docs/*.md works as written.

The convention (CONTRIBUTING.md, "Commands in the docs"): the line right before a fenced shell
block (`````bash``) is an HTML comment that says what the block is::

    <!-- doc-command: quick -->                      run by the default test run (short commands)
    <!-- doc-command: slow -->                       run by `make test ARGS="-m slow"` (graph runs,
                                                     the study, benchmarks, make models)
    <!-- doc-command: synopsis -->                   a usage synopsis (BAG, [--out DIR], ...): for
                                                     each command, `COMMAND --help` must exit 0 and
                                                     name every --option the synopsis shows (quick)
    <!-- doc-command: skip (REASON) -->              not run here, REASON says why (hardware, a
                                                     full ROS install, needs a running graph)

Options follow after ``;``, e.g. ``<!-- doc-command: slow; omit "make test" (the suite itself) -->``:

* ``omit "TEXT" (REASON)``: the block's commands containing TEXT are not run;
* ``file NAME=REPO_PATH``: a copy of the repository file REPO_PATH is put at NAME first (a file the
  doc asks the reader to provide, e.g. a rig spec of their own);
* ``copy PATH ...``: these repository paths are copied into the sandbox instead of linked (the
  command writes into them, e.g. ``make models`` into bags/ and src/);
* ``timeout S``: the block's time limit (default 60 s quick, 1800 s slow).

A block runs as one bash script, each logical command (``\\``-continued lines joined) in turn, from
a sandbox directory that links every top-level entry of the repository except ``runs/`` (so the
``runs/...`` a command writes stays in the test's tmp_path); ``/tmp/`` in a command becomes the
sandbox's own ``tmp/``. Every command must exit 0 unless its trailing comment says ``exit N``;
for ``make`` (make exits 2 whenever its recipe fails), ``exit N`` means make exits 2 after
``Error N``. The environment is the conftest's ``ros_env`` (network rule, the workspace sourced).

Every fenced block that is shell (```` ```bash ````/``sh``/``console``, or unlabelled with a line
that starts like a command: ``make``, ``ros2``, ``source``, ``tools/``...) must be marked.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").glob("*.md"))]
CLASSES = ("quick", "slow", "synopsis", "skip")
SHELL_INFO = ("bash", "sh", "shell", "console")
REPORT_LINE = re.compile(r"^\[graph\] report: \S+report\.md$", re.M)
MARKER = re.compile(r"^\s*<!--\s*doc-command:\s*(.*?)\s*-->\s*$")
FENCE = re.compile(r"^(\s*)(```+|~~~+)\s*([^\s`]*)")
#: first words of a line that make an unlabelled block a shell block
COMMAND_WORDS = ("make", "ros2", "source", "export", "colcon", "cd", "python", "python3", "sudo",
                 "pip", "bash", "unshare", "git")
COMMAND_PREFIXES = ("tools/", "bags/", "bench/", ".venv/", "./")


@dataclass
class Block:
    """One fenced block of a doc page."""

    doc: Path
    line: int  # 1-based line of the opening fence
    info: str
    text: str
    marker: str | None  # the marker comment's content, if any

    @property
    def where(self) -> str:
        return f"{self.doc.relative_to(ROOT)}:{self.line}"


@dataclass
class Spec:
    """A parsed marker."""

    cls: str
    reason: str = ""
    omit: list[tuple[str, str]] = field(default_factory=list)
    files: dict[str, str] = field(default_factory=dict)
    copy: list[str] = field(default_factory=list)
    timeout: float | None = None


class MarkerError(ValueError):
    """A malformed doc-command marker."""


def blocks(doc: Path) -> list[Block]:
    """Return every fenced block of ``doc`` with the marker on the line before it (if any)."""
    lines = doc.read_text(encoding="utf-8").split("\n")
    out = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence = m.group(2)
        j = i + 1
        while j < len(lines) and not lines[j].strip().startswith(fence):
            j += 1
        prev = MARKER.match(lines[i - 1]) if i > 0 else None
        out.append(Block(doc, i + 1, m.group(3).strip().lower(), "\n".join(lines[i + 1:j]),
                         prev.group(1) if prev else None))
        i = j + 1
    return out


def all_blocks() -> list[Block]:
    return [b for doc in DOCS for b in blocks(doc)]


def is_shell(block: Block) -> bool:
    """A shell block: labelled as one, or unlabelled with a line that starts like a command."""
    if block.info in SHELL_INFO:
        return True
    if block.info:
        return False
    for line in block.text.splitlines():
        words = line.split()
        if words and (words[0] in COMMAND_WORDS
                      or (words[0].startswith(COMMAND_PREFIXES) and not words[0].endswith("/"))):
            return True  # (a layout line such as "bench/   benchmarks" names a folder, not a command)
    return False


def parse_marker(text: str) -> Spec:
    """Parse a marker's content (``quick``, ``slow; omit "x" (why)``, ``skip (why)``, ...)."""
    parts, depth, quote, cur = [], 0, False, ""
    for ch in text:  # split at the ";" outside parentheses and quotes
        if ch == '"':
            quote = not quote
        elif not quote and ch in "()":
            depth += 1 if ch == "(" else -1
        if ch == ";" and depth == 0 and not quote:
            parts.append(cur.strip())
            cur = ""
        else:
            cur += ch
    parts.append(cur.strip())
    head = parts[0]
    m = re.fullmatch(r"(\w+)\s*(?:\((.+)\))?", head)
    if not m or m.group(1) not in CLASSES:
        raise MarkerError(f"expected one of {', '.join(CLASSES)} first, got {head!r}")
    spec = Spec(m.group(1), (m.group(2) or "").strip())
    if spec.cls == "skip" and not spec.reason:
        raise MarkerError("skip needs a reason: skip (REASON)")
    for opt in parts[1:]:
        if mo := re.fullmatch(r'omit\s+"([^"]+)"\s*\((.+)\)', opt):
            spec.omit.append((mo.group(1), mo.group(2)))
        elif mo := re.fullmatch(r"file\s+([^=\s]+)=(\S+)", opt):
            spec.files[mo.group(1)] = mo.group(2)
        elif mo := re.fullmatch(r"copy\s+(.+)", opt):
            spec.copy += mo.group(1).split()
        elif mo := re.fullmatch(r"timeout\s+(\d+(?:\.\d+)?)", opt):
            spec.timeout = float(mo.group(1))
        else:
            raise MarkerError(f"unknown option {opt!r} (omit \"TEXT\" (REASON), file NAME=PATH, "
                              "copy PATH..., timeout S)")
    return spec


def split_comment(line: str) -> tuple[str, str]:
    """Split a shell line into (command, trailing comment), honouring quotes."""
    quote = ""
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ""
            elif ch == "\\" and quote == '"':
                continue
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip(), line[i + 1:].strip()
    return line.rstrip(), ""


def commands(text: str) -> list[tuple[str, str]]:
    """Logical commands of a block: (command, trailing comment); blank and comment lines dropped."""
    out: list[tuple[str, str]] = []
    pending = ""
    for raw in text.splitlines():
        cmd, comment = split_comment(raw)
        if pending:
            cmd = pending + " " + cmd.strip()
        if cmd.endswith("\\"):
            pending = cmd[:-1].rstrip()
            continue
        pending = ""
        if cmd.strip():
            out.append((cmd.strip(), comment))
    if pending:
        out.append((pending.strip(), ""))
    return out


def expected_exit(comment: str) -> int:
    """The exit status a command's comment states (``# exit 3``, ``# graph exit 3, ...``), else 0."""
    m = re.search(r"\bexit (\d+)\b", comment)
    return int(m.group(1)) if m else 0


def is_make(cmd: str) -> bool:
    words = cmd.split()
    if words and words[0] == "tools/in_netns.sh":
        words = words[1:]
    return bool(words) and words[0] == "make"


def marked(cls: str) -> list[Any]:
    """pytest params of the blocks marked ``cls`` (slow ones carry the slow marker)."""
    found = []
    for b in all_blocks():
        if b.marker is None:
            continue
        try:
            spec = parse_marker(b.marker)
        except MarkerError:
            continue  # reported by test_every_marker_is_well_formed
        if spec.cls == cls:
            found.append(pytest.param(b, spec, id=b.where,
                                      marks=[pytest.mark.slow] if cls == "slow" else []))
    return found


# ----------------------------------------------------------------------------- the convention


def test_every_shell_block_is_marked() -> None:
    unmarked = [b.where + ": " + b.text.splitlines()[0][:70] for b in all_blocks()
                if is_shell(b) and b.marker is None]
    assert not unmarked, ("shell blocks without a <!-- doc-command: quick|slow|synopsis|skip (why) --> line "
                          "before them:\n" + "\n".join(unmarked))


def test_every_marker_is_well_formed_and_precedes_a_bash_block() -> None:
    problems = []
    for doc in DOCS:
        lines = doc.read_text(encoding="utf-8").split("\n")
        for i, line in enumerate(lines):
            m = MARKER.match(line)
            if not m:
                continue
            where = f"{doc.relative_to(ROOT)}:{i + 1}"
            try:
                spec = parse_marker(m.group(1))
            except MarkerError as exc:
                problems.append(f"{where}: {exc}")
                continue
            nxt = FENCE.match(lines[i + 1]) if i + 1 < len(lines) else None
            if nxt is None or nxt.group(3).lower() not in ("bash", "sh"):
                problems.append(f"{where}: the marker must be followed by a ```bash fence")
            for path in [*spec.files.values(), *spec.copy]:
                if not (ROOT / path).exists():
                    problems.append(f"{where}: {path}: no such file in the repository")
    assert not problems, "\n".join(problems)


def test_the_parser_reads_the_convention() -> None:
    """The parsing the other tests rely on, on known input."""
    spec = parse_marker('slow; omit "make test" (the suite itself); file r.yaml=a/b.yaml; copy bags src; '
                        'timeout 90')
    assert (spec.cls, spec.omit, spec.files, spec.copy, spec.timeout) == (
        "slow", [("make test", "the suite itself")], {"r.yaml": "a/b.yaml"}, ["bags", "src"], 90.0)
    assert parse_marker("skip (hardware only)").reason == "hardware only"
    assert parse_marker("skip (a node; runs until Ctrl-C)").reason == "a node; runs until Ctrl-C"
    for bad in ("skip", "fast", "quick; omit make"):
        with pytest.raises(MarkerError):
            parse_marker(bad)
    text = ('make run ARGS="--a #b"   # exit 3, report written\n# a comment\n\n'
            "ros2 run x y --p 1 \\\n    --q 2 # the end\n")
    assert commands(text) == [('make run ARGS="--a #b"', "exit 3, report written"),
                              ("ros2 run x y --p 1 --q 2", "the end")]
    assert expected_exit("graph exit 3 (goal missed)") == 3 and expected_exit("default row") == 0
    assert is_make("tools/in_netns.sh make run") and not is_make("ros2 run a b")
    out = blocks(ROOT / "CONTRIBUTING.md")
    assert out and all(b.line > 0 and b.doc.name == "CONTRIBUTING.md" for b in out)
    assert is_shell(Block(ROOT, 1, "", "[graph] bag: x\nmake run", None))
    assert not is_shell(Block(ROOT, 1, "", "[graph] bag: runs/x/bag\n## 1. figures", None))
    assert not is_shell(Block(ROOT, 1, "yaml", "source: x", None))
    assert synopsis_commands("a B [--c D]\n    [--e]\nf --g \\\n  --h") == ["a B [--c D] [--e]", "f --g --h"]
    assert synopsis_command("ros2 run p exe BAG [--out DIR] [-t|--topic-name] --ros-args -p x:=1") == (
        "ros2 run p exe", ["--out", "--topic-name"])
    assert not is_shell(Block(ROOT, 1, "", "src/x   code\nbench/   benchmarks", None))
    assert is_shell(Block(ROOT, 1, "", "bench/run_all.py", None))


# ----------------------------------------------------------------------------- running the blocks


def sandbox(tmp_path: Path, spec: Spec) -> Path:
    """A directory that looks like the repository root; what the commands write stays in it."""
    box = tmp_path / "repo"
    box.mkdir()
    (box / "tmp").mkdir()
    for entry in ROOT.iterdir():
        if entry.name in ("runs", ".git") or entry.name in spec.copy:
            continue
        (box / entry.name).symlink_to(entry)
    for rel in spec.copy:
        src = ROOT / rel
        if src.is_dir():
            shutil.copytree(src, box / rel, symlinks=True)
        else:
            shutil.copy2(src, box / rel)
    for name, rel in spec.files.items():
        dest = box / name
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dest)
    return box


@dataclass
class Result:
    """One command of a block, run."""

    cmd: str
    comment: str
    want: int
    got: int
    out: str


def run_block(block: Block, spec: Spec, tmp_path: Path, ros_process: Callable[..., Any],
              timeout: float) -> tuple[list[Result], str]:
    """Run ``block``; return a :class:`Result` per command and the whole output."""
    box = sandbox(tmp_path, spec)
    todo = []
    for cmd, comment in commands(block.text):
        if any(text in cmd for text, _ in spec.omit):
            continue
        todo.append((cmd.replace("/tmp/", f"{box}/tmp/"), comment))
    assert todo, f"{block.where}: nothing to run"
    script = [f"cd {shlex.quote(str(box))}"]
    for i, (cmd, _) in enumerate(todo):
        script += [f"echo '::doc-command {i}:: {cmd.replace(chr(39), '')[:200]}'", cmd,
                   f"echo \"::doc-command-rc {i} $?::\""]
    path = tmp_path / "block.sh"
    path.write_text("\n".join(script) + "\n", encoding="utf-8")
    # a make of its own, as in the reader's shell (make test exports its ARGS to the recipes)
    env = {"MAKEFLAGS": "", "MAKELEVEL": "", "ARGS": ""}
    proc = ros_process(["bash", str(path)], env=env, cwd=box)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        out, _ = proc.communicate()
        pytest.fail(f"{block.where}: still running after {timeout:g} s\n{out[-4000:]}", pytrace=False)
    results = []
    for i, (cmd, comment) in enumerate(todo):
        part = out.split(f"::doc-command {i}::", 1)[-1].split(f"::doc-command-rc {i} ", 1)[0]
        m = re.search(rf"^::doc-command-rc {i} (-?\d+)::$", out, re.M)
        results.append(Result(cmd, comment, expected_exit(comment), int(m.group(1)) if m else -999, part))
    return results, out


def check_results(block: Block, results: list[Result], out: str) -> None:
    """Every command exited as the doc says (0 unless stated); a "report written" was written."""
    bad = []
    for r in results:
        if is_make(r.cmd) and r.want != 0:
            ok = r.got == 2 and re.search(rf"\*\*\* \[.*\] Error {r.want}$", r.out, re.M) is not None
        else:
            ok = r.got == r.want
        if not ok:
            bad.append(f"  {r.cmd}\n    exit {r.got}, the doc says {r.want}"
                       + (" (make: 2 after 'Error N')" if is_make(r.cmd) and r.want else ""))
        elif "report written" in r.comment and not REPORT_LINE.search(r.out):
            bad.append(f"  {r.cmd}\n    the doc says the report is written; graph printed no report: line")
    assert not bad, f"{block.where}: documented commands failed:\n" + "\n".join(bad) + "\n" + out[-6000:]


@pytest.mark.ros
@pytest.mark.parametrize(("block", "spec"), marked("quick"))
def test_quick_doc_block_works(block: Block, spec: Spec, tmp_path: Path,
                               ros_process: Callable[..., Any]) -> None:
    results, out = run_block(block, spec, tmp_path, ros_process, spec.timeout or 60.0)
    check_results(block, results, out)


@pytest.mark.ros
@pytest.mark.parametrize(("block", "spec"), marked("slow"))
def test_slow_doc_block_works(block: Block, spec: Spec, tmp_path: Path,
                              ros_process: Callable[..., Any]) -> None:
    results, out = run_block(block, spec, tmp_path, ros_process, spec.timeout or 1800.0)
    check_results(block, results, out)


def synopsis_commands(text: str) -> list[str]:
    """The commands of a synopsis block: an indented line (or one after a ``\\``) continues the last."""
    out: list[str] = []
    for line in text.splitlines():
        if not line.strip():
            continue
        if out and (line[:1].isspace() or out[-1].endswith("\\")):
            out[-1] = out[-1].rstrip("\\").rstrip() + " " + line.strip()
        else:
            out.append(line.strip())
    return out


def synopsis_command(cmd: str) -> tuple[str, list[str]]:
    """(the command up to its first argument placeholder or option, the --options it shows)."""
    words = shlex.split(cmd.replace("[", " [ ").replace("]", " ] ").replace("|", " | "))
    head = []
    for w in words:
        if w.startswith(("-", "[")) or w.isupper() or re.fullmatch(r"[A-Z][A-Z0-9_.]*", w.split("=")[0]):
            break
        head.append(w)
    tail = cmd.split("--ros-args")[0]
    opts = sorted(set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", tail)) - {"--ros-args", "--help"})
    return " ".join(head), opts


@pytest.mark.ros
@pytest.mark.parametrize(("block", "spec"), marked("synopsis"))
def test_synopsis_options_exist(block: Block, spec: Spec, tmp_path: Path,
                                ros_process: Callable[..., Any]) -> None:
    """Each synopsis command answers ``--help`` (exit 0) and knows every option the doc shows."""
    problems = []
    for cmd in synopsis_commands(block.text):
        if any(text in cmd for text, _ in spec.omit):
            continue
        head, opts = synopsis_command(cmd)
        proc = ros_process([*shlex.split(head), "--help"], cwd=tmp_path)
        try:
            out, _ = proc.communicate(timeout=spec.timeout or 15.0)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            out, _ = proc.communicate()
        if proc.returncode != 0:
            problems.append(f"  {head} --help: exit {proc.returncode}\n{out[-1500:]}")
            continue
        missing = [o for o in opts if o not in out]
        if missing:
            problems.append(f"  {head} --help does not know {', '.join(missing)}")
    assert not problems, f"{block.where}:\n" + "\n".join(problems)


@pytest.mark.ros
def test_the_runner_reports_a_failing_command(tmp_path: Path, ros_process: Callable[..., Any]) -> None:
    """The runner sees each command's own status, the stated exit codes, and what a command writes."""
    text = ("true\nbash -c 'exit 3'   # exit 3\nfalse\nmkdir -p runs/x && echo hi > /tmp/f\n"
            "make -f /dev/null nothing   # exit 5\n")
    block = Block(ROOT / "README.md", 1, "bash", text, "quick")
    results, out = run_block(block, Spec("quick"), tmp_path, ros_process, 30.0)
    assert [(r.want, r.got) for r in results] == [(0, 0), (3, 3), (0, 1), (0, 0), (5, 2)], out
    assert (tmp_path / "repo" / "runs" / "x").is_dir() and (tmp_path / "repo" / "tmp" / "f").is_file()
    assert not (ROOT / "runs" / "x").exists()
    with pytest.raises(AssertionError, match=r"(?s)false\s+exit 1, the doc says 0.*nothing\s+exit 2"):
        check_results(block, results, out)
