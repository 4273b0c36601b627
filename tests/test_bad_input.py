"""Bad input: one line naming the key or file, exit != 0, summary.json failed, MLflow run FAILED."""

from __future__ import annotations

import os

import pytest

from helpers import ROOT, cli


def failed(run, *overrides, match: str, capsys):
    doc, _ = run(*overrides, expect_fail=True)
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("error: "), err
    line = err[-1]
    assert match in line, line
    assert doc["status"] == "failed" and match in doc["error"]
    assert doc["metrics"] == {} and doc["params"] == {}
    assert run.mlflow_run(doc["mlflow_run_id"]).info.status == "FAILED"
    return line


CASES = {
    "non-numeric coefficients": (["plant=tf", "plant.num=[a,b]"], "plant.num: expected a list of numbers"),
    "improper plant": (["plant=tf", "plant.num=[1,2,3]", "plant.den=[1,1]"], "plant.num: improper"),
    "biproper plant": (["plant=tf", "plant.num=[1,0.5]", "plant.den=[1,0.2]", "plant.ts=0.01"],
                       "plant.num: the plant must be strictly proper"),
    "empty coefficient list": (["plant=tf", "plant.den=[]"], "plant.den: expected a non-empty"),
    "wrong number of gains": (["acquire.initial_params={KP:1,KI:1,KD:1,KX:2}"], "acquire.initial_params: expected gains"),
    "non-positive sampling time": (["plant.sample_time=0"], "plant.sample_time: must be a positive"),
    "discrete model at another rate": (["plant=tf", "plant.num=[0.1]", "plant.den=[1,-0.9]", "plant.ts=0.02"],
                                       "plant.ts: discrete transfer function has ts=0.02"),
    "unstable plant in open loop": (["plant=tf", "plant.den=[1,-1]", "acquire.loop=open", "data=prbs"],
                                    "acquire.loop: plant tf is unstable in open loop"),
    "unknown loop": (["acquire.loop=sideways"], "acquire.loop: must be one of closed, open"),
    "lb > ub": (["method.bounds={lb:{KP:1},ub:{KP:0}}"], "method.bounds: lb > ub for KP"),
    "unknown bound name": (["method.bounds={lb:{KX:1}}"], "method.bounds.lb: unknown parameter"),
    "rank deficient": (["controller=basis", "controller.basis=[{num:[1],den:[1,-1]},{num:[1],den:[1,-1]}]",
                        "acquire.loop=open", "data=prbs"], "not persistently exciting"),
    "unstable reference-model inverse": (["method.reference_model={num:[1,-1.5],den:[1,-0.5,0],ts:0.01}",
                                          "method.filter=none"],
                                         "method.reference_model: M(z) has zeros outside the unit circle"),
    "reference model without an inverse": (["method.reference_model={num:[1],den:[1,1],discretisation:tustin}",
                                            "method.filter=none"],
                                           "method.filter=m1m (L = M(1 - M)) cancels M^-1"),
    "unstable reference model": (["method.reference_model={num:[0.1],den:[1,-1.1],ts:0.01}"],
                                 "method.reference_model: reference model M(z) is not stable"),
    "unknown filter": (["method.filter=magic"], "method.filter: expected none, m1m, optimal"),
    "bad prefilter step": (["method.prefilter=[smooth]"], "method.prefilter[0]: unknown prefilter step"),
    "negative duration": (["data.duration=-1"], "data.duration: must be a positive number of seconds"),
    "bad saturation": (["plant.input_limits=[1,-1]"], "plant.input_limits: lower limit"),
    "half-open bounds for CMA-ES": (["optimiser=cmaes", "method.bounds={lb:{KP:0}}"],
                                    "method.bounds: CMA-ES needs finite lb and ub"),
    "destabilising initial controller": (["acquire.initial_params={KP:50,KI:0,KD:0}"],
                                         "acquire.initial_params: the initial controller does not stabilise"),
    "optimiser for an online method": (["method=frit_rls", "optimiser=cmaes", "acquire.initial_params={KP:1,KI:1,KD:0}"],
                                       "optimiser: frit_rls tunes online by recursive least squares"),
    "prefilter for an online method": (["method=frit_rls", "+method.prefilter=[remove_offset]",
                                        "acquire.initial_params={KP:1,KI:1,KD:0}"],
                                       "method.prefilter: frit_rls tunes inside the loop"),
    "zero repeats": (["acquire.repeats=0"], "acquire.repeats: must be a whole number in [1, 1000]"),
    "a method that cannot use the data": (["method=vtiger", "data=sinusoid"],
                                          "data: vtiger tunes from step-response data, and data=sinusoid is not a step"),
    "zero validation repeats": (["validate.repeats=0"], "validate.repeats: must be a whole number in [1, 1000]"),
    # sizes beyond what a run can hold, and values that overflow
    "huge sampling time": (["plant.sample_time=1e308"], "plant.sample_time: 1e+308 s is outside [1e-07, 10000] s"),
    "tiny sampling time": (["plant.sample_time=1e-9"], "plant.sample_time: 1e-09 s is outside [1e-07, 10000] s"),
    "infinite duration": (["data.duration=1e308"], "data.duration: 1e+308 s at a sampling time of 0.01 s is inf samples"),
    "too many samples": (["data.duration=1e9"], "data.duration: 1e+09 s at a sampling time of 0.01 s is 1e+11 samples, "
                                                "above the limit of 10,000,000"),
    "shorter than two samples": (["data.duration=0.001"], "data.duration: 0.001 s is shorter than two samples"),
    "huge amplitude": (["data.amplitude=1e308"], "data.amplitude: 1e+308 is beyond ±1e+12"),
    "huge offset": (["data.offset=-1e20"], "data.offset: -1e+20 is beyond ±1e+12"),
    "unstable data filter": (["data.filter={num:[1],den:[1,-1.5],ts:0.01}"],
                             "data.filter: the filter is unstable (pole radius 1.5)"),
    # the run's own keys: types and ranges (pipeline.config.schema, methods.core.checks)
    "text repeats": (["acquire.repeats=abc"], "acquire.repeats: must be a whole number in [1, 1000], got 'abc'"),
    "fractional repeats": (["acquire.repeats=1.5"], "acquire.repeats: must be a whole number in [1, 1000], got 1.5"),
    "text warm-up": (["acquire.warmup_s=abc"], "acquire.warmup_s: must be a non-negative number of seconds, got 'abc'"),
    "negative warm-up": (["acquire.warmup_s=-1"], "acquire.warmup_s: must be a non-negative number of seconds, got -1"),
    "gains not a mapping": (["acquire.initial_params=[1,2,3]"], "acquire.initial_params: must be named gains"),
    "negative validation repeats": (["validate.repeats=-1"], "validate.repeats: must be a whole number in [1, 1000], got -1"),
    "text validation repeats": (["validate.repeats=two"], "validate.repeats: must be a whole number in [1, 1000], got 'two'"),
    "unknown predictor": (["validate.predictor=oracle"], "validate.predictor: must be one of auto, virtual, periodic, spectral, parametric, none, got 'oracle'"),
    "validation reference not a mapping": (["validate.reference=7"], "validate.reference: must be a data-source config"),
    "text seed": (["seed=abc"], "seed: must be a whole number >= 0, got 'abc'"),
    "negative seed": (["seed=-1"], "seed: must be a whole number >= 0, got -1"),
    "fractional seed": (["seed=1.5"], "seed: must be a whole number >= 0, got 1.5"),
    "text plots": (["plots=maybe"], "plots: must be true or false, got 'maybe'"),
    "text strict": (["strict=2"], "strict: must be true or false, got 2"),
    "unknown artifacts option": (["artifacts=some"], "artifacts: must be one of all, minimal, got 'some'"),
    "text tracking switch": (["tracking.enabled=abc"], "tracking.enabled: must be true or false, got 'abc'"),
    "empty experiment name": (["tracking.experiment=''"], "tracking.experiment: must be a non-empty string, got ''"),
    "text tracking.required": (["tracking.required=yes"], "tracking.required: must be true or false, got 'yes'"),
    "a UI address without a scheme": (["tracking.ui_url=localhost:5001"],
                                      "tracking.ui_url: must be the UI's address, e.g. http://127.0.0.1:5001, got "
                                      "'localhost:5001'"),
    "unknown top-level key": (["+colour=red"], "colour: unknown top-level key"),
    # solver settings name their own key
    "text PSO inertia": (["method=vtiger", "optimiser=pso", "optimiser.w=abc"], "optimiser.w: must be a non-negative number, got 'abc'"),
    "text PSO particles": (["method=vtiger", "optimiser=pso", "optimiser.n_particles=abc"],
                           "optimiser.n_particles: must be a whole number in [2, 10000], got 'abc'"),
    "one PSO particle": (["method=vtiger", "optimiser=pso", "optimiser.n_particles=1"],
                         "optimiser.n_particles: must be a whole number in [2, 10000], got 1"),
    "text CMA-ES step": (["method=mvrft", "optimiser=cmaes", "optimiser.sigma0=abc"],
                         "optimiser.sigma0: must be a positive number, got 'abc'"),
    "zero CMA-ES step": (["method=mvrft", "optimiser=cmaes", "optimiser.sigma0=0"], "optimiser.sigma0: must be a positive number, got 0"),
    "text rcond": (["optimiser.rcond=abc"], "optimiser.rcond: must be a number in (0, 1], got 'abc'"),
    "negative optimiser seed": (["method=mvrft", "optimiser=cmaes", "optimiser.seed=-3"],
                                "optimiser.seed: must be a whole number >= 0, got -3"),
    # the start point and where it came from
    "start outside the bounds (defaults)": (["method=mvrft", "optimiser=cmaes",
                                             "method.bounds={lb:{KP:1,KI:0,KD:0},ub:{KP:2,KI:1,KD:1}}"],
                                            "controller.initial_params: the start point lies outside the bounds: KP = 0.6"),
    "start outside the bounds (given)": (["method=mvrft", "optimiser=cmaes", "acquire.initial_params={KP:0.8,KI:0.3,KD:0.2}",
                                          "method.bounds={lb:{KP:1,KI:0,KD:0},ub:{KP:2,KI:1,KD:1}}"],
                                         "acquire.initial_params: the start point lies outside the bounds: KP = 0.8"),
    "dead-zone start outside the bounds": (["plant=usm_load", "method=mvrft_d", "method.a0=99"],
                                           "method.a0: the start point lies outside the bounds: a = 99"),
    "FIR without gains in closed loop": (["controller=fir", "controller.order=0"],
                                         "acquire.initial_params: a closed-loop experiment needs the initial controller's "
                                         "gains, and the controller group gives none"),
    "negative FIR order": (["controller=fir", "controller.order=-1"], "controller.order: must be a whole number in [0, 1000]"),
    # config values are data, never callables
    "nested _target_": (["method.filter={_target_:shutil.copyfile,src:a,dst:b}"],
                        "method.filter: a nested _target_ ('shutil.copyfile') is not allowed"),
    "nested _target_ deeper": (["+plant.extra={inner:{_target_:os.system,command:ls}}"],
                               "plant.extra.inner: a nested _target_ ('os.system') is not allowed"),
    "a group's _target_ outside the project": (["plant._target_=builtins.dict"],
                                                "plant._target_: 'builtins.dict' is not one of the project's classes"),
    "validate.reference naming a callable": (["validate.reference={_target_:builtins.open,file:x,mode:w}"],
                                             "validate.reference._target_: 'builtins.open' is not one of the project's "
                                             "classes"),
    "a nested _target_ in a run key": (["+acquire.extra={_target_:os.system,command:ls}"],
                                       "acquire.extra: a nested _target_ ('os.system') is not allowed"),
    "delay not whole samples": (["plant.delay_s=0.005"], "plant.delay_s: 0.005 s is not a whole number of samples"),
    # sizes are bounded before anything is allocated (no hang, no MemoryError without a key)
    "delay of 6000 samples": (["plant.delay_s=60"], "plant.delay_s: 60 s is 6,000 samples of 0.01 s, above the limit "
                                                    "of 1,000"),
    "a million repeats": (["acquire.repeats=1e6"], "acquire.repeats: must be a whole number in [1, 1000]"),
    "a million validation repeats": (["validate.repeats=1e6"], "validate.repeats: must be a whole number in [1, 1000]"),
    "repeats beyond the samples' limit": (["acquire.repeats=999", "data.duration=200"],
                                          "acquire.repeats: 999 runs of 20,000 samples are 19,980,000 samples"),
    "a warm-up of 1e9 s": (["acquire.warmup_s=1e9"], "acquire.warmup_s: 1e+09 s is 100,000,000,000 samples"),
    "FIR of order 100000": (["controller=fir", "controller.order=100000"],
                            "controller.order: must be a whole number in [0, 1000]"),
    "ten million particles": (["method=vtiger", "optimiser.n_particles=1e7"],
                              "optimiser.n_particles: must be a whole number in [2, 10000]"),
    # a setting the group does not have: its key, the settings it has, the nearest one
    "a misspelt plant setting": (["+plant.nosie_std=0.1"], "plant.nosie_std: not a setting of LinearPlant (plant); its "
                                                           "settings are num, den, ts, sample_time, discretisation, "
                                                           "noise_std, seed, input_limits, input_quantum, "
                                                           "output_quantum, name, delay_s: did you mean "
                                                           "plant.noise_std?"),
    "bounds for an online method": (["method=frit_rls", "controller=pid_filtered", "+method.bounds={lb:{KP:0}}"],
                                    "method.bounds: not a setting of FRITRLS (method)"),
    # values each plant, source and method checks
    "text load switch": (["plant=usm_load", "plant.load=abc"], "plant.load: must be true or false, got 'abc'"),
    "text input resolution": (["plant=dc_motor", "plant.input_bits=abc"],
                              "plant.input_bits: must be a whole number of bits in [0, 32], got 'abc'"),
    "a 64-bit converter": (["plant=dc_motor", "plant.adc_bits=64"],
                           "plant.adc_bits: must be a whole number of bits in [0, 32], got 64"),
    "zero motor time constant": (["plant=dc_motor", "plant.tau_mech=0"], "plant.tau_mech: must be a positive number"),
    "text plant noise": (["plant.noise_std=abc"], "plant.noise_std: must be a non-negative number, got 'abc'"),
    "negative plant noise": (["plant.noise_std=-1"], "plant.noise_std: must be a non-negative number, got -1"),
    "NaN in a plant coefficient": (["plant=tf", "plant.den=[1,nan]"], "plant.den: coefficients must be finite"),
    "a zero plant numerator": (["plant=tf", "plant.num=[0]"], "plant.num: coefficients are all zero"),
    "a static-gain plant": (["plant=tf", "plant.num=[1]", "plant.den=[0,1]"],
                            "plant.num: the plant must be strictly proper (y(k) may not depend on u(k)), and this one "
                            "is biproper"),
    "a negative delay": (["plant.delay_s=-0.01"], "plant.delay_s: must be a non-negative number of seconds"),
    "text input limits": (["plant.input_limits=abc"], "plant.input_limits: expected [lo, hi], got 'abc'"),
    "a step after the end": (["data.start=100", "data.duration=5"],
                             "data.start: 100 s is not before the end of the experiment (data.duration=5 s)"),
    "text step time": (["data.start=abc"], "data.start: must be a non-negative number of seconds, got 'abc'"),
    "PRBS held for no samples": (["data=prbs", "data.hold=0"], "data.hold: must be a whole number of samples >= 1"),
    "a sinusoid without a period": (["data=sinusoid", "data.period=0"], "data.period: must be a positive number of "
                                                                        "seconds, got 0"),
    "a negative square-wave period": (["data=square", "data.period=-2"], "data.period: must be a positive number"),
    "negative overshoot limit": (["method=vtiger", "method.max_overshoot_pct=-1"],
                                 "method.max_overshoot_pct: must be a non-negative number, got -1"),
    "negative gain-margin limit": (["method=vtiger", "method.min_gain_margin_db=-3"],
                                   "method.min_gain_margin_db: must be a non-negative number, got -3"),
    "phase-margin limit beyond 180": (["method=vtiger", "method.min_phase_margin_deg=200"],
                                      "method.min_phase_margin_deg: must be a number in [0, 180], got 200"),
    "reversed search range": (["method=vtiger", "method.search_range=[2,0]"], "method.search_range: lb > ub"),
    "forgetting factor above 1": (["method=frit_rls", "controller=pid_filtered", "method.lam=1.5"],
                                  "method.lam: must be a number in (0, 1], got 1.5"),
    "negative RLS covariance": (["method=frit_rls", "controller=pid_filtered", "method.gamma=-1"],
                                "method.gamma: must be a positive number, got -1"),
    "zero CMA-ES iterations": (["method=mvrft", "optimiser=cmaes", "optimiser.max_iter=0"],
                               "optimiser.max_iter: must be a whole number in [1, 1e+06], got 0"),
    "text CMA-ES population": (["method=mvrft", "optimiser=cmaes", "optimiser.popsize=abc"],
                               "optimiser.popsize: must be a whole number in [2, 10000], got 'abc'"),
    "PSO without finite bounds": (["optimiser=pso"], "method.bounds: PSO needs finite lb and ub for every parameter"),
    "least squares for a nonlinear criterion": (["method=frit", "optimiser=least_squares"],
                                                "optimiser: least_squares solves criteria linear in the parameters"),
    "a zero derivative filter": (["controller=pid_filtered", "controller.tau=0"],
                                 "controller.tau: must be a positive number of seconds, got 0"),
    "unknown PID form": (["controller.form=weird"], "controller.form: unknown PID form 'weird'"),
    "unknown PID terms": (["controller.terms=PQ"], "controller.terms: expected a combination of P, I, D, got 'PQ'"),
    "an empty basis": (["controller=basis", "controller.basis=[]"], "controller.basis: give at least one transfer"),
    "a NaN bound": (["method.bounds={lb:{KP:nan}}"], "method.bounds.lb.KP: bound is NaN"),
    "text bound": (["method.bounds={lb:{KP:abc}}"], "method.bounds.lb.KP: expected a number, got 'abc'"),
    "reference model with a negative sampling time": (["method.reference_model={num:[1],den:[1,1],ts:-1}"],
                                                      "method.reference_model.ts: sampling time must be positive"),
    "reference model without a denominator": (["method.reference_model={num:[1]}"],
                                              "method.reference_model.den: expected a list of numbers, got None"),
    "automatic reference model at zero speed": (["reference_model@method.reference_model=auto",
                                                 "method.reference_model.speed=0"],
                                                "method.reference_model.speed: must be a positive number, got 0"),
    "missing initial gain": (["acquire.initial_params={KP:1,KI:1}"], "acquire.initial_params: expected gains "
                                                                     "['KP', 'KI', 'KD']; missing ['KD']"),
    "text initial gain": (["acquire.initial_params={KP:abc,KI:1,KD:0}"], "acquire.initial_params: expected 3 numbers"),
    "NaN initial gain": (["acquire.initial_params={KP:nan,KI:1,KD:0}"], "acquire.initial_params: gains must be finite"),
    # method=none evaluates the user's gains: they are named, not a tuner
    "given gains that diverge": (["method=none", "method.params={KP:50,KI:0,KD:0}"],
                                 "method.params: the given controller makes the loop diverge in the validation run"),
    "NaN given gains": (["method=none", "method.params={KP:nan,KI:0,KD:0}"], "method.params: gains must be finite"),
    "text validation reference amplitude": (["validate.reference={_target_:pipeline.data.sources.Step,amplitude:abc}"],
                                            "validate.reference.amplitude: must be a number, got 'abc'"),
}


