"""Every bad command-line value: one ``error:`` line on stderr, exit 2, no traceback, fast.

The options come from the Typer/Click command tree itself, so a new option is covered: every
int, float and path option (and ``--operate``) must map to a *kind* in ``KIND_OF`` (the test
fails naming any that does not), and each kind to a strategy of bad values. Every example calls
the real entry point, ``gridresponder.cli.main:main``, with ``sys.argv`` patched, and checks what
a user of ``gridresponder`` sees: the exit status and stderr (warnings and log records
included). A bad value must be refused before any long work: each call gets ``LIMIT_S``.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import logging
import math
import re
import signal
import socket
import string
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_args, get_origin
from unittest import mock

import numpy as np
import pytest
import typer
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import gridresponder
import gridresponder.cases
from gridresponder.cli import checks
from gridresponder.cli import main as cli

#: Wall seconds a bad value may take to be refused (imports of a command's first call included).
LIMIT_S = 30.0

# ---- the entry point, as a user runs it -------------------------------------------------------


class _TooSlow(BaseException):
    """Raised in the command by SIGALRM: the bad value was not refused before long work."""


@dataclass(frozen=True)
class Outcome:
    """What ``gridresponder ARGV`` did: exit status, stdout, stderr."""

    argv: tuple[str, ...]
    code: int | str
    stdout: str
    stderr: str

    def lines(self) -> list[str]:
        """The stderr lines (a terminal breaks lines at ``\\n`` only)."""
        return [ln for ln in self.stderr.split("\n") if ln.strip()]


_build_command = typer.main.get_command


@functools.cache
def _command(app: typer.Typer) -> Any:
    return _build_command(app)


def invoke(argv: list[str], *, stdin: str = "", limit_s: float = LIMIT_S) -> Outcome:
    """Run ``main()`` with ``sys.argv = ["gridresponder", *argv]``; what a user would see.

    An exception that escapes ``main`` is printed as the interpreter would (a traceback, exit
    1); warnings are shown as by default; log records of WARNING and above go to stderr in the
    entry point's format. The Click command tree is built once (``main`` rebuilds the same tree
    on every call, 70 ms).
    """
    out, err = io.StringIO(), io.StringIO()
    handler = logging.StreamHandler(err)
    handler.setLevel(logging.WARNING)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))

    def too_slow(signum: int, frame: object) -> None:
        raise _TooSlow

    previous = signal.signal(signal.SIGALRM, too_slow)
    signal.setitimer(signal.ITIMER_REAL, limit_s)
    logging.getLogger().addHandler(handler)
    code: int | str = 0
    try:
        with (
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
            mock.patch.object(sys, "argv", ["gridresponder", *argv]),
            mock.patch.object(sys, "stdin", io.StringIO(stdin)),
            mock.patch.object(typer.main, "get_command", _command),
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("default")
            for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning):
                warnings.simplefilter("ignore", quiet)
            try:
                cli.main()
            except SystemExit as exc:
                code = 0 if exc.code is None else exc.code
            except _TooSlow:
                code = f"still running after {limit_s} s"
            except Exception:  # what the interpreter prints for an uncaught exception
                traceback.print_exc(file=err)
                code = 1
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        logging.getLogger().removeHandler(handler)
    return Outcome(tuple(argv), code, out.getvalue(), err.getvalue())


def assert_refused(res: Outcome, *names: str) -> None:
    """Exit 2, exactly one stderr line ``error: ...`` naming one of ``names``, no traceback."""
    shown = f"gridresponder {' '.join(res.argv)}\nexit {res.code}\nstderr:\n{res.stderr}"
    assert "Traceback" not in res.stderr, shown
    assert res.code == 2, shown
    lines = res.lines()
    assert len(lines) == 1 and lines[0].startswith("error: "), shown
    assert any(n in lines[0] for n in names if n), shown


# ---- the command tree -------------------------------------------------------------------------


def _tree() -> dict[str, Any]:
    """Every command and group of the CLI by its path (``""`` is the root), in --help order."""
    cli._register()
    found: dict[str, Any] = {}

    def walk(cmd: Any, path: tuple[str, ...]) -> None:
        found[" ".join(path)] = cmd
        for name, sub in (getattr(cmd, "commands", None) or {}).items():
            walk(sub, (*path, name))

    walk(typer.main.get_command(cli.app), ())
    return found


TREE = _tree()
COMMANDS = {path: cmd for path, cmd in TREE.items() if not getattr(cmd, "commands", None)}


def _annotation(param: Any) -> tuple[Any, bool]:
    """``(type, multiple)`` of a parameter: ``int``, ``float``, ``Path``, ``str``, ``bool``."""
    descriptor = getattr(param, "type_descriptor", None)
    if descriptor is not None:
        ann = descriptor.annotation
    else:  # a plain Click parameter
        ann = {"integer": int, "float": float, "path": Path, "boolean": bool}.get(
            getattr(param.type, "name", ""), str
        )
    if get_origin(ann) is list:
        return get_args(ann)[0], True
    return ann, False


def _is_flag(param: Any) -> bool:
    return bool(getattr(param, "is_flag", False)) or _annotation(param)[0] is bool


# What each option is, by ``"COMMAND --option"`` first, then ``"--option"``.
KIND_OF: dict[str, str] = {
    # ints
    "--port": "port0",
    "dnp3 poll --port": "port",
    "hmi --port": "port",
    "--live-port": "port0",
    "--dnp3-port": "port0",
    "dnp3 poll --address": "dnp3_address",
    "--day": "day",
    "--hour": "hour",
    "--seed": "seed",
    "--days": "count",
    "--top": "count",
    "--order": "order",
    "--total-steps": "count",
    "--feedback-hours": "feedback_hours",
    "--workers": "count",
    "--samples": "count",
    "--tsne-iter": "count",
    "--n": "count",
    "--n-pandapower": "count",
    "--states": "count",
    "--steps": "count",
    "--repeats": "count",
    "--live-polls": "count",
    "--reference-steps": "count",
    "--n-envs": "count",
    "--env-steps": "count",
    "--rows": "rows",
    "--limit": "count",
    "--importance-repeats": "nonneg_int",
    "--n-capacitors": "nonneg_int",
    "--n-oltcs": "nonneg_int",
    "--n-batteries": "nonneg_int",
    "--n-reactors": "nonneg_int",
    "--tune-days": "count",
    "--check-days": "count",
    "--max-rounds": "count",
    # floats
    "--load-scale": "positive",
    "--decision-timeout": "seconds",
    "--speed": "seconds",
    "--duration": "seconds_positive",
    "--timeout-s": "seconds_positive",
    "--threshold": "unit",
    "--perplexity": "positive",
    "--feedback-penalty": "nonneg",
    "--feedback-radius-pu": "nonneg",
    "--load-min": "positive",
    "--load-max": "positive",
    "--vm-min-pu": "positive",
    "--vm-max-pu": "positive",
    # paths
    "--db": "store",
    "--report": "dir_out",
    "--out": "dir_out",
    "cases export --out": "file_out",
    "cases generate --out": "toml_out",
    "--scenarios-out": "dir_out",
    "fusion dataset --out": "parquet_out",
    "--plot": "dir_out",
    "--config": "file_in",
    "--data": "file_in",
    "--devices-json": "file_in",
    "--map-json": "file_in",
    "--feedback": "file_in",
    "--matrix": "matrix",
    # strings carrying numbers
    "--operate": "operate",
}

#: Kinds that need a path in the example's own folder.
PATH_KINDS = {"file_out", "parquet_out", "toml_out", "dir_out", "store", "file_in", "matrix"}

#: Valid values for what a command requires (so the bad value is the only fault): by
#: ``"COMMAND PARAMETER"``, then ``"PARAMETER"`` (an option or an argument's name).
GOOD_STR = {"--case": "wscc9", "--model": "pretrained", "name": "wscc9", "--net": "case9"}
GOOD_INT = {"dnp3_address": "1"}
#: A command with ``--password-stdin`` gets it, and this on stdin (else it would prompt).
PASSWORD = "Correct-Horse-Battery-Staple-42\n"


def _kind(command: str, option: str) -> str | None:
    return KIND_OF.get(f"{command} {option}", KIND_OF.get(option))


@dataclass(frozen=True)
class Target:
    """One option of one command, and what kind of value it takes."""

    command: str
    option: str
    kind: str

    def __str__(self) -> str:
        return f"{self.command} {self.option}"


def _targets() -> tuple[list[Target], list[str]]:
    targets, unclassified = [], []
    for path, cmd in COMMANDS.items():
        for p in cmd.params:
            if p.param_type_name != "option" or _is_flag(p) or p.name == "help":
                continue
            ann, _ = _annotation(p)
            option = max(p.opts, key=len)
            kind = _kind(path, option)
            if kind is not None:
                targets.append(Target(path, option, kind))
            elif ann in (int, float, Path):
                unclassified.append(f"{path} {option} ({ann.__name__})")
    return targets, unclassified


TARGETS, UNCLASSIFIED = _targets()


def test_every_numeric_and_path_option_is_classified():
    assert not UNCLASSIFIED, f"add these options to KIND_OF: {UNCLASSIFIED}"
    covered = {t.command for t in TARGETS}
    # every command with a numeric or path option is driven below
    assert {"run", "testbed", "hmi", "users add", "dnp3 poll", "rid", "sweep"} <= covered


# ---- bad values by kind -----------------------------------------------------------------------


def _not_a(parse: Callable[[str], Any], ok: Callable[[Any], bool]) -> st.SearchStrategy[str]:
    """Text that ``parse`` rejects (or parses to a value ``ok`` refuses)."""
    alphabet = string.ascii_letters + string.punctuation + " é½"

    def bad(s: str) -> bool:
        try:
            return not ok(parse(s))
        except (ValueError, OverflowError):
            return True

    fixed = st.sampled_from(["", " ", "abc", "1.5", "0x10", "1,000", "--", "½", "1e3x"])
    return st.one_of(fixed, st.text(alphabet, max_size=6)).filter(bad)


def _ints(*bad: st.SearchStrategy[int]) -> st.SearchStrategy[str]:
    return st.one_of(*(s.map(str) for s in bad), _not_a(int, lambda _: True))


def _below(n: int) -> st.SearchStrategy[int]:
    return st.integers(max_value=n - 1)


def _above(n: int) -> st.SearchStrategy[int]:
    return st.integers(min_value=n + 1)


_NON_FINITE = st.sampled_from(
    ["nan", "NaN", "-nan", "inf", "+inf", "-inf", "Infinity", "-Infinity", "1e400", "-1e999"]
)


def _floats(*bad: st.SearchStrategy[float]) -> st.SearchStrategy[str]:
    return st.one_of(_NON_FINITE, *(s.map(repr) for s in bad), _not_a(float, math.isfinite))


_NEGATIVE = st.floats(max_value=0.0, exclude_max=True, allow_nan=False)
_NOT_POSITIVE = st.floats(max_value=0.0, allow_nan=False)
_OVER_A_YEAR = st.floats(min_value=checks.SECONDS_MAX, exclude_min=True, allow_nan=False)

_operate = st.one_of(
    st.sampled_from(
        ["ao:0=1e39", "ao:0=-1e39", "ao:0=nan", "ao:0=inf", "ao:0=-inf", "crob:0=nan"]
        + ["crob:0=2", "crob:0=0.5", "ao:70000=1", "ao:x=1", "ao:0=abc", "ao:0", "=1", "xx:0=1"]
    ),
    st.floats(min_value=checks.FLOAT32_MAX * 1.01, allow_infinity=False).map(lambda v: f"ao:1={v}"),
    st.floats(allow_nan=False).filter(lambda v: v not in (0.0, 1.0)).map(lambda v: f"crob:0={v}"),
)

VALUE_KINDS: dict[str, st.SearchStrategy[str]] = {
    "port0": _ints(_below(0), _above(65535)),
    "port": _ints(_below(1), _above(65535)),
    "dnp3_address": _ints(_below(0), _above(65519)),
    "count": _ints(_below(1)),
    "nonneg_int": _ints(_below(0)),
    "rows": _ints(_below(50)),
    "feedback_hours": _ints(_below(0), _above(12)),
    "order": _ints(st.integers().filter(lambda n: n not in (1, 2))),
    "day": _ints(_below(0), _above(checks.DAY_MAX)),
    "hour": _ints(_below(0), _above(23)),
    "seed": _ints(_below(0), _above(checks.SEED_MAX)),
    "positive": _floats(_NOT_POSITIVE),
    "nonneg": _floats(_NEGATIVE),
    "seconds": _floats(_NEGATIVE, _OVER_A_YEAR),
    "seconds_positive": _floats(_NOT_POSITIVE, _OVER_A_YEAR),
    "unit": _floats(_NEGATIVE, st.floats(min_value=1.0, exclude_min=True, allow_nan=False)),
    "operate": _operate,
}


@dataclass(frozen=True)
class BadPath:
    """A path that is wrong for its kind, made in the example's folder."""

    shape: str
    name: str

    def make(self, root: Path, suffix: str) -> Path:
        """Create what the shape needs under ``root``; the path to pass."""
        blocker = root / "a-file"
        blocker.write_text("")
        target = root / f"{self.name}{suffix}"
        if self.shape == "dir":
            target.mkdir()
            return target
        if self.shape == "file":
            target.write_text("")
            return target
        if self.shape == "under-file":
            return blocker / f"{self.name}{suffix}"
        if self.shape == "under-file-deep":
            return blocker / self.name / f"x{suffix}"
        if self.shape == "missing":
            return target
        if self.shape == "garbage":
            target.write_bytes(b"\x00\xff not what it should be {[\n")
            return target
        if self.shape == "wrong-suffix":
            return root / f"{self.name}.csv"
        arrays = {
            "npy-0x0": np.zeros((0, 0)),
            "npy-0x3": np.zeros((0, 3)),
            "npy-3x0": np.zeros((3, 0)),
            "npy-1d": np.ones(3),
            "npy-3d": np.ones((2, 2, 2)),
            "npy-nan": np.array([[1.0, np.nan]]),
            "npy-inf": np.array([[1.0], [-np.inf]]),
            "npy-text": np.array([["a", "b"]]),
            "npy-complex": np.array([[1 + 1j]]),
        }
        np.save(target, arrays[self.shape], allow_pickle=False)
        return target.with_name(target.name + ".npy") if target.suffix != ".npy" else target


