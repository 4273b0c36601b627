"""The shape of the code: import layering, one contract per kind, configs whose defaults are stated once."""

from __future__ import annotations

import inspect
import subprocess
import sys

import numpy as np
import pytest
import yaml

from helpers import CONF, ROOT, compose

LAYERS = {
    # what importing each module may bring in of the project (besides itself and its package)
    "methods.core": ("methods.core",),
    "methods.vrft, methods.mvrft, methods.frit, methods.frit_rls, methods.vtiger, methods.optim": ("methods",),
    "plants": ("methods.core", "plants"),
}


@pytest.mark.parametrize("modules", list(LAYERS))
def test_import_layering(modules):
    """core ← methods ← plants ← pipeline: a fresh interpreter imports each layer without the ones above it."""
    code = ("import sys\n" + "".join(f"import {m}\n" for m in modules.split(", ")) +
            "print('\\n'.join(sorted(m for m in sys.modules if m.split('.')[0] in ('methods', 'plants', 'pipeline'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    allowed = LAYERS[modules]
    loaded = [m for m in out.split() if m != "methods"]
    stray = [m for m in loaded if not any(m == a or m.startswith(a + ".") for a in allowed)]
    assert not stray, f"importing {modules} loads {stray}"
    assert loaded  # (the check saw the modules themselves)


def _sources(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def test_pipeline_dispatches_on_the_method_kind_only():
    """No type switch on a solver class and no attribute probing of a method in the pipeline."""
    for path in _sources("pipeline"):
        if path.name == "bench.py":  # (builds its own methods and solvers to time them)
            continue
        text = path.read_text()
        for needle in ("LeastSquares", "CMAES", "PSO(", "getattr(method",
                       "getattr(comps.method", "VTiger", "extras["):
            assert needle not in text, f"{path.relative_to(ROOT)} contains {needle!r}"


@pytest.mark.parametrize("package", ["methods", "plants", "pipeline"])
def test_modules_have_one_topic(package):
    """No module over 400 lines: a longer one holds several topics and is split by them."""
    long = {str(p.relative_to(ROOT)): n for p in _sources(package) if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long


# -- configs: each default stated once, in the YAML; the code's defaults equal it ----------------
GROUPS = ("plant", "data", "controller", "method", "optimiser")
PIPELINE_KEYS = {"controller": {"initial_params"}, "method": {"prefilter"}}
REQUIRED = {"plant/recorded": {"path": "x.csv"}, "data/file": {"path": "x.csv"},
            "plant/fmu": {"path": "example:dc_motor", "input": "u", "output": "speed", "sample_time": 0.01},
            "plant/device": {"url": "socket://127.0.0.1:9", "sample_time": 0.01, "input_limits": "[0,5]"}}


def _options():
    for group in GROUPS:
        for path in sorted((CONF / group).glob("*.yaml")):
            yield group, path.stem


def _own_file(group: str, option: str) -> tuple[dict, bool]:
    """The keys the option's own YAML sets, and whether it extends a base config of its group."""
    doc = yaml.safe_load((CONF / group / f"{option}.yaml").read_text()) or {}
    defaults = doc.pop("defaults", [])
    extends = any(isinstance(d, str) and d != "_self_" for d in defaults)
    return doc, extends


def _normal(v):
    if isinstance(v, (list, tuple)):
        return [_normal(x) for x in v]
    if isinstance(v, dict):
        return {k: _normal(x) for k, x in v.items()}
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (int, float)):
        return float(v)
    return v


def _same(a, b, where: str) -> None:
    """Equal object state (numpy arrays, random generators and nested objects compared by value)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, np.random.Generator):
        assert a.bit_generator.state == b.bit_generator.state, where
    elif isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif callable(a) and not hasattr(a, "__dict__"):
        return  # bound methods and lambdas: behaviour, not state
    elif hasattr(a, "__dict__") and not isinstance(a, type):
        assert type(a) is type(b), where
        _same(vars(a), vars(b), where)
    else:
        assert _normal(a) == _normal(b), f"{where}: {a!r} != {b!r}"


@pytest.mark.parametrize("group,option", list(_options()))
def test_config_defaults_are_the_code_defaults(group, option):
    """Every option instantiated from its YAML equals the object the code builds from its own defaults
    (plus, for a variant, the keys its file sets); every YAML key is a constructor argument."""
    from hydra.utils import get_object
    from omegaconf import OmegaConf

    cfg = compose([f"{group}={option}", *(f"{group}.{k}={v}" for k, v in REQUIRED.get(f"{group}/{option}", {}).items())])
    node = {k: v for k, v in OmegaConf.to_container(cfg[group], resolve=True).items()
            if k not in PIPELINE_KEYS.get(group, set())}
    target = get_object(node.pop("_target_"))
    params = inspect.signature(target).parameters
    dead = [k for k in node if k not in params]
    assert not dead, f"conf/{group}/{option}.yaml: keys {dead} are not arguments of {target.__name__}"
    own, extends = _own_file(group, option)
    # a variant: it extends a base of its group, or shares its target with the option named after it
    # (pi, pd, pid_velocity, pid_filtered are variants of pid)
    siblings = {p.stem for p in (CONF / group).glob("*.yaml")
                if yaml.safe_load(p.read_text()).get("_target_") == cfg[group]._target_}
    extends = extends or (target.__name__ in siblings and option != target.__name__)
    given = REQUIRED.get(f"{group}/{option}", {})
    kwargs = {k: v for k, v in node.items()
              if params[k].default is inspect.Parameter.empty or (extends and k in own) or k in given}
    extra = {"ts": 0.01} if group == "controller" else {}
    for k, v in node.items():
        if k not in kwargs:
            assert _normal(v) == _normal(params[k].default), \
                f"conf/{group}/{option}.yaml: {k} = {v!r}, but {target.__name__} defaults to {params[k].default!r}"
    _same(target(**node, **extra), target(**kwargs, **extra), f"{group}/{option}")


def test_variants_extend_their_base():
    """usm_load is usm plus the brake; G1–G9 are tf with their own name and coefficients."""
    assert _own_file("plant", "usm_load") == ({"name": "usm_load", "load": True}, True)
    for i in range(1, 10):
        own, extends = _own_file("plant", f"g{i}")
        assert extends and set(own) == {"name", "num", "den"}


def test_every_group_is_chosen_in_the_primary_config():
    """data, controller, optimiser and method are visible in conf/config.yaml; a plant overrides them."""
    doc = yaml.safe_load((CONF / "config.yaml").read_text())
    chosen = {next(iter(d)) for d in doc["defaults"] if isinstance(d, dict)}
    assert set(GROUPS) <= chosen
    cfg = compose([], return_hydra_config=True)
    choices = cfg.hydra.runtime.choices
    assert (choices.plant, choices.method, choices.data, choices.controller, choices.optimiser) == \
        ("usm_load", "mvrft_d", "sinusoid", "pid_velocity", "cmaes")
    g1 = compose(["plant=g1"], return_hydra_config=True).hydra.runtime.choices
    assert (g1.method, g1.data, g1.controller, g1.optimiser) == ("vrft", "step", "pid", "least_squares")
    assert "optimiser" not in compose(["experiment=frit_rls_1dof"])


def _readme_blocks(lang: str) -> list[str]:
    import re

    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Add a method"):text.index("## Documentation")]
    return re.findall(rf"```{lang}\n(.*?)```", section, re.S)


def test_readme_worked_example_of_a_new_method(tmp_path, monkeypatch, store):
    """The README's new method (VRFT with a Tikhonov penalty, from scratch in at most 25 lines) works
    as shown: from Python it solves the penalised normal equations, at λ = 0 it is VRFT, and through
    the pipeline with the README's YAML it gives the same gains."""
    import types

    module_src, usage = _readme_blocks("python")
    assert len(module_src.strip().splitlines()) <= 25
    assert "from methods.vrft" not in module_src  # (written from scratch, not a subclass of VRFT)
    module = types.ModuleType("methods.ridge_vrft")
    exec(compile(module_src, "methods/ridge_vrft.py", "exec"), module.__dict__)
    monkeypatch.setitem(sys.modules, "methods.ridge_vrft", module)
    ns: dict = {}  # (the usage block alone, as a user runs it: its own imports, the module from its file)
    exec(compile(usage, "README", "exec"), ns)
    plain, small, exp, m = ns["plain"], ns["small"], ns["exp"], ns["m"]
    assert np.linalg.norm(small.theta) < 0.9 * np.linalg.norm(plain.theta)
    # the penalised normal equations (ΦᵀΦ/N + λI) θ = Φᵀt/N, with Φ and t computed here from scipy alone
    from scipy import signal

    from methods.core.controllers import pid
    from methods.core.transfer import discretise

    md = discretise(np.array([1.0]), np.array([1.0, 2.0, 1.0]), 0.01, "zoh")
    one_minus_a = np.polysub(md.a[::-1], np.pad(md.b, (len(md.a) - len(md.b), 0))[::-1])[::-1]  # A − B: 1 − M = (A − B)/A
    l_e = signal.lfilter(np.convolve(one_minus_a, one_minus_a), np.convolve(md.a, md.a), exp.y)
    phi = np.column_stack([b.filter(l_e) for b in pid(0.01).basis])
    target = signal.lfilter(np.convolve(md.b, one_minus_a), np.convolve(md.a, md.a), exp.u)
    n = target.size
    expected = np.linalg.solve(phi.T @ phi / n + 1e-2 * np.eye(3), phi.T @ target / n)
    np.testing.assert_allclose(small.theta, expected, rtol=1e-6)
    zero = module.RidgeVRFT(m, ridge=0.0).tune(exp, pid(0.01), ns["LeastSquares"]())
    np.testing.assert_allclose(zero.theta, plain.theta, rtol=1e-6)  # λ = 0: VRFT with L = M(1 − M)
    # through the pipeline, with the README's YAML in a config group of its own search path
    (tmp_path / "conf" / "method").mkdir(parents=True)
    (tmp_path / "conf" / "method" / "ridge_vrft.yaml").write_text(_readme_blocks("yaml")[0])
    from helpers import Runner

    doc, _ = Runner(store, tmp_path)("plant=g1", "method=ridge_vrft", "method.ridge=0.01", "data.duration=30",
                                     "reference_model@method.reference_model=unit_second_order",
                                     f"hydra.searchpath=[file://{tmp_path / 'conf'}]")
    assert doc["status"] == "ok", doc["error"]
    assert doc["params"] == pytest.approx(small.params, rel=1e-9)


def test_a_run_without_plots_imports_neither_python_control_nor_matplotlib():
    """python-control (which imports matplotlib.pyplot) and matplotlib cost a plots=false run a third
    of its imports: the run's path samples and realises with SciPy, and plots import matplotlib.
    The same for the main job (M-VRFT-D by CMA-ES: ``cma`` imports pyplot unless kept from it),
    after which pyplot still imports."""
    code = ("import sys\nfrom pipeline import config\nfrom pipeline.stages.execute import execute\n"
            "from pipeline.stages.state import JobState\n"
            "from pathlib import Path\n"
            "for overrides in (['plant=g1', 'method=vrft', 'data.duration=10'], []):\n"
            "    run = config.load([*overrides, 'plots=false', 'tracking.enabled=false'])\n"
            "    job = JobState()\n    execute(run, Path('.'), job)\n    assert job.validation is not None\n"
            "    print(sorted({m.split('.')[0] for m in sys.modules} & {'control', 'matplotlib'}), 'cma' in sys.modules)\n"
            "import matplotlib.pyplot\nprint(matplotlib.pyplot.__name__)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-3:] == ["[] False", "[] True", "matplotlib.pyplot"], out.stdout


def test_blas_runs_one_thread_unless_the_environment_says_otherwise():
    """Importing the pipeline before NumPy sets one BLAS thread (small matrices: threads only contend
    between a sweep's jobs); a value the user set is kept."""
    import os

    code = "import pipeline, os; print(*(os.environ[k] for k in pipeline.BLAS_THREADS))"
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, env=env)
    assert out.stdout.split() == ["1", "1", "1"], out.stderr
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env={**env, "OPENBLAS_NUM_THREADS": "4"})
    assert out.stdout.split() == ["4", "1", "1"], out.stderr
