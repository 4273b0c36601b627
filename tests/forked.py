"""A command as a process of its own, forked from a warm interpreter.

Most of a short CLI run is its imports: MLflow, SciPy, Hydra and pandas are about 3.5 s of CPU of the
5 s a small VRFT run takes. The suite's CLI tests check what a user sees of a process (its exit status,
stdout and stderr, files, runs, and how it takes a signal), not how it imports. So the test session
keeps one *zygote* (the xdist controller starts it for its workers; without xdist, the test process
starts its own on first use): an interpreter started as ``python -c``, with the project's modules and
their libraries imported and nothing run.

Each launch forks the zygote. The child takes the test's cwd, environment, argv and pipes. Then it runs
``python -m MODULE`` as the interpreter does (:func:`runpy._run_module_as_main`), or a console script as
its wrapper does (``sys.exit(entry_point())``). It ends as any interpreter ends: ``SystemExit``'s code,
or a traceback and 1, then the ``atexit`` handlers and the non-daemon threads. The zygote reports the
child's pid, and then its exit status.

A fork does not reproduce three things, and the tests that depend on them start a fresh interpreter
(:func:`subprocess.run` on ``sys.executable``):

- which modules a run imports;
- anything read from the environment at import time;
- a process started with a resource limit, or with a signal ignored other than SIGINT.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Imported by the zygote beyond the project's own packages: what runs import inside functions.
LIBRARIES = ("mlflow", "mlflow.tracking", "mlflow.store.tracking.sqlalchemy_store",
             "mlflow.store.artifact.local_artifact_repo", "sqlalchemy.dialects.sqlite", "scipy.signal", "pandas",
             "hydra", "matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg", "serial",
             "asyncua", "pipeline.tools.emulate", "pipeline.tools.report")
#: The project's packages whose every module the zygote imports.
PACKAGES = ("pipeline", "methods", "plants", "hydra_plugins.ddtune_launcher")


def _preload() -> None:
    import importlib
    import pkgutil

    for name in LIBRARIES:
        with contextlib.suppress(ImportError):
            importlib.import_module(name)
    for package in PACKAGES:
        root = importlib.import_module(package)
        for info in pkgutil.walk_packages(root.__path__, package + "."):
            if ".tools." in info.name or info.name.endswith(".__main__"):
                continue  # (the side commands: those a test launches are in LIBRARIES)
            with contextlib.suppress(ImportError):  # (an optional extra that is not installed)
                importlib.import_module(info.name)


def serve(path: str) -> dict:
    """The zygote's loop: it returns only in a forked child, with that child's request."""
    import gc

    _preload()
    if threading.active_count() != 1:  # (a fork copies only the thread that forks)
        raise SystemExit(f"forked: the zygote has {threading.active_count()} threads after its imports")
    gc.freeze()  # (a child never collects the imports' objects, so their pages are not copied on write)
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path + ".new")
    listener.listen(16)
    os.rename(path + ".new", path)  # (the path appears once the zygote listens)
    wake_r, wake_w = os.pipe()  # (SIGCHLD wakes the loop through this pipe)
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    parent = os.getppid()
    children: dict[int, socket.socket] = {}
    sel = selectors.DefaultSelector()
    sel.register(listener, selectors.EVENT_READ)
    sel.register(wake_r, selectors.EVENT_READ)
    while os.getppid() == parent:  # (a test process killed hard: its zygote ends too)
        for key, _ in sel.select(2.0):
            if key.fileobj is not listener:
                os.read(wake_r, 4096)
                continue
            conn, _ = listener.accept()
            msg, fds, _, _ = socket.recv_fds(conn, 1 << 20, 3)
            pid = os.fork()
            if pid == 0:
                signal.set_wakeup_fd(-1)
                signal.signal(signal.SIGCHLD, signal.SIG_DFL)
                sel.close()
                for fd in (listener.fileno(), wake_r, wake_w, *(c.fileno() for c in children.values())):
                    os.close(fd)
                for target, fd in zip((0, 1, 2), fds):
                    os.dup2(fd, target)
                    os.close(fd)
                conn.close()
                return json.loads(msg)
            for fd in fds:
                os.close(fd)
            conn.sendall(f"{pid}\n".encode())
            children[pid] = conn
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
            if pid == 0:
                break
            conn = children.pop(pid)
            with contextlib.suppress(OSError):  # (a test that stopped listening)
                conn.sendall(f"{os.waitstatus_to_exitcode(status)}\n".encode())
            conn.close()
    raise SystemExit(0)


def main(path: str) -> None:
    """The zygote's ``__main__``; in a child, the command, as ``python -m`` or its console script runs it."""
    import runpy

    request = serve(path)
    if request["sigint_ignored"]:  # (as an interpreter started so leaves it: no KeyboardInterrupt)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    namespace = sys.modules["__main__"].__dict__  # (the zygote's own names are not the command's)
    for name in [k for k in namespace if not k.startswith("__")]:
        del namespace[name]
    if "script" in request:
        from importlib.metadata import entry_points

        (entry,) = entry_points(group="console_scripts", name=request["script"])
        sys.argv = [str(Path(sys.executable).parent / request["script"]), *request["args"]]
        sys.exit(entry.load()())
    sys.argv = ["-m", *request["args"]]
    sys.path[0] = request["cwd"]
    runpy._run_module_as_main(request["module"])


