"""Where a run's params come from, in order: a base (a checkpoint's stored params, or the
defaults packaged with hatraj), then a params file or mapping over it (the keys it names),
then ``section.key=value`` overrides. The result is checked as a whole.

The packaged defaults are the project's ``params.yaml`` (installed as
``hatraj/params.yaml``): ``hatraj scenes`` and ``hatraj show`` work from any folder.
"""

from __future__ import annotations

import json
import typing
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from hatraj.core.config import ConfigError, Params, apply_overrides, check_params, load_params

__all__ = ["checkpoint_params", "default_params", "merge_params", "resolve_params"]


def default_params() -> dict[str, Any]:
    """The params packaged with hatraj (the project's ``params.yaml``) as a plain dict."""
    text = resources.files("hatraj").joinpath("params.yaml").read_text()
    data = yaml.safe_load(text)
    if not isinstance(data, dict):  # a broken install, not a user error
        raise ConfigError("hatraj/params.yaml: the packaged defaults are not a mapping")
    return data


def merge_params(
    base: Mapping[str, Any], overlay: Mapping[str, Any], where: str = "params"
) -> dict[str, Any]:
    """A copy of ``base`` with every key ``overlay`` names set (section by section: a
    partial params file sets only its keys). An unknown section or key of ``overlay`` is a
    :class:`ConfigError` naming ``where`` and ``section.key``."""
    out = json.loads(json.dumps(dict(base)))
    for name, section in overlay.items():
        if name not in out or not isinstance(out[name], dict):
            raise ConfigError(f"{where}: unknown section {name!r} (see hatraj's params.yaml)")
        if section is None:
            continue
        if not isinstance(section, Mapping):
            raise ConfigError(f"{where}: section {name!r} must be a mapping of keys")
        for key, value in section.items():
            if key not in out[name]:
                raise ConfigError(f"{where}: unknown key {name}.{key} (see hatraj's params.yaml)")
            out[name][key] = json.loads(json.dumps(value, default=list))
    return out


def resolve_params(
    base: Mapping[str, Any] | None,
    params: str | Path | Mapping[str, Any] | Params | None = None,
    overrides: typing.Iterable[str] = (),
) -> Params:
    """The checked params of a run: ``base`` (None: the packaged defaults; a section or key
    it lacks, added to hatraj after it was stored, is the defaults'), ``params`` over
    it (a params file's path or a loaded mapping: the keys it names; typed :class:`Params`:
    used as they are) and then ``overrides`` (``section.key=value``, YAML values)."""
    overrides = list(overrides)
    if isinstance(params, Params):
        if not overrides:
            return params
        p: dict[str, Any] = params.as_dict()
    else:
        defaults = default_params()
        # a section or key added after a checkpoint was written: the packaged defaults' (the
        # model's own keys are always stored, so only planning settings can be missing)
        p = defaults
        if base is not None:
            p = {**defaults, **dict(base)}
            for name, sec in dict(base).items():
                if isinstance(sec, Mapping) and isinstance(defaults.get(name), Mapping):
                    p[name] = {**defaults[name], **sec}
        if params is not None:
            where = "params" if isinstance(params, Mapping) else str(params)
            overlay = params if isinstance(params, Mapping) else load_params(params)
            p = merge_params(p, overlay, where)
    return check_params(apply_overrides(p, overrides))


def checkpoint_params(
    stored: Mapping[str, Any] | None,
    where: str | Path,
    params: str | Path | Mapping[str, Any] | Params | None = None,
    overrides: typing.Iterable[str] = (),
) -> Params:
    """:func:`resolve_params` over a checkpoint's ``stored`` params (``where``: its path);
    a checkpoint written before checkpoints stored them needs ``params``: a
    :class:`ConfigError` names the fix."""
    if stored is None and params is None:
        raise ConfigError(
            f"{where}: this checkpoint carries no params (written before checkpoints "
            "stored them): pass the params file it was trained with (--params "
            "params.yaml), or retrain it (`dvc repro`)"
        )
    return resolve_params(stored, params, overrides)
