"""Build the typed test FMUs (src/typed2.c: FMI 2.0, src/typed3.c: FMI 3.0) with the system C compiler.

The FMI headers are FMPy's (``fmpy/c-code``). Every FMI function a wrapper does not define is generated here as a
stub from the header's ``...TYPE`` typedefs (it returns an error, NULL or nothing), because FMPy looks up every
entry point of a version when it loads an FMU. The modelDescription.xml is written from :data:`VARIABLES`, so the
C model (``src/typed_model.h``) and the description share one table of value references.

    python tests/typed_fmus/build.py OUT_DIR      # typed2.fmu and typed3.fmu into OUT_DIR
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

SRC = Path(__file__).parent / "src"
COLORS = (("red", 1), ("green", 2), ("blue", 3))
"""The Enumeration type ``Color`` of p_enum, u_enum and y_enum."""
UNITS = {"y_real": "m"}
"""Declared units (defined in UnitDefinitions, base unit m); u_real has none, so an SSP connector may give it one."""
UNIT_DEFINITIONS = '<UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit></UnitDefinitions>'

# name, value reference, causality, master type (FMI 2.0 name), start (None: calculated output)
VARIABLES = (
    ("p_real", 1, "parameter", "Real", 1.5),
    ("p_int", 2, "parameter", "Integer", 3),
    ("p_bool", 3, "parameter", "Boolean", False),
    ("p_string", 4, "parameter", "String", "hello"),
    ("p_enum", 5, "parameter", "Enumeration", 1),
    ("terminate_time", 6, "parameter", "Real", 1e300),
    ("error_time", 7, "parameter", "Real", 1e300),
    ("u_real", 11, "input", "Real", 0.0),
    ("u_int", 12, "input", "Integer", 0),
    ("u_bool", 13, "input", "Boolean", False),
    ("u_string", 14, "input", "String", ""),
    ("u_enum", 15, "input", "Enumeration", 1),
    ("y_real", 21, "output", "Real", None),
    ("y_int", 22, "output", "Integer", None),
    ("y_bool", 23, "output", "Boolean", None),
    ("y_string", 24, "output", "String", None),
    ("y_enum", 25, "output", "Enumeration", None),
)
FMI3_ONLY = (("y_f32", 26, "output", "Float32", None), ("u_f32", 27, "input", "Float32", 0.0))
"""FMI 3.0 has a Float32 pair too (y_f32 = 2 u_f32)."""
FMI3_NAMES = {"Real": "Float64", "Integer": "Int32"}
PLATFORM = {2: "linux64", 3: "x86_64-linux"}


def headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def variables(version: int):
    return VARIABLES + (FMI3_ONLY if version == 3 else ())


def build_fmu(out: Path, version: int, name: str | None = None, interface: str = "CoSimulation",
              cc: str = "cc", colors=COLORS) -> Path:
    """Compile and zip ``typed<version>.fmu`` (or ``name``) into ``out``; ``interface`` is the element the
    modelDescription declares (``ModelExchange`` makes an FMU the co-simulation master must refuse); ``colors``
    the items of its Enumeration type (other items make an FMU whose Enumerations do not connect to the others)."""
    name = name or f"typed{version}"
    work = out / f"{name}.build"
    shutil.rmtree(work, ignore_errors=True)
    binaries = work / "binaries" / PLATFORM[version]
    binaries.mkdir(parents=True)
    source = SRC / f"typed{version}.c"
    stubs = work / f"stubs{version}.c"
    stubs.write_text(stub_source(version, defined(source.read_text())))
    subprocess.run([cc, "-std=c99", "-O2", "-shared", "-fPIC", f"-I{headers()}", f"-I{SRC}",
                    f"-DFMI_MODEL_NAME={name}", "-o", str(binaries / f"{name}.so"), str(source), str(stubs), "-lm"],
                   check=True, capture_output=True, text=True)
    (work / "modelDescription.xml").write_text(model_description(version, name, interface, colors))
    fmu = out / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        for f in sorted(work.rglob("*")):
            if f.is_file() and f.suffix != ".c":
                zf.write(f, f.relative_to(work).as_posix())
    shutil.rmtree(work)
    return fmu


def defined(source: str) -> set[str]:
    """The FMI functions a C file defines (a line starting with a type and the function's name; typed3.c's
    ``ACCESSORS(Type, ...)`` lines define fmi3GetType and fmi3SetType)."""
    names = set(re.findall(r"^[A-Za-z][\w \*]*?\b(fmi[23]\w+)\s*\(", source, flags=re.M))
    for kind in re.findall(r"^ACCESSORS\((\w+),", source, flags=re.M):
        names |= {f"fmi3Get{kind}", f"fmi3Set{kind}"}
    return names


def stub_source(version: int, skip: set[str]) -> str:
    """C definitions of every ``fmi<version>`` function in FMPy's header that ``skip`` does not name."""
    text = (headers() / f"fmi{version}FunctionTypes.h").read_text()
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    out = [f'#include "fmi{version}Functions.h"', "#include <stddef.h>"]
    for ret, fn, params in re.findall(r"typedef\s+([\w \*]+?)\s*\b(fmi[23]\w+)TYPE\s*\(([^;]*?)\)\s*;", text,
                                      flags=re.S):
        if fn in skip:
            continue
        params = " ".join(params.split())
        named = [] if params in ("", "void") else [_named(p.strip(), k) for k, p in enumerate(params.split(","))]
        unused = " ".join(f"(void){n};" for _, n in named)
        params = ", ".join(d for d, _ in named) or "void"
        ret = " ".join(ret.split())
        value = {"void": "", f"fmi{version}Status": f" fmi{version}Error"}.get(ret, " NULL")
        if ret == "const char*" or ret == "const char *":
            value = ' ""'
        out.append(f"{ret} {fn}({params}) {{ {unused} return{value}; }}")
    return "\n".join(out) + "\n"


