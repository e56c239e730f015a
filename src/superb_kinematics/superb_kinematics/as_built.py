"""As-built overlays: how a built rig differs from a model parameter set.

An overlay is a YAML file holding only what differs from a parameter set (params/*.yaml), in the
same keys. It has up to three sections, applied in this order:

- ``set``: absolute values (``four_bars: {dof1: {link1: {mass_kg: 0.5632}}}``);
- ``add``: deltas added to the current value (``counter_masses: {corrected: {dof1: {coupler:
  {mass_kg: -0.021}}}}``), for numbers and lists of numbers;
- ``trim``: point masses added to (or, negative, removed from) a counter-mass at its current
  distance from the link's joint, at ``angle_deg`` from the link's direction (counter-clockwise,
  the side of ``offset_m``), with ``inertia_kgm2`` of extra CoM inertia:
  ``trim: {dof1: {coupler: {mass_kg: 0.0213, angle_deg: 0.4, inertia_kgm2: 1.0e-5}}}``. The
  combined counter-mass (mass, CoM along and across the link, CoM inertia) is computed exactly,
  for every counter-mass reading of the set. This is how the identification's recommendation is
  written: it is applied on top of whatever the rig is, without knowing it.

Overlays compose: :func:`load_as_built` applies a list in order. Before the first one, the values
a parameter set derives (``ground_angle_deg: null`` -> eq. 19, the eq. 24 angle ``theta_m_deg``,
the load-cell reference point) are frozen to their nominal values: the rig was built once, to
the nominal design, so an overlay that changes a mass must not silently move link 1 or the load
cells. The optional keys an overlay may use beyond the set's own are ``theta_m_deg`` (per four-
bar), ``offset_m`` (per counter-mass), ``cell_gains`` and ``cell_offsets_n`` (load cells).

Every key is checked: an unknown one is an error naming it, e.g.
``thesis.yaml: set.four_bars.dof1.link1.mas_kg: unknown key (known: com_m, inertia_kgm2,
mass_kg)``. The merged set is validated by :func:`superb_kinematics.params.params_from_dict`.

Identity (for a run's metadata): ``name`` joins the overlays' names with ``+``; ``sha256`` is
the hash of ``text``, the canonical YAML (sorted keys) of the list of applied overlays, so
comments and formatting do not change it.
"""

from __future__ import annotations

import copy
import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from superb_kinematics.params import (
    BUILTIN_SETS,
    ModelParams,
    ParamsError,
    eq19_ground_angle,
    params_from_dict,
)

OVERLAY_KEYS = ("name", "description", "base", "set", "add", "trim")
TRIM_KEYS = ("mass_kg", "angle_deg", "inertia_kgm2")
COUNTER_MASS_NAMES = ("coupler", "link3")
DOFS = ("dof1", "dof2")
NOMINAL = "nominal"


class AsBuiltError(ParamsError):
    """An overlay is malformed, names an unknown key or yields an invalid parameter set."""


@dataclass(frozen=True)
class AsBuilt:
    """A parameter set with overlays applied (``overlays`` empty: the nominal set itself)."""

    name: str                 # "nominal" or the overlays' names joined by "+"
    sources: tuple[str, ...]  # where each overlay came from
    text: str                 # canonical YAML of the applied overlays ("" for nominal)
    sha256: str               # of ``text`` ("" for nominal)
    data: dict[str, Any]      # the merged parameter structure (params/*.yaml layout)
    params: ModelParams


def shipped_overlays(folders: Sequence[Any] = ()) -> dict[str, Any]:
    """Overlays found in ``folders`` (paths or importlib resources), by name (file stem).

    The model package ships none: the as-built files describe a (simulated) rig, so they live
    with it (``superb_drivers.sim.as_built``, folder ``superb_drivers/as_built``).
    """
    found: dict[str, Any] = {}
    for entry in folders:
        folder = Path(entry) if isinstance(entry, str) else entry
        if not folder.is_dir():
            continue
        for item in sorted(folder.iterdir(), key=lambda p: p.name):
            if item.name.endswith(".yaml"):
                found.setdefault(item.name[:-5], item)
    return found


def read_overlay(name_or_path: str | Path, folders: Sequence[Any] = ()
                 ) -> tuple[dict[str, Any], str]:
    """An overlay document (top-level keys checked) and where it came from: a shipped name
    (looked up in ``folders``) or a path."""
    key = str(name_or_path)
    shipped = shipped_overlays(folders)
    if key in shipped:
        text = shipped[key].read_text(encoding="utf-8")
        source = f"shipped:{key}"
    else:
        path = Path(key)
        if not path.is_file():
            raise AsBuiltError(f"as_built: {key!r} is neither a shipped overlay "
                               f"{tuple(shipped)} nor a readable file")
        text = path.read_text(encoding="utf-8")
        source = str(path)
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise AsBuiltError(f"{source}: invalid YAML: {exc}") from exc
    if doc is None:
        doc = {}
    if not isinstance(doc, Mapping):
        raise AsBuiltError(f"{source}: an overlay must be a mapping")
    for k in doc:
        if k not in OVERLAY_KEYS:
            raise AsBuiltError(f"{source}: {k}: unknown key (known: {', '.join(OVERLAY_KEYS)})")
    doc = dict(doc)
    doc.setdefault("name", key if key in shipped else Path(key).stem)
    return doc, source


