"""The suite's CLI launches (tests/forked.py) end as a new interpreter's would: the same output, exit
status, signals, cwd, environment and ``atexit`` handlers."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from forked import Forked, run
from helpers import cli_env, wait_for

SCRIPT = '''
import atexit, os, sys, time
atexit.register(lambda: print("atexit ran", flush=True))
print(os.getcwd(), os.environ.get("DDTUNE_PROBE"), sys.argv[1:], __name__, flush=True)
if sys.argv[1:] == ["wait"]:
    open("started", "w").close()
    time.sleep(60)
if sys.argv[1:] == ["fail"]:
    raise ValueError("probe")
sys.exit(int(sys.argv[1]) if sys.argv[1:] and sys.argv[1].isdigit() else 0)
'''


@pytest.fixture
def probe(tmp_path):
    (tmp_path / "probe_module.py").write_text(SCRIPT)
    return tmp_path


def fresh(module: str, *args: str, cwd, env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize("args", [(), ("3",), ("fail",)])
def test_a_forked_launch_ends_as_a_new_interpreter_does(probe, args):
    """Its cwd (and the module found there), environment and argv; the exit status, a traceback
    and 1 on an exception, and the ``atexit`` handlers."""
    env = cli_env({"DDTUNE_PROBE": "seen"})
    a, b = fresh("probe_module", *args, cwd=probe, env=env), run("probe_module", *args, cwd=probe, env=env)
    assert f"{probe} seen" in a.stdout and "__main__" in a.stdout and "atexit ran" in a.stdout
    assert (b.returncode, b.stdout) == (a.returncode, a.stdout)
    assert a.returncode == (3 if args == ("3",) else 1 if args == ("fail",) else 0)
    assert b.stderr.splitlines()[-1:] == a.stderr.splitlines()[-1:]  # ("ValueError: probe", or nothing)


def test_a_module_that_is_not_there_is_the_interpreters_line(tmp_path):
    a = fresh("no_such_module_here", cwd=tmp_path, env=cli_env())
    b = run("no_such_module_here", cwd=tmp_path, env=cli_env())
    assert (b.returncode, b.stderr) == (a.returncode, a.stderr) == (1, f"{sys.executable}: No module named "
                                                                       "no_such_module_here\n")


def test_a_signal_ends_the_forked_process_and_sigint_ignored_is_kept(probe):
    proc = Forked("probe_module", "wait", cwd=probe, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert wait_for(lambda: (probe / "started").exists(), 30, 0.02)
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGTERM
    (probe / "started").unlink()
    proc = Forked("probe_module", "wait", cwd=probe, env=cli_env(), stdout=subprocess.PIPE, sigint_ignored=True)
    assert wait_for(lambda: (probe / "started").exists(), 30, 0.02)
    proc.send_signal(signal.SIGINT)
    with pytest.raises(subprocess.TimeoutExpired):
        proc.wait(0.5)  # (still running: SIGINT is ignored)
    proc.kill()
    assert proc.wait(30) == -signal.SIGKILL
