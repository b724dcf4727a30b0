"""Configuration errors, and the value checks that constructors and the config validation share."""
import math
from typing import Any, List, Optional, Sequence


class ConfigError(ValueError):
    """A configuration that cannot work; the message names the key and the valid values.

    The CLI turns it (and only it, with OmegaConf's own errors and targets Hydra cannot locate)
    into one message and exit status 2; any other exception is a bug and keeps its traceback.
    """


def check_number(key: str, value: Any, *, low: float = -math.inf, high: float = math.inf, integer: bool = False,
                 strict: bool = False, strict_high: bool = False, optional: bool = False) -> Any:
    """``value`` itself when it is a finite number (an int, not a bool, with ``integer``) in
    ``[low, high]`` (open at ``low`` with ``strict``, at ``high`` with ``strict_high``), or None
    with ``optional``; else raises a :class:`ConfigError` naming ``key`` and the valid values. The
    one check of numeric settings."""
    if value is None and optional:
        return value
    ok = not isinstance(value, bool) and isinstance(value, int if integer else (int, float)) and math.isfinite(value)
    if not ok or not (value > low if strict else value >= low) or not (value < high if strict_high else value <= high):
        kind = "an integer" if integer else "a number"
        if high < math.inf:
            bound = f"in {'(' if strict else '['}{low:g}, {high:g}{')' if strict_high else ']'}"
        elif low > -math.inf:
            bound = f"{'>' if strict else '>='} {low:g}"
        else:
            bound = ""
        text = " ".join(filter(None, [kind, bound, "or null" if optional else ""]))
        raise ConfigError(f"{key} must be {text}, got {value!r}.")
    return value


def check_names(key: str, names: Optional[Sequence[Any]], size: int, default: str) -> List[str]:
    """``size`` distinct identifiers, or ``default_0 ... default_{size-1}`` when ``names`` is None."""
    if names is None:
        return [f"{default}_{i}" for i in range(size)]
    names = [str(n) for n in names]
    if len(names) != size or len(set(names)) != size or not all(n.isidentifier() for n in names):
        raise ConfigError(f"{key} must list {size} distinct identifiers, got {names}.")
    return names


def check_choice(key: str, value: Any, choices: Sequence[Any]) -> Any:
    if value not in choices:
        raise ConfigError(f"{key}={value!r} is not supported; use one of {', '.join(map(str, choices))}.")
    return value