@pytest.mark.parametrize("override", [
    "+hydra.callbacks.x={_target_:shutil.copyfile,src:a,dst:b}",
    "hydra.callbacks.pipeline._target_=shutil.copyfile",
    "plant._target_=builtins.dict",
    "validate.reference={_target_:builtins.open,file:x,mode:w}",
])
def test_a_command_line_callable_is_refused_before_hydra_runs_anything(override):
    """Hydra instantiates its callbacks before the project's code: the entry point refuses a
    _target_ or a callbacks change on the command line, in one line naming the key."""
    from pipeline.__main__ import refused_override

    said = refused_override(["plant=g1", override])
    key = override.lstrip("+").partition("=")[0]
    assert said is not None and said.startswith(key + ": "), said
    assert refused_override(["plant=g1", "method=vrft", "+plant.seed=3", "-m"]) is None


@pytest.mark.cli
def test_a_callback_added_on_the_command_line_never_runs(tmp_path):
    (tmp_path / "a").write_text("data")
    res = cli("pipeline", "+hydra.callbacks.x={_target_:shutil.copyfile,src:a,dst:b}", cwd=tmp_path, timeout=120)
    assert res.returncode == 1 and not (tmp_path / "b").exists()
    assert res.stderr.strip() == "error: hydra.callbacks.x: the run's callbacks cannot be changed from the command line"


