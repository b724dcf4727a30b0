"""Configuration errors, and the value checks that constructors and the config validation share."""
import math
from typing import Any, List, Optional, Sequence


class ConfigError(ValueError):
    """A configuration that cannot work; the message names the key and the valid values.

    The CLI turns it (and only it, with OmegaConf's own errors and targets Hydra cannot locate)
    into one message and exit status 2; any other exception is a bug and keeps its traceback.
    """


def check_int(key: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"{key} must be an integer >= {low}, got {value!r}.")
    return value


def check_positive_seconds(key: str, value: Any, what: str) -> Optional[float]:
    """``None`` or a finite number of seconds > 0."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{key} must be a positive number of seconds {what}, or null for no limit; got {value!r}.")
    return float(value)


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
