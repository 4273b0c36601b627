"""A tracking server for sweeps on several machines: ``ddtune-server`` (``python -m pipeline.tracking.server``).

Starts ``mlflow server`` with a SQLite (default) or PostgreSQL backend and artifacts served by the
server itself (``--artifacts-destination``, proxied: the workers upload through HTTP and need no
path of this machine), waits until it answers, and prints the line to export on the launching
machine::

    export MLFLOW_TRACKING_URI=http://127.0.0.1:5000

It runs until Ctrl-C or SIGTERM, and stops the server with it. ``--host 0.0.0.0 --expose`` serves the
other machines of a cluster (give ``--allowed-hosts`` the names they use to reach it) behind MLflow's
basic authentication (the ``auth`` extra): one user, ``ddtune``, whose password is made once in
``<root>/server-password`` (mode 600), and the lines to export print it as MLflow's
``MLFLOW_TRACKING_USERNAME``/``MLFLOW_TRACKING_PASSWORD``, which every job forwards. Without
``--expose`` a bind beyond loopback is refused; ``--no-auth`` serves it open, with a warning.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from pipeline.tracking.store import db_path, seed, sqlite_uri


def command(backend: str, artifacts: Path, host: str, port: int, workers: int,
            allowed_hosts: str | None = None, auth: bool = False) -> list[str]:
    """The ``mlflow server`` command line (``auth``: MLflow's basic-auth app)."""
    cmd = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", backend, "--serve-artifacts",
           "--artifacts-destination", str(artifacts), "--host", host, "--port", str(port), "--workers", str(workers)]
    if allowed_hosts:
        cmd += ["--allowed-hosts", allowed_hosts]
    if auth:
        cmd += ["--app-name", "basic-auth"]
    return cmd


def _has_auth_app() -> bool:
    import importlib.util

    return importlib.util.find_spec("flask_wtf") is not None


#: The user every job logs in as on a server with authentication.
AUTH_USER = "ddtune"


def auth_config(root: Path) -> tuple[Path, Path, str]:
    """MLflow's basic-auth config under ``root`` (its users in ``basic_auth.db``, nobody but the
    admin allowed anything) and the file holding the admin's password, made once (mode 600) and
    kept: the jobs read it as ``MLFLOW_TRACKING_PASSWORD``. The key of the UI's CSRF tokens is made
    once beside it (``server-secret``) and returned."""
    import secrets

    for name in ("server-password", "server-secret"):
        if not (root / name).exists():
            fd = os.open(root / name, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "w") as fh:
                fh.write(secrets.token_urlsafe(24))
    password = root / "server-password"
    ini = root / "basic_auth.ini"
    ini.write_text("[mlflow]\ndefault_permission = NO_PERMISSIONS\n"
                   f"database_uri = {sqlite_uri(root / 'basic_auth.db')}\n"
                   f"admin_username = {AUTH_USER}\nadmin_password = {password.read_text().strip()}\n"
                   "authorization_function = mlflow.server.auth:authenticate_request_basic_auth\n")
    os.chmod(ini, 0o600)
    return ini, password, (root / "server-secret").read_text().strip()


def public_uri(host: str, port: int) -> str:
    """The URI the workers use: this machine's name when the server listens on every interface."""
    name = socket.getfqdn() if host in ("0.0.0.0", "::") else host
    return f"http://{name}:{port}"


def answers(uri: str, timeout: float = 1.0) -> bool:
    try:
        with urllib.request.urlopen(uri + "/health", timeout=timeout) as reply:
            return reply.status == 200
    except Exception:  # noqa: BLE001 - not up yet
        return False