@pytest.mark.parametrize("name", list(CASES))
def test_bad_config(run, capsys, name):
    overrides, match = CASES[name]
    filler = "seed=0" if any(o.startswith(("data.duration=", "seed=")) for o in overrides) else "data.duration=5"
    failed(run, *overrides, filler if not any(o.startswith("seed=") for o in overrides) else "plots=false", match=match,
           capsys=capsys)


def _csv(path, text):
    path.write_text(text)
    return path


CSV_CASES = {
    "missing": (None, "data file not found"),
    "empty": ("", "data file is empty"),
    "malformed": ('t,r,u,y\n0,1,2,3\n0.1,1,"2\n', "malformed CSV"),
    "missing column": ("t,r,u\n0,1,1\n0.1,1,1\n", "missing column(s) y"),
    "NaN": ("t,r,u,y\n0,1,1,0\n0.1,1,nan,0.1\n0.2,1,1,0.2\n", "column u row 3: nan (NaN or inf in data)"),
    "inf": ("t,r,u,y\n0,1,1,0\n0.1,1,1,inf\n0.2,1,1,0.2\n", "column y row 3: inf"),
    "mismatched lengths": ("t,r,u,y\n0,1,1,0\n0.1,1,1,0.1\n0.2,1,1\n0.3,1,1\n", "mismatched column lengths (t=4, r=4, u=4, y=2)"),
    "text in data": ("t,r,u,y\n0,1,1,0\n0.1,1,one,0.1\n", "column u row 3: not a number ('one')"),
    "non-uniform time": ("t,r,u,y\n0,1,1,0\n0.1,1,1,0.1\n0.3,1,1,0.2\n", "not uniformly sampled"),
    "runs of different lengths": ("t,r,u,y,run\n0,1,1,0,0\n0.1,1,1,0.1,0\n0,1,1,0,1\n", "runs of different lengths"),
    "runs with different references": ("t,r,u,y,run\n0,1,1,0,0\n0.1,1,1,0.1,0\n0,1,1,0,1\n0.1,2,1,0.1,1\n",
                                       "run 1 has a different reference from run 0"),
    "runs interleaved": ("t,r,u,y,run\n0,1,1,0,0\n0,1,1,0,1\n0.1,1,1,0.1,0\n0.1,1,1,0.1,1\n",
                         "the rows of each run must be consecutive"),
    "one row per run": ("t,r,u,y,run\n0,1,0.5,0.1,0\n0,1,0.5,0.1,1\n0,1,0.5,0.1,2\n",
                        "each run holds 1 sample(s)"),
    "one sample": ("t,r,u,y\n0,1,0.5,0.1\n", "needs at least 2 samples, has 1"),
    "overflowing value": ("t,r,u,y\n" + "".join(f"{i / 100},1,0.5,{1e308 if i == 50 else 0.1}\n" for i in range(200)),
                          "column y row 52: 1e+308 is beyond ±1e+12"),
    "wide layout": ("run,t0,t1,t2\n0,0.1,0.2,0.3\n1,0.1,0.2,0.3\n", "missing column(s) t, r, u, y"),
}