#: The zygote's source, ``python -c``.
_MAIN = """
import sys
sys.path.insert(0, {tests!r})
import forked
forked.main({path!r})
"""


class Zygote:
    """The warm interpreter: the test session's (:func:`share`, started by the xdist controller and
    named to its workers by ``DDTUNE_TEST_ZYGOTE``), else one per test process, started on first use."""

    VARIABLE = "DDTUNE_TEST_ZYGOTE"
    _lock = threading.Lock()
    _proc: subprocess.Popen | None = None
    _path: str = ""

    @classmethod
    def _start(cls) -> None:
        import atexit
        import tempfile

        if cls._proc is not None:  # (this process's earlier one, gone)
            cls.stop()
        short = "/tmp" if os.path.isdir("/tmp") else None  # (a socket's path holds at most 107 bytes)
        folder = Path(tempfile.mkdtemp(prefix="ddtune-zygote-", dir=short))
        cls._path = str(folder / "sock")
        first = cls._proc is None
        with open(folder / "log", "w") as log:  # (the zygote's own errors)
            cls._proc = subprocess.Popen(
                [sys.executable, "-c", _MAIN.format(tests=str(ROOT / "tests"), path=cls._path)], cwd=ROOT,
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log)
        if first:  # (one handler stops whichever zygote is this process's at exit)
            atexit.register(cls.stop)

    @classmethod
    def _ready(cls, timeout: float = 300) -> str:
        """The socket's path, once the zygote listens there."""
        deadline = time.monotonic() + timeout
        while not os.path.exists(cls._path):
            if (cls._proc is not None and cls._proc.poll() is not None) or time.monotonic() > deadline:
                log = Path(cls._path).with_name("log")
                raise RuntimeError(f"forked: the zygote did not start: {log.read_text()[-2000:] if log.exists() else ''}")
            time.sleep(0.05)
        return cls._path

    @classmethod
    def share(cls) -> None:
        """Start the session's zygote in the background, for this process and those it starts."""
        with cls._lock:
            cls._start()
            os.environ[cls.VARIABLE] = cls._path

    @classmethod
    def address(cls) -> str:
        with cls._lock:
            if not cls._path:
                if os.environ.get(cls.VARIABLE):
                    cls._path = os.environ[cls.VARIABLE]
                else:
                    cls._start()
            elif cls._proc is not None and cls._proc.poll() is not None:
                cls._start()  # (this process's own, gone: another)
            return cls._ready()

    @classmethod
    def stop(cls) -> None:
        if cls._proc is None:
            return
        if cls._proc.poll() is None:
            cls._proc.kill()
            cls._proc.wait(30)  # (reaped, so that its CPU and its children's count in this process's)
        shutil.rmtree(Path(cls._path).parent, ignore_errors=True)  # (its socket and log: nothing left in /tmp)


