"""Outputs are never half-written and output paths are checked first; bad numeric options are refused (issue 12,
items 3, 4 and 9). Everything about a command goes through the installed ``upfc-cosim`` in a subprocess and reads
exit codes, files and JSON, not message wording."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.master.outputs import atomic_file, staged_folder

UPFC = str(Path(sys.executable).with_name("upfc-cosim"))
ROOT = Path(__file__).resolve().parents[1]

# a short monolithic run: about 1 s of solving, its four files (two CSVs, summary.json, PNG) in about 3 s
QUICK_RUN = ["run", "--engine", "monolithic", "--model", "linear", "--stop", "2"]


def cli(*args, cwd, timeout=120):
    return subprocess.run([UPFC, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def one_line_error(proc):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def tree(folder: Path) -> dict:
    """Every file under ``folder`` (hidden ones included) with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def entries(folder: Path) -> set:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


# ---- item 4: output paths checked before any work -------------------------------------------------------------------

FOLDER_OUTPUTS = [("run", "--out"), ("run", "--fmu-dir"), ("report", "--out"), ("report", "--fmu-dir"),
                  ("build", "--out"), ("sweep", "--fmus")]
FILE_OUTPUTS = [("design", "--out"), ("sweep", "--out")]


def _bad_paths(tmp_path: Path, kind: str) -> list[Path]:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    (tmp_path / "a-folder").mkdir()
    wrong = tmp_path / ("a-file" if kind == "folder" else "a-folder")
    return [Path("/proc/upfc-x"), a_file / "below", wrong]


@pytest.mark.parametrize("command,option", FOLDER_OUTPUTS + FILE_OUTPUTS)
def test_an_unusable_output_path_is_one_line_exit_2_and_nothing_is_done(tmp_path, command, option):
    kind = "file" if (command, option) in FILE_OUTPUTS else "folder"
    fmus = tmp_path / "fmus"          # where the command would build FMUs if it started working
    for bad in _bad_paths(tmp_path, kind):
        before = tree(tmp_path)
        extra = [] if option == "--fmu-dir" or option == "--fmus" or command in ("design", "build") else (
            ["--fmus" if command == "sweep" else "--fmu-dir", fmus])
        proc = cli(command, option, bad, *extra, cwd=tmp_path)
        one_line_error(proc)
        assert tree(tmp_path) == before         # no FMU built, no folder, no probe or temporary file left
        assert not fmus.exists()


# ---- item 3: a re-run never destroys the previous complete run ------------------------------------------------------

