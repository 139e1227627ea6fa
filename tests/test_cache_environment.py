"""A bad unzip-cache setting ($UPFC_COSIM_CACHE a file or an unwritable place, a bound that is not a positive whole
number) is one stderr line and exit 2 BEFORE any work, in every command that uses the cache.

Through the installed ``upfc-cosim`` with ``$TMPDIR`` and ``$XDG_CACHE_HOME`` of the test's own. "Before any work" is
read from the file system: no output folder, no FMU folder built, no validation line, no cache entry removed.
"""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.master import cache
from cosim.master.errors import CosimError

UPFC_COSIM = str(Path(sys.executable).parent / "upfc-cosim")
BAD_BOUNDS = [("UPFC_COSIM_CACHE_MAX_ENTRIES", "0"), ("UPFC_COSIM_CACHE_MAX_ENTRIES", "-3"),
              ("UPFC_COSIM_CACHE_MAX_ENTRIES", "many"), ("UPFC_COSIM_CACHE_MAX_MB", "1.5"),
              ("UPFC_COSIM_CACHE_MAX_MB", "0"), ("UPFC_COSIM_CACHE_MAX_MB", "inf"),
              ("UPFC_COSIM_CACHE_MAX_MB", "1e300")]


def _env(tmp_path: Path, **extra) -> dict:
    (tmp_path / "tmpdir").mkdir(exist_ok=True)
    env = dict(os.environ, TMPDIR=str(tmp_path / "tmpdir"), XDG_CACHE_HOME=str(tmp_path / "xdg"))
    env.pop("UPFC_COSIM_CACHE", None)
    env.update(extra)
    return env


def _bad_folders(tmp_path: Path) -> dict[str, Path]:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    folders = {"a file": a_file, "under a file": a_file / "cache"}
    if sys.platform.startswith("linux"):
        folders["unwritable"] = Path("/proc/upfc-cosim-cache")   # no one, root included, creates files in /proc
    return folders


def _commands(tmp_path: Path, fmus: Path) -> dict[str, tuple[list[str], Path | None]]:
    """command -> (arguments, what it would have created had it started working)."""
    return {
        "run": (["run", "--set", "pi", "--no-plot", "--fmu-dir", str(fmus), "--out", str(tmp_path / "run")],
                tmp_path / "run"),
        "run --ssp": (["run", "--ssp", str(fmus / "pi.ssp"), "--out", str(tmp_path / "run")], tmp_path / "run"),
        "report": (["report", "--quick", "--fmu-dir", str(fmus), "--out", str(tmp_path / "report")],
                   tmp_path / "report"),
        "sweep": (["sweep", "--grid", "1x1", "--serial", "--set", "pi", "--fmus", str(fmus), "--out",
                   str(tmp_path / "sweep" / "s.csv")], tmp_path / "sweep"),
        "validate": (["validate", str(fmus), "--no-libcosim"], None),
        "cache": (["cache"], None),
    }


def _refused(proc: subprocess.CompletedProcess, command: str, *named: str) -> None:
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith(f"upfc-cosim {command.split()[0]}: error: "), lines
    assert all(n in lines[0] for n in named), (named, lines[0])   # the variable and its value
    assert proc.stdout == ""                                       # no check ran, nothing was reported done


@pytest.mark.parametrize("name, value", BAD_BOUNDS, ids=[f"{n}={v}" for n, v in BAD_BOUNDS])
def test_the_bound_must_be_a_positive_whole_number(monkeypatch, name, value):
    monkeypatch.setenv(name, value)
    with pytest.raises(CosimError):
        cache.check_environment()


@pytest.mark.parametrize("kind", ["a file", "under a file", "unwritable"])
def test_the_folder_must_take_files(monkeypatch, tmp_path, kind):
    folders = _bad_folders(tmp_path)
    if kind not in folders:
        pytest.skip("no folder that refuses files to every user on this platform")
    monkeypatch.setenv("UPFC_COSIM_CACHE", str(folders[kind]))
    with pytest.raises(CosimError) as info:
        cache.check_environment()
    assert info.value.file == str(folders[kind])


