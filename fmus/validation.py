"""Validate a build folder: every FMU against the FMI rules and its cross-check data, every SSP file against the
SSP schema, its FMUs' declared units and in a second FMI engine (libcosim).

``validate_dir(path)`` returns a :class:`Report`; ``report.ok`` is False if any check failed. Each check is a
:class:`Check` (subject, what, ok, detail, skipped); :meth:`Report.as_dict` groups them per file (``validate
--json``). A file that cannot be read (not a zip, truncated, no modelDescription.xml / SystemStructure.ssd) or
must not be unpacked (a member that would land outside it: zip slip) fails its first check with the reason and skips the checks that need its contents; the other files are still checked.
Checks:

* ``fmi``: ``fmpy.validation.validate_fmu`` (schema, variable names, model structure, start values, units);
* ``cross-check``: a fresh ``fmpy.simulate_fmu`` run with ``<fmu>_in.csv`` against ``<fmu>_ref.csv`` over the
  interval of ``<fmu>_ref.opt``, both with FMPy's cross-check band (``fmpy.cross_check.validate_result``) and with
  a tight ``numpy.allclose`` (rtol 1e-9, atol 1e-12: the reference comes from the same library code);
* ``ssp-schema``: ``fmpy.ssp.ssd.read_ssd(validate=True)``, every component's FMU present in the archive, every
  connector an existing variable of that FMU with the matching causality and, for a connector that names a unit,
  the unit the FMU declares for that variable (modelDescription.xml ``unit`` or its declared type's); a connector
  without a unit has the FMU's (SSP 1.0), the same rule for FMI 2.0 and FMI 3.0;
* ``libcosim``: the SSP file run by libcosim (``CosimExecution.from_ssp_file``, integer nanoseconds) from its
  DefaultExperiment start to its stop time at its own ``osp:FixedStepAlgorithm`` step, ending without error with
  finite plant outputs, and equal to this package's master running the same file with Jacobi coupling at the
  same step (the algorithm libcosim's fixed-step master uses).
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.master.master import DEFAULT_STEP

TIGHT_RTOL, TIGHT_ATOL = 1e-9, 1e-12
ENGINES_RTOL = 1e-9
"""libcosim against the master's Jacobi on the same file: both evaluate the same FMU code in the same order with
the same inputs, so they differ only by rounding in the exchanged doubles (measured < 1e-12 relative over 16 s;
1e-9 leaves room for a libm that rounds differently, and is far below any coupling error, ~1e-4 at 1 ms)."""
SSD_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
          "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}


@dataclass
class Check:
    subject: str
    what: str
    ok: bool
    detail: str = ""
    skipped: bool = False
    data: dict = field(default_factory=dict)  # the check's numbers (validate --json), e.g. libcosim's reach

    def line(self) -> str:
        mark = "skip" if self.skipped else "ok  " if self.ok else "FAIL"
        return f"{mark} {self.what:12s} {self.subject}" + (f": {self.detail}" if self.detail else "")

    def as_dict(self) -> dict:
        return {"what": self.what, "ok": self.ok, "skipped": self.skipped, "detail": self.detail,
                "data": self.data}


@dataclass
class Report:
    folder: Path
    checks: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        ran = [c for c in self.checks if not c.skipped]
        return bool(ran) and all(c.ok for c in ran)

    def add(self, subject, what, ok, detail="", data=None, *, skipped=False) -> Check:
        c = Check(subject, what, bool(ok), detail, skipped, dict(data or {}))
        self.checks.append(c)
        return c

    def as_dict(self) -> dict:
        """``{"folder", "ok", "passed", "failed", "skipped", "files": {file: {"ok", "checks": [...]}}}``."""
        files: dict[str, dict] = {}
        for c in self.checks:
            entry = files.setdefault(c.subject, {"ok": True, "checks": []})
            entry["checks"].append(c.as_dict())
            entry["ok"] = entry["ok"] and (c.ok or c.skipped)
        return {"folder": str(self.folder), "ok": self.ok,
                "passed": sum(c.ok and not c.skipped for c in self.checks),
                "failed": sum(not c.ok and not c.skipped for c in self.checks),
                "skipped": sum(c.skipped for c in self.checks), "files": files}


def archive_problem(path: Path, member: str) -> str | None:
    """Why ``path`` is not a safe, readable archive holding ``member`` (garbage, truncated, a member that would be
    extracted outside it, ``member`` missing or corrupt), or None."""
    from cosim.master.ssp import escaping_member

    try:
        with zipfile.ZipFile(path) as zf:
            unsafe = escaping_member(zf.namelist())
            if unsafe is not None:
                return f"unsafe archive: member '{unsafe}' would be extracted outside it (zip slip)"
            if member not in zf.namelist():
                return f"not a valid archive: it holds no {member}"
            bad = zf.testzip()
            if bad is not None:
                return f"corrupt archive: member {bad} fails its CRC check"
    except zipfile.BadZipFile as exc:
        return f"not a valid archive (zip): {_one_line(exc)}"
    except OSError as exc:
        return f"cannot read the file: {exc.strerror or _one_line(exc)}"
    except Exception as exc:  # zlib errors of a damaged member
        return f"corrupt archive: {_one_line(exc)}"
    return None


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _guarded(check, *args) -> tuple:
    """``check(*args)``, an unexpected exception turned into a failed check naming it (validate goes on)."""
    try:
        return check(*args)
    except Exception as exc:  # noqa: BLE001 - one file's problem must not stop the others' checks
        return False, f"check failed: {_one_line(exc)}"


def check_fmi(fmu: Path) -> tuple[bool, str]:
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    return not problems, "; ".join(problems)


def _fmi_version(zf: zipfile.ZipFile) -> str:
    from xml.etree import ElementTree

    return ElementTree.fromstring(zf.read("modelDescription.xml")).get("fmiVersion", "")


def fmi_version_of(fmu: Path) -> str:
    """The ``fmiVersion`` of an FMU archive's modelDescription.xml ("2.0", "3.0"); "" for a file that is none."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            return _fmi_version(zf)
    except Exception:  # noqa: BLE001 - an unreadable file: its own checks report why
        return ""