def test_a_rerun_killed_mid_write_leaves_the_earlier_run_intact(tmp_path):
    out = tmp_path / "runs" / "latest"
    first = cli(*QUICK_RUN, "--out", out, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    complete = tree(out)
    assert {"results-mu.csv", "results-pi.csv", "summary.json"} <= set(complete)

    # a different run into the same folder (one set, so other file names), killed as soon as a new file appears
    # anywhere beside or inside it (its first output, being written): SIGKILL, no clean-up of any kind
    files_before = {p for p in out.parent.rglob("*") if p.is_file()}
    proc = subprocess.Popen([UPFC, *QUICK_RUN, "--set", "pi", "--stop", "3", "--out", str(out)], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    written = set()
    while time.monotonic() < deadline and proc.poll() is None and not written:
        written = {p for p in out.parent.rglob("*") if p.is_file()} - files_before
        time.sleep(0.002)
    assert written and proc.poll() is None, "the re-run wrote nothing before it ended"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL

    assert tree(out) == complete                # same files, same bytes: the earlier complete run
    # the next run clears what the killed one left and holds exactly the new run
    again = cli(*QUICK_RUN, "--set", "pi", "--out", out, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in out.parent.iterdir()) == ["latest"]
    assert {"results.csv", "summary.json"} <= set(tree(out)) and "results-mu.csv" not in tree(out)
    summary = json.loads((out / "summary.json").read_text())
    assert "pi" in summary and "mu" not in summary         # the new run's summary, not a mix of the two


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_an_exception_while_writing_leaves_no_partial_file_or_folder(tmp_path, error):
    out = tmp_path / "run"
    with staged_folder(out) as stage:
        (stage / "results.csv").write_text("old\n")
    target = tmp_path / "design.json"
    target.write_text("old design")
    before = tree(tmp_path)
    with pytest.raises(error):
        with staged_folder(out) as stage:
            (stage / "results.csv").write_text("new, half")
            raise error()
    with pytest.raises(error):
        with atomic_file(target) as tmp:
            tmp.write_text("new, ha")
            raise error()
    with pytest.raises(error):
        with atomic_file(tmp_path / "new" / "deeper" / "x.png") as tmp:
            tmp.write_bytes(b"\x89PNG")
            raise error()
    assert tree(tmp_path) == before and entries(tmp_path) == {"run", "run/results.csv", "design.json"}


def test_a_run_folder_holding_other_files_is_refused_not_replaced(tmp_path):
    mine = tmp_path / "notes.txt"
    mine.write_text("keep me")
    proc = cli(*QUICK_RUN, "--out", tmp_path, cwd=tmp_path)
    one_line_error(proc)
    assert tree(tmp_path) == {"notes.txt": b"keep me"}


@pytest.fixture(scope="module")
def complete_run(tmp_path_factory):
    """A complete monolithic run (results, summary, PNG) to re-run into: (its folder, its files' bytes)."""
    root = tmp_path_factory.mktemp("complete")
    out = root / "o2"
    proc = cli(*QUICK_RUN, "--set", "pi", "--out", out, cwd=root)
    assert proc.returncode == 0, proc.stderr
    return out, tree(out)


@pytest.mark.parametrize("args", [
    ["--step", "1.5e-9"],                                    # not a whole number of nanoseconds
    ["--stop", "1e20"], ["--stop", "1e300"],                 # beyond the master's int64-nanosecond clock
    ["--step", "1e-9"],                                      # 2e9 steps
    ["--step", "0.0007"],                                    # not a whole number of steps in 2 s
    ["--controller-step", "kpe2=1e9"],                       # does not divide the run
    ["--algorithm", "iterative", "--controller-step", "kpe2=0.005"],   # iterative is single-rate
])
@pytest.mark.parametrize("engine", ["cosim", "monolithic"])
def test_a_run_the_master_would_refuse_at_its_start_is_refused_before_any_work(complete_run, tmp_path, args,
                                                                                engine):
    """Refused in one line before any work (no FMU built, nothing staged), and the earlier complete results
    stay as they were (F7, F8)."""
    out, before = complete_run
    if engine == "monolithic" and args[0] in ("--controller-step", "--algorithm"):
        pytest.skip("the monolithic engine has no communication steps")
    fmus = tmp_path / "fmus"
    one_line_error(cli("run", "--engine", engine, "--set", "pi", "--stop", "2", *args, "--fmu-dir", fmus,
                       "--out", out, cwd=tmp_path))
    assert tree(out) == before and sorted(p.name for p in out.parent.iterdir()) == ["o2"]
    assert entries(tmp_path) == set()


@pytest.mark.parametrize("args", [["--stop", "1e300"], ["--quick", "--step", "0.0007"], ["--step", "1e-9"]])
def test_a_report_the_master_would_refuse_is_refused_before_any_work(tmp_path, args):
    one_line_error(cli("report", *args, "--fmu-dir", tmp_path / "fmus", "--out", tmp_path / "r", cwd=tmp_path))
    assert entries(tmp_path) == set()


# ---- item 9: the smaller ones ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("args", [
    ["plant", "--Vt", "0"], ["plant", "--P", "nan"], ["plant", "--Q", "inf"],
    ["run", "--step", "0"], ["run", "--stop", "-1"], ["run", "--stop", "inf"],
    ["run", "--scenario", "fault", "--fault-ms", "nan"],
    ["report", "--step", "-0.001"], ["report", "--stop", "0"],
    ["sweep", "--step", "nan"], ["sweep", "--stop", "-1"], ["sweep", "--seed", "-1"], ["sweep", "--Vt", "inf"],
    ["sweep", "--samples", "0"], ["sweep", "--workers", "0"], ["sweep", "--point-timeout", "-5"],
    ["design", "--tune-seconds", "-1"], ["design", "--tune-seconds", "nan"], ["design", "--max-iter", "0"],
    ["design", "--P", "inf"], ["design", "--Vt", "-1"],
])
def test_a_non_positive_or_non_finite_number_is_refused_before_any_work(tmp_path, args):
    out = {"plant": [], "design": ["--out", tmp_path / "o.json"], "sweep": ["--out", tmp_path / "o.csv"]}.get(
        args[0], ["--out", tmp_path / "o"])
    one_line_error(cli(*args, *out, cwd=tmp_path))
    assert entries(tmp_path) == set()


