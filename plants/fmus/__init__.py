"""The project's own FMUs: FMI 2.0 co-simulation models built from C sources with FMPy's tools.

Each model is a short C file of its equations (``dc_motor.c``, ``tank.c``) around one core
(``slave_core.c``: RK4 in sub-steps of at most ``max_step``) and an FMI 2.0 or 3.0 slave
(``fmi2_slave.c``, ``fmi3_slave.c``; the FMI 3.0 functions it does not support are generated
from the standard's header). Its variables are declared once, here: :func:`build` writes the
``modelDescription.xml`` and the C header ``model.h`` from the same list, then compiles the binary
for this platform with FMPy's CMake project (:func:`fmpy.build.create_cmake_settings`), so an FMU
needs nothing from outside but a C compiler.

* ``dc_motor``: the geared DC motor of the V-Tiger paper's section 4 (the physics of
  :class:`plants.dc_motor.DCMotor`; ``plant=fmu_dc_motor`` adds its PWM, ADC and noise);
* ``tank``: a pump-filled, gravity-drained tank with a valve dead band (``plant=fmu_tank``), a
  nonlinear plant for M-VRFT-D.

``python -m plants.fmus build dc_motor`` writes ``dc_motor.fmu`` (``--fmi 3``: an FMI 3.0 one);
``plant.path: example:dc_motor`` (``example:dc_motor:fmi3``) builds it once into the user's cache
(:func:`example`).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from methods.core.errors import ConfigError

__all__ = ["MODELS", "Model", "Variable", "build", "example"]

SOURCES = Path(__file__).parent
#: The slave sources every FMU is built with (the FMI 2.0 or 3.0 one is compiled, the core in both).
SLAVE_FILES = ("slave_core.c", "fmi2_slave.c", "fmi3_slave.c")


@dataclass(frozen=True)
class Variable:
    """One real variable of a model: ``causality`` is input, output, parameter or local."""

    name: str
    causality: str
    unit: str
    start: float | None
    description: str


@dataclass(frozen=True)
class Model:
    """A model's C file, its number of states and its variables (value reference = position)."""

    name: str
    description: str
    states: int
    variables: tuple[Variable, ...]
    step: float  # the default communication step (DefaultExperiment)

    @property
    def guid(self) -> str:
        """A GUID that changes whenever the variables or any C source changes."""
        digest = hashlib.sha256(repr(self).encode())
        for file in (f"{self.name}.c", *SLAVE_FILES):
            digest.update((SOURCES / file).read_bytes())
        return str(uuid.UUID(digest.hexdigest()[:32]))


def _p(name: str, unit: str, start: float, what: str) -> Variable:
    return Variable(name, "parameter", unit, start, what)


MAX_STEP = _p("max_step", "s", 5e-4, "longest RK4 sub-step of a communication step")

MODELS = {
    "dc_motor": Model("dc_motor", "Geared DC motor (V-Tiger paper, section 4): speed and angle", 4, (
        Variable("u", "input", "V", 0.0, "armature voltage"),
        Variable("speed", "output", "rpm", None, "output-shaft speed after the F/V converter"),
        Variable("shaft_speed", "output", "rpm", None, "output-shaft speed"),
        Variable("angle", "output", "deg", None, "output-shaft angle"),
        _p("gain", "rpm/V", 25.0, "output-shaft rpm per volt beyond the friction voltage"),
        _p("tau_elec", "s", 0.003, "armature L/R"),
        _p("tau_mech", "s", 0.2, "mechanical time constant"),
        _p("tau_fv", "s", 0.1, "F/V converter smoothing"),
        _p("friction_v", "V", 0.4, "Coulomb friction as an input dead band"),
        MAX_STEP), step=0.01),
    "tank": Model("tank", "Pump-filled tank drained through an outlet, with a valve dead band", 1, (
        Variable("u", "input", "%", 0.0, "pump command"),
        Variable("level", "output", "cm", None, "water level"),
        Variable("outflow", "output", "cm3/s", None, "outflow through the outlet"),
        _p("area", "cm2", 10.0, "tank cross-section"),
        _p("outlet", "cm2", 0.1, "outlet cross-section"),
        _p("k_pump", "cm3/(s.%)", 0.5, "pump flow per percent beyond the dead band"),
        _p("dead_band", "%", 15.0, "pump command that moves no water"),
        _p("height", "cm", 40.0, "tank height (above it the water spills)"),
        _p("level_start", "cm", 0.0, "level at the start"),
        _p("max_step", "s", 0.01, "longest RK4 sub-step of a communication step")), step=0.2),
}