PATH_SHAPES: dict[str, list[str]] = {
    "file_out": ["dir", "under-file", "under-file-deep"],
    "parquet_out": ["dir", "under-file", "under-file-deep", "wrong-suffix"],
    "toml_out": ["dir", "under-file", "under-file-deep", "wrong-suffix"],
    "store": ["dir", "under-file", "under-file-deep", "garbage"],
    "dir_out": ["file", "under-file", "under-file-deep"],
    "file_in": ["missing", "dir", "under-file"],
    "matrix": ["missing", "dir", "under-file", "garbage", "npy-0x0", "npy-0x3", "npy-3x0"]
    + ["npy-1d", "npy-3d", "npy-nan", "npy-inf", "npy-text", "npy-complex"],
}
SUFFIX = {"parquet_out": ".parquet", "toml_out": ".toml", "store": ".sqlite", "matrix": ".npy"}
_names = st.text(string.ascii_letters + string.digits + "-_ .é", min_size=1, max_size=8).filter(
    lambda s: s.strip(".") != "" and s == s.strip()
)


def _bad(kind: str) -> st.SearchStrategy[Any]:
    if kind in PATH_KINDS:
        return st.builds(BadPath, st.sampled_from(PATH_SHAPES[kind]), _names)
    return VALUE_KINDS[kind]


