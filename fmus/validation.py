"""Validate a build folder: every FMU against the FMI rules and its cross-check data, every SSP file against the
SSP schema and in a second FMI engine (libcosim).

``validate_dir(path)`` returns a :class:`Report`; ``report.ok`` is False if any check failed. Each check is a
:class:`Check` (subject, what, ok, detail). Checks:

* ``fmi``: ``fmpy.validation.validate_fmu`` (schema, variable names, model structure, start values, units);
* ``cross-check``: a fresh ``fmpy.simulate_fmu`` run with ``<fmu>_in.csv`` against ``<fmu>_ref.csv`` over the
  interval of ``<fmu>_ref.opt``, both with FMPy's cross-check band (``fmpy.cross_check.validate_result``) and with
  a tight ``numpy.allclose`` (rtol 1e-9, atol 1e-12: the reference comes from the same library code);
* ``ssp-schema``: ``fmpy.ssp.ssd.read_ssd(validate=True)``, every component's FMU present in the archive and every
  connector an existing variable of that FMU with the matching causality;
* ``libcosim``: the SSP file run by libcosim (``CosimExecution.from_ssp_file``, integer nanoseconds) for a few
  seconds, ending without error and with finite plant outputs.
"""
from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

TIGHT_RTOL, TIGHT_ATOL = 1e-9, 1e-12
LIBCOSIM_SECONDS = 2.0


@dataclass
class Check:
    subject: str
    what: str
    ok: bool
    detail: str = ""

    def line(self) -> str:
        return f"{'ok  ' if self.ok else 'FAIL'} {self.what:12s} {self.subject}" + (f": {self.detail}" if self.detail
                                                                                     else "")


@dataclass
class Report:
    folder: Path
    checks: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return bool(self.checks) and all(c.ok for c in self.checks)

    def add(self, subject, what, ok, detail="") -> Check:
        c = Check(subject, what, bool(ok), detail)
        self.checks.append(c)
        return c


def check_fmi(fmu: Path) -> tuple[bool, str]:
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    return not problems, "; ".join(problems)


def run_cross_check(fmu: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """(result, reference, options) of a fresh FMPy run of ``fmu`` against its cross-check files."""
    from fmpy import simulate_fmu
    from fmpy.util import read_csv, read_ref_opt_file

    stem = fmu.with_suffix("")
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


def check_ssp(ssp: Path) -> tuple[bool, str]:
    from fmpy import read_model_description
    from fmpy.ssp.ssd import read_ssd

    try:
        ssd = read_ssd(str(ssp), validate=True)
    except Exception as exc:  # the schema validation raises with the problems listed
        return False, f"SSP schema: {exc}"
    problems = []
    with zipfile.ZipFile(ssp) as zf:
        names = set(zf.namelist())
        for comp in ssd.system.elements:
            if comp.source not in names:
                problems.append(f"{comp.name}: {comp.source} is not in the archive")
                continue
            with zf.open(comp.source) as f:
                md = read_model_description(f)
            variables = {v.name: v for v in md.modelVariables}
            for conn in comp.connectors:
                v = variables.get(conn.name)
                if v is None:
                    problems.append(f"{comp.name}.{conn.name}: no such variable in {comp.source}")
                elif v.causality != conn.kind:
                    problems.append(f"{comp.name}.{conn.name}: connector kind {conn.kind}, variable {v.causality}")
    return not problems, "; ".join(problems) or f"{len(ssd.system.elements)} components, " \
                                                 f"{len(ssd.system.connections)} connections"


def run_libcosim(ssp: Path, seconds: float = LIBCOSIM_SECONDS, step: float = 1e-3,
                 outputs=("Pe2", "Vdc", "dw")):
    """Run ``ssp`` in libcosim; returns (times s, {output: values}) of the plant after each macro step."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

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
        raise RuntimeError(f"libcosim stopped early: {ex.status()}")
    series = {}
    times = None
    for name in outputs:
        # from step 1: libcosimpy trims its sample arrays by counting step numbers equal to 0, which would drop a
        # real sample if step 0 were requested
        t_ns, steps, values = obs.time_series_real_samples(plant, refs[name], from_step=1, sample_count=n_steps)
        series[name] = np.asarray(values, dtype=float)
        times = np.asarray(t_ns, dtype=float) * 1e-9
    return times, series


def check_libcosim(ssp: Path, seconds: float = LIBCOSIM_SECONDS) -> tuple[bool, str]:
    try:
        times, series = run_libcosim(ssp, seconds)
    except Exception as exc:
        return False, f"libcosim: {exc}"
    if times is None or len(times) == 0 or times[-1] < seconds - 1e-9:
        return False, f"libcosim reached only t={times[-1] if times is not None and len(times) else 0} s"
    bad = [n for n, v in series.items() if not np.all(np.isfinite(v))]
    if bad:
        return False, f"non-finite plant outputs {bad}"
    pe2 = series["Pe2"]
    return True, f"{len(times)} steps to t={times[-1]:g} s; plant.Pe2 {pe2[0]:.4f} -> {pe2[-1]:.4f} pu"


def validate_dir(folder: Path | str, libcosim: bool = True, log=None) -> Report:
    """Validate every FMU and SSP file in ``folder``."""
    folder = Path(folder)
    report = Report(folder)
    say = log or (lambda c: None)
    fmus = sorted(folder.glob("*.fmu"))
    ssps = sorted(folder.glob("*.ssp"))
    if not fmus and not ssps:
        say(report.add(str(folder), "folder", False, "no .fmu or .ssp file here (run 'upfc-cosim build' first)"))
        return report
    for fmu in fmus:
        say(report.add(fmu.name, "fmi", *check_fmi(fmu)))
        if Path(f"{fmu.with_suffix('')}_ref.csv").is_file():
            try:
                say(report.add(fmu.name, "cross-check", *check_cross_check(fmu)))
            except Exception as exc:
                say(report.add(fmu.name, "cross-check", False, f"run failed: {exc}"))
        else:
            say(report.add(fmu.name, "cross-check", False, "no cross-check data beside the FMU"))
    for ssp in ssps:
        say(report.add(ssp.name, "ssp-schema", *check_ssp(ssp)))
        if libcosim:
            say(report.add(ssp.name, "libcosim", *check_libcosim(ssp)))
    return report