@pytest.mark.parametrize("name", list(CSV_CASES))
def test_bad_recorded_file(run, capsys, tmp_path, name):
    text, match = CSV_CASES[name]
    path = tmp_path / f"{name.replace(' ', '_')}.csv"
    if text is not None:
        _csv(path, text)
    line = failed(run, "plant=recorded", f"plant.path={path}", match=match, capsys=capsys)
    assert str(path) in line  # the file is named


REPLAY = "t,r\n" + "".join(f"{i / 100},{1.0 if i >= 50 else 0.0}\n" for i in range(500))

FILE_CASES = {
    "negative start": (REPLAY, ["data.start=-1"], "data.start: must be a non-negative number of seconds, got -1"),
    "text resample": (REPLAY, ["data.resample=abc"], "data.resample: must be true or false, got 'abc'"),
    "huge amplitude": (REPLAY, ["data.amplitude=1e308"], "data.amplitude: 1e+308 is beyond ±1e+12"),
    "longer than the file": (REPLAY, ["data.duration=100"], "data.duration: 100 s is longer than the file's 5 s"),
    "starts after the end": (REPLAY, ["data.start=5", "data.duration=3"],
                             "data.start: 5 s is not before the end of the experiment (data.duration=3 s)"),
    "a start beyond the samples' limit": (REPLAY, ["data.start=1e9"], "data.start: 1e+09 s before the file's 500 "
                                                                      "samples are 1e+11 samples"),
    "unknown setting": (REPLAY, ["+data.colum=r"], "data.colum: not a setting of FileSignal (data); its settings are "
                                                   "amplitude, duration, start, offset, filter, path, column, resample: "
                                                   "did you mean data.column?"),
    "missing column": (REPLAY, ["data.column=u"], "missing column(s) u; found t, r"),
    "overflowing value": (REPLAY.replace("\n2.0,1.0\n", "\n2.0,1e300\n"), [], "column r row 202: 1e+300 is beyond"),
    "another sampling time": ("t,r\n" + "".join(f"{i / 50},1\n" for i in range(100)), [],
                              "sampled at 0.02 s but the plant runs at 0.01 s: set data.resample=true"),
}


