"""Usage errors of every subcommand are ONE line on stderr and exit 2; ``--help`` prints the full help, exit 0;
negative numbers are values (``--step -1e-3``), so they reach the command's own check and its one-line message."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli import COMMANDS, _parser, main

UPFC_COSIM = str(Path(sys.executable).parent / "upfc-cosim")


def _lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_unknown_option_is_one_line_and_exit_2(command, capsys):
    assert main([command, "--no-such-option"]) == 2
    captured = capsys.readouterr()
    (line,) = _lines(captured.err)
    assert line.startswith(f"upfc-cosim {command}: error: ") and "--no-such-option" in line
    assert captured.out == ""


@pytest.mark.parametrize("argv, prog, offending", [
    (["run", "--step"], "upfc-cosim run", "--step"),                 # an option without its value
    (["sweep", "--workers", "two"], "upfc-cosim sweep", "two"),     # a value of the wrong type
    (["run", "--model", "cubic"], "upfc-cosim run", "cubic"),        # not one of the choices
    (["sweep", "--serial", "--workers", "2"], "upfc-cosim sweep", "--workers"),  # mutually exclusive
    (["bogus"], "upfc-cosim", "bogus"),                              # not a command
])
def test_other_usage_errors_are_one_line_and_exit_2(argv, prog, offending, capsys):
    assert main(argv) == 2
    (line,) = _lines(capsys.readouterr().err)
    assert line.startswith(f"{prog}: error: ") and offending in line


@pytest.mark.parametrize("command", list(COMMANDS))
def test_help_is_the_full_help_and_exit_0(command, capsys):
    assert main([command, "--help"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith(f"usage: upfc-cosim {command}") and len(_lines(captured.out)) > 3
    assert captured.err == ""


NEGATIVE = [  # (command, option, text on the command line, attribute, value parsed)
    ("run", "--step", "-1e-3", "step", -1e-3),
    ("run", "--stop", "-5", "stop", -5.0),
    ("run", "--fault-ms", "-1.5E1", "fault_ms", -15.0),
    ("report", "--stop", "-.5", "stop", -0.5),
    ("report", "--step", "-2e-3", "step", -2e-3),
    ("design", "--tune-seconds", "-1", "tune_seconds", -1.0),
    ("design", "--Vt", "-1e0", "Vt", -1.0),
    ("plant", "--Vt", "-inf", "Vt", -math.inf),
    ("sweep", "--step", "-1e-3", "step", -1e-3),
    ("sweep", "--stop", "-5", "stop", -5.0),
]


@pytest.mark.parametrize("command, option, text, attribute, value", NEGATIVE,
                         ids=[f"{c}{o}={t}" for c, o, t, _, _ in NEGATIVE])
def test_a_negative_number_is_a_value_and_reaches_the_commands_check(command, option, text, attribute, value,
                                                                      tmp_path, capsys):
    args = _parser(command).parse_args([command, option, text])
    assert getattr(args, attribute) == value
    out = {"run": ["--out", str(tmp_path / "run")], "report": ["--out", str(tmp_path / "report")],
           "design": ["--out", str(tmp_path / "mu.json")], "plant": [],
           "sweep": ["--out", str(tmp_path / "s.csv"), "--fmus", str(tmp_path / "fmus")]}[command]
    assert main([command, option, text, *out]) == 2
    (line,) = _lines(capsys.readouterr().err)
    assert line.startswith(f"upfc-cosim {command}: error: {option} ")   # check_numbers names the option first
    assert list(tmp_path.iterdir()) == []                                 # refused before any work


@pytest.mark.parametrize("option, text, attribute", [("--P", "-0.2:1", "P"), ("--Q", "-9:-9", "Q"),
                                                     ("--grid", "-1x2", "grid")])
def test_a_negative_range_or_grid_is_a_value_and_reaches_the_commands_check(option, text, attribute, tmp_path,
                                                                           capsys):
    assert getattr(_parser("sweep").parse_args(["sweep", option, text]), attribute) == text
    if option == "--grid":     # the grid's own check answers, in one line, before any work
        out = tmp_path / "s.csv"
        assert main(["sweep", option, text, "--serial", "--out", str(out), "--fmus", str(tmp_path / "f")]) == 2
        (line,) = _lines(capsys.readouterr().err)
        assert line.startswith(f"upfc-cosim sweep: error: {option} ") and text in line
        assert list(tmp_path.iterdir()) == []


def test_the_installed_command(tmp_path):
    """As a program: one stderr line and exit 2 for a usage error and for a negative step; help exits 0."""
    bad = subprocess.run([UPFC_COSIM, "run", "--stop", "2", "--no-such-option"], capture_output=True, text=True)
    assert bad.returncode == 2 and len(_lines(bad.stderr)) == 1 and "--no-such-option" in bad.stderr
    negative = subprocess.run([UPFC_COSIM, "run", "--step", "-1e-3", "--out", str(tmp_path / "run")],
                              capture_output=True, text=True)
    assert negative.returncode == 2 and _lines(negative.stderr)[0].startswith("upfc-cosim run: error: --step ")
    assert len(_lines(negative.stderr)) == 1 and "Traceback" not in negative.stderr
    helped = subprocess.run([UPFC_COSIM, "run", "--help"], capture_output=True, text=True)
    assert helped.returncode == 0 and "--step" in helped.stdout and helped.stderr == ""


@pytest.mark.parametrize("option, value", [("--scenario", "pm-step"), ("--set", "pi"),
                                           ("--fmu-dir", "/nonexistent/fmus"), ("--kind", "python")])
def test_run_ssp_refuses_every_option_it_would_ignore(option, value, tmp_path, capsys):
    """``run --ssp FILE`` runs the file's own FMUs and scenario: an option that chooses others would be silently
    ignored, so it is one line and exit 2, before anything is read or written (F27: --fmu-dir was ignored)."""
    assert main(["run", "--ssp", str(tmp_path / "loop.ssp"), option, value, "--out", str(tmp_path / "run")]) == 2
    (line,) = _lines(capsys.readouterr().err)
    assert line.startswith("upfc-cosim run: error: --ssp ") and option in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["report", "sweep"])
def test_help_shows_every_default(command, capsys):
    """F27: ``report --help`` did not say where the report goes (runs/report). Every option that has a default
    value names it in its help (a choice may say "(default)" beside its own description instead)."""
    import argparse

    parser = _parser(command).commands[command]
    hidden = []
    for action in parser._actions:
        if action.default in (None, False, argparse.SUPPRESS) or not action.option_strings:
            continue
        text = parser._get_formatter()._expand_help(action)
        shown = (str(action.default) in text or f"{action.default:g}" in text if isinstance(action.default, float)
                 else str(action.default) in text) or (action.choices is not None and "(default)" in text)
        if not shown:
            hidden.append(action.option_strings[0])
    assert hidden == []


def test_the_fmu_folder_option_has_one_name_on_every_command():
    """F27: the sweep called it --fmus, run and report --fmu-dir. Every command that takes one takes --fmu-dir
    (the sweep keeps --fmus as an alias, for scripts that use it), into the same attribute."""
    for command in ("run", "report", "sweep"):
        assert _parser(command).parse_args([command, "--fmu-dir", "x"]).fmu_dir == "x"
    assert _parser("sweep").parse_args(["sweep", "--fmus", "y"]).fmu_dir == "y"
