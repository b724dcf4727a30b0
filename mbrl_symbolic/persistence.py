"""The model file: a JSON document (no pickle, nothing evaluated), checked strictly on load, and
written atomically."""
import json
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from mbrl_symbolic.atomic import atomic_write
from mbrl_symbolic.expression import Expression, ExpressionError
from mbrl_symbolic.front import FrontEntry

FILE_FORMAT = "mbrl_symbolic.SymbolicEnsemble"
FILE_VERSION = 3  # 2 adds each output's candidates ("fronts"), 3 residuals; older files still load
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
        fronts: ``fronts[m][o]``, the candidates ``members[m][o]`` was chosen from (empty
            before the first round and for files of version 1).
        errors: ``errors[m][o]``, the held-out mean squared error of ``members[m][o]`` in the
            round it was searched, which reuse compares against (NaN: unknown; empty before the
            first round and for files of version 1).
        logvars: ``logvars[m][o]``, the log-variance expression of a probabilistic ensemble's
            noise model (empty for a deterministic one).
        residuals: the members' residuals (:class:`mbrl_symbolic.residuals.Residuals`' JSON), or
            None for laws only.
    """

    members: List[List[Expression]]
    elite_models: List[int]
    output_low: List[float]
    output_high: List[float]
    output_fallback: List[float]
    fit_rounds: int
    fingerprint: str
    fronts: List[List[List[FrontEntry]]] = field(default_factory=list)
    errors: List[List[float]] = field(default_factory=list)
    logvars: List[List[Expression]] = field(default_factory=list)
    residuals: Optional[Dict[str, Any]] = None


def _number(value: float) -> Any:
    return value if math.isfinite(value) else None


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
        "fronts": [[[{"size": e.size, "error": _number(e.error), "se": _number(e.se),
                      "criteria": {k: _number(v) for k, v in e.criteria.items()}, "expression": e.expression.to_json()}
                     for e in front] for front in row] for row in state.fronts],
        "errors": [[_number(e) for e in row] for row in state.errors],
        "logvars": [[e.to_json() for e in row] for row in state.logvars],
        "residuals": state.residuals,
    }


def from_document(doc: Any, in_size: int, out_size: int, ensemble_size: int) -> ModelState:
    """Checks every field of a document for a model of these sizes; raises :class:`ModelFileError`."""
    if not isinstance(doc, dict):
        raise ModelFileError("model document must be a JSON object")
    if doc.get("format") != FILE_FORMAT:
        raise ModelFileError(f"not a {FILE_FORMAT} document (format={doc.get('format')!r})")
    if type(doc.get("version")) is not int or doc["version"] not in range(1, FILE_VERSION + 1):
        raise ModelFileError(f"file version {doc.get('version')!r} is not a supported version (1 to {FILE_VERSION})")
    for key, value in {"in_size": in_size, "out_size": out_size, "ensemble_size": ensemble_size}.items():
        if type(doc.get(key)) is not int or doc[key] != value:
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
    fronts = doc.get("fronts", []) if doc["version"] >= 2 else []
    if not isinstance(fronts, list) or (fronts and (len(fronts) != ensemble_size or any(
            not isinstance(row, list) or len(row) != out_size or any(not isinstance(f, list) for f in row)
            for row in fronts))):
        raise ModelFileError(f"fronts must be empty or {ensemble_size} lists of {out_size} lists of candidates")
    errors = doc.get("errors", []) if doc["version"] >= 2 else []
    if not isinstance(errors, list) or (errors and (len(errors) != ensemble_size or any(
            not isinstance(row, list) or len(row) != out_size or any(
                e is not None and (type(e) not in (int, float) or not math.isfinite(e)) for e in row)
            for row in errors))):
        raise ModelFileError(f"errors must be empty or {ensemble_size} lists of {out_size} numbers or nulls")
    logvars = doc.get("logvars", []) if doc["version"] >= 2 else []
    if not isinstance(logvars, list) or (logvars and (len(logvars) != ensemble_size or any(
            not isinstance(row, list) or len(row) != out_size for row in logvars))):
        raise ModelFileError(f"logvars must be empty or {ensemble_size} lists of {out_size} expressions")
    if doc.get("support") is not None:  # written by release 0.1 with noise.epistemic > 0
        raise ModelFileError("support (noise.epistemic's variance beyond the data) was removed in mbrl-symbolic 1.0, "
                             "and this model's noise depends on it: fit the model again")
    try:
        parsed_logvars = [[Expression.from_json(e, in_size) for e in row] for row in logvars]
        parsed = [[Expression.from_json(e, in_size) for e in row] for row in members]
        parsed_fronts = [[[_entry(e, in_size) for e in front] for front in row] for row in fronts]
    except ExpressionError as e:
        raise ModelFileError(f"invalid expression: {e}") from e
    return ModelState(members=parsed, elite_models=list(elites), output_low=[float(v) for v in doc["output_low"]],
                      output_high=[float(v) for v in doc["output_high"]],
                      output_fallback=[float(v) for v in doc["output_fallback"]], fit_rounds=doc["fit_rounds"],
                      fingerprint=doc["fingerprint"], fronts=parsed_fronts,
                      errors=[[math.nan if e is None else float(e) for e in row] for row in errors],
                      logvars=parsed_logvars, residuals=doc.get("residuals") if doc["version"] >= 3 else None)


def _entry(doc: Any, in_size: int) -> FrontEntry:
    if not isinstance(doc, dict) or set(doc) != {"size", "error", "se", "criteria", "expression"} \
            or type(doc["size"]) is not int or not isinstance(doc["criteria"], dict):
        raise ModelFileError("a front entry must be {size: int, error, se, criteria: {name: number}, expression}")
    values = {key: doc[key] for key in ("error", "se")}
    values.update({f"criteria.{k}": v for k, v in doc["criteria"].items()})
    for key, value in values.items():
        if value is not None and (type(value) not in (int, float) or not math.isfinite(value)):
            raise ModelFileError(f"a front entry's {key} must be a number or null")
    number = {k: math.nan if v is None else float(v) for k, v in values.items()}
    criteria = {k: number[f"criteria.{k}"] for k in doc["criteria"]}
    return FrontEntry(Expression.from_json(doc["expression"], in_size), doc["size"], number["error"], number["se"],
                      criteria)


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


def write_model(save_dir: pathlib.Path, document: Dict[str, Any], report: Dict[str, Any], markdown: str) -> None:
    """Writes the model file, ``equations.json`` and ``equations.md`` into ``save_dir``, each
    atomically (processes saving into one folder at once leave each file whole); creates
    ``save_dir`` if it is missing."""
    save_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(save_dir / MODEL_FNAME, json.dumps(document, allow_nan=False))
    atomic_write(save_dir / EQUATIONS_JSON, json.dumps(report, indent=2))
    atomic_write(save_dir / EQUATIONS_MD, markdown)


def _reject_constant(name: str):
    raise ModelFileError(f"non-finite number {name} in model file")