def test_good_settings_pass(monkeypatch, tmp_path):
    monkeypatch.setenv("UPFC_COSIM_CACHE", str(tmp_path / "new" / "cache"))
    monkeypatch.setenv("UPFC_COSIM_CACHE_MAX_ENTRIES", "3")
    monkeypatch.setenv("UPFC_COSIM_CACHE_MAX_MB", "")       # empty: the default
    assert cache.check_environment() == cache.Bound(3, cache.DEFAULT_MAX_MB * 1_000_000)
    assert not (tmp_path / "new").exists()                   # checked, not created


@pytest.mark.parametrize("command", ["run", "run --ssp", "report", "sweep", "validate", "cache"])
def test_every_command_refuses_a_bad_cache_before_any_work(tmp_path, command):
    fmus = tmp_path / "fmus"          # missing: run, report and sweep would build the FMUs there first
    if command in ("run --ssp", "validate"):
        fmus.mkdir()
        (fmus / "pi.ssp").write_bytes(b"PK\x05\x06" + bytes(18))   # an empty zip: read only after the check
    for env, named in ([(_env(tmp_path, **{n: v}), (f"${n}", repr(v))) for n, v in BAD_BOUNDS[:1] + BAD_BOUNDS[3:4]]
                       + [(_env(tmp_path, UPFC_COSIM_CACHE=str(p)), ("$UPFC_COSIM_CACHE", str(p)))
                          for p in _bad_folders(tmp_path).values()]):
        argv, created = _commands(tmp_path, fmus)[command]
        proc = subprocess.run([UPFC_COSIM, *argv], env=env, capture_output=True, text=True, timeout=120)
        _refused(proc, command, *named)
        assert created is None or not created.exists()
        assert command in ("run --ssp", "validate") or not fmus.exists()   # no FMU was built
        assert os.listdir(tmp_path / "tmpdir") == []


def test_cache_clear_with_a_bad_bound_removes_nothing(tmp_path):
    env = _env(tmp_path)
    archive = tmp_path / "a.ssp"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("data.bin", b"x" * 1000)
    code = ("import sys; from pathlib import Path; from cosim.master import cache; from cosim.master.ssp import _unpack; "
            "print(cache.entry('ssp', Path(sys.argv[1]), _unpack))")
    made = subprocess.run([sys.executable, "-c", code, str(archive)], env=env, capture_output=True, text=True)
    entry = Path(made.stdout.strip())
    assert made.returncode == 0 and entry.is_dir(), made.stderr
    proc = subprocess.run([UPFC_COSIM, "cache", "clear"], env=dict(env, UPFC_COSIM_CACHE_MAX_ENTRIES="0"),
                          capture_output=True, text=True, timeout=60)
    _refused(proc, "cache", "$UPFC_COSIM_CACHE_MAX_ENTRIES", "'0'")
    assert entry.is_dir()


def test_a_relative_cache_folder_is_taken_from_the_current_folder(built_fmus, tmp_path):
    """F22: ``UPFC_COSIM_CACHE=rel/cache`` extracted FMUs and then failed in fmi2Instantiate ("relative path can't
    be expressed as a file URI"). It is resolved against the current folder, as any relative path is."""
    env = _env(tmp_path, UPFC_COSIM_CACHE="rel/cache")
    code = "from cosim.master import cache; print(cache.root())"
    where = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True)
    assert Path(where.stdout.strip()) == tmp_path / "rel" / "cache"
    proc = subprocess.run([UPFC_COSIM, "run", "--ssp", str(built_fmus / "pi.ssp"), "--stop", "0.1", "--out", "o"],
                          env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "o" / "results.csv").is_file() and any((tmp_path / "rel" / "cache" / "fmus").iterdir())
