"""The docs cannot rot: every command README.md and docs/ show must run as shown.

A command is a line of a fenced code block (or an inline code span) that starts with ``./dev ``,
``python -m ``, ``./dev python -m `` or ``ros2 run `` (one of the project's nodes); a trailing ``\\`` joins the next line. Each is checked
without running the job it starts:

* ``python -m MODULE [SUB] ARGS``: ``python -m MODULE [SUB] --help`` exits 0, and every ``--flag``
  the command shows is an option of that parser (listed in its help);
* ``./dev train ARGS`` is ``python -m gait_trainer.launch ARGS``; ``./dev test ARGS`` is pytest:
  its ``--flags`` are pytest's, the markers of ``-m`` are declared in pytest.ini and the test
  paths exist;
* ``./dev python SCRIPT.py ARGS``: the script exists, and its ``--help`` as above;
* a ROS node (``--ros-args -p NAME:=VALUE``), whose ``--help`` would start the node: every
  parameter named is one the node declares (a field of the option groups it declares).

The ``--help`` calls run once per parser, in parallel. Also: the user documents state the
present (no development diary), and every relative link in them points at a file.
"""
from __future__ import annotations

import configparser
import os
import re
import shlex
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from gait_trainer.bags.cli import VERBS as BAG_VERBS

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
#: module docstrings that point at the docs instead of repeating them
DOCSTRINGS = [ROOT / "src/climber_sim/climber_sim/lockstep.py",
              ROOT / "src/leg_agent/leg_agent/agent.py"]
PREFIXES = ("./dev ", "python -m ", "ros2 run ")
#: ``ros2 run PACKAGE EXECUTABLE``: the module behind each node's console script
ROS2_RUN = {("climber_sim", "sim_node"): "climber_sim.sim_node",
            ("leg_agent", "leg_node"): "leg_agent.leg_node",
            ("gait_trainer", "trainer_node"): "gait_trainer.graph.trainer_node"}
#: modules whose first argument picks a sub-parser
SUBCOMMANDS = {"gait_trainer.bag": set(BAG_VERBS)}  # the CLI's own table of verbs
#: ROS nodes: the option groups whose fields are the node's parameters
NODES = {"climber_sim.sim_node": ["climber_sim.sim_node:SimNodeConfig"],
         "leg_agent.leg_node": ["leg_agent.leg_node:LegNodeConfig"],
         "gait_trainer.graph.trainer_node": ["gait_trainer.config:TrainConfig",
                                             "gait_trainer.graph.trainer_node:TrainerNodeConfig"]}
FLAG = re.compile(r"(?<![\w-])--[A-Za-z][\w-]*")


@dataclass
class Command:
    """One command shown in a document: where, the text, and how to check it."""

    where: str
    text: str
    module: str = ""
    help_args: tuple[str, ...] = ()
    args: list[str] = field(default_factory=list)
    kind: str = "module"  # module, pytest, node, dev

    @property
    def parser(self) -> tuple[str, tuple[str, ...]]:
        return self.module, self.help_args


def _joined_lines(text: str) -> list[tuple[int, str]]:
    """Lines of the fenced code blocks, continuations (trailing backslash) joined."""
    out, fenced, start, buf = [], False, 0, ""
    for n, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if not fenced:
            continue
        if not buf:
            start = n
        if line.rstrip().endswith("\\"):
            buf += line.rstrip()[:-1] + " "
            continue
        out.append((start, (buf + line).strip()))
        buf = ""
    return out


def _inline_spans(text: str) -> list[tuple[int, str]]:
    """Inline code spans outside fenced blocks that start like a command."""
    out, fenced = [], False
    for n, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if not fenced:
            out += [(n, s) for s in re.findall(r"`([^`]+)`", line) if s.startswith(PREFIXES)]
    return out