def _base_data(base: str | Path) -> tuple[dict[str, Any], str]:
    key = str(base)
    if key in BUILTIN_SETS:
        text = (resources.files("superb_kinematics") / "params" / f"{key}.yaml").read_text(
            encoding="utf-8")
    else:
        path = Path(key)
        if not path.is_file():
            raise AsBuiltError(f"base: {key!r} is neither a built-in set {BUILTIN_SETS} nor a "
                               "readable file")
        text = path.read_text(encoding="utf-8")
    data = yaml.safe_load(text)
    if not isinstance(data, dict):
        raise AsBuiltError(f"base {key}: not a parameter set")
    return data, key


def freeze_derived(data: dict[str, Any], counter_mass_reading: str = "corrected") -> dict[str, Any]:
    """Copy of a parameter structure with the derived values made explicit (see module doc)."""
    nominal = params_from_dict(data, counter_mass_reading=counter_mass_reading)
    from superb_kinematics.balance import theta_m
    from superb_kinematics.dynamics import load_cell_reference

    out = copy.deepcopy(data)
    tm = theta_m(nominal)
    for k, dof in enumerate(DOFS):
        fb = out["four_bars"][dof]
        if fb.get("ground_angle_deg") is None:
            fbp = nominal.four_bars[k]
            fb["ground_angle_deg"] = math.degrees(eq19_ground_angle(
                fbp.l1, fbp.l4, math.radians(float(fb["ground_angle_centre_deg"]))))
        if fb.get("theta_m_deg") is None:
            fb["theta_m_deg"] = math.degrees(tm[k])
    for reading in out["counter_masses"].values():
        for dof in DOFS:
            for name in COUNTER_MASS_NAMES:
                reading[dof][name].setdefault("offset_m", 0.0)
    lc = out["load_cells"]
    if lc.get("reference_point_m") is None:
        lc["reference_point_m"] = [float(v) for v in load_cell_reference(nominal)]
    lc.setdefault("cell_gains", [1.0, 1.0, 1.0])
    lc.setdefault("cell_offsets_n", [0.0, 0.0, 0.0])
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _apply(target: dict[str, Any], change: Any, where: str, mode: str) -> None:
    """Apply ``set`` or ``add`` ``change`` onto ``target`` in place, checking every key."""
    if not isinstance(change, Mapping):
        raise AsBuiltError(f"{where}: expected a mapping, got {change!r}")
    for key, value in change.items():
        path = f"{where}.{key}"
        if key not in target or key in ("name", "description"):
            known = ", ".join(sorted(k for k in target if k not in ("name", "description")))
            raise AsBuiltError(f"{path}: unknown key (known: {known})")
        current = target[key]
        if isinstance(current, Mapping):
            _apply(current, value, path, mode)  # type: ignore[arg-type]
            continue
        if isinstance(current, list):
            if (not isinstance(value, list) or len(value) != len(current)
                    or not all(_is_number(v) for v in value)):
                raise AsBuiltError(f"{path}: expected a list of {len(current)} numbers, "
                                   f"got {value!r}")
            target[key] = ([float(a) + float(b) for a, b in zip(current, value, strict=True)]
                           if mode == "add" else [float(v) for v in value])
            continue
        if not _is_number(value):
            raise AsBuiltError(f"{path}: expected a number, got {value!r}")
        if mode == "add":
            if not _is_number(current):
                raise AsBuiltError(f"{path}: cannot add to {current!r}")
            target[key] = float(current) + float(value)
        else:
            target[key] = float(value)


def trim_counter_mass(cm: Mapping[str, Any], mass: float, angle_deg: float,
                      inertia: float) -> dict[str, float]:
    """A counter-mass (position_m, offset_m, mass_kg, inertia_kgm2) with a point mass ``mass``
    added at its current distance from the joint, ``angle_deg`` off the link, plus ``inertia``."""
    m0 = float(cm["mass_kg"])
    c0 = np.array([float(cm["position_m"]), float(cm.get("offset_m", 0.0))])
    dist = float(np.hypot(*c0))
    a = math.radians(angle_deg) + math.atan2(c0[1], c0[0])
    t = dist * np.array([math.cos(a), math.sin(a)])
    m1 = m0 + mass
    if not m1 > 0.0:
        raise AsBuiltError(f"trim of {mass:+.6g} kg leaves {m1:.6g} kg")
    c1 = (m0 * c0 + mass * t) / m1
    i1 = (float(cm["inertia_kgm2"]) + m0 * float(np.sum((c0 - c1) ** 2))
          + mass * float(np.sum((t - c1) ** 2)) + inertia)
    if i1 < 0.0:
        raise AsBuiltError(f"trim leaves a negative inertia {i1:.6g} kg m^2")
    return {"position_m": float(c1[0]), "offset_m": float(c1[1]), "mass_kg": m1,
            "inertia_kgm2": i1}


