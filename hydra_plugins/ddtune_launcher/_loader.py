"""Hydra's config loader, composing each shape of job once per process (and keeping it for the next ones).

Hydra composes every job from nothing: the defaults tree, each YAML file it names, each merged in
turn (about 0.12 s for the pipeline's config, most of a small job's set-up in a sweep's worker and
most of an in-process test). What the group choices compose does not depend on the values typed
beside them: Hydra applies those afterwards, to the merged config, one by one
(``ConfigLoaderImpl._apply_overrides_to_config``). So this loader composes a *shape* (the config
name, the run mode and the overrides that are not plain values, as Hydra tells them apart) once, and
for a job of that shape applies the job's values to a copy (unpickled) with the function Hydra uses, then
sets what Hydra's composition derives from all the overrides: the override lists,
``hydra.job.override_dirname``, the working folder and the copied environment.

What this cannot reproduce exactly is composed from scratch: a sweep override (``a=1,2``), a value
for a key Hydra's composition itself reads or writes (``hydra.searchpath``, ``hydra.runtime``,
``hydra.job.env_copy``/``env_set``), a config with a search path of its own. A shape is reused only
while the config files of the search path (name, size, modification time) and the config store are
unchanged, so a config edited in the same process composes again.

A shape composed for the first time reads its files once per process too: Hydra's composition
re-reads and re-parses every YAML file and config-store entry it names, for every composition
(a third of its time). Here the repository a composition reads from hands out a copy of what an
earlier composition over the same files read (:class:`_KeptReadsRepository`), keyed like the shapes.

And a shape composed by one process is kept for the next ones (a run's command line, each worker of
a sweep, the emulator): pickled, one file per shape in ``$DDTUNE_CACHE/configs`` (default
``~/.cache/ddtune/configs``, at most :data:`MAX_FILES` files), named by a hash of everything its
composition depends on (the key above, with the versions of Python, Hydra and OmegaConf). A file
that cannot be read or unpickled is composed again and rewritten; a folder that cannot be written
only means composing each time.

It builds on Hydra's own functions (``ConfigLoaderImpl.load_configuration``, its
``_apply_overrides_to_config``, ``_parse_overrides_and_create_caching_repo`` and
``_process_config_searchpath``, ``get_overrides_dirname``, ``CachingConfigRepository``, and the
name ``hydra._internal.hydra.ConfigLoaderImpl`` for the command line: :func:`in_hydras_main`),
which is why ``hydra-core`` is pinned to 1.3.x; ``tests/test_config_cache.py`` compares every
result and error with Hydra's own loader.

(The leading underscore keeps the module out of Hydra's plugin scan, which executes every other
module of ``hydra_plugins`` again whenever it runs, as a launcher's worker does for each job: that
would empty the cache and redefine the class.)
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import importlib
import importlib.util
import io
import os
import pickle
import sys
import threading
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from hydra._internal.config_loader_impl import ConfigLoaderImpl, get_overrides_dirname
from hydra._internal.config_repository import CachingConfigRepository, IConfigRepository
from hydra.core.config_search_path import ConfigSearchPath
from hydra.core.config_store import ConfigStore
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override
from hydra.core.utils import JobRuntime
from hydra.errors import ConfigCompositionException
from hydra.plugins.config_source import ConfigResult
from hydra.types import RunMode
from omegaconf import DictConfig, open_dict
from omegaconf.errors import OmegaConfBaseException

__all__ = ["ShapeCachingConfigLoader", "in_hydras_main"]

#: Keys that Hydra's composition reads or sets after the merge: a value for one composes from scratch.
COMPOSED_BY_HYDRA = ("hydra.searchpath", "hydra.runtime", "hydra.job.env_copy", "hydra.job.env_set")

#: Shapes kept per process (the least recently used are dropped beyond this).
MAX_SHAPES = 64
#: Shapes kept on disk (the least recently written are deleted beyond this).
MAX_FILES = 256

#: Each shape's composition, pickled: a job gets it unpickled, its own copy (a sixth of a deep copy's time;
#: a config that does not pickle is kept as it is, and deep-copied).
_shapes: OrderedDict[tuple[Any, ...], bytes | DictConfig] = OrderedDict()
_lock = threading.Lock()  # (a launcher may compose from threads: joblib's threading backend)
_own_search_path: set[tuple[Any, ...]] = set()  # (shapes whose config names a search path: composed from scratch)
#: What the compositions over one set of sources (:meth:`ShapeCachingConfigLoader._sources`) have read:
#: config path → the result as read, pickled (None: no such config), kept for as many sets of sources as shapes.
_reads: OrderedDict[tuple[Any, ...], dict[str, bytes]] = OrderedDict()


class ShapeCachingConfigLoader(ConfigLoaderImpl):
    """:class:`ConfigLoaderImpl` whose :meth:`load_configuration` composes each shape once (see the module doc)."""

    @classmethod
    def of(cls, loader: ConfigLoaderImpl) -> ShapeCachingConfigLoader:
        """This loader over ``loader``'s search path and repository."""
        if isinstance(loader, cls):
            return loader
        new = cls.__new__(cls)
        new.__dict__.update(loader.__dict__)
        return new

    def load_configuration(self, config_name: str | None, overrides: list[str], run_mode: RunMode,
                           from_shell: bool = True, validate_sweep_overrides: bool = True) -> DictConfig:
        parsed = OverridesParser.create().parse_overrides(overrides=list(overrides))
        split = self._split(parsed)
        base = None if split is None else self._shape(config_name, split[0], run_mode, from_shell,
                                                      validate_sweep_overrides)
        if split is None or base is None:
            return super().load_configuration(config_name, overrides, run_mode, from_shell, validate_sweep_overrides)
        values = split[1]
        cfg = pickle.loads(base) if isinstance(base, bytes) else copy.deepcopy(base)  # (a pickle this module wrote)
        try:
            ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
        except OmegaConfBaseException as err:  # (as Hydra's load_configuration reports it)
            raise ConfigCompositionException().with_traceback(sys.exc_info()[2]) from err
        _derived(cfg, parsed)
        return cfg

    def _shape(self, config_name: str | None, shape: Sequence[Override], run_mode: RunMode, from_shell: bool,
               validate_sweep_overrides: bool) -> bytes | DictConfig | None:
        """What ``shape`` composes, pickled and kept per process; None for a config that names its own
        search path."""
        key = (self._sources(), config_name, run_mode, _job_name(), tuple(o.input_line for o in shape))
        with _lock:
            if key in _own_search_path:
                return None
            base = _shapes.get(key)
            if base is not None:
                _shapes.move_to_end(key)
                return base
        kept = _kept_file(key)
        base = _read_kept(kept)
        if base is not None:
            with _lock:
                _shapes[key] = base
            return base
        composed = super().load_configuration(config_name, [o.input_line for o in shape], run_mode, from_shell,
                                              validate_sweep_overrides)
        with _lock:
            if composed.hydra.searchpath:  # (its groups are not known to this loader's repository)
                if len(_own_search_path) >= MAX_SHAPES:
                    _own_search_path.clear()
                _own_search_path.add(key)
                return None
            base = _shapes[key] = _pickled(composed) or composed
            while len(_shapes) > MAX_SHAPES:
                _shapes.popitem(last=False)
        if isinstance(base, bytes):
            _write_kept(kept, base)
        return base

    def _parse_overrides_and_create_caching_repo(self, config_name: str | None, overrides: list[str]
                                                 ) -> tuple[list[Override], CachingConfigRepository]:
        """Hydra's step that parses the overrides and opens the composition's repository (and reads the
        primary config's search path), the repository handing out what earlier compositions read."""
        parsed = OverridesParser.create().parse_overrides(overrides=overrides)
        key = self._sources()
        with _lock:
            kept = _reads.setdefault(key, {})
            _reads.move_to_end(key)
            while len(_reads) > MAX_SHAPES:
                _reads.popitem(last=False)
        repo = _KeptReadsRepository(self.repository, kept)
        self._process_config_searchpath(config_name, parsed, repo)
        return parsed, repo

    def _split(self, parsed: Sequence[Override]) -> tuple[list[Override], list[Override]] | None:
        """(shape, values) as Hydra's defaults list tells them apart; None: compose from scratch."""
        shape, values = [], []
        for o in parsed:
            if o.is_sweep_override():
                return None
            if isinstance(o.value(), dict) or not self.repository.group_exists(o.key_or_group):
                if o.key_or_group.startswith(COMPOSED_BY_HYDRA):
                    return None
                values.append(o)
            else:
                shape.append(o)
        return shape, values

    def _sources(self) -> tuple[Any, ...]:
        """The search path, each file of its folders (``file://`` and ``pkg://``: name, size,
        modification time) and the config store."""
        out: list[Any] = []
        for element in self.config_search_path.get_path():
            out.append((element.provider, element.path))
            folder = _folder(element.path or "")
            if folder is not None:
                out.append(_files(folder))
        out.append(_store(ConfigStore.instance().repo))
        return tuple(out)