def _classify(where: str, text: str) -> Command | None:
    """The Command for one shown line, or None if it is not a command (a prompt, prose)."""
    try:
        tokens = shlex.split(text, comments=True)
    except ValueError as exc:
        pytest.fail(f"{where}: cannot split {text!r}: {exc}")
    tokens = [t for t in tokens if t != "..."]  # "and so on" in prose
    if tokens[:2] == ["ros2", "run"]:
        exe = tuple(tokens[2:4])
        assert exe in ROS2_RUN, f"{where}: no node {' '.join(exe)}: {text}"
        tokens = ["python", "-m", ROS2_RUN[exe], *tokens[4:]]
    if tokens[:1] == ["./dev"]:
        verb, rest = (tokens[1], tokens[2:]) if len(tokens) > 1 else ("", [])
        if verb == "train":
            tokens = ["python", "-m", "gait_trainer.launch", *rest]
        elif verb == "test":
            return Command(where, text, "pytest", (), rest, "pytest")
        elif verb == "python":
            tokens = ["python", *rest]
        else:
            return Command(where, text, verb, (), rest, "dev")
    if tokens[:1] == ["python"] and len(tokens) > 1 and tokens[1].endswith(".py"):
        assert (ROOT / tokens[1]).is_file(), f"{where}: no such script {tokens[1]}: {text}"
        return Command(where, text, tokens[1], (), tokens[2:], "script")
    if tokens[:2] != ["python", "-m"] or len(tokens) < 3:
        return None
    module, args = tokens[2], tokens[3:]
    if module in NODES:
        return Command(where, text, module, (), args, "node")
    help_args: tuple[str, ...] = ()
    if module in SUBCOMMANDS:
        sub = args[0] if args else ""
        assert sub in SUBCOMMANDS[module], f"{where}: {module} has no subcommand {sub!r}: {text}"
        help_args, args = (sub,), args[1:]
    return Command(where, text, module, help_args, args)


def shown_commands() -> list[Command]:
    cmds = []
    for doc in DOCS:
        text = doc.read_text()
        rel = doc.relative_to(ROOT)
        for n, line in _joined_lines(text) + _inline_spans(text):
            if line.startswith(PREFIXES):
                cmd = _classify(f"{rel}:{n}", line)
                if cmd is not None:
                    cmds.append(cmd)
    return cmds


COMMANDS = shown_commands()


def _help(parser: tuple[str, tuple[str, ...]]) -> subprocess.CompletedProcess:
    module, sub = parser
    run = [module] if module.endswith(".py") else ["-m", module]
    argv = [sys.executable, *run, *sub, "--help"]
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF", "COLUMNS": "200"}
    return subprocess.run(argv, capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)


