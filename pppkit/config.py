"""Config helpers below the training layer: plain data, trusted instantiation, config differences.

A checkpoint stores the composed model config as plain data next to the weights
(:func:`plain`), so any tool rebuilds the model from the checkpoint alone
(:func:`instantiate_trusted`). A ``_target_`` read from a file could name any callable
(``os.system``), so only callables under ``pppkit.`` and under the modules the caller names as
trusted are instantiated. Hydra is imported only when something is instantiated.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from torch import Tensor

__all__ = [
    "UntrustedTargetError",
    "config_differences",
    "config_targets",
    "instantiate_config",
    "instantiate_trusted",
    "plain",
    "with_defaults",
]

#: Module prefixes trusted without being named: pppkit's own.
BUILTIN_TRUST = ("pppkit",)


def plain(value: Any) -> Any:
    """Convert OmegaConf containers, tuples, tensors and numpy scalars into plain Python types.

    Checkpoints must load with ``torch.load(weights_only=True)``, which only accepts plain
    containers, numbers, strings and tensors; configs therefore go through this first.

    Example:
        >>> plain({"a": (1, 2), "b": {"c": None}})
        {'a': [1, 2], 'b': {'c': None}}
    """
    from omegaconf import DictConfig, ListConfig, OmegaConf  # a dependency of hydra-core, light to import

    if isinstance(value, (DictConfig, ListConfig)):
        value = OmegaConf.to_container(value, resolve=True)
    if isinstance(value, Mapping):
        return {(k if isinstance(k, (int, str)) else str(k)): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, Tensor):
        return value.tolist()
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        return value.item()
    return value


def with_defaults(cfg: Mapping[str, Any] | None, defaults: Mapping[str, Any]) -> dict[str, Any]:
    """``cfg`` over ``defaults`` when it names the defaults' ``_target_`` (or none); else ``cfg`` alone.

    The defaults only fill in keys of the same class: AdamW's config must not inherit StepLR's ``step_size``.

    Example:
        >>> with_defaults({"lr": 0.1}, {"_target_": "torch.optim.Adam", "lr": 1e-4, "betas": [0.9, 0.999]})
        {'_target_': 'torch.optim.Adam', 'lr': 0.1, 'betas': [0.9, 0.999]}
        >>> with_defaults({"_target_": "torch.optim.SGD", "lr": 0.1}, {"_target_": "torch.optim.Adam", "lr": 1e-4})
        {'_target_': 'torch.optim.SGD', 'lr': 0.1}
    """
    cfg = dict(cfg or {})
    if cfg.get("_target_", defaults["_target_"]) == defaults["_target_"]:
        return {**defaults, **cfg}
    return cfg


def _nodes(cfg: Any, path: str = "") -> Iterator[tuple[str, Any]]:
    """Every ``(key path, node)`` of a nested config, the node itself first, depth first."""
    yield path, cfg
    items = cfg.items() if isinstance(cfg, Mapping) else enumerate(cfg) if isinstance(cfg, (list, tuple)) else ()
    for key, value in items:
        yield from _nodes(value, f"{path}.{key}" if path else str(key))


def config_targets(cfg: Any) -> Iterator[tuple[str, str]]:
    """Every ``(key path, _target_)`` in a nested config, depth first.

    Example:
        >>> list(config_targets({"_target_": "a.B", "enc": {"x": {"_target_": "c.D"}}, "l": [{"_target_": "e.F"}]}))
        [('', 'a.B'), ('enc.x', 'c.D'), ('l.0', 'e.F')]
    """
    return (
        (path, str(node["_target_"])) for path, node in _nodes(cfg) if isinstance(node, Mapping) and "_target_" in node
    )


class UntrustedTargetError(ValueError):
    """A config read from a file names a callable outside ``pppkit.`` and the trusted modules."""


def _is_trusted(target: str, trust: Sequence[str]) -> bool:
    return any(target == prefix or target.startswith(prefix + ".") for prefix in (*BUILTIN_TRUST, *trust))


def _trust_names(trust: str | Sequence[str] | None) -> tuple[str, ...]:
    if trust is None:
        return ()
    names = (trust,) if isinstance(trust, str) else tuple(trust)
    for name in names:
        if not isinstance(name, str) or not name or name.startswith(".") or name.endswith("."):
            raise ValueError(f"trust: expected module names such as 'mypkg' or 'mypkg.models', got {name!r}")
    return names


def instantiate_trusted(
    cfg: Mapping[str, Any], trust: str | Sequence[str] | None = (), *, source: str = "config"
) -> Any:
    """``hydra.utils.instantiate`` of a config read from a file, refusing callables that are not trusted.

    Every ``_target_`` in ``cfg`` (nested ones included) must lie under ``pppkit.`` or under one of
    the ``trust`` modules; the config must be plain data without interpolations (a checkpoint
    stores it resolved). The module of each target is imported before Hydra builds anything, so
    a missing user module fails with its name. Nested containers reach the constructors as plain
    ``dict``/``list`` (``_convert_="all"``).

    Args:
        cfg: a plain config mapping with ``_target_`` (e.g. a checkpoint's model config).
        trust: module names whose callables may be instantiated besides pppkit's, e.g.
            ``["mypkg"]`` (trusts ``mypkg.models.MyNet``).
        source: where ``cfg`` came from, for the messages (e.g. the checkpoint path).

    Returns:
        The instantiated object.

    Raises:
        UntrustedTargetError: a target outside the trusted modules (the message names it and how to trust it).
        ValueError: the config is not a mapping with ``_target_``, or holds interpolations.
        ModuleNotFoundError: a trusted target's module cannot be imported.

    Example:
        >>> instantiate_trusted({"_target_": "os.system", "command": "echo hi"})
        Traceback (most recent call last):
        ...
        pppkit.config.UntrustedTargetError: config: refusing to instantiate os.system (at the top level): it is not under pppkit. or a trusted module; if you trust the code of 'os', pass trust=['os'] (on the command line: trust=[os])
    """
    names = _trust_names(trust)
    if not isinstance(cfg, Mapping) or "_target_" not in cfg:
        raise ValueError(f"{source}: expected a config mapping with a _target_, got {type(cfg).__name__}")
    interpolated = [path for path, node in _nodes(cfg) if isinstance(node, str) and "${" in node]
    if interpolated:
        raise ValueError(f"{source}: a stored config must be plain data; interpolations at {', '.join(interpolated)}")
    for path, target in config_targets(cfg):
        if not _is_trusted(target, names):
            module = target.rsplit(".", 1)[0] if "." in target else target
            top = module.split(".")[0]
            raise UntrustedTargetError(
                f"{source}: refusing to instantiate {target} (at {path or 'the top level'}): it is not under "
                f"pppkit. or a trusted module; if you trust the code of {top!r}, pass trust=[{top!r}] "
                f"(on the command line: trust=[{top}])"
            )
    return instantiate_config(cfg)


def instantiate_config(cfg: Mapping[str, Any]) -> Any:
    """``hydra.utils.instantiate`` of a config the user composed (no trust check), nested containers as plain types.

    The module of each ``_target_`` is imported first, so a missing user module fails with its
    name rather than Hydra's generic "Error locating target". For configs read from a file use
    :func:`instantiate_trusted`.

    Example:
        >>> instantiate_config({"_target_": "pppkit.geometry.RoiConfig", "in_size": 32, "out_size": 8}).in_size
        32
    """
    for _, target in config_targets(cfg):
        if "." in target:
            importlib.import_module(target.rsplit(".", 1)[0])
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    try:
        return instantiate(plain(cfg), _convert_="all")
    except InstantiationException as err:
        # the constructor's own error (it names the argument) instead of Hydra's wrapper around it
        if err.__cause__ is not None:
            raise err.__cause__ from None
        raise


def config_differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Key paths where two plain configs differ (a key missing on one side counts), sorted.

    Example:
        >>> config_differences({"x": 1, "enc": {"depth": 18}}, {"x": 1, "enc": {"depth": 34}, "y": 2})
        ['enc.depth', 'y']
    """
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        keys = sorted(set(a) | set(b), key=str)
        out: list[str] = []
        for key in keys:
            sub = f"{path}.{key}" if path else str(key)
            if key not in a or key not in b:
                out.append(sub)
            else:
                out.extend(config_differences(a[key], b[key], sub))
        return out
    return [] if plain(a) == plain(b) else [path or "(top level)"]
