"""Campaign plan files: YAML lists of runs, validated with errors that name the entry and key.

Format (docs/experiments.md)::

    campaign: thesis                  # default campaign name (bags/<campaign>/)
    description: free text
    defaults: {repetitions: 1, settle_time: 0.5, sample_rate: 1000.0}
    runs:
      - id: "dof{dof}-{peak_tip_accel_g}g-{build}"   # may use the matrix keys
        matrix: {dof: [1, 2], build: [balanced, unbalanced], peak_tip_accel_g: [1.6, 3.1]}
      - id: sweep-dof1
        kind: sweep
        dof: 1
        chirp: {f0_hz: 10, f1_hz: 200, duration_s: 4, amplitude_rad: 1.0e-4}

Poses are in degrees; left out, a profile run uses the thesis start and goal poses of its DoF
and a sweep the workspace centre (sequencing/spec.py). Runs are returned grouped by build (in
order of first appearance, stable), so a campaign swaps the counter-masses as rarely as
possible.
"""

from __future__ import annotations

import difflib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from superb_experiments.sequencing.spec import (
    CENTRE_DEG,
    THESIS_GOAL_DEG,
    THESIS_START_DEG,
    Experiment,
    SpecError,
    validate,
)

TOP_KEYS = {"campaign", "description", "defaults", "runs"}
RUN_KEYS = {"id", "matrix", "dof", "build", "kind", "start_theta_deg", "goal_theta_deg",
            "peak_tip_accel_g", "max_velocity", "max_acceleration", "max_jerk", "sample_rate",
            "chirp", "repetitions", "settle_time", "tare_duration", "notes"}
DEFAULT_KEYS = RUN_KEYS - {"id", "matrix"}
MATRIX_KEYS = {"dof", "build", "peak_tip_accel_g", "kind"}
CHIRP_KEYS = {"f0_hz", "f1_hz", "duration_s", "amplitude_rad"}


class PlanError(ValueError):
    """A plan file is invalid; the message names the file, the entry and the key."""


@dataclass
class Plan:
    """A validated plan: its campaign name and the runs in execution order."""

    name: str
    description: str
    runs: list[Experiment]
    source: str = ""
    builds: list[str] = field(default_factory=list)


def builtin_plan_path(name: str) -> Path | None:
    """Path of an installed plan (share/superb_experiments/plans/NAME.yaml), if any."""
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory("superb_experiments")) / "plans" / f"{name}.yaml"
        if path.is_file():
            return path
    except (ImportError, LookupError, ValueError):
        pass
    here = Path(__file__).resolve().parents[2] / "plans" / f"{name}.yaml"  # source tree
    return here if here.is_file() else None


def _unknown(keys: set[str], allowed: set[str], where: str) -> None:
    for key in sorted(keys - allowed):
        hint = difflib.get_close_matches(key, sorted(allowed), n=1)
        extra = f" (did you mean {hint[0]!r}?)" if hint else ""
        raise PlanError(f"{where}.{key}: unknown key{extra}; allowed: {', '.join(sorted(allowed))}")