def ssp_fmi_versions(ssp: Path) -> set[str]:
    """The ``fmiVersion`` of every FMU an SSP archive holds ("" for a member that is no readable FMU)."""
    import io

    versions = set()
    with zipfile.ZipFile(ssp) as zf:
        for name in zf.namelist():
            if name.lower().endswith(".fmu"):
                try:
                    with zipfile.ZipFile(io.BytesIO(zf.read(name))) as inner:
                        versions.add(_fmi_version(inner))
                except Exception:  # noqa: BLE001 - an unreadable member: ssp-schema reports it
                    versions.add("")
    return versions


def check_binaries(fmu: Path) -> tuple[bool, str, dict]:
    """Which platforms the FMU holds binaries for, the newest glibc symbol version each Linux binary needs (read
    from the ELF file: the oldest glibc it loads on) and whether it carries ``sources/``; fails when this machine's
    platform has no binary. Data: ``{"platforms": [...], "glibc": {platform: "2.17"}, "sources": bool}``."""
    import tempfile

    from fmpy import platform, platform_tuple

    from fmus.native.binaries import glibc_versions

    glibc: dict[str, str] = {}
    with zipfile.ZipFile(fmu) as zf:
        names = zf.namelist()
        # FMI 3.0 names its platform folders <arch>-<os> (x86_64-linux), FMI 2.0 <os><bits> (linux64)
        host_platform = platform_tuple if _fmi_version(zf) == "3.0" else platform
        platforms = sorted({n.split("/")[1] for n in names
                            if n.startswith("binaries/") and n.count("/") >= 2 and not n.endswith("/")})
        for plat in platforms:
            libs = [n for n in names if n.startswith(f"binaries/{plat}/") and n.endswith(".so")]
            if not libs:
                continue
            with tempfile.TemporaryDirectory() as tmp:
                try:
                    needed = glibc_versions(zf.extract(libs[0], tmp))
                except ValueError:  # not a 64-bit little-endian ELF file: nothing to say
                    needed = []
            if needed:
                glibc[plat] = ".".join(map(str, needed[-1]))
    data = {"platforms": platforms, "glibc": glibc, "sources": any(n.startswith("sources/") for n in names)}
    detail = ", ".join(f"{p} (glibc >= {glibc[p]})" if p in glibc else p for p in platforms) or "no binaries"
    detail += "; sources/ included" if data["sources"] else ""
    if host_platform not in platforms:
        return False, f"no binary for this platform ({host_platform}): {detail}", data
    return True, detail, data


