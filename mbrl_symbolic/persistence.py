"""The model file: a JSON document (no pickle, nothing evaluated), checked strictly on load, and
written atomically."""
import json
import math
import os
import pathlib
from dataclasses import dataclass
from typing import Any, Dict, List

from mbrl_symbolic.expression import Expression, ExpressionError

FILE_FORMAT = "mbrl_symbolic.SymbolicEnsemble"
FILE_VERSION = 1
MODEL_FNAME = "symbolic_ensemble.json"
EQUATIONS_JSON = "equations.json"
EQUATIONS_MD = "equations.md"
MAX_FILE_BYTES = 64 * 2**20


class ModelFileError(ValueError):
    """Raised when a saved model file is missing, truncated, corrupted or not for this model."""


@dataclass
class ModelState:
    """Everything that defines a fitted ensemble, as stored in its file and its state dict.

    Attributes:
        members: ``members[m][o]``, with the current constant values.
        elite_models: member indices, best first.
        output_low, output_high: per output, the clip band of predictions.
        output_fallback: per output, the value that replaces a NaN or inf prediction.
        fit_rounds: training rounds so far.
        fingerprint: hash of the rows of the last round (a later epoch with the same rows
            does not refit).
    """

    members: List[List[Expression]]
    elite_models: List[int]
    output_low: List[float]
    output_high: List[float]
    output_fallback: List[float]
    fit_rounds: int
    fingerprint: str


def to_document(state: ModelState, in_size: int, out_size: int) -> Dict[str, Any]:
    return {
        "format": FILE_FORMAT,
        "version": FILE_VERSION,
        "in_size": in_size,
        "out_size": out_size,
        "ensemble_size": len(state.members),
        "members": [[e.to_json() for e in row] for row in state.members],
        "elite_models": list(state.elite_models),
        "output_low": list(state.output_low),
        "output_high": list(state.output_high),
        "output_fallback": list(state.output_fallback),
        "fit_rounds": state.fit_rounds,
        "fingerprint": state.fingerprint,
    }


def from_document(doc: Any, in_size: int, out_size: int, ensemble_size: int) -> ModelState:
    """Checks every field of a document for a model of these sizes; raises :class:`ModelFileError`."""
    if not isinstance(doc, dict):
        raise ModelFileError("model document must be a JSON object")
    if doc.get("format") != FILE_FORMAT:
        raise ModelFileError(f"not a {FILE_FORMAT} document (format={doc.get('format')!r})")
    if doc.get("version") != FILE_VERSION:
        raise ModelFileError(f"file version {doc.get('version')!r} is not the supported version {FILE_VERSION}")
    for key, value in {"in_size": in_size, "out_size": out_size, "ensemble_size": ensemble_size}.items():
        if doc.get(key) != value:
            raise ModelFileError(f"file has {key}={doc.get(key)!r}, this model has {key}={value}")
    members = doc.get("members")
    if not isinstance(members, list) or len(members) != ensemble_size or any(
        not isinstance(row, list) or len(row) != out_size for row in members
    ):
        raise ModelFileError(f"members must be {ensemble_size} lists of {out_size} expressions")
    elites = doc.get("elite_models")
    if not isinstance(elites, list) or not elites or any(
        type(i) is not int or not 0 <= i < ensemble_size for i in elites
    ):
        raise ModelFileError(f"elite_models must be a non-empty list of ints in [0, {ensemble_size})")
    for name in ("output_low", "output_high", "output_fallback"):
        values = doc.get(name)
        if not isinstance(values, list) or len(values) != out_size or any(
            type(v) not in (int, float) or not math.isfinite(v) for v in values
        ):
            raise ModelFileError(f"{name} must be a list of {out_size} numbers")
    if type(doc.get("fit_rounds")) is not int or not isinstance(doc.get("fingerprint"), str):
        raise ModelFileError("fit_rounds must be an int and fingerprint a string")
    try:
        parsed = [[Expression.from_json(e, in_size) for e in row] for row in members]
    except ExpressionError as e:
        raise ModelFileError(f"invalid expression: {e}") from e
    return ModelState(members=parsed, elite_models=list(elites), output_low=[float(v) for v in doc["output_low"]],
                      output_high=[float(v) for v in doc["output_high"]],
                      output_fallback=[float(v) for v in doc["output_fallback"]], fit_rounds=doc["fit_rounds"],
                      fingerprint=doc["fingerprint"])


def read_document(path: pathlib.Path) -> Any:
    """The parsed JSON of a model file, refusing files over :data:`MAX_FILE_BYTES` and non-finite
    numbers; raises :class:`ModelFileError`."""
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ModelFileError(f"{path} is larger than {MAX_FILE_BYTES} bytes")
        return json.loads(path.read_text(encoding="utf-8"), parse_constant=_reject_constant)
    except ModelFileError:
        raise
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        raise ModelFileError(f"cannot load symbolic model from {path}: {e}") from e


def atomic_write(path: pathlib.Path, text: str) -> None:
    """Writes ``text`` so that an interrupt leaves the previous complete file, never a truncated one."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_model(save_dir: pathlib.Path, document: Dict[str, Any], report: Dict[str, Any], markdown: str) -> None:
    """Writes the model file, ``equations.json`` and ``equations.md`` into ``save_dir``."""
    atomic_write(save_dir / MODEL_FNAME, json.dumps(document, allow_nan=False))
    atomic_write(save_dir / EQUATIONS_JSON, json.dumps(report, indent=2))
    atomic_write(save_dir / EQUATIONS_MD, markdown)


def _reject_constant(name: str):
    raise ModelFileError(f"non-finite number {name} in model file")
