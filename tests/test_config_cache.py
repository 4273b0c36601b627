"""The shape-caching config loader (hydra_plugins/ddtune_launcher/_loader.py) composes what Hydra's
own loader composes: the same config, Hydra's node included, and the same errors."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from helpers import compose

#: Group choices, values, additions, deletions, dicts, interpolations, packages, Hydra's own keys.
OVERRIDES = [
    [],
    ["plant=g1", "seed=3"],
    ["plant=g1", "method=vrft", "plots=false", "data.duration=5", "tracking.root='/tmp/a b?c'"],
    ["plant=g1", "method=vrft", "+foo=1", "~acquire.dry_run"],
    ["experiment=table1", "case=case3", "seed=2"],
    ["plant=wood_berry", "controller=pi_diagonal", "acquire.initial_params={KP_11: 0.375, KI_11: 0.04524}"],
    ["plant=tf", "plant.num=[1]", "plant.den=[1, 2, 1]", "seed=${plant.sample_time}"],
    ["reference_model@method.reference_model=auto", "seed=1"],
    ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "hydra.job.config.override_dirname.kv_sep=:", "seed=4"],
    ["hydra.job.env_copy=[HOME]", "seed=5"],  # (a key of Hydra's composition: composed from scratch)
    ["method=mvrft_d", "optimiser.bounds.lb=[1, 1, 1]", "plant.den=[1, nan]"],
    # errors: an unknown option, a key the config lacks, a value of the wrong type, a sweep in a run
    ["plant=g42"],
    ["plant=g1", "plant.nosie_std=0.1"],
    ["plant=g1", "acquire.repeats=abc"],
    ["plant=g1", "seed=0,1"],
]


def hydras(overrides):
    """What Hydra's own loader composes."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from pipeline.config.context import config_dir

    with initialize_config_dir(version_base="1.3", config_dir=str(config_dir())):
        return hydra_compose("config", overrides=overrides, return_hydra_config=True)


def outcome(fn, overrides):
    try:
        return repr(OmegaConf.to_container(fn(overrides), resolve=False))  # (repr: NaN equals NaN)
    except Exception as err:  # noqa: BLE001 - the error is the outcome compared
        return f"{type(err).__name__}: {err}"


@pytest.mark.parametrize("overrides", OVERRIDES, ids=" ".join)
def test_a_shape_composed_again_is_what_hydra_composes(overrides):
    mine = [outcome(lambda o: compose(o, return_hydra_config=True), overrides) for _ in range(2)]  # (cold, warm)
    assert mine[0] == mine[1] == outcome(hydras, overrides)


def test_each_composition_is_a_copy_of_its_shape():
    first = compose(["plant=g1", "seed=1"])
    first.plant.sample_time = 99.0
    first.data.duration = 1
    again = compose(["plant=g1", "seed=2"])
    assert again.plant.sample_time != 99.0 and again.data.duration != 1 and again.seed == 2


def test_an_edited_config_composes_again(tmp_path):
    """A config file changed in the same process (a user's notebook, a test writing one) is read again."""
    import os

    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.types import RunMode

    from hydra_plugins.ddtune_launcher._loader import ShapeCachingConfigLoader

    (tmp_path / "plant").mkdir()
    (tmp_path / "config.yaml").write_text("defaults:\n  - plant: a\n  - _self_\nseed: 0\n")
    group = tmp_path / "plant" / "a.yaml"
    group.write_text("gain: 1\n")
    with initialize_config_dir(version_base="1.3", config_dir=str(tmp_path)):
        loader = ShapeCachingConfigLoader.of(GlobalHydra.instance().hydra.config_loader)

        def gain(*overrides):
            return loader.load_configuration("config", list(overrides), RunMode.RUN).plant.gain

        assert gain("seed=1") == 1 and gain("seed=2") == 1
        group.write_text("gain: 22\n")
        os.utime(group, ns=(group.stat().st_atime_ns, group.stat().st_mtime_ns + 10**9))
        assert gain("seed=3") == 22
        assert loader.load_configuration("config", ["seed=4"], RunMode.RUN).hydra.overrides.task == ["seed=4"]