@pytest.mark.parametrize("name", list(FILE_CASES))
def test_bad_replayed_file(run, capsys, tmp_path, name):
    """``data=file`` gets the checks every source gets; a fault of the file names the file, not ``data.<path>``."""
    text, overrides, match = FILE_CASES[name]
    path = _csv(tmp_path / "replay.csv", text)
    line = failed(run, "data=file", f"data.path={path}", *overrides, match=match, capsys=capsys)
    assert f"data.{path}" not in line
    if not any(o.lstrip("+").startswith("data.") for o in overrides):
        assert line.startswith(f"error: {path}: "), line


RECORD = "t,r,u,y\n" + "".join(f"{i / 100},{1.0 if i >= 50 else 0.0},{0.5 if i >= 50 else 0.0},"
                                f"{0.3 * (1 - 0.9 ** max(i - 50, 0)) if i >= 50 else 0.0}\n" for i in range(500))

SIDECAR_CASES = {
    "a JSON array": ("[1, 2]", "expected a JSON object"),
    "not JSON": ("{initial_params", "not a JSON document"),
    "another loop": ('{"loop": "open"}', "says the data was taken in loop='open', and plant.loop='closed': set "
                                         "plant.loop=open or correct the sidecar"),
    "another sampling time": ('{"ts": 0.02}', "says ts=0.02 s, and the time column of run.csv is sampled at 0.01 s"),
    "text gains": ('{"initial_params": {"KP": "x"}}', "initial_params.KP must be a finite number, got 'x'"),
    "gains as a list": ('{"initial_params": [1, 2, 3]}', "initial_params must be a name -> value map"),
    "a negative sampling time": ('{"ts": -1}', "ts must be a positive number of seconds, got -1"),
}