def _good(command: str, param: Any, root: Path) -> str:
    """A valid value for a required parameter of ``command``."""
    option = max(param.opts, key=len)
    kind = _kind(command, option) if param.param_type_name == "option" else None
    if kind in GOOD_INT:
        return GOOD_INT[kind]
    if kind in ("file_out", "parquet_out", "toml_out", "store"):
        return str(root / f"good{SUFFIX.get(kind, '.out')}")
    if kind == "dir_out":
        return str(root / "good-folder")
    if kind in ("file_in", "matrix"):
        (root / "good.in").write_text("")
        return str(root / "good.in")
    name = param.name if param.param_type_name == "argument" else option
    if command.startswith("users ") and name == "name":
        return "op"
    return GOOD_STR.get(f"{command} {name}", GOOD_STR.get(name, "wscc9"))


def _takes_password(command: str) -> bool:
    return any("--password-stdin" in p.opts for p in COMMANDS[command].params)


def argv_for(target: Target, value: str, root: Path) -> list[str]:
    """The command line: ``target`` set to ``value``, every other required parameter valid."""
    cmd = COMMANDS[target.command]
    argv = target.command.split()
    args = []
    for p in cmd.params:
        if not p.required or max(p.opts, key=len) == target.option:
            continue
        if p.param_type_name == "argument":
            args.append(_good(target.command, p, root))
        else:
            argv.append(f"{max(p.opts, key=len)}={_good(target.command, p, root)}")
    extra = ["--password-stdin"] if _takes_password(target.command) else []
    return [*argv, *extra, f"{target.option}={value}", *args]