def test_a_config_with_its_own_search_path_composes_as_hydra_does(tmp_path):
    """A group found only on the config's own ``hydra.searchpath`` is a group choice, not a value."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.types import RunMode

    from hydra_plugins.ddtune_launcher._loader import ShapeCachingConfigLoader

    main, extra = tmp_path / "main", tmp_path / "extra"
    (extra / "plant").mkdir(parents=True)
    main.mkdir()
    (main / "config.yaml").write_text(f"defaults:\n  - _self_\nseed: 0\nhydra:\n  searchpath: [file://{extra}]\n")
    (extra / "plant" / "b.yaml").write_text("gain: 3\n")
    with initialize_config_dir(version_base="1.3", config_dir=str(main)):
        loader = ShapeCachingConfigLoader.of(GlobalHydra.instance().hydra.config_loader)
        mine = [loader.load_configuration("config", ["+plant=b", f"seed={s}"], RunMode.RUN) for s in (1, 2)]
        theirs = hydra_compose("config", overrides=["+plant=b", "seed=2"], return_hydra_config=True)
    assert mine[0].plant.gain == mine[1].plant.gain == 3 and mine[1].seed == 2
    assert repr(OmegaConf.to_container(mine[1], resolve=False)) == repr(OmegaConf.to_container(theirs, resolve=False))


def test_the_sweeper_hands_its_launcher_the_caching_loader():
    """Every process that runs a sweep's jobs composes through the caching loader (it pickles)."""
    import pickle
    from types import SimpleNamespace

    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from pipeline.config.context import config_dir

    with initialize_config_dir(version_base="1.3", config_dir=str(config_dir())):
        from hydra_plugins.ddtune_launcher._loader import ShapeCachingConfigLoader
        from hydra_plugins.ddtune_launcher.sweeper import ShapeCheckedSweeper

        master = compose(["plant=g1"], return_hydra_config=True)
        sweeper = ShapeCheckedSweeper(max_batch_size=None, params=None)
        context = SimpleNamespace(config_loader=GlobalHydra.instance().config_loader(), callbacks=None)
        sweeper.setup(hydra_context=context, task_function=lambda cfg: None, config=master)
        loader = sweeper.launcher.hydra_context.config_loader
        assert isinstance(loader, ShapeCachingConfigLoader)
        job = pickle.loads(pickle.dumps(loader)).load_sweep_config(master, ["plant=g1", "seed=7"])
        assert job.seed == 7 and list(job.hydra.overrides.task) == ["plant=g1", "seed=7"]


def test_the_shapes_outlive_hydras_plugin_scan():
    """A launcher's worker scans Hydra's plugins again for each job (executing their modules anew):
    the kept shapes are not in a module it executes."""
    from hydra.core.plugins import Plugins

    import hydra_plugins
    from hydra_plugins.ddtune_launcher import _loader

    compose(["plant=g1", "seed=1"])
    kept = dict(_loader._shapes)
    Plugins._scan_all_plugins([hydra_plugins])
    assert kept and dict(_loader._shapes) == kept


#: Shapes that share most of their files (each composed once here, after nothing was read).
SHAPES = [["plant=g1"], ["plant=g2", "method=frit"], ["experiment=table1", "case=case3"],
          ["plant=wood_berry", "controller=pi_diagonal"], ["plant=g1", "hydra/launcher=joblib"]]