def _named(param: str, k: int) -> tuple[str, str]:
    """``(declaration, name)`` of one parameter; an unnamed one (``fmi2Byte[]``) is named ``a<k>``."""
    array = param.endswith("]")
    base = re.sub(r"\[\s*\]$", "", param).strip()
    last = base.replace("*", " ").split()[-1]
    if base.endswith("*") or re.match(r"fmi[23][A-Z]", last) or last in ("size_t", "int", "char", "double", "void",
                                                                          "const"):
        last = f"a{k}"
        base = f"{base} {last}"
    return base + ("[]" if array else ""), last


def model_description(version: int, name: str, interface: str = "CoSimulation", colors=COLORS) -> str:
    guid = "{8c4e810f-3df3-4a00-8276-176fa3c9f0%02d}" % version
    enum_type = "".join(f'<Item name="{n}" value="{v}"/>' for n, v in colors)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    if version == 2:
        lines.append(f'<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{guid}" '
                     'variableNamingConvention="flat" numberOfEventIndicators="0">')
        lines.append(_interface(interface, name, version))
        lines.append(UNIT_DEFINITIONS)
        lines.append(f'<TypeDefinitions><SimpleType name="Color"><Enumeration>{enum_type}</Enumeration>'
                     "</SimpleType></TypeDefinitions>")
    else:
        lines.append(f'<fmiModelDescription fmiVersion="3.0" modelName="{name}" instantiationToken="{guid}">')
        lines.append(_interface(interface, name, version))
        lines.append(UNIT_DEFINITIONS)
        lines.append(f'<TypeDefinitions><EnumerationType name="Color">{enum_type}</EnumerationType>'
                     "</TypeDefinitions>")
    lines.append('<DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>')
    lines.append("<ModelVariables>")
    if version == 3:
        lines.append('<Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>')
    outputs = []
    for index, (var, vr, causality, kind, start) in enumerate(variables(version), start=1):
        lines.append(_variable(version, var, vr, causality, kind, start))
        if causality == "output":
            outputs.append((index + (version == 3), vr))
    lines.append("</ModelVariables>")
    if version == 2:
        unknowns = "".join(f'<Unknown index="{i}"/>' for i, _ in outputs)
        lines.append(f"<ModelStructure><Outputs>{unknowns}</Outputs><InitialUnknowns>{unknowns}"
                     "</InitialUnknowns></ModelStructure>")
    else:
        structure = "".join(f'<Output valueReference="{vr}"/>' for _, vr in outputs)
        structure += "".join(f'<InitialUnknown valueReference="{vr}"/>' for _, vr in outputs)
        lines.append(f"<ModelStructure>{structure}</ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def _interface(interface: str, name: str, version: int) -> str:
    state = f' canGetAndSetFMU{"state" if version == 2 else "State"}="true"'
    extra = ' canHandleVariableCommunicationStepSize="true"' if interface == "CoSimulation" else ""
    return f'<{interface} modelIdentifier="{name}"{extra}{state}/>'


def _start(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _variable(version: int, var: str, vr: int, causality: str, kind: str, start) -> str:
    continuous = kind in ("Real", "Float32")
    variability = "fixed" if causality == "parameter" else ("continuous" if continuous else "discrete")
    declared = ' declaredType="Color"' if kind == "Enumeration" else ""
    declared += f' unit="{UNITS[var]}"' if var in UNITS else ""
    attrs = f'name="{var}" valueReference="{vr}" causality="{causality}" variability="{variability}"'
    if version == 2:
        body = f'<{kind}{declared}{"" if start is None else f" start={_quote(_start(start))}"}/>'
        return f"<ScalarVariable {attrs}>{body}</ScalarVariable>"
    tag = FMI3_NAMES.get(kind, kind)
    if kind == "String":
        inner = "" if start is None else f"<Start value={_quote(start)}/>"
        return f"<String {attrs}>{inner}</String>"
    return f'<{tag} {attrs}{declared}{"" if start is None else f" start={_quote(_start(start))}"}/>'


def _quote(text: str) -> str:
    from xml.sax.saxutils import quoteattr

    return quoteattr(text)


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    target.mkdir(parents=True, exist_ok=True)
    for v in (2, 3):
        print(build_fmu(target, v))