@contextlib.contextmanager
def workspace() -> Iterator[Path]:
    """A fresh empty folder, also the working directory (defaults land there)."""
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        yield Path(tmp)


def check_refused(target: Target, bad: Any) -> None:
    with workspace() as root:
        if isinstance(bad, BadPath):
            value = str(bad.make(root, SUFFIX.get(target.kind, "")))
        else:
            value = str(bad)
        stdin = PASSWORD if _takes_password(target.command) else ""
        res = invoke(argv_for(target, value, root), stdin=stdin)
        paths = (value,) if isinstance(bad, BadPath) else ()
        assert_refused(res, target.option, target.option.lstrip("-"), *paths)


_QUICK = settings(
    max_examples=6,
    deadline=None,
    database=None,
    phases=[Phase.explicit, Phase.generate],  # no shrinking: a failure shows its first example
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
_EXHAUSTIVE = settings(_QUICK, max_examples=60, phases=list(Phase))


@pytest.mark.parametrize("target", TARGETS, ids=str)
@_QUICK
@given(data=st.data())
def test_bad_value_is_refused_at_the_edge(target: Target, data: st.DataObject) -> None:
    check_refused(target, data.draw(_bad(target.kind), label=str(target)))


@pytest.mark.slow
@pytest.mark.parametrize("target", TARGETS, ids=str)
@_EXHAUSTIVE
@given(data=st.data())
def test_bad_value_is_refused_at_the_edge_exhaustive(target: Target, data: st.DataObject) -> None:
    check_refused(target, data.draw(_bad(target.kind), label=str(target)))


@pytest.mark.slow
@pytest.mark.parametrize("target", [t for t in TARGETS if t.kind in PATH_KINDS], ids=str)
def test_every_bad_path_shape(target: Target) -> None:
    for shape in PATH_SHAPES[target.kind]:
        check_refused(target, BadPath(shape, "p"))


# ---- case spec files: numbers must be finite and in range -------------------------------------

_WSCC9 = (Path(gridresponder.cases.__file__).parent / "data" / "wscc9.toml").read_text("utf-8")

# field -> (line of wscc9.toml to change, its replacement with {} for the value, bad values)
_SPEC_FIELDS: dict[str, tuple[str, str, st.SearchStrategy[float]]] = {
    "q_mvar": ("q_mvar = 4.0", "q_mvar = {}", st.sampled_from([0.0, -0.0])),  # < 0: a reactor
    "p_max_mw": ("p_max_mw = 85.0", "p_max_mw = {}", _NOT_POSITIVE),
    "e_max_mwh": ("e_max_mwh = 340.0", "e_max_mwh = {}", _NOT_POSITIVE),
    "q_max_mvar": ("q_max_mvar = 40.0", "q_max_mvar = {}", _NEGATIVE),
    "soc_min": ("soc_min = 0.1", "soc_min = {}", st.one_of(_NEGATIVE, st.floats(0.51, 1e9))),
    "soc_max": ("soc_max = 0.9", "soc_max = {}", st.one_of(_NEGATIVE, st.floats(1.01, 1e9))),
    "soc_init": ("soc_init = 0.5", "soc_init = {}", st.one_of(_NEGATIVE, st.floats(0.91, 1e9))),
    "efficiency": ("efficiency = 0.95", "efficiency = {}", st.one_of(_NOT_POSITIVE, _above(1))),
    "load_min": ("load_min = 0.5", "load_min = {}", _NOT_POSITIVE),
    "load_max": ("load_max = 1.6", "load_max = {}", st.floats(-1e9, 0.49)),
    "bus_variation": (
        "bus_variation = 0.05",
        "bus_variation = {}",
        st.one_of(_NEGATIVE, _above(0)),
    ),
    "vm_setpoints": ("1 = 1.04", "1 = {}", st.one_of(st.floats(-1e9, 0.49), st.floats(1.51, 1e9))),
    "load_scale": ("load_scale = 1.05", "load_scale = {}", _NOT_POSITIVE),
    "step_percent": (
        "convert_line = true",
        "convert_line = true\nstep_percent = {}",
        st.one_of(_NOT_POSITIVE, st.floats(10.0, 1e9)),
    ),
    "vm_min_pu": ('base = "case9"', 'base = "case9"\nvm_min_pu = {}', st.floats(1.05, 1e9)),
    "vm_max_pu": ('base = "case9"', 'base = "case9"\nvm_max_pu = {}', st.floats(-1e9, 0.95)),
}
_TOML_NON_FINITE = st.sampled_from(["nan", "+nan", "-nan", "inf", "+inf", "-inf"])
_TOML_NOT_A_NUMBER = st.sampled_from(['"4.0"', "true", "[1.0]", "{ x = 1 }"])


@st.composite
def _bad_spec(draw: st.DrawFn) -> tuple[str, str]:
    field = draw(st.sampled_from(sorted(_SPEC_FIELDS)))
    line, replacement, out_of_range = _SPEC_FIELDS[field]
    value = draw(st.one_of(_TOML_NON_FINITE, _TOML_NOT_A_NUMBER, out_of_range.map(repr)))
    whole_line = re.compile(rf"^{re.escape(line)}$", re.MULTILINE)  # not a comment quoting it
    text, n = whole_line.subn(lambda _: replacement.format(value), _WSCC9, count=1)
    assert n == 1, line
    return field, text


def _check_spec(field: str, text: str, command: str) -> None:
    with workspace() as root:
        spec = root / "bad.toml"
        spec.write_text(text, encoding="utf-8")
        argv = (
            ["cases", "show", str(spec)]
            if command == "cases show"
            else [command, "--case", str(spec)]
        )
        assert_refused(invoke(argv), field)


@settings(_QUICK, max_examples=25)
@given(bad=_bad_spec(), command=st.sampled_from(["cases show", "powerflow", "profile"]))
def test_bad_number_in_a_case_spec_is_refused(bad: tuple[str, str], command: str) -> None:
    _check_spec(*bad, command)


@pytest.mark.slow
@settings(_QUICK, max_examples=300)
@given(bad=_bad_spec(), command=st.sampled_from(["cases show", "powerflow", "profile"]))
def test_bad_number_in_a_case_spec_is_refused_exhaustive(
    bad: tuple[str, str], command: str
) -> None:
    _check_spec(*bad, command)


# ---- the HMI port of ``run --hmi`` -------------------------------------------------------------


def test_run_hmi_on_a_taken_port_fails_before_the_run():
    with socket.socket() as taken, workspace() as root:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = invoke(
            ["run", "--hmi", "--auto-apply", f"--port={port}", f"--db={root / 'x.sqlite'}"]
        )
    assert_refused(res, f"127.0.0.1:{port}")
    assert "HMI at" not in res.stderr


def test_ctrl_c_is_exit_130_and_the_run_resumes(tmp_path):
    db = tmp_path / "s.sqlite"
    cmd = [sys.executable, "-m", "gridresponder.cli.main", "run", "--auto-apply", f"--db={db}",
           f"--report={tmp_path / 'r'}", "--json"]  # fmt: skip

    # a user's shell delivers Ctrl-C: SIGINT at its default, even where the test runner was
    # started in the background (which ignores SIGINT, and a child inherits that)
    def default_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)  # fmt: skip
    store_path = db.with_name(db.name + ".run1.field.jsonl")
    deadline = time.monotonic() + 120
    while not (store_path.exists() and store_path.read_text().count('"op":"end"') >= 3):
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "interrupted"
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert again.returncode == 0 and "resuming run 1 at hour" in again.stderr
    assert json.loads(again.stdout)["run_id"] == 1