def test_design_refuses_a_negative_tuning_time_and_writes_nothing(tmp_path):
    out = tmp_path / "d" / "mu.json"
    one_line_error(cli("design", "--tune-seconds", "-1", "--out", out, cwd=tmp_path))
    assert not out.parent.exists()


def test_plant_warns_at_a_motoring_point_with_its_unstable_eigenvalue(tmp_path):
    motoring = cli("plant", "--P", "-1", "--json", cwd=tmp_path)
    assert motoring.returncode == 0, motoring.stderr
    eig = json.loads(motoring.stdout)["eigenvalues"]
    unstable = [re_ for re_, _ in eig if re_ > 0]
    assert len(unstable) == 1                                    # a real eigenvalue, about +0.049 1/s
    assert len(motoring.stderr.strip().splitlines()) == 1        # one warning line, stdout still pure JSON
    assert f"{unstable[0]:.5g}" in motoring.stderr               # it names that eigenvalue
    generating = cli("plant", "--P", "0.5", "--json", cwd=tmp_path)
    assert generating.returncode == 0 and generating.stderr == ""
    assert all(re_ < 0 for re_, _ in json.loads(generating.stdout)["eigenvalues"])


def test_sweep_over_a_loading_without_steady_state_stores_the_plants_verdict(built_fmus, tmp_path):
    from plant import operating_point
    from plant.errors import UserInputError

    with pytest.raises(UserInputError) as verdict:
        operating_point(P=3.0, Q=0.2, Vt=1.032)
    out = tmp_path / "s.csv"
    proc = cli("sweep", "--serial", "--grid", "1x1", "--P", "3:3", "--Q", "0.2:0.2", "--set", "pi", "--stop",
               "1.5", "--fmus", built_fmus, "--out", out, "--no-progress", "--no-maps", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    assert len(rows) == 1 and rows[0]["status"] == "failed"
    assert rows[0]["error"] == str(verdict.value)       # the plant's own check, not a NaN out of the FMU


@pytest.mark.parametrize("extra", [["--set", "pi"], ["--scenario", "pm-step"], ["--load", "heavy"],
                                   ["--model", "linear"]])
def test_run_ssp_refuses_what_it_would_ignore(built_fmus, tmp_path, extra):
    out = tmp_path / "out"
    one_line_error(cli("run", "--ssp", built_fmus / "pi.ssp", *extra, "--out", out, cwd=tmp_path))
    assert not out.exists()


@pytest.mark.parametrize("args", [
    [*QUICK_RUN, "--scenario", "blackout"],                 # refused after the output check
    ["sweep", "--engine", "monolithic", "--set", "nope"],
    ["build", "--set", "nope"],
    ["run", "--ssp", "missing.ssp"],                        # used to create --out, then fail
])
def test_a_failing_command_leaves_no_output_folder(tmp_path, args):
    out = tmp_path / "new" / "deeper" / ("s.csv" if args[0] == "sweep" else "out")
    proc = cli(*args, "--out", out, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert entries(tmp_path) == set()


def test_the_model_documentation_is_in_the_repository():
    model = ROOT / "docs" / "model.md"
    assert model.is_file()
    help_text = subprocess.run([UPFC, "plant", "--help"], capture_output=True, text=True).stdout
    for text in (help_text, (ROOT / "README.md").read_text(encoding="utf-8")):
        assert "shared/spec" not in text and "docs/model.md" in text
    # the assumption register plant --help points to (§8) is there, with the assumptions A1-A11 of plant/params.py
    register = model.read_text(encoding="utf-8").split("## 8.")[1]
    assert all(f"| A{i} |" in register for i in range(1, 12))


def test_temporaries_of_a_killed_process_are_removed_by_the_next_write(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()                                  # a pid that no longer runs
    leftovers = [tmp_path / f".mu.json.tmp-{dead.pid}-0.json", tmp_path / f".latest.new-{dead.pid}-1"]
    leftovers[0].write_text("half a des")
    leftovers[1].mkdir()
    (leftovers[1] / "results.csv").write_text("time,a\n0.0,")
    with atomic_file(tmp_path / "mu.json") as tmp:
        tmp.write_text("{}")
    with staged_folder(tmp_path / "latest") as stage:
        (stage / "summary.json").write_text("{}")
    assert entries(tmp_path) == {"mu.json", "latest", "latest/summary.json"}


def test_an_interrupt_between_the_two_renames_of_a_swap_puts_the_old_run_back(tmp_path, monkeypatch):
    import cosim.master.outputs as outputs

    out = tmp_path / "latest"
    with staged_folder(out) as stage:
        (stage / "results.csv").write_text("old run\n")
    real, calls = os.replace, []

    def replace(src, dst):            # the second rename (new folder in) is interrupted
        calls.append(dst)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(src, dst)

    monkeypatch.setattr(outputs.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        with staged_folder(out) as stage:
            (stage / "results.csv").write_text("new run\n")
    assert calls[1:] == [out, out]     # new in: interrupted; then the old folder back in
    assert tree(tmp_path) == {"latest/results.csv": b"old run\n"}


# ---- where a folder replaced as a whole may be ----------------------------------------------------------------------

@pytest.mark.parametrize("args", [QUICK_RUN, ["report", "--engine", "monolithic", "--quick", "--no-loops"]],
                         ids=["run", "report"])
@pytest.mark.parametrize("out", [".", ".."])
def test_the_current_folder_as_out_is_one_line_exit_2_and_nothing_is_done(tmp_path, args, out):
    """``--out .`` was a ValueError traceback (F4); replacing the folder one stands in as a whole would leave the
    shell in a deleted folder: refused, before any work."""
    here = tmp_path / "here"
    here.mkdir()
    one_line_error(cli(*args, "--out", out, cwd=here))
    assert entries(tmp_path) == {"here"}


def test_a_linked_out_folder_is_written_through_the_link(tmp_path):
    """``--out`` a symbolic link to a folder: the link stays a link and its target holds the run (F6); a link
    whose target does not exist is refused in one line."""
    (tmp_path / "disk").mkdir()
    (tmp_path / "disk" / "run42").mkdir()
    link = tmp_path / "latest"
    link.symlink_to(tmp_path / "disk" / "run42")
    for _ in range(2):                                # a first run and a rerun through the same link
        proc = cli(*QUICK_RUN, "--set", "pi", "--out", "latest", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert link.is_symlink() and (tmp_path / "disk" / "run42" / "results.csv").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["disk", "latest"]
    assert sorted(p.name for p in (tmp_path / "disk").iterdir()) == ["run42"]
    dangling = tmp_path / "gone"
    dangling.symlink_to(tmp_path / "nowhere" / "run")
    one_line_error(cli(*QUICK_RUN, "--out", dangling, cwd=tmp_path))
    assert not (tmp_path / "nowhere").exists()


@pytest.fixture
def bind_mounted(tmp_path):
    """A folder bind-mounted onto itself (it cannot be renamed: EBUSY), unmounted afterwards; root only."""
    folder = tmp_path / "mounted"
    folder.mkdir()
    if not sys.platform.startswith("linux") or os.geteuid() != 0 or subprocess.run(
            ["mount", "--bind", str(folder), str(folder)], capture_output=True).returncode != 0:
        pytest.skip("bind mounts need root on Linux")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


def test_a_mount_point_as_out_is_refused_before_any_work(bind_mounted, tmp_path):
    """F5: the folder itself cannot be renamed (only its parent was probed): one line before the run, not a
    traceback after it."""
    one_line_error(cli(*QUICK_RUN, "--out", bind_mounted, cwd=tmp_path))
    assert entries(tmp_path) == {"mounted"}


def test_a_folder_that_cannot_be_replaced_at_the_end_keeps_the_new_output_beside_it(tmp_path):
    """The final rename refused (the folder became a mount point while the output was written): the output
    computed is kept in a visible sibling the error names (its ``file``), the folder is as it was."""
    from cosim.master.errors import CosimError
    from cosim.master.outputs import staging

    out = tmp_path / "latest"
    with staged_folder(out) as stage:
        (stage / "results.csv").write_text("old run\n")
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        pytest.skip("bind mounts need root on Linux")
    with pytest.raises(CosimError) as info:
        with staging(out) as stage:
            (stage.path / "results.csv").write_text("new run\n")
            if subprocess.run(["mount", "--bind", str(out), str(out)], capture_output=True).returncode != 0:
                pytest.skip("bind mounts are not allowed here")
    try:
        kept = Path(info.value.file)
        assert len(str(info.value).splitlines()) == 1 and kept.parent == tmp_path and not kept.name.startswith(".")
        assert tree(kept) == {"results.csv": b"new run\n"} and tree(out) == {"results.csv": b"old run\n"}
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["latest", kept.name])
    finally:
        subprocess.run(["umount", str(out)], check=True)


# ---- outputs that are not the command's own are never overwritten ---------------------------------------------------

@pytest.mark.parametrize("name, content", [("build-manifest.json", '{"kind": "python", "guids": {}}'),
                                           ("README.md", "# my notes\n"), ("empty.json", "")])
def test_design_refuses_to_overwrite_a_file_that_is_not_a_design_before_any_work(tmp_path, name, content):
    """F28: ``design --out build/fmus/build-manifest.json`` replaced the manifest after minutes of D-K."""
    target = tmp_path / name
    target.write_text(content)
    one_line_error(cli("design", "--max-iter", "1", "--out", target, cwd=tmp_path))
    assert tree(tmp_path) == {name: content.encode()}


def test_a_design_file_is_recognised_as_one():
    from cosim.cli.design import is_design_file

    assert is_design_file(ROOT / "controllers" / "designs" / "mu.json")
    assert not is_design_file(ROOT / "pyproject.toml")


def test_build_refuses_a_folder_holding_other_things(tmp_path):
    """F29: ``build --out runs/latest`` mixed 30 FMU files into a run folder and replaced its case SSP files."""
    run = tmp_path / "latest"
    proc = cli(*QUICK_RUN, "--set", "pi", "--out", run, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    (run / "pi.ssp").write_bytes(b"the run's own case file")
    before = tree(tmp_path)
    one_line_error(cli("build", "--kind", "python", "--out", run, cwd=tmp_path))
    assert tree(tmp_path) == before
    (tmp_path / "layout" / "python").mkdir(parents=True)
    (tmp_path / "layout" / "python" / "notes.txt").write_text("mine")
    one_line_error(cli("build", "--kind", "python", "--out", tmp_path / "layout", cwd=tmp_path))
    assert (tmp_path / "layout" / "python").exists() and entries(tmp_path / "layout") == {"python", "python/notes.txt"}


def test_design_warns_at_a_motoring_point_as_plant_does_before_the_d_k_iteration(tmp_path):
    """F15: ``design --P -1`` ran minutes of D-K without a word; ``plant --P -1`` warns. The same warning line is
    on design's stderr before its first D-K iteration (the command is stopped once it is there)."""
    plant = cli("plant", "--P", "-1", "--Q", "0.2", "--Vt", "1.032", "--json", cwd=tmp_path)   # the design point's
    warning = plant.stderr.strip().split("upfc-cosim plant: ", 1)[1]
    proc = subprocess.Popen([UPFC, "design", "--loop", "vdc", "--max-iter", "1", "--P", "-1", "--out",
                             str(tmp_path / "d.json")], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    first_iteration = ""
    while "iter" not in first_iteration:            # stdout: the design point, the loop, then its first iteration
        first_iteration = proc.stdout.readline()
        assert first_iteration or proc.poll() is None, proc.stderr.read()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert err.splitlines()[0] == f"upfc-cosim design: {warning}"
    assert not (tmp_path / "d.json").exists()


def test_an_error_leaving_a_staged_folder_names_the_output_not_the_staging_folder(tmp_path):
    """F23: messages named ``.X.new-PID-N/...``, which no longer exists when the user reads them."""
    from cosim.master.errors import CosimError
    from plant.errors import UserInputError

    out = tmp_path / "latest"
    for error in (CosimError, UserInputError):
        with pytest.raises(error) as info:
            with staged_folder(out) as stage:
                kwargs = {"file": stage / "pi.ssp"} if error is CosimError else {}
                raise error(f"{stage / 'pi.ssp'}: component 'plant': refused", **kwargs)
        assert str(info.value) == f"{out / 'pi.ssp'}: component 'plant': refused"
        if error is CosimError:
            assert info.value.file == str(out / "pi.ssp")
    assert entries(tmp_path) == set()