def test_new_shapes_read_each_file_once_and_compose_as_hydra_does(monkeypatch, tmp_path):
    """A shape composed for the first time reads only the files no earlier composition read, and
    still composes exactly what Hydra's own loader composes."""
    import collections

    from hydra._internal.core_plugins.file_config_source import FileConfigSource

    from hydra_plugins.ddtune_launcher import _loader

    reads: collections.Counter[str] = collections.Counter()
    own = FileConfigSource.load_config

    def counted(self, config_path):
        reads[config_path] += 1
        return own(self, config_path)

    monkeypatch.setenv("DDTUNE_CACHE", str(tmp_path))  # (no shape kept by another process)
    monkeypatch.setattr(_loader, "_reads", collections.OrderedDict())
    monkeypatch.setattr(_loader, "_shapes", collections.OrderedDict())
    monkeypatch.setattr(FileConfigSource, "load_config", counted)
    mine = [outcome(lambda o: compose(o, return_hydra_config=True), shape) for shape in SHAPES]
    assert reads["config"] == 1 and reads["plant/tf"] == 1 and max(reads.values()) == 1, reads
    assert mine == [outcome(hydras, shape) for shape in SHAPES]


def test_the_command_line_reads_each_config_file_once(monkeypatch, tmp_path, capsys):
    """``python -m pipeline`` composes twice before its run starts (Hydra's run mode, then the run):
    the second composition reads no file again."""
    import collections
    import signal

    from hydra._internal.core_plugins.file_config_source import FileConfigSource
    from hydra.core.global_hydra import GlobalHydra

    from hydra_plugins.ddtune_launcher import _loader
    from pipeline.__main__ import run

    reads: collections.Counter[str] = collections.Counter()
    own = FileConfigSource.load_config

    def counted(self, config_path):
        reads[config_path] += 1
        return own(self, config_path)

    monkeypatch.setenv("DDTUNE_CACHE", str(tmp_path / "cache"))  # (no shape kept by another process)
    monkeypatch.setattr(_loader, "_reads", collections.OrderedDict())
    monkeypatch.setattr(FileConfigSource, "load_config", counted)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("sys.argv", ["pipeline", "plant=g1", "method=vrft", "data.duration=5", "plots=false",
                                     "tracking.enabled=false"])
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        run()
    finally:
        GlobalHydra.instance().clear()
        for s, h in handlers.items():
            signal.signal(s, h)
    assert "\nverdict: " in capsys.readouterr().out  # (the run ran to its end)
    assert reads["config"] == 1 and max(reads.values()) == 1, reads


def _as_a_new_process(monkeypatch):
    """This process's kept shapes and reads forgotten (what the next process starts with)."""
    import collections

    from hydra_plugins.ddtune_launcher import _loader

    monkeypatch.setattr(_loader, "_reads", collections.OrderedDict())
    monkeypatch.setattr(_loader, "_shapes", collections.OrderedDict())


def _hydra_composes(monkeypatch) -> list[int]:
    """A count of the compositions Hydra's own loader makes from here on."""
    from hydra._internal.config_loader_impl import ConfigLoaderImpl

    calls = [0]
    own = ConfigLoaderImpl._load_configuration_impl

    def counted(self, *args, **kwargs):
        calls[0] += 1
        return own(self, *args, **kwargs)

    monkeypatch.setattr(ConfigLoaderImpl, "_load_configuration_impl", counted)
    return calls