class Forked:
    """The part of :class:`subprocess.Popen` the tests use, for ``python -m MODULE ARGS`` (or, with
    ``script``, the console script of that name; with ``sigint_ignored``, started as a shell starts a
    background job, SIGINT ignored)."""

    def __init__(self, module: str | None, *args: str, cwd: Path, env: dict, stdout=None, stderr=None,
                 script: str | None = None, sigint_ignored: bool = False, text: bool = True):
        self.args = [sys.executable, "-m", module, *args] if script is None else [script, *args]
        self.returncode: int | None = None
        self.stdout = self.stderr = None
        self._text = text
        self._buf = b""
        theirs, opened = [os.open(os.devnull, os.O_RDONLY)], []
        for which, spec, own in (("stdout", stdout, 1), ("stderr", stderr, 2)):
            if spec == subprocess.PIPE:
                r, w = os.pipe()
                setattr(self, which, os.fdopen(r, "r" if text else "rb"))
            elif spec == subprocess.DEVNULL:
                w = os.open(os.devnull, os.O_WRONLY)
            else:
                theirs.append(own if spec is None else spec.fileno())  # (this process's, as Popen's; or a file)
                continue
            theirs.append(w)
            opened.append(w)
        request = {"args": list(args), "cwd": str(cwd), "env": dict(env), "sigint_ignored": sigint_ignored,
                   **({"module": module} if script is None else {"script": script})}
        self._conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._conn.connect(Zygote.address())
        socket.send_fds(self._conn, [json.dumps(request).encode()], theirs)
        for fd in (theirs[0], *opened):
            os.close(fd)
        self.pid = int(self._line(None))

    def _line(self, timeout: float | None) -> str | None:
        """The zygote's next line (the pid, then the exit status), or None if none came within ``timeout``."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while b"\n" not in self._buf:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left < 0:
                return None
            if not select.select([self._conn], [], [], left)[0]:
                return None
            chunk = self._conn.recv(4096)
            if not chunk:
                raise RuntimeError("forked: the zygote went away")
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line.decode()

    def _ended(self, line: str | None) -> int | None:
        if line is not None:
            self.returncode = int(line)
            self._conn.close()
        return self.returncode

    def poll(self) -> int | None:
        return self.returncode if self.returncode is not None else self._ended(self._line(0))

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None and self._ended(self._line(timeout)) is None:
            raise subprocess.TimeoutExpired(self.args, timeout)
        return self.returncode

    def communicate(self, timeout: float | None = None) -> tuple:
        """Both pipes read to their end, then the exit status; :class:`subprocess.TimeoutExpired` past ``timeout``."""
        deadline = None if timeout is None else time.monotonic() + timeout
        streams = [s for s in (self.stdout, self.stderr) if s is not None]
        data: dict = {s: [] for s in streams}
        sel = selectors.DefaultSelector()
        for s in streams:
            sel.register(s, selectors.EVENT_READ)
        while sel.get_map():
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            for key, _ in sel.select(left):
                chunk = os.read(key.fileobj.fileno(), 1 << 16)
                if chunk:
                    data[key.fileobj].append(chunk)
                else:
                    sel.unregister(key.fileobj)
                    key.fileobj.close()
        self.wait(None if deadline is None else max(deadline - time.monotonic(), 0.1))

        def decoded(s):
            if s is None:
                return None
            raw = b"".join(data[s])
            return raw.decode() if self._text else raw

        return decoded(self.stdout), decoded(self.stderr)

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def run(module: str, *args: str, cwd: Path, env: dict, timeout: float = 300) -> subprocess.CompletedProcess:
    """:func:`subprocess.run` of ``python -m MODULE ARGS``, its output captured as text."""
    proc = Forked(module, *args, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(30)
        raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