def test_run_hmi_without_auto_apply_needs_a_decision_timeout():
    with workspace() as root:
        res = invoke(["run", "--hmi", "--port=0", f"--db={root / 'x.sqlite'}"])
    assert_refused(res, "--decision-timeout > 0")


_IEEE24_POLICY = Path(gridresponder.__file__).parent / "agents" / "pretrained" / "ieee24.zip"


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--policy=greedy", f"--model={_IEEE24_POLICY}"], "greedy never uses"),
        (["--policy=agent", "--model=no/such/model.zip"], "model file not found"),
        (["--policy=agent", f"--model={_IEEE24_POLICY}"], "acts on case ieee24's devices"),
    ],
)  # fmt: skip
@pytest.mark.parametrize("command", [["run"], ["bench", "respond"]])
def test_a_bad_engine_model_is_refused_before_the_run(command, argv, says):
    with workspace() as root:
        db = [f"--db={root / 'x.sqlite'}"] if command == ["run"] else []
        res = invoke([*command, "--case=wscc9", "--scenario=normal", *db, *argv])
    assert_refused(res, says)


# ---- the checks themselves --------------------------------------------------------------------


def test_output_paths_get_their_folder(tmp_path):
    assert checks.output_file("--out", tmp_path / "a" / "b" / "f.json") == tmp_path / "a/b/f.json"
    assert (tmp_path / "a" / "b").is_dir()
    checks.output_dir("--out", tmp_path / "c" / "d")
    assert (tmp_path / "c" / "d").is_dir()