def _number(value: Any, where: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlanError(f"{where}: expected a number, got {value!r}")
    if positive and value <= 0:
        raise PlanError(f"{where}: must be > 0, got {value!r}")
    return float(value)


def _pose(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise PlanError(f"{where}: expected [theta_1, theta_2] in degrees, got {value!r}")
    a, b = (_number(v, where, positive=False) for v in value)
    return math.radians(a), math.radians(b)


def _expand(entry: dict[str, Any], where: str) -> list[dict[str, Any]]:
    matrix = entry.get("matrix")
    if matrix is None:
        return [entry]
    if not isinstance(matrix, dict) or not matrix:
        raise PlanError(f"{where}.matrix: expected a mapping of key -> list of values")
    _unknown(set(matrix), MATRIX_KEYS, f"{where}.matrix")
    keys = list(matrix)
    for k in keys:
        if not isinstance(matrix[k], list) or not matrix[k]:
            raise PlanError(f"{where}.matrix.{k}: expected a non-empty list, got {matrix[k]!r}")
        if k in entry:
            raise PlanError(f"{where}.{k}: given both directly and in the matrix")
    out = []
    for combo in itertools.product(*(matrix[k] for k in keys)):
        e = {k: v for k, v in entry.items() if k != "matrix"}
        e.update(zip(keys, combo, strict=True))
        out.append(e)
    return out


def _run(entry: dict[str, Any], campaign: str, where: str) -> Experiment:
    rid = entry.get("id")
    if not isinstance(rid, str) or not rid:
        raise PlanError(f"{where}.id: required (a run name, may use {{dof}}, {{build}}, "
                        "{peak_tip_accel_g}, {kind})")
    try:
        rid = rid.format(**{k: entry.get(k) for k in MATRIX_KEYS})
    except (KeyError, IndexError, ValueError) as exc:
        raise PlanError(f"{where}.id: bad template {rid!r}: {exc}") from exc
    kind = entry.get("kind", "profile")
    dof = entry.get("dof")
    if dof not in (1, 2):
        raise PlanError(f"{where}.dof: must be 1 or 2, got {dof!r}")
    kw: dict[str, Any] = {}
    for key in ("peak_tip_accel_g", "max_velocity", "max_acceleration", "max_jerk",
                "sample_rate"):
        if entry.get(key) is not None:
            kw[key] = _number(entry[key], f"{where}.{key}")
    for key in ("settle_time", "tare_duration"):
        if entry.get(key) is not None:
            kw[key] = _number(entry[key], f"{where}.{key}", positive=False)
    if "repetitions" in entry:
        reps = entry["repetitions"]
        if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
            raise PlanError(f"{where}.repetitions: expected an integer >= 1, got {reps!r}")
        kw["repetitions"] = reps
    if kind == "sweep":
        start = _pose(entry.get("start_theta_deg", list(CENTRE_DEG)), f"{where}.start_theta_deg")
        if "goal_theta_deg" in entry:
            raise PlanError(f"{where}.goal_theta_deg: a sweep has no goal (it runs about "
                            "start_theta_deg)")
        chirp = entry.get("chirp")
        if not isinstance(chirp, dict):
            raise PlanError(f"{where}.chirp: a sweep needs chirp: {{f0_hz, f1_hz, duration_s, "
                            "amplitude_rad}")
        _unknown(set(chirp), CHIRP_KEYS, f"{where}.chirp")
        for key in CHIRP_KEYS:
            if key not in chirp:
                raise PlanError(f"{where}.chirp.{key}: missing")
        kw.update(chirp_f0=_number(chirp["f0_hz"], f"{where}.chirp.f0_hz"),
                  chirp_f1=_number(chirp["f1_hz"], f"{where}.chirp.f1_hz"),
                  chirp_duration=_number(chirp["duration_s"], f"{where}.chirp.duration_s"),
                  chirp_amplitude=_number(chirp["amplitude_rad"],
                                          f"{where}.chirp.amplitude_rad"))
        goal = None
    elif kind == "profile":
        if "chirp" in entry:
            raise PlanError(f"{where}.chirp: only for kind: sweep")
        start = _pose(entry.get("start_theta_deg", list(THESIS_START_DEG[dof])),
                      f"{where}.start_theta_deg")
        goal = _pose(entry.get("goal_theta_deg", list(THESIS_GOAL_DEG[dof])),
                     f"{where}.goal_theta_deg")
    else:
        raise PlanError(f"{where}.kind: must be profile or sweep, got {kind!r}")
    notes = entry.get("notes", "")
    plan_entry = {k: v for k, v in entry.items()}
    exp = Experiment(campaign=campaign, run_id=rid, dof=dof, build=entry.get("build", "balanced"),
                     kind=kind, start_theta=start, goal_theta=goal, notes=str(notes),
                     plan_entry=plan_entry, **kw)
    try:
        return validate(exp)
    except SpecError as exc:
        raise PlanError(f"{where} ({rid}): {exc}") from exc


def parse_plan(data: Any, source: str = "<plan>", campaign: str | None = None) -> Plan:
    """Validate the YAML structure of a plan and build its runs."""
    if not isinstance(data, dict):
        raise PlanError(f"{source}: the top level must be a mapping with 'runs'")
    _unknown(set(data), TOP_KEYS, source)
    name = campaign or data.get("campaign") or Path(source).stem
    if not isinstance(name, str):
        raise PlanError(f"{source}.campaign: expected a name, got {name!r}")
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, dict):
        raise PlanError(f"{source}.defaults: expected a mapping")
    _unknown(set(defaults), DEFAULT_KEYS, f"{source}.defaults")
    runs = data.get("runs")
    if not isinstance(runs, list) or not runs:
        raise PlanError(f"{source}.runs: expected a non-empty list of runs")
    out: list[Experiment] = []
    seen: dict[str, str] = {}
    for i, entry in enumerate(runs):
        where = f"{source}: runs[{i}]"
        if not isinstance(entry, dict):
            raise PlanError(f"{where}: expected a mapping, got {entry!r}")
        _unknown(set(entry), RUN_KEYS, where)
        for e in _expand({**defaults, **entry}, where):
            exp = _run(e, name, where)
            if exp.run_id in seen:
                raise PlanError(f"{where}: run id {exp.run_id!r} already used by "
                                f"{seen[exp.run_id]}")
            seen[exp.run_id] = where
            out.append(exp)
    builds = list(dict.fromkeys(e.build for e in out))
    out.sort(key=lambda e: builds.index(e.build))
    return Plan(name=name, description=str(data.get("description", "")), runs=out,
                source=source, builds=builds)


def load_plan(path_or_name: str | Path, campaign: str | None = None) -> Plan:
    """Load a plan file, or an installed plan by name ("thesis", "demo")."""
    path = Path(path_or_name)
    if not path.is_file():
        found = builtin_plan_path(str(path_or_name))
        if found is None:
            raise PlanError(f"{path_or_name}: no such plan file (and no installed plan of that "
                            "name)")
        path = found
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise PlanError(f"{path}: invalid YAML: {exc}") from exc
    except OSError as exc:
        raise PlanError(f"{path}: cannot read: {exc}") from exc
    return parse_plan(data, str(path), campaign)
