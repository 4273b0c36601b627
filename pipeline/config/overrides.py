"""Hydra's composition errors as the one line a user reads, naming the key or option at fault
(``plant.nosie_std: not a key of plant: did you mean plant.noise_std?``): for ``python -m pipeline``
and ``ddtune-emulate`` alike."""

from __future__ import annotations

__all__ = ["hydra_error"]


def hydra_error(err: Exception, args: list[str]) -> str:
    """Hydra's error in one line; a value override of a key the config lacks (a typo) names the
    closest key of its node: ``plant.nosie_std: not a key of plant: did you mean plant.noise_std?``;
    an option that does not exist names the group's options."""
    import difflib
    import re

    text = str(err)
    found = re.match(r"Could not override '([^']+)'", text)
    if found and "not in struct" in f"{text} {err.__cause__}":
        key = found.group(1)
        hint = _closest_key(key, [a for a in args if a.split("=", 1)[0].lstrip("+~") != key])
        return (f"{key}: not a key of {key.rpartition('.')[0] or 'the config'}"
                f"{f': did you mean {hint}?' if hint else ''} (a new key is +{key}=...)")
    missing = re.search(r"Could not find '([^']+)/([^'/]+)'", text)
    if missing and "Available options in" in text:
        group, option = missing.groups()
        options = [line.strip() for line in text.split("Available options in", 1)[1].split("Config search path")[0]
                   .splitlines()[1:] if line.strip()]
        close = difflib.get_close_matches(option, options, n=1)
        return (f"{group}={option}: no such option of {group}{f' (did you mean {group}={close[0]}?)' if close else ''}"
                f"; its options are {', '.join(options)}")
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def _closest_key(key: str, args: list[str]) -> str | None:
    """The key of the composed config closest to ``key`` in its node (and the node's constructor's
    settings, for a group whose YAML leaves some at their defaults)."""
    import difflib

    from omegaconf import OmegaConf

    from pipeline.config.compose import settings_of
    from pipeline.config.context import compose_config

    parent, _, leaf = key.rpartition(".")
    try:
        node = OmegaConf.select(compose_config([a for a in args if not a.startswith("-") and "=" in a]), parent)
    except Exception:  # noqa: BLE001 - the other overrides fail too: no hint
        return None
    if node is None or not OmegaConf.is_dict(node):
        return None
    known = [str(k) for k in node if k != "_target_"]
    target = node.get("_target_")
    if isinstance(target, str):
        known += [p for p in settings_of(target) or () if p not in known]
    close = difflib.get_close_matches(leaf, known, n=1)
    return f"{parent}.{close[0]}" if close else None
