"""What the term registries share (observations, terminations, events, rewards): a list of term
names checked against a registry and put in its order, the fixed order that observations,
checkpoints and logs rely on."""

from __future__ import annotations


def in_registry_order(kind: str, names, registry) -> tuple:
    """The names (any iterable of them, a {name: ...} table too) in the registry's order, else a
    ValueError naming the first unknown one and the allowed (`kind`: "reward", "observation", ...)."""
    unknown = sorted(set(names) - set(registry))
    if unknown:
        raise ValueError(f"{kind} term {unknown[0]!r} unknown; allowed: {', '.join(registry)}")
    return tuple(n for n in registry if n in names)