@pytest.mark.parametrize("name", list(SIDECAR_CASES))
def test_bad_sidecar(run, capsys, tmp_path, name):
    """The sidecar beside a recorded CSV is checked, and never contradicts the data or the config silently."""
    text, match = SIDECAR_CASES[name]
    path = _csv(tmp_path / "run.csv", RECORD)
    (tmp_path / "run.json").write_text(text)
    line = failed(run, "plant=recorded", f"plant.path={path}", match=match, capsys=capsys)
    assert line.startswith(f"error: {tmp_path / 'run.json'}: "), line


@pytest.mark.parametrize("column", ["u", "y"])
def test_a_record_that_never_moves_is_named_for_its_column(run, capsys, tmp_path, column):
    """An all-zero column is the file's fault, not the reference model's."""
    rows = RECORD.splitlines()
    i = rows[0].split(",").index(column)
    text = "\n".join([rows[0]] + [",".join("0" if j == i else v for j, v in enumerate(r.split(","))) for r in rows[1:]])
    path = _csv(tmp_path / "still.csv", text + "\n")
    failed(run, "plant=recorded", f"plant.path={path}", match=f"{path}: column {column} is constant (0 throughout): "
                                                             "the record shows no response to tune from", capsys=capsys)


def test_recorded_without_path(run, capsys):
    failed(run, "plant=recorded", match="plant.path: no data file given", capsys=capsys)