#: Interfaces that only this machine reaches.
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def port_free(host: str, port: int) -> bool:
    """Whether ``host:port`` can be listened on (a port held only by connections in TIME_WAIT, as
    after a server stopped mid-sweep, is free: the server binds with SO_REUSEADDR as well)."""
    with socket.socket() as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError:
            return False
    return True


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="ddtune-server", description=__doc__.split("\n\n")[0])
    ap.add_argument("--host", default="127.0.0.1", help="interface to listen on (0.0.0.0: every one)")
    ap.add_argument("--port", type=int, default=5000)
    ap.add_argument("--root", default="outputs/server",
                    help="folder of the SQLite store and the artifacts (default outputs/server)")
    ap.add_argument("--backend-store-uri", default=None,
                    help="e.g. postgresql://user:password@db-host/mlflow (default: sqlite:///<root>/mlflow.db)")
    ap.add_argument("--artifacts-destination", default=None, help="default: <root>/artifacts")
    ap.add_argument("--workers", type=int, default=2, help="server worker processes")
    ap.add_argument("--allowed-hosts", default=None, help="Host headers the server accepts (MLflow's check)")
    ap.add_argument("--expose", action="store_true",
                    help="confirm a --host other than loopback: every machine that reaches the port reaches the "
                         "tracking API (behind MLflow's basic authentication unless --no-auth)")
    ap.add_argument("--auth", action=argparse.BooleanOptionalAction, default=None,
                    help="MLflow's basic authentication (user ddtune, password in <root>/server-password); "
                         "default: on beyond loopback, off on it")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds to wait for the server to answer")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    root = Path(args.root).resolve()
    backend = args.backend_store_uri or sqlite_uri(root / "mlflow.db")
    artifacts = Path(args.artifacts_destination).resolve() if args.artifacts_destination else root / "artifacts"
    exposed = args.host not in LOOPBACK
    if exposed and not args.expose:
        print(f"error: --host: {args.host} serves the tracking API to every machine that reaches it: add --expose "
              "to confirm (with MLflow's basic authentication, on by default beyond loopback)", file=sys.stderr)
        return 1
    auth = exposed if args.auth is None else args.auth
    if auth and not _has_auth_app():
        print("error: --auth: MLflow's basic-auth app needs Flask-WTF: pip install 'ddtune[auth]' (or --no-auth on "
              "a network you trust)", file=sys.stderr)
        return 1
    if exposed and not auth:
        print(f"warning: the tracking server on {args.host}:{args.port} has no authentication (--no-auth): every "
              "machine that reaches the port can read, change and delete runs", file=sys.stderr, flush=True)
    if not port_free(args.host, args.port):
        print(f"error: --port: {args.host}:{args.port} is in use (another server?)", file=sys.stderr)
        return 1
    if (db := db_path(backend)) is not None:
        db.parent.mkdir(parents=True, exist_ok=True)
        seed(db)  # (a new one: a copy of the kept empty store, which MLflow would migrate for seconds)
    artifacts.mkdir(parents=True, exist_ok=True)
    root.mkdir(parents=True, exist_ok=True)
    env = {**os.environ}
    if auth:
        ini, password, secret = auth_config(root)
        env["MLFLOW_AUTH_CONFIG_PATH"] = str(ini)
        env.setdefault("MLFLOW_FLASK_SERVER_SECRET_KEY", secret)  # (unless the user set one for several servers)
    uri = public_uri(args.host, args.port)
    local = f"http://127.0.0.1:{args.port}" if args.host in ("0.0.0.0", "::") else uri
    # MLflow 3's server also starts a job runner (a pool of consumer processes for GenAI jobs) that
    # tracking does not use: off unless asked for. The server stays in this process group, so that
    # stopping this process (or its group) stops it.
    env.setdefault("MLFLOW_SERVER_ENABLE_JOB_EXECUTION", "false")
    proc = subprocess.Popen(command(backend, artifacts, args.host, args.port, args.workers, args.allowed_hosts, auth),
                            env=env)

    def stop(*_):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    try:
        deadline = time.monotonic() + args.timeout
        while not answers(local):
            if proc.poll() is not None:
                print(f"error: mlflow server exited with code {proc.returncode} (backend {backend})", file=sys.stderr)
                return 1
            if time.monotonic() > deadline:
                print(f"error: --timeout: the server did not answer within {args.timeout:g} s", file=sys.stderr)
                return 1
            time.sleep(0.3)
        print(f"tracking server up (backend {backend}, artifacts {artifacts}); on the launching machine:", flush=True)
        print(f"export MLFLOW_TRACKING_URI={uri}", flush=True)
        if auth:  # (MLflow's own variables: every job, on every machine, logs in with them)
            print(f"export MLFLOW_TRACKING_USERNAME={AUTH_USER}", flush=True)
            print(f"export MLFLOW_TRACKING_PASSWORD=$(cat {password})", flush=True)
        return proc.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()


if __name__ == "__main__":
    sys.exit(main())
