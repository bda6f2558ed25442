"""A sweep axis' parameter names: dotted keys into a configuration tree, list elements as ``[i]``
(``"environment.stiffness[0]"`` -> ``("environment", "stiffness", 0)``), and the base value a key
names (:func:`lookup`), with one-line errors naming the key.
"""

from __future__ import annotations

import re

from ..exceptions import ConfigError

__all__ = ["KEY", "key_text", "lookup", "parse_key"]


KEY = re.compile(r"[A-Za-z_]\w*(\[\d+\])*(\.[A-Za-z_]\w*(\[\d+\])*)*")


_PART = re.compile(r"([A-Za-z_]\w*)((?:\[\d+\])*)")


def parse_key(text: str) -> tuple:
    """'environment.stiffness[0]' -> ('environment', 'stiffness', 0)."""
    if not isinstance(text, str) or not KEY.fullmatch(text):
        raise ConfigError(f"axes: {text!r} is not a parameter name (dotted keys, list elements as [i])", str(text))
    path = []
    for name, indices in _PART.findall(text):
        path.append(name)
        path += [int(i) for i in re.findall(r"\d+", indices)]
    return tuple(path)


def key_text(path: tuple) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def lookup(tree: dict, path: tuple, key: str):
    """The base value at ``path``; ConfigError if the path is not a parameter."""
    node, walked = tree, ""
    for part in path:
        if isinstance(part, int):
            if not isinstance(node, list):
                raise ConfigError(f"axes: {walked} is not a list, so {key!r} has no element [{part}]", key)
            if part >= len(node):
                raise ConfigError(f"axes: {walked} has {len(node)} elements, so {key!r} is out of range", key)
            node = node[part]
            walked += f"[{part}]"
            continue
        if not isinstance(node, dict) or part not in node:
            known = ", ".join(sorted(node)) if isinstance(node, dict) else ""
            where = f" in {walked}" if walked else ""
            raise ConfigError(f"axes: unknown parameter {key!r} (known{where}: {known})", key)
        node = node[part]
        walked = f"{walked}.{part}" if walked else part
    if isinstance(node, dict):
        raise ConfigError(f"axes: {key!r} is a table, not a parameter", key)
    return node