def test_port_block():
    assert checks.port_block("--live-port", 0, 100) == 0
    assert checks.port_block("--live-port", 65527, 9) == 65527
    with pytest.raises(checks.InputError, match="no room for 9 outstation ports"):
        checks.port_block("--live-port", 65528, 9)


# ---- the in-process harness is what a user gets --------------------------------------------------


@pytest.mark.parametrize(
    "argv", [["powerflow", "--load-scale=nan"], ["dnp3", "poll", "--address=1", "--port=70000"]]
)
def test_in_process_matches_the_real_entry_point(argv):
    real = subprocess.run(
        [sys.executable, "-m", "gridresponder.cli.main", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    mine = invoke(argv)
    assert (mine.code, mine.stderr, mine.stdout) == (real.returncode, real.stderr, real.stdout)


# ---- every --help renders whole ---------------------------------------------------------------

_BOX = re.compile(r"[│─╭╮╰╯]")


def _flat(text: str) -> str:
    return " ".join(_BOX.sub(" ", text).split())


def _help_texts(cmd: Any) -> list[str]:
    texts = [cmd.help or ""]
    texts += [getattr(p, "help", None) or "" for p in cmd.params]
    return [t for t in texts if t]


@pytest.mark.parametrize("path", list(TREE), ids=lambda p: p or "gridresponder")
def test_help_renders_whole(path: str) -> None:
    res = invoke([*path.split(), "--help"])
    assert res.code == 0 and "Traceback" not in res.stderr, res.stderr
    shown = _flat(res.stdout)
    cmd = TREE[path]
    for text in _help_texts(cmd):
        for part in re.findall(r"\[[^\]\n]*\]", text):
            assert _flat(part) in shown, f"{path} --help lost {part!r}:\n{res.stdout}"
    for p in cmd.params:
        if getattr(p, "help", None):
            assert _flat(p.help) in shown, f"{path} --help lost {p.help!r}:\n{res.stdout}"