def _node_parameters(module: str) -> subprocess.CompletedProcess:
    """The parameter names a node declares: the fields of its option groups, one a line."""
    code = ("import dataclasses, importlib\n"
            f"for spec in {NODES[module]!r}:\n"
            "    mod, cls = spec.split(':')\n"
            "    for f in dataclasses.fields(getattr(importlib.import_module(mod), cls)):\n"
            "        print(f.name)\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)


@pytest.fixture(scope="module")
def helps() -> dict:
    """Every parser's ``--help`` (and every node's parameter list), run once each, in parallel."""
    jobs = {c.parser: (_help, c.parser) for c in COMMANDS
            if c.kind in ("module", "pytest", "script")}
    jobs.update({("node", c.module): (_node_parameters, c.module)
                 for c in COMMANDS if c.kind == "node"})
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {key: pool.submit(fn, arg) for key, (fn, arg) in jobs.items()}
        return {key: f.result() for key, f in futures.items()}


def known_flags(help_text: str) -> set[str]:
    """The long options a parser's help lists: its usage lines and its option lines."""
    usage = help_text.split("\n\n", 1)[0] if help_text.startswith("usage:") else ""
    specs = re.findall(r"^\s{1,8}(-[^\s].*?)(?:\s{2,}|$)", help_text, flags=re.M)
    return set(FLAG.findall(usage)) | {f for s in specs for f in FLAG.findall(s)}


def shown_flags(args: list[str]) -> list[str]:
    """The ``--flags`` a command shows (``--flag=value`` counts as ``--flag``)."""
    return [m for a in args for m in FLAG.findall(a.split("=", 1)[0]) if a.startswith(("--", "["))]


def test_the_docs_show_commands_of_every_kind():
    kinds = {c.kind for c in COMMANDS}
    assert {"module", "pytest", "node", "dev", "script"} <= kinds, kinds
    assert len(COMMANDS) >= 40, len(COMMANDS)
    print(f"{len(COMMANDS)} commands in {len(DOCS)} documents, "
          f"{len({c.parser for c in COMMANDS})} parsers")


@pytest.mark.parametrize("cmd", COMMANDS, ids=[c.where for c in COMMANDS])
def test_every_shown_command_runs_as_shown(cmd, helps):
    if cmd.kind == "dev":
        dev = (ROOT / "dev").read_text()
        assert re.search(rf"^\s+{re.escape(cmd.module)}\)", dev, flags=re.M), \
            f"{cmd.where}: ./dev has no verb {cmd.module!r}: {cmd.text}"
        return
    if cmd.kind == "node":
        _check_node(cmd, helps[("node", cmd.module)])
        return
    r = helps[cmd.parser]
    assert r.returncode == 0, f"{cmd.where}: `{' '.join(cmd.parser[1])} --help` of " \
                              f"{cmd.module} exits {r.returncode}: {r.stderr[-500:]}"
    known = known_flags(r.stdout)
    unknown = [f for f in shown_flags(cmd.args) if f not in known]
    assert not unknown, f"{cmd.where}: {cmd.module} does not know {unknown}: {cmd.text}"
    if cmd.kind == "pytest":
        _check_pytest_args(cmd)


def _check_node(cmd: Command, params: subprocess.CompletedProcess) -> None:
    assert params.returncode == 0, params.stderr[-500:]
    declared = set(params.stdout.split())
    assert not cmd.args or cmd.args[0] == "--ros-args", \
        f"{cmd.where}: a node's arguments start with --ros-args: {cmd.text}"
    names = [cmd.args[i + 1].split(":=", 1)[0] for i, a in enumerate(cmd.args[:-1]) if a == "-p"]
    unknown = [n for n in names if n not in declared]
    assert not unknown, f"{cmd.where}: {cmd.module} declares no parameter {unknown}: {cmd.text}"


def _check_pytest_args(cmd: Command) -> None:
    """``-m`` names declared markers, and every test path shown exists."""
    ini = configparser.ConfigParser()
    ini.read(ROOT / "pytest.ini")
    markers = {m.split(":")[0].strip() for m in ini["pytest"]["markers"].splitlines() if m}
    for i, a in enumerate(cmd.args):
        if a == "-m":
            words = set(re.findall(r"[A-Za-z_]\w*", cmd.args[i + 1])) - {"and", "or", "not"}
            assert words <= markers, f"{cmd.where}: undeclared markers {words - markers}"
        elif a.startswith("tests"):
            assert (ROOT / a.split("::")[0]).exists(), f"{cmd.where}: no such test path {a}"


def test_an_unknown_flag_fails_the_check(helps):
    """The check above can fail: a shown command with a flag its parser lacks is caught."""
    cmd = _classify("here", "./dev train --seed 7 --no-such-flag 3")
    known = known_flags(helps[cmd.parser].stdout) if cmd.parser in helps else \
        known_flags(_help(cmd.parser).stdout)
    assert "--seed" in known
    assert [f for f in shown_flags(cmd.args) if f not in known] == ["--no-such-flag"]


HISTORY = re.compile(r"\bsessions?\b|\brebas\w*|\bissue \d+|\bbranch\w*|\b(?:before|after) this "
                     r"change\b|\bthis session\b", re.I)


@pytest.mark.parametrize("doc", DOCS + DOCSTRINGS, ids=lambda p: str(p.relative_to(ROOT)))
def test_user_documents_state_the_present(doc):
    """No development diary in what users read (the git log keeps the history)."""
    text = doc.read_text()
    if doc.suffix == ".py":
        text = text.split('"""', 2)[1]
    hits = [f"{n}: {m.group(0)}" for n, line in enumerate(text.splitlines(), 1)
            for m in HISTORY.finditer(line)]
    assert not hits, hits


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_points_at_a_file(doc):
    links = re.findall(r"\]\(([^)#:\s]+)(?:#[^)]*)?\)", doc.read_text())
    missing = [l for l in links if not (doc.parent / l).exists()]
    assert not missing, missing