def _model(name: str) -> Model:
    if name not in MODELS:
        raise ConfigError("model", f"{name!r} is not one of the project's FMUs ({', '.join(MODELS)})")
    return MODELS[name]


def _variables(model: Model, fmi: int) -> list[str]:
    rows = []
    for vr, v in enumerate(model.variables):
        kind = {"input": 'variability="continuous"', "output": 'variability="continuous"',
                "parameter": 'variability="fixed"', "local": 'variability="continuous"'}[v.causality]
        if v.causality == "parameter":
            kind += ' initial="exact"'
        start = "" if v.start is None else f' start="{v.start!r}"'
        unit = f" unit={quoteattr(v.unit)}" if v.unit else ""
        head = (f"name={quoteattr(v.name)} valueReference=\"{vr}\" causality=\"{v.causality}\" {kind} "
                f"description={quoteattr(v.description)}")
        rows.append(f"    <ScalarVariable {head}><Real{unit}{start}/></ScalarVariable>" if fmi == 2
                    else f"    <Float64 {head}{unit}{start}/>")
    return rows


def model_description(model: Model, fmi: int = 2) -> str:
    """The ``modelDescription.xml`` of ``model`` (co-simulation; FMI 2.0 with its source files
    listed, FMI 3.0 with them in ``sources/buildDescription.xml``)."""
    units = "".join(f"<Unit name={quoteattr(u)}/>" for u in sorted({v.unit for v in model.variables if v.unit}))
    outputs = [i for i, v in enumerate(model.variables) if v.causality == "output"]
    common = (f'modelName="{model.name}" description={quoteattr(model.description)} '
              'generationTool="ddtune (plants.fmus)" variableNamingConvention="flat"')
    cs = f'modelIdentifier="{model.name}" canHandleVariableCommunicationStepSize="true"'
    if fmi == 2:
        structure = "".join(f'<Unknown index="{i + 1}"/>' for i in outputs)
        head = (f'<fmiModelDescription fmiVersion="2.0" {common} guid="{{{model.guid}}}" numberOfEventIndicators="0">\n'
                f'  <CoSimulation {cs} canBeInstantiatedOnlyOncePerProcess="false" '
                f'canNotUseMemoryManagementFunctions="true">\n'
                f'    <SourceFiles><File name="{model.name}.c"/></SourceFiles>\n  </CoSimulation>')
        tail = (f"<ModelStructure><Outputs>{structure}</Outputs><InitialUnknowns>{structure}</InitialUnknowns>"
                "</ModelStructure>")
    else:
        head = (f'<fmiModelDescription fmiVersion="3.0" {common} instantiationToken="{{{model.guid}}}">\n'
                f'  <CoSimulation {cs} providesIntermediateUpdate="false" '
                'canReturnEarlyAfterIntermediateUpdate="false"/>')
        tail = ("<ModelStructure>" + "".join(f'<Output valueReference="{i}"/>' for i in outputs)
                + "".join(f'<InitialUnknown valueReference="{i}"/>' for i in outputs) + "</ModelStructure>")
    rows = "\n".join(_variables(model, fmi) + ([] if fmi == 2 else [
        f'    <Float64 name="time" valueReference="{len(model.variables)}" causality="independent" '
        'variability="continuous" description="simulation time"/>']))
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n{head}\n  <UnitDefinitions>{units}</UnitDefinitions>\n'
            f'  <DefaultExperiment startTime="0" stepSize="{model.step!r}"/>\n  <ModelVariables>\n{rows}\n'
            f"  </ModelVariables>\n  {tail}\n</fmiModelDescription>\n")


def build_description(model: Model) -> str:
    """FMI 3.0's ``sources/buildDescription.xml``: the one C file to compile."""
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{model.name}">\n'
            f'    <SourceFileSet language="C99"><SourceFile name="{model.name}.c"/></SourceFileSet>\n'
            f"  </BuildConfiguration>\n</fmiBuildDescription>\n")