@contextlib.contextmanager
def in_hydras_main() -> Iterator[None]:
    """``@hydra.main`` composing through :class:`ShapeCachingConfigLoader` while the context lasts.

    Hydra's command line builds its loader by name (``Hydra.create_main_hydra2``) and composes twice
    before a run starts (for the run mode, then for the run); no hook of Hydra's comes before the
    first. With this loader the second composition reads no file again."""
    import hydra._internal.hydra as main_hydra

    own = main_hydra.ConfigLoaderImpl
    main_hydra.ConfigLoaderImpl = ShapeCachingConfigLoader  # type: ignore[misc]
    try:
        yield
    finally:
        main_hydra.ConfigLoaderImpl = own  # type: ignore[misc]


class _KeptReadsRepository(CachingConfigRepository):
    """Hydra's repository of one composition (each config read once, the same object each time it is
    asked for), reading a config that an earlier composition over the same sources read as a copy of
    what that one read. The configs a composition reads are its own: Hydra merges them into the
    result without copying and then edits it, so the kept reads are never handed out themselves."""

    def __init__(self, delegate: IConfigRepository, kept: dict[str, bytes]) -> None:
        # (Hydra's copies the delegate, which only a primary config's own search path changes:
        # copied then, in initialize_sources)
        self.delegate = delegate
        self.cache: dict[str, ConfigResult | None] = {}
        self._kept = kept
        self._own_sources = False

    def initialize_sources(self, config_search_path: ConfigSearchPath) -> None:
        if not self._own_sources:
            self.delegate, self._kept, self._own_sources = copy.deepcopy(self.delegate), {}, True
        super().initialize_sources(config_search_path)

    def load_config(self, config_path: str) -> ConfigResult | None:
        key = f"config_path={config_path}"  # (Hydra's cache key)
        if key not in self.cache:
            with _lock:
                kept = self._kept.get(config_path)
            if kept is not None:
                self.cache[key] = pickle.loads(kept)
            else:
                result = self.delegate.load_config(config_path=config_path)
                pickled = _pickled(result)
                if pickled is not None:
                    with _lock:
                        self._kept[config_path] = pickled
                self.cache[key] = result
        return self.cache[key]


