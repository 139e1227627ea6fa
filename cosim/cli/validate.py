"""`upfc-cosim validate [DIR]`: validate every FMU and SSP file in DIR; exit 1 if any check fails.

Checks (see :mod:`fmus.validation`): FMPy's full FMI validation, the cross-check data beside each FMU (FMPy's
band and a tight allclose), the SSP schema, wiring and connector units, and a run of each SSP file in libcosim to
its stop time, compared with the master's Jacobi run. A file that cannot be read fails its own checks; the others
are still checked. Passed checks go to stdout, failed ones to stderr; ``--json`` writes the per-file results as
one JSON document on stdout instead of the passed lines.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from cosim.master.errors import CosimError
from cosim.study.runner import DEFAULT_FMU_DIR


def add_arguments(parser) -> None:
    parser.add_argument("dir", nargs="?", type=Path, default=DEFAULT_FMU_DIR,
                        help=f"folder written by 'upfc-cosim build' (default {DEFAULT_FMU_DIR}): each kind's "
                             "subfolder, or a folder of FMUs and SSP files")
    from fmus.kinds import KINDS

    parser.add_argument("--kind", action="append", choices=KINDS,
                        help="validate only this kind's subfolder (repeatable; default every kind built)")
    parser.add_argument("--no-libcosim", action="store_true", help="skip the runs in libcosim")
    parser.add_argument("--json", action="store_true",
                        help="print the results per file as JSON on stdout (failures still on stderr)")


def _printer(as_json: bool, interrupt=None):
    def say(check) -> None:
        if interrupt is not None:
            interrupt.check()   # Ctrl-C: stop before the next line (a check it cut short is not a FAIL)
        if not check.ok and not check.skipped:
            print(check.line(), file=sys.stderr, flush=True)
        elif not as_json:
            print(check.line(), flush=True)
    return say


def run(args) -> int:
    from cosim.master.cache import check_environment
    from fmus.validation import validate_dir

    folders = _folders(args.dir, args.kind)
    check_environment()
    say = _printer(args.json, getattr(args, "interrupt", None))
    reports = [validate_dir(folder, libcosim=not args.no_libcosim, log=say) for folder in folders]
    summary = _summary(reports)
    line = f"validate: {summary['passed']} checks passed, {summary['failed']} checks failed" + \
           (f", {summary['skipped']} skipped" if summary["skipped"] else "")
    if args.json:
        print(json.dumps(summary, indent=1))
        print(line, file=sys.stderr)
    else:
        print(line, file=sys.stdout if summary["ok"] else sys.stderr)
    return 0 if summary["ok"] else 1


def _folders(folder: Path, kinds) -> list[Path]:
    """The folders to validate: ``folder`` itself when it holds FMUs or SSP files, else its kinds' subfolders."""
    from fmus.kinds import KINDS, kind_of

    if not folder.is_dir():
        raise CosimError(f"{folder} is not a folder (run 'upfc-cosim build --out {folder}' first)")
    own = kind_of(folder)
    if own is not None or any(folder.glob("*.fmu")) or any(folder.glob("*.ssp")):
        if kinds and own not in kinds:
            raise CosimError(f"{folder} holds {own or 'unlabelled'} FMUs, not {' or '.join(kinds)}")
        return [folder]
    built = [folder / k for k in (kinds or KINDS) if kind_of(folder / k) is not None]
    if kinds and len(built) < len(kinds):
        missing = [k for k in kinds if folder / k not in built]
        raise CosimError(f"{folder}: no {' or '.join(missing)} build in it "
                         f"(run 'upfc-cosim build --out {folder} --kind {missing[0]}')")
    return built or [folder]   # nothing built: validate_dir reports the empty folder as a FAIL


def _summary(reports) -> dict:
    """One report's dict as it is; several (one per kind) as ``{"ok", "passed", "failed", "skipped", "folders"}``."""
    dicts = [r.as_dict() for r in reports]
    if len(dicts) == 1:
        return dicts[0]
    return {"ok": all(d["ok"] for d in dicts), "folders": dicts,
            **{k: sum(d[k] for d in dicts) for k in ("passed", "failed", "skipped")}}
