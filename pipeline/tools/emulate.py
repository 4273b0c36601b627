"""``ddtune-emulate plant=<name> [plant.key=value ...] --serial socket://127.0.0.1:PORT`` (also
``python -m pipeline.tools.emulate``): serve a simulated plant as a device (see :mod:`plants.emulate`).

The plant is composed as ``python -m pipeline`` composes it (the same overrides, the same errors).
Prints ``serving <plant> on <url>`` when ready (port 0: a free one, printed), and serves until
Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from urllib.parse import urlparse

from methods.core.errors import ConfigError, one_line
from plants.base import Plant
from plants.emulate.server import Faults, LineServer


def _not_emulable(name: str) -> ConfigError:
    """The one refusal of a plant that is not a simulator (a device, recorded data)."""
    return ConfigError("plant", f"{name} is not a simulated plant to emulate (plant=dc_motor, usm, g1, "
                                "fmu_dc_motor, ...)")


def compose_plant(overrides: list[str]) -> Plant:
    """The plant ``python -m pipeline <overrides>`` would build (its errors name ``plant.<key>``)."""
    from pipeline.config.compose import instantiate_group
    from pipeline.config.context import compose_config
    from pipeline.config.overrides import hydra_error

    try:
        cfg = compose_config(overrides)
    except Exception as err:  # noqa: BLE001 - Hydra's override and composition errors: one line
        raise ConfigError("", hydra_error(err, overrides)) from None
    target = str(cfg.plant.get("_target_", "")) if cfg.get("plant") is not None else ""
    if target.startswith(("plants.device.", "pipeline.data.")):  # (refused before it is built: no device is opened)
        raise _not_emulable(target.rpartition(".")[2])
    plant = instantiate_group(cfg, "plant")
    if not isinstance(plant, Plant) or not plant.simulated:
        raise _not_emulable(type(plant).__name__)
    return plant


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ddtune-emulate", description="Serve a simulated plant as a "
                                     "device, in lock step with its host.")
    parser.add_argument("overrides", nargs="*", help="plant=dc_motor plant.noise_std=0 ... (as python -m pipeline)")
    parser.add_argument("--serial", help="socket://HOST:PORT to serve the line protocol on (PORT 0: a free one)")
    parser.add_argument("--opcua", help="opc.tcp://HOST:PORT/ to serve OPC UA nodes y and u on")
    parser.add_argument("--latency-ms", type=float, default=0.0)
    parser.add_argument("--jitter-ms", type=float, default=0.0)
    parser.add_argument("--drop", type=float, default=0.0, help="probability that a reply is lost")
    parser.add_argument("--burst-after", type=int, default=0, help="after this many inputs, lose --burst replies")
    parser.add_argument("--burst", type=int, default=0)
    parser.add_argument("--stop-after", type=int, default=0, help="after this many inputs, answer nothing more")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--log", type=Path, help="write every request received to this CSV")
    args = parser.parse_args(argv)
    if bool(args.serial) == bool(args.opcua):
        parser.error("give one of --serial socket://HOST:PORT or --opcua opc.tcp://HOST:PORT/")
    faults = Faults(args.latency_ms, args.jitter_ms, args.drop, args.burst_after, args.burst, args.stop_after,
                    args.seed)
    try:
        plant = compose_plant(args.overrides)
        if args.serial:
            where = urlparse(args.serial)
            if where.scheme != "socket" or where.port is None:
                raise ConfigError("--serial", f"{args.serial} is not socket://HOST:PORT")
            server = LineServer(plant, where.hostname or "127.0.0.1", where.port, faults, args.log)
        else:
            from plants.emulate.opcua import OPCUAServer

            server = OPCUAServer(plant, args.opcua, faults, args.log)
    except (ConfigError, OSError) as err:
        print(f"error: {one_line(err)}", file=sys.stderr)
        return 1
    signal.signal(signal.SIGTERM, lambda *_: server.shutdown())
    try:
        server.serve_forever(on_ready=lambda: print(f"serving {plant.name} on {server.url}", flush=True))
    except KeyboardInterrupt:
        pass
    finally:
        server.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