def test_online_method_on_recorded_data(run, capsys):
    failed(run, "plant=recorded", "plant.path=x.csv", "method=frit_rls", "controller=pid_filtered",
           match="plant: frit_rls tunes online and needs a simulated plant", capsys=capsys)


@pytest.mark.cli
def test_cli_unknown_option_and_one_line_error(tmp_path):
    """In a new interpreter, as typed, and forked from the suite's warm one (tests/forked.py, which
    the other CLI tests use): the same line, exit status and stdout."""
    options = ", ".join(sorted(p.stem for p in (ROOT / "conf" / "plant").glob("*.yaml")))
    fresh, forked = (cli("pipeline", "plant=g42", cwd=tmp_path, fresh=new) for new in (True, False))
    assert fresh.returncode == 1
    assert fresh.stderr == (f"error: plant=g42: no such option of plant (did you mean plant=g4?); "
                            f"its options are {options}\n")
    assert (forked.returncode, forked.stdout, forked.stderr) == (fresh.returncode, fresh.stdout, fresh.stderr)


@pytest.mark.parametrize("typed, said", [
    ("plant.nosie_std=0.1", "error: plant.nosie_std: not a key of plant: did you mean plant.noise_std? (a new key is "
                            "+plant.nosie_std=...)"),
    ("method.filtr=none", "error: method.filtr: not a key of method: did you mean method.filter? (a new key is "
                          "+method.filtr=...)"),
    ("method=vrtf", "error: method=vrtf: no such option of method (did you mean method=vrft?); its options are "),
])
def test_a_misspelt_key_or_option_names_the_closest_in_one_line(monkeypatch, capsys, typed, said):
    """As ``python -m pipeline plant=g1 <typo>`` runs (its entry point, in this process): one line, exit 1,
    the closest key or option named, not Hydra's hint to append a new key."""
    from helpers import entry_point

    code, _, err = entry_point(monkeypatch, capsys, "plant=g1", typed)
    err = err.strip().splitlines()
    assert code == 1 and len(err) == 1 and err[0].startswith(said), err
    assert "HYDRA_FULL_ERROR" not in os.environ
    # (that a bad value is one `error:` line at the console, exit 1: tests/test_reliability.py runs such CLIs)


@pytest.mark.cli
def test_cli_sweep_with_a_failing_job_exits_nonzero_and_keeps_the_others(tmp_path):
    """A bad value in one job (also one the schema refuses, seed=abc): that job fails alone, nothing
    stays RUNNING. On joblib's worker processes, the pipeline's launcher (the default suite's one
    sweep on them)."""
    res = cli("pipeline", "-m", "plant=g1", "method=vrft", "seed=0,abc", "data.duration=3", "plots=false",
              "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", cwd=tmp_path)
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert "seed: must be a whole number >= 0, got 'abc'" in res.stderr
    assert "1 job(s) of the sweep failed" in res.stderr
    import json
    import sqlite3

    docs = [json.loads(p.read_text()) for p in sorted(tmp_path.glob("outputs/multirun/*/*/*/summary.json"))]
    assert sorted(d["status"] for d in docs) == ["failed", "ok"]
    with sqlite3.connect(tmp_path / "outputs" / "mlflow.db") as con:
        statuses = sorted(r[0] for r in con.execute("select status from runs"))
    assert statuses == ["FAILED", "FAILED", "FINISHED"]  # job 1 and the parent