def _derived(cfg: DictConfig, parsed: Sequence[Override]) -> None:
    """What Hydra's composition sets from all the overrides, after applying them."""
    app = [o for o in parsed if not o.is_hydra_override()]
    hc = cfg.hydra
    hc.overrides.hydra = [o.input_line for o in parsed if o.is_hydra_override()]
    hc.overrides.task = [o.input_line for o in app]
    with open_dict(hc):
        for name in hc.job.env_copy:
            hc.job.env_set[name] = os.environ[name]
    hc.runtime.cwd = os.getcwd()
    dirname = hc.job.config.override_dirname
    hc.job.override_dirname = get_overrides_dirname(overrides=app, kv_sep=dirname.kv_sep, item_sep=dirname.item_sep,
                                                    exclude_keys=dirname.exclude_keys)


def cache_folder() -> Path:
    """Where shapes are kept between processes: ``$DDTUNE_CACHE/configs``, else ``~/.cache/ddtune/configs``."""
    return Path(os.environ.get("DDTUNE_CACHE") or Path.home() / ".cache" / "ddtune") / "configs"


class _Pickler(pickle.Pickler):
    """A pickler that refers to a class by its module's current definition of it. Hydra's plugin scan
    executes the plugins' modules again (a launcher's worker does for every job), which defines
    their classes anew: a config composed before refers to a class its module no longer holds, and
    pickle refuses that class. The class of the same module and name is the same definition."""

    def reducer_override(self, obj: Any) -> Any:
        if isinstance(obj, type):
            module = sys.modules.get(obj.__module__)
            current = getattr(module, obj.__qualname__, None) if module is not None else None
            if current is not obj and isinstance(current, type) and current.__qualname__ == obj.__qualname__:
                return _class, (obj.__module__, obj.__qualname__)
        return NotImplemented