def _apply_trim(data: dict[str, Any], trim: Any, where: str) -> None:
    if not isinstance(trim, Mapping):
        raise AsBuiltError(f"{where}: expected a mapping, got {trim!r}")
    for dof, per in trim.items():
        if dof not in DOFS:
            raise AsBuiltError(f"{where}.{dof}: unknown key (known: {', '.join(DOFS)})")
        if not isinstance(per, Mapping):
            raise AsBuiltError(f"{where}.{dof}: expected a mapping, got {per!r}")
        for name, spec in per.items():
            path = f"{where}.{dof}.{name}"
            if name not in COUNTER_MASS_NAMES:
                raise AsBuiltError(f"{path}: unknown key (known: {', '.join(COUNTER_MASS_NAMES)})")
            if not isinstance(spec, Mapping):
                raise AsBuiltError(f"{path}: expected a mapping, got {spec!r}")
            for k, v in spec.items():
                if k not in TRIM_KEYS:
                    raise AsBuiltError(f"{path}.{k}: unknown key (known: {', '.join(TRIM_KEYS)})")
                if not _is_number(v):
                    raise AsBuiltError(f"{path}.{k}: expected a number, got {v!r}")
            for reading in data["counter_masses"].values():
                try:
                    reading[dof][name] = trim_counter_mass(
                        reading[dof][name], float(spec.get("mass_kg", 0.0)),
                        float(spec.get("angle_deg", 0.0)), float(spec.get("inertia_kgm2", 0.0)))
                except AsBuiltError as exc:
                    raise AsBuiltError(f"{path}: {exc}") from None


def merge(data: dict[str, Any], overlay: Mapping[str, Any], source: str = "<overlay>"
          ) -> dict[str, Any]:
    """``data`` (frozen, see :func:`freeze_derived`) with one overlay applied (a new dict)."""
    out = copy.deepcopy(data)
    for section in ("set", "add"):
        if overlay.get(section) is not None:
            _apply(out, overlay[section], f"{source}: {section}", section)
    if overlay.get("trim") is not None:
        _apply_trim(out, overlay["trim"], f"{source}: trim")
    return out


def canonical_text(overlays: Sequence[Mapping[str, Any]]) -> str:
    """Canonical YAML of a list of overlay documents (what ``sha256`` is taken of)."""
    return yaml.safe_dump([dict(o) for o in overlays], sort_keys=True, default_flow_style=False)


def parse_as_built_list(value: str | Path | Sequence[str | Path] | None) -> list[str]:
    """``"thesis,fix.yaml"``, ``["thesis", "fix.yaml"]``, ``""``/``"none"``/None -> names."""
    if value is None:
        return []
    if isinstance(value, Path):
        value = str(value)
    items = value.split(",") if isinstance(value, str) else [str(v) for v in value]
    items = [str(v).strip() for v in items if str(v).strip()]
    return [] if items in ([NOMINAL], ["none"]) else items


def load_as_built(overlays: str | Path | Sequence[str | Path] | None,
                  base: str | Path = "superb",
                  counter_mass_reading: str = "corrected", folders: Sequence[Any] = ()
                  ) -> AsBuilt:
    """``base`` with ``overlays`` (names shipped in ``folders``, or paths, or a comma-separated
    string of them) applied in order; empty/None/"none": the nominal set, unchanged."""
    names = parse_as_built_list(overlays)
    data, base_key = _base_data(base)
    if not names:
        params = params_from_dict(data, counter_mass_reading, source=f"nominal:{base_key}")
        return AsBuilt(NOMINAL, (), "", "", data, params)
    merged = freeze_derived(data, counter_mass_reading)
    docs, sources = [], []
    for item in names:
        doc, source = read_overlay(item, folders)
        declared = doc.get("base")
        if declared is not None and str(declared) != Path(base_key).stem:
            raise AsBuiltError(f"{source}: base: the overlay is for {declared!r}, not "
                               f"{Path(base_key).stem!r}")
        merged = merge(merged, doc, source)
        docs.append(doc)
        sources.append(source)
    name = "+".join(str(d["name"]) for d in docs)
    try:
        params = params_from_dict(merged, counter_mass_reading, source=f"as_built:{name}")
    except ParamsError as exc:
        raise AsBuiltError(f"as built {name}: {exc}") from exc
    text = canonical_text(docs)
    return AsBuilt(name, tuple(sources), text, hashlib.sha256(text.encode()).hexdigest(),
                   merged, params)


def write_overlay(path: str | Path, overlay: Mapping[str, Any], header: str = "") -> Path:
    """Write an overlay document (``header``: comment lines put on top)."""
    path = Path(path)
    lines = "".join(f"# {h}\n" if h else "#\n" for h in header.splitlines()) if header else ""
    path.write_text(lines + yaml.safe_dump(dict(overlay), sort_keys=False), encoding="utf-8")
    return path