def model_header(model: Model, fmi: int = 2) -> str:
    """``model.h``: the value references, start values, GUID and slave the C model is compiled with."""
    names = "\n".join(f"#define V_{v.name} {vr}" for vr, v in enumerate(model.variables))
    start = ", ".join(repr(0.0 if v.start is None else float(v.start)) for v in model.variables)
    settable = ", ".join("1" if v.causality == "input" else "0" for v in model.variables)
    return (f"/* Generated by plants.fmus from the variables of {model.name}; do not edit. */\n"
            f'#define MODEL_GUID "{{{model.guid}}}"\n#define NV {len(model.variables)}\n#define NX {model.states}\n'
            f'#define SLAVE "fmi{fmi}_slave.c"\n'
            f"{names}\nstatic const double START[NV] = {{{start}}};\n"
            f"static const int SETTABLE_AFTER_INIT[NV] = {{{settable}}};\n")


def fmi3_stubs(header: Path, implemented: str) -> str:
    """The FMI 3.0 functions ``implemented`` (a C source) does not define, each returning an error,
    from the function types of FMPy's ``fmi3FunctionTypes.h`` (the standard's header)."""
    import re

    text = re.sub(r"/\*.*?\*/", "", header.read_text(), flags=re.S)
    done = set(re.findall(r"^[\w\s\*]*?\b(fmi3\w+)\s*\(", implemented, re.M))
    out = ["/* Generated by plants.fmus from fmi3FunctionTypes.h: what this slave does not support. */"]
    for ret, name, args in re.findall(r"typedef\s+([\w\s\*]+?)\s*(fmi3\w+)TYPE\s*\(([^;]*?)\)\s*;", text, re.S):
        if name in done:
            continue
        ret = " ".join(ret.split())
        value = {"void": "", "fmi3Status": " fmi3Error", "fmi3Instance": " NULL"}.get(ret, " 0")
        out.append(f"{ret} {name}({' '.join(args.split())}) {{ return{value}; }}")
    return "\n".join(out) + "\n"


def build(name: str, out: str | os.PathLike[str], fmi: int = 2) -> Path:
    """Build the project's FMU ``name`` (FMI ``fmi`` = 2 or 3) for this platform into the file
    ``out``; returns its path."""
    import fmpy
    from fmpy.build import create_cmake_settings

    model = _model(name)
    if fmi not in (2, 3):
        raise ConfigError("fmi", f"must be 2 or 3, got {fmi!r}")
    out = Path(out)
    c_code = Path(fmpy.__file__).parent / "c-code"
    with tempfile.TemporaryDirectory(prefix="ddtune-fmu-") as tmp:
        root, build_dir = Path(tmp) / "fmu", Path(tmp) / "build"
        (root / "sources").mkdir(parents=True)
        build_dir.mkdir()
        (root / "modelDescription.xml").write_text(model_description(model, fmi))
        (root / "sources" / "model.h").write_text(model_header(model, fmi))
        for file in (f"{name}.c", "slave_core.c", f"fmi{fmi}_slave.c"):
            shutil.copy(SOURCES / file, root / "sources" / file)
        if fmi == 3:
            (root / "sources" / "buildDescription.xml").write_text(build_description(model))
            (root / "sources" / "fmi3_stubs.h").write_text(
                fmi3_stubs(c_code / "fmi3FunctionTypes.h", (SOURCES / "fmi3_slave.c").read_text()))
        create_cmake_settings(root, build_dir)
        _cmake(["-S", str(c_code), "-B", str(build_dir)])
        _cmake(["--build", str(build_dir), "--target", "install", "--config", "Release"])
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.with_name(f".{out.name}.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            for file in sorted(root.rglob("*")):
                if file.is_file():
                    zf.write(file, file.relative_to(root).as_posix())
        part.replace(out)
    return out


def _cmake(args: list[str]) -> None:
    done = subprocess.run(["cmake", *args], capture_output=True, text=True)
    if done.returncode:
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"building the FMU failed (cmake {args[0]}): {tail[0]}")


def cache_dir() -> Path:
    """Where :func:`example` keeps the FMUs it builds (``DDTUNE_CACHE``, else ``~/.cache/ddtune``)."""
    return Path(os.environ.get("DDTUNE_CACHE") or Path.home() / ".cache" / "ddtune") / "fmus"


def example(name: str, fmi: int = 2) -> Path:
    """The project's FMU ``name`` (FMI ``fmi``), built once per version of its sources into
    :func:`cache_dir` (processes that ask at once build it once: a lock file)."""
    import fcntl

    model = _model(name)
    folder = cache_dir()
    target = folder / f"{name}-fmi{fmi}-{model.guid[:8]}.fmu"
    if target.exists():
        return target
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f".{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not target.exists():
            build(name, target, fmi)
    return target