def test_a_shape_another_process_composed_is_read_from_the_cache(monkeypatch, tmp_path):
    """The next process reads a kept shape instead of composing it, and gets what Hydra composes;
    a damaged file is composed again and rewritten; beyond MAX_FILES the oldest files go."""
    from hydra_plugins.ddtune_launcher import _loader

    monkeypatch.setenv("DDTUNE_CACHE", str(tmp_path))
    _as_a_new_process(monkeypatch)
    overrides = ["plant=g2", "method=frit", "seed=4"]
    first = outcome(lambda o: compose(o, return_hydra_config=True), overrides)
    assert first == outcome(hydras, overrides)
    (kept,) = (tmp_path / "configs").glob("*.pickle")
    _as_a_new_process(monkeypatch)
    calls = _hydra_composes(monkeypatch)
    again = outcome(lambda o: compose(o, return_hydra_config=True), ["plant=g2", "method=frit", "seed=5"])
    assert calls == [0] and again == first.replace("'seed': 4", "'seed': 5").replace("seed=4", "seed=5")

    kept.write_bytes(kept.read_bytes()[:100])  # (a write cut short by a full disk, say)
    _as_a_new_process(monkeypatch)
    assert outcome(lambda o: compose(o, return_hydra_config=True), overrides) == first and calls == [1]
    _as_a_new_process(monkeypatch)
    assert outcome(lambda o: compose(o, return_hydra_config=True), overrides) == first and calls == [1]

    monkeypatch.setattr(_loader, "MAX_FILES", 2)
    for shape in (["plant=g3"], ["plant=g4"], ["plant=g5"]):
        compose(shape)
    assert len(list((tmp_path / "configs").glob("*"))) == 2


def test_a_cache_folder_that_cannot_be_written_only_means_composing(monkeypatch, tmp_path):
    blocked = tmp_path / "not-a-folder"
    blocked.write_text("")
    monkeypatch.setenv("DDTUNE_CACHE", str(blocked))
    _as_a_new_process(monkeypatch)
    overrides = ["plant=g6", "seed=1"]
    assert outcome(lambda o: compose(o, return_hydra_config=True), overrides) == outcome(hydras, overrides)


def test_a_user_without_a_home_folder_composes(monkeypatch):
    """No $DDTUNE_CACHE and no home folder (a container's user without one): nothing is kept on disk,
    and the config composes as Hydra's own loader composes it."""
    from pathlib import Path

    def nowhere():
        raise RuntimeError("Could not determine home directory.")

    monkeypatch.delenv("DDTUNE_CACHE", raising=False)
    monkeypatch.setattr(Path, "home", staticmethod(nowhere))
    _as_a_new_process(monkeypatch)
    overrides = ["plant=g8", "seed=1"]
    assert outcome(lambda o: compose(o, return_hydra_config=True), overrides) == outcome(hydras, overrides)
def test_a_config_composed_before_hydras_plugin_scan_is_kept(monkeypatch):
    """Hydra's plugin scan (a launcher's worker runs it for each job) executes the plugins' modules
    again and so defines their classes anew: a config composed before it refers to classes its
    modules no longer hold, which plain pickle refuses. The loader pickles it by the classes'
    current definitions, and it comes back the same."""
    import pickle

    from hydra.core.plugins import Plugins

    import hydra_plugins
    from hydra_plugins.ddtune_launcher._loader import _pickled

    before = compose(["plant=g3", "hydra/launcher=joblib", "seed=2"], return_hydra_config=True)
    Plugins._scan_all_plugins([hydra_plugins])
    with pytest.raises(pickle.PicklingError):
        pickle.dumps(before)  # (the hazard)
    kept = pickle.loads(_pickled(before))
    assert repr(OmegaConf.to_container(kept, resolve=False)) == repr(OmegaConf.to_container(before, resolve=False))
    pickle.dumps(kept)  # (and it pickles as a launcher sends it)


def test_a_kept_shape_of_another_user_is_composed_over(monkeypatch, tmp_path):
    """Unpickling runs code: a kept file the user does not own (another user's, planted in a shared
    folder) is never read; the shape is composed and its file written anew."""
    import os

    if os.getuid() != 0:
        pytest.skip("giving a file to another user needs root")
    monkeypatch.setenv("DDTUNE_CACHE", str(tmp_path))
    _as_a_new_process(monkeypatch)
    compose(["plant=g7"])
    (kept,) = (tmp_path / "configs").glob("*.pickle")
    os.chown(kept, 12345, -1)
    _as_a_new_process(monkeypatch)
    calls = _hydra_composes(monkeypatch)
    compose(["plant=g7"])
    assert calls == [1] and kept.stat().st_uid == 0