def _class(module: str, name: str) -> type:
    return getattr(importlib.import_module(module), name)


def _pickled(obj: Any) -> bytes | None:
    """``obj`` pickled (:class:`_Pickler`), or None where it does not pickle."""
    out = io.BytesIO()
    try:
        _Pickler(out, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    except (pickle.PicklingError, TypeError, AttributeError):
        return None
    return out.getvalue()


def _kept_file(key: tuple[Any, ...]) -> Path | None:
    """The file of a shape: a hash of its key, the versions of Python, Hydra and OmegaConf, and the
    config store's nodes pickled (their types too, which the key's reprs do not show: another
    version of a plugin's schema is another file)."""
    import hydra
    import omegaconf

    store = _pickled([node for _, node in _store_nodes(ConfigStore.instance().repo)])
    if store is None:
        return None
    digest = hashlib.sha256(repr((key, sys.version, hydra.__version__, omegaconf.__version__)).encode())
    digest.update(store)
    try:
        folder = cache_folder()
    except RuntimeError:  # (no home folder to keep them in: a container's user without one, say)
        return None
    return folder / f"{digest.hexdigest()[:32]}.pickle"


def _read_kept(path: Path | None) -> bytes | None:
    """The shape another process kept at ``path`` (its pickle, checked to load), or None. Only a file
    of the user's own is read (unpickling runs code: a file someone else put there is composed over)."""
    if path is None:
        return None
    try:
        with open(path, "rb") as f:
            if os.fstat(f.fileno()).st_uid != os.getuid():
                return None
            data = f.read()
        pickle.loads(data)
    except Exception:  # noqa: BLE001 - missing, unreadable or damaged: composed again
        return None
    return data


def _write_kept(path: Path | None, data: bytes) -> None:
    """Keep a shape for other processes at ``path``: written to a temporary name and renamed (complete
    or absent); the oldest files beyond :data:`MAX_FILES` deleted. A folder that cannot be written is
    left alone."""
    if path is None:
        return
    tmp = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        os.replace(tmp, path)
        files = sorted(path.parent.glob("*.pickle"), key=lambda f: f.stat().st_mtime_ns)
        for old in files[:max(0, len(files) - MAX_FILES)]:
            old.unlink(missing_ok=True)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def _folder(path: str) -> Path | None:
    """The folder of a search path's element (``file://``, a bare path or ``pkg://``; None for the
    config store's ``structured://``)."""
    if path.startswith("pkg://"):
        try:
            spec = importlib.util.find_spec(path[len("pkg://"):].replace("/", "."))
        except (ImportError, ValueError):
            return None
        locations = list(spec.submodule_search_locations or []) if spec is not None else []
        return Path(locations[0]) if locations else None
    if not path or ("://" in path and not path.startswith("file://")):
        return None
    return Path(path.removeprefix("file://")).absolute()  # (a relative one: from the process's folder)


def _files(folder: Path) -> tuple[tuple[str, int, int], ...]:
    out = []
    for dirpath, _, names in os.walk(folder):
        for name in names:
            try:
                st = os.stat(os.path.join(dirpath, name))
            except OSError:
                continue
            out.append((os.path.join(dirpath, name), st.st_size, st.st_mtime_ns))
    return tuple(sorted(out))


def _store(node: dict[str, Any]) -> tuple[tuple[str, str], ...]:
    """The config store's entries by content (a launcher's worker receives a new copy of the store with
    each job)."""
    return tuple(sorted((name, repr(value)) for name, value in _store_nodes(node)))


def _store_nodes(node: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """The config store's entries (path, ConfigNode), in path order."""
    out: list[tuple[str, Any]] = []
    for name, value in node.items():
        if isinstance(value, dict):
            out.extend(_store_nodes(value, f"{prefix}{name}/"))
        else:
            out.append((f"{prefix}{name}", value))
    return sorted(out, key=lambda item: item[0])


def _job_name() -> str | None:
    try:
        return str(JobRuntime.instance().get("name"))
    except KeyError:
        return None