def run_cross_check(fmu: Path, data: Path | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """(result, reference, options) of a fresh FMPy run of ``fmu`` against its cross-check files (those of the FMU
    ``data`` instead: an FMI 3.0 twin run on its FMI 2.0 twin's inputs)."""
    from fmpy import simulate_fmu
    from fmpy.util import read_csv, read_ref_opt_file

    stem = Path(data or fmu).with_suffix("")
    opts = read_ref_opt_file(f"{stem}_ref.opt")
    reference = read_csv(f"{stem}_ref.csv")
    in_path = Path(f"{stem}_in.csv")
    inputs = read_csv(str(in_path)) if in_path.is_file() else None
    result = simulate_fmu(str(fmu), start_time=opts["StartTime"], stop_time=opts["StopTime"],
                          output_interval=opts["StepSize"], relative_tolerance=opts["RelTol"], input=inputs,
                          output=list(reference.dtype.names[1:]))
    return result, reference, opts


def check_cross_check(fmu: Path) -> tuple[bool, str]:
    from fmpy.cross_check import validate_result

    import warnings

    result, reference, opts = run_cross_check(fmu)
    with warnings.catch_warnings():  # FMPy 0.3.32 imports a deprecated scipy.ndimage namespace here
        warnings.simplefilter("ignore", DeprecationWarning)
        problem = validate_result(result=result, reference=reference, t_start=opts["StartTime"],
                                  t_stop=opts["StopTime"])
    if problem:
        return False, f"FMPy cross-check band: {problem}"
    if len(result) != len(reference) or not np.array_equal(result["time"], reference["time"]):
        return False, f"time grid differs from the reference ({len(result)} vs {len(reference)} samples)"
    worst, worst_name = 0.0, ""
    for name in reference.dtype.names[1:]:
        a, b = result[name], reference[name]
        if not np.allclose(a, b, rtol=TIGHT_RTOL, atol=TIGHT_ATOL):
            err = float(np.max(np.abs(a - b)))
            return False, f"{name} differs from the reference by up to {err:.3g} (allclose rtol={TIGHT_RTOL})"
        err = float(np.max(np.abs(a - b)))
        if err >= worst:
            worst, worst_name = err, name
    return True, f"{len(result)} samples, max |result - reference| = {worst:.2g} ({worst_name})"


def ssd_facts(ssp: Path) -> dict:
    """What validate reads from an archive's SystemStructure.ssd itself: ``units`` ({(component, connector):
    unit} of the Real connectors that declare one), ``start``, ``stop`` (s, DefaultExperiment) and ``step`` (s, the
    ``osp:FixedStepAlgorithm baseStepSize``; None if absent)."""
    from xml.etree.ElementTree import fromstring

    with zipfile.ZipFile(ssp) as zf:
        root = fromstring(zf.read("SystemStructure.ssd"))
    units, connectors = {}, {}
    for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", SSD_NS):
        connectors[comp.get("name")] = {conn.get("name") for conn in comp.iterfind("ssd:Connectors/ssd:Connector",
                                                                                  SSD_NS)}
        for conn in comp.iterfind("ssd:Connectors/ssd:Connector", SSD_NS):
            real = conn.find("ssc:Real", SSD_NS)
            if real is not None and real.get("unit") is not None:
                units[(comp.get("name"), conn.get("name"))] = real.get("unit")
    exp = root.find("ssd:DefaultExperiment", SSD_NS)
    algo = None if exp is None else exp.find(".//osp:FixedStepAlgorithm", SSD_NS)

    def number(element, name):
        raw = None if element is None else element.get(name)
        return None if raw is None else float(raw)

    return {"units": units, "connectors": connectors, "start": number(exp, "startTime") or 0.0,
            "stop": number(exp, "stopTime"), "step": number(algo, "baseStepSize")}


def check_ssp(ssp: Path) -> tuple[bool, str]:
    from fmpy import read_model_description
    from fmpy.ssp.ssd import read_ssd

    try:
        ssd = read_ssd(str(ssp), validate=True)
    except Exception as exc:  # the schema validation raises with the problems listed
        return False, f"SSP schema: {_one_line(exc)}"
    units = ssd_facts(ssp)["units"]
    problems = []
    with zipfile.ZipFile(ssp) as zf:
        names = set(zf.namelist())
        for comp in ssd.system.elements:
            if comp.source not in names:
                problems.append(f"{comp.name}: {comp.source} is not in the archive")
                continue
            try:
                with zf.open(comp.source) as f:
                    md = read_model_description(f)
            except Exception as exc:  # a garbage or truncated FMU inside the archive
                problems.append(f"{comp.name}: {comp.source} is not a readable FMU ({_one_line(exc)})")
                continue
            variables = {v.name: v for v in md.modelVariables}
            for conn in comp.connectors:
                v = variables.get(conn.name)
                if v is None:
                    problems.append(f"{comp.name}.{conn.name}: no such variable in {comp.source}")
                    continue
                if v.causality != conn.kind:
                    problems.append(f"{comp.name}.{conn.name}: connector kind {conn.kind}, variable {v.causality}")
                declared = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
                written = units.get((comp.name, conn.name))
                # SSP: a connector without a unit has the FMU's; only an explicit other unit is a mismatch (one
                # rule for FMI 2.0's Real and FMI 3.0's Float64: the type is not looked at)
                if written is not None and written != declared:
                    problems.append(f"{comp.name}.{conn.name}: connector unit {written!r}, the FMU declares "
                                    f"{declared!r}")
    return not problems, "; ".join(problems) or f"{len(ssd.system.elements)} components, " \
                                                 f"{len(ssd.system.connections)} connections, units as declared"


class LibcosimStopped(RuntimeError):
    """libcosim ended before the requested time; ``reached`` is its last time (s)."""

    def __init__(self, reached: float, message: str):
        super().__init__(message)
        self.reached = reached


def run_libcosim(ssp: Path, seconds: float | None = None, step: float | None = None,
                 outputs=("Pe2", "Vdc", "dw")):
    """Run ``ssp`` in libcosim for ``seconds`` (default: to the file's stop time) at ``step`` s (default: the
    file's ``osp:FixedStepAlgorithm`` step, else the master's default step); returns (times s, {output: values}) of the plant after each
    macro step."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    if seconds is None or step is None:
        facts = ssd_facts(ssp)
        seconds = facts["stop"] - facts["start"] if seconds is None else seconds
        step = (facts["step"] or DEFAULT_STEP) if step is None else step
    log_output_level(CosimLogLevel.ERROR)
    step_ns = int(round(step * 1e9))  # libcosim takes integer nanoseconds: a float 1e-3 would truncate to 0
    n_steps = int(round(seconds / step))
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
    plant = ex.slave_index_from_instance_name("plant")
    refs = {}
    for v in ex.slave_variables(plant):
        name = v.name.decode() if isinstance(v.name, bytes) else v.name
        refs[name] = v.reference
    obs = CosimObserver.create_time_series(buffer_size=n_steps + 10)
    ex.add_observer(obs)
    for name in outputs:
        obs.start_time_series(plant, value_reference=refs[name], variable_type=CosimVariableType.REAL)
    if not ex.simulate_until(target_time=n_steps * step_ns):
        status = ex.status()
        raise LibcosimStopped(status.current_time * 1e-9, f"libcosim stopped early at t = "
                                                          f"{status.current_time * 1e-9:g} s: {status}")
    series = {}
    times = None
    for name in outputs:
        # from step 1: libcosimpy trims its sample arrays by counting step numbers equal to 0, which would drop a
        # real sample if step 0 were requested
        t_ns, steps, values = obs.time_series_real_samples(plant, refs[name], from_step=1, sample_count=n_steps)
        series[name] = np.asarray(values, dtype=float)
        times = np.asarray(t_ns, dtype=float) * 1e-9
    return times, series


def _not_growing(times: np.ndarray, values: np.ndarray) -> bool:
    """The signal stays bounded: its peak-to-peak over the last eighth of the run is at most that over the first
    quarter (which holds the disturbance), plus rounding (1e-9 of its size). A Jacobi loop beyond its stable step
    fails this well before it overflows; the sets here decay by 3x to 1e5x between the two windows."""
    span = times[-1] - times[0]
    early = np.ptp(values[times <= times[0] + span / 4])
    late = np.ptp(values[times >= times[-1] - span / 8])
    return bool(late <= early + 1e-9 * max(1.0, float(np.max(np.abs(values)))))


LIBCOSIM_OUTPUTS = ("Pe2", "Vdc", "dw")
"""The plant outputs the libcosim check follows (and compares with the master's Jacobi run)."""


def _is_study_system(ssp: Path) -> bool:
    """Whether the SSP file wires the study's plant (a component ``plant``, whose outputs libcosim is checked on):
    other systems (a user's own FMUs) get no libcosim check."""
    try:
        return "plant" in ssd_facts(ssp)["connectors"]
    except Exception:  # noqa: BLE001 - an unreadable file: check_libcosim reports it
        return True


def check_libcosim(ssp: Path, compare: bool = True) -> tuple[bool, str, dict]:
    """libcosim runs ``ssp`` to its stop time at its own step with finite, not growing plant outputs; with
    ``compare``, the master's Jacobi run of the same file at the same step equals it to :data:`ENGINES_RTOL`.
    Returns (ok, detail, data) with data ``stop``, ``step``, ``reached`` (s) and ``max_rel_diff``."""
    facts = ssd_facts(ssp)
    if facts["stop"] is None:
        return False, "the file gives no DefaultExperiment stopTime", {}
    step = facts["step"] or DEFAULT_STEP
    seconds = facts["stop"] - facts["start"]
    data = {"stop": facts["stop"], "step": step, "reached": None, "max_rel_diff": None}
    outputs = LIBCOSIM_OUTPUTS
    ours = None
    if compare:
        from cosim.master.compat.pythonfmu07 import before_foreign_instantiation
        from cosim.study.runner import run_ssp
        from cosim.master.ssp import read_system

        try:
            ours = run_ssp(ssp, "jacobi", step, facts["stop"])
        except Exception as exc:  # noqa: BLE001 - reported as this file's failure
            return False, f"the master's Jacobi run at {step:g} s: {_one_line(exc)}", data
        before_foreign_instantiation(read_system(ssp))  # PythonFMU 0.7.0 in one process: see that module
    try:
        times, series = run_libcosim(ssp, seconds, step, outputs)
    except Exception as exc:
        data["reached"] = getattr(exc, "reached", None)
        return False, f"libcosim at {step:g} s: {_one_line(exc)}", data
    data["reached"] = float(times[-1]) if times is not None and len(times) else 0.0
    if data["reached"] < facts["stop"] - 1e-9:
        return False, f"libcosim reached only t={data['reached']:g} s of {facts['stop']:g} s", data
    bad = [n for n, v in series.items() if not np.all(np.isfinite(v))]
    if bad:
        return False, f"non-finite plant outputs {bad}", data
    growing = [n for n, v in series.items() if not _not_growing(times, v)]
    if growing:
        return False, f"plant outputs {growing} oscillate more at the end than after the disturbance " \
                      f"(step {step:g} s too large for Jacobi?)", data
    pe2 = series["Pe2"]
    detail = f"{len(times)} steps of {step:g} s to t={times[-1]:g} s; plant.Pe2 {pe2[0]:.4f} -> {pe2[-1]:.4f} pu"
    if ours is not None:
        worst = 0.0
        for name in outputs:
            mine = np.asarray(ours.signals[f"plant.{name}"][1:])  # ours t_0..t_N, libcosim's t_1..t_N
            if mine.shape != series[name].shape:
                return False, f"libcosim gave {len(series[name])} samples, the master {len(mine)}", data
            scale = max(1.0, float(np.max(np.abs(mine))))
            err = float(np.max(np.abs(series[name] - mine))) / scale
            worst = max(worst, err)
            data["max_rel_diff"] = worst
            if not err <= ENGINES_RTOL:
                return False, f"plant.{name} differs from the master's Jacobi run by {err:.3g} (relative), " \
                              f"more than {ENGINES_RTOL:g}", data
        detail += f"; equals the master's Jacobi to {worst:.1g}"
    return True, detail, data


def validate_dir(folder: Path | str, libcosim: bool = True, log=None) -> Report:
    """Validate every FMU and SSP file in ``folder``; an unreadable file fails its own checks, the others go on."""
    folder = Path(folder)
    report = Report(folder)
    say = log or (lambda c: None)
    fmus = sorted(folder.glob("*.fmu"))
    ssps = sorted(folder.glob("*.ssp"))
    if not fmus and not ssps:
        say(report.add(str(folder), "folder", False, "no .fmu or .ssp file here (run 'upfc-cosim build' first)"))
        return report
    for fmu in fmus:
        problem = archive_problem(fmu, "modelDescription.xml")
        if problem:
            say(report.add(fmu.name, "fmi", False, problem))
            say(report.add(fmu.name, "binaries", False, "not run: the FMU cannot be read", skipped=True))
            say(report.add(fmu.name, "cross-check", False, "not run: the FMU cannot be read", skipped=True))
            continue
        say(report.add(fmu.name, "fmi", *_guarded(check_fmi, fmu)))
        say(report.add(fmu.name, "binaries", *_guarded(check_binaries, fmu)))
        if Path(f"{fmu.with_suffix('')}_ref.csv").is_file():
            say(report.add(fmu.name, "cross-check", *_guarded(check_cross_check, fmu)))
        else:
            say(report.add(fmu.name, "cross-check", False, "no cross-check data beside the FMU"))
    for ssp in ssps:
        problem = archive_problem(ssp, "SystemStructure.ssd")
        schema = report.add(ssp.name, "ssp-schema", False, problem) if problem else \
            report.add(ssp.name, "ssp-schema", *_guarded(check_ssp, ssp))
        say(schema)
        # the SSP file's own FMUs: an FMI 3.0 FMU elsewhere in the folder does not keep an FMI 2.0 system from libcosim
        fmi3 = schema.ok and any(v.startswith("3") for v in ssp_fmi_versions(ssp))
        if libcosim and fmi3:   # libcosim (0.0.6) imports FMI 2.0 only
            say(report.add(ssp.name, "libcosim", False, "not run: libcosim imports FMI 2.0 FMUs only, these are "
                           "FMI 3.0", {"not_run": "fmi3"}, skipped=True))
        elif libcosim and schema.ok and not _is_study_system(ssp):
            say(report.add(ssp.name, "libcosim", False, "not run: the libcosim comparison follows the study's plant "
                           f"outputs ({', '.join('plant.' + n for n in LIBCOSIM_OUTPUTS)}); this system has no plant",
                           {"not_run": "no study plant"}, skipped=True))
        elif libcosim and schema.ok:
            say(report.add(ssp.name, "libcosim", *_guarded(check_libcosim, ssp)))
        elif libcosim:  # libcosim is not given a file that failed the checks above (it may crash on it)
            say(report.add(ssp.name, "libcosim", False, "not run: the file failed ssp-schema", skipped=True))
    return report
