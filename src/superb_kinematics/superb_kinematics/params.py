"""Parameter sets of the Super-B model: dataclasses and validated YAML loading.

All values are SI (m, kg, kg m^2, rad inside the model). The YAML files use explicit unit
suffixes (``_m``, ``_kg``, ``_deg``) so a reader can check them against the thesis tables.
Angles given in degrees in YAML are converted to radians here, once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

BUILTIN_SETS = ("superb", "ds4")
COUNTER_MASS_READINGS = ("corrected", "printed")
CIM_BEAMS = ("beam_1", "beam_2", "beam_3", "beam_4", "beam_1s", "beam_2s", "beam_3s", "beam_4s")


class ParamsError(ValueError):
    """A parameter file is missing a field or holds an invalid value (message names the field)."""


@dataclass(frozen=True)
class Beam:
    """A CIM beam: length, CoM at (p, q) in the beam frame from its proximal joint, mass, inertia.

    ``inertia`` is about the beam's own CoM.
    """

    length: float
    p: float
    q: float
    mass: float
    inertia: float


@dataclass(frozen=True)
class Payload:
    """End-effector point mass, carried by beam 3 at distance ``p`` (= L3) from its joint."""

    mass: float
    inertia: float
    p: float


@dataclass(frozen=True)
class LinkMass:
    """A rigid link of an inverted four-bar: CoM distance along the link, mass, CoM inertia."""

    com: float
    mass: float
    inertia: float


@dataclass(frozen=True)
class CounterMass:
    """A counter-mass on a four-bar link: position along the link, mass, CoM inertia.

    ``offset`` (optional key ``offset_m``, default 0) is the CoM's distance across the link, to
    the left of the direction from the link's joint toward the counter-mass (as-built trims).
    """

    position: float
    mass: float
    inertia: float
    offset: float = 0.0


@dataclass(frozen=True)
class FourBar:
    """One inverted four-bar (antiparallelogram, crossed branch) driving one DoF.

    Link 1 (length l1) pivots at the origin, tied to the imaginary beam; link 3 (l3) pivots at
    the actuator; the coupler (l2) joins their tips; the ground link is l4 = |O P|.
    ``ground_angle`` is gamma_thk of eq. 22 in rad. ``theta_m`` (optional key ``theta_m_deg``)
    is eq. 24's angle between the imaginary beam and its parallelogram link as built, in rad;
    None (the default) derives it from the first moments, i.e. link 1 exactly opposite the
    imaginary beam's CoM.
    """

    l1: float
    l2: float
    l3: float
    l4: float
    ground_angle: float
    link1: LinkMass
    coupler: LinkMass
    link3: LinkMass
    coupler_cm: CounterMass
    link3_cm: CounterMass
    theta_m: float | None = None


@dataclass(frozen=True)
class Actuators:
    rotor_inertia: float
    torque_limit: float
    velocity_limit: float


@dataclass(frozen=True)
class Friction:
    """Joint friction at each actuator: tau = viscous*qd + coulomb*tanh(qd/smoothing)."""

    viscous: float
    coulomb: float
    smoothing: float


@dataclass(frozen=True)
class Limits:
    """Workspace in parallelogram angles (rad) and the smallest allowed transmission sine."""

    theta1: tuple[float, float]
    theta2: tuple[float, float]
    min_singularity_margin: float


@dataclass(frozen=True)
class LoadCells:
    """Load-cell geometry; ``reference_point`` None means the mechanism CoM (eq. 25 frame).

    ``cell_gains`` and ``cell_offsets`` (optional keys ``cell_gains``, ``cell_offsets_n``, order
    y, x low, x high) are as-built properties of the cells, used by the simulated DAQ only.
    """

    x_cell_offset: float
    reference_point: tuple[float, float] | None
    range_n: float
    cell_gains: tuple[float, float, float] = (1.0, 1.0, 1.0)
    cell_offsets: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class ModelParams:
    """A complete, validated parameter set. Hashed by identity so derived data can be cached."""

    name: str
    description: str
    beams: Mapping[str, Beam]
    counter_angle_offsets: tuple[float, float]
    payload: Payload
    four_bars: tuple[FourBar, FourBar]
    actuators: Actuators
    friction: Friction
    limits: Limits
    load_cells: LoadCells
    counter_mass_reading: str = "corrected"
    source: str = field(default="")

    def beam(self, name: str) -> Beam:
        return self.beams[name]


def eq19_ground_angle(l1: float, l4: float, centre: float) -> float:
    """Optimal ground angle gamma_opt of eq. 19 (rad) for crank l1, ground l4, centre angle."""
    root = math.sqrt(l4**2 - l1**2)
    num = l1 * math.cos(centre) - math.sin(centre) * root
    den = l1 * math.sin(centre) + math.cos(centre) * root
    return math.atan(num / den) + math.pi / 2


# --- validation helpers -------------------------------------------------------------------


def _get(node: Mapping[str, Any], key: str, where: str) -> Any:
    if not isinstance(node, Mapping):
        raise ParamsError(f"{where}: expected a mapping, got {type(node).__name__}")
    if key not in node:
        raise ParamsError(f"{where}.{key}: missing field")
    return node[key]


def _num(node: Mapping[str, Any], key: str, where: str, *, minimum: float | None = None,
         positive: bool = False) -> float:
    value = _get(node, key, where)
    path = f"{where}.{key}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamsError(f"{path}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParamsError(f"{path}: must be finite, got {value!r}")
    if positive and value <= 0.0:
        raise ParamsError(f"{path}: must be > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise ParamsError(f"{path}: must be >= {minimum}, got {value!r}")
    return value


def _pair(node: Mapping[str, Any], key: str, where: str) -> tuple[float, float]:
    value = _get(node, key, where)
    path = f"{where}.{key}"
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise ParamsError(f"{path}: expected a list of two numbers, got {value!r}")
    lo, hi = float(value[0]), float(value[1])
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ParamsError(f"{path}: values must be finite, got {value!r}")
    return lo, hi


def _check_equal(a: float, b: float, what: str) -> None:
    if abs(a - b) > 1e-9 * max(1.0, abs(a), abs(b)):
        raise ParamsError(f"{what}: lengths must be equal, got {a!r} and {b!r}")


def _beam(node: Mapping[str, Any], where: str) -> Beam:
    return Beam(
        length=_num(node, "length_m", where, positive=True),
        p=_num(node, "com_p_m", where),
        q=_num(node, "com_q_m", where),
        mass=_num(node, "mass_kg", where, minimum=0.0),
        inertia=_num(node, "inertia_kgm2", where, minimum=0.0),
    )


def _link(node: Mapping[str, Any], where: str) -> LinkMass:
    return LinkMass(
        com=_num(node, "com_m", where),
        mass=_num(node, "mass_kg", where, minimum=0.0),
        inertia=_num(node, "inertia_kgm2", where, minimum=0.0),
    )


def _counter(node: Mapping[str, Any], where: str) -> CounterMass:
    return CounterMass(
        position=_num(node, "position_m", where),
        mass=_num(node, "mass_kg", where, minimum=0.0),
        inertia=_num(node, "inertia_kgm2", where, minimum=0.0),
        offset=_num(node, "offset_m", where) if "offset_m" in node else 0.0,
    )


def _triple(node: Mapping[str, Any], key: str, where: str,
            default: tuple[float, float, float]) -> tuple[float, float, float]:
    """Optional list of three finite numbers (``default`` when the key is absent)."""
    if key not in node:
        return default
    value = node[key]
    if (not isinstance(value, (list, tuple)) or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value)):
        raise ParamsError(f"{where}.{key}: expected a list of three finite numbers, got {value!r}")
    return float(value[0]), float(value[1]), float(value[2])


def _four_bar(node: Mapping[str, Any], cms: Mapping[str, Any], where: str,
              cm_where: str) -> FourBar:
    l1 = _num(node, "l1_m", where, positive=True)
    l2 = _num(node, "l2_m", where, positive=True)
    l3 = _num(node, "l3_m", where, positive=True)
    l4 = _num(node, "l4_m", where, positive=True)
    _check_equal(l1, l3, f"{where}.l1_m/l3_m (antiparallelogram)")
    _check_equal(l2, l4, f"{where}.l2_m/l4_m (antiparallelogram)")
    if l1 >= l4:
        raise ParamsError(f"{where}.l1_m: the crank must be shorter than the ground link l4_m")
    gamma = _get(node, "ground_angle_deg", where)
    if gamma is None:
        centre = math.radians(_num(node, "ground_angle_centre_deg", where))
        ground = eq19_ground_angle(l1, l4, centre)
    else:
        ground = math.radians(_num(node, "ground_angle_deg", where))
    theta_m = node.get("theta_m_deg")
    return FourBar(
        l1=l1, l2=l2, l3=l3, l4=l4, ground_angle=ground,
        link1=_link(_get(node, "link1", where), f"{where}.link1"),
        coupler=_link(_get(node, "coupler", where), f"{where}.coupler"),
        link3=_link(_get(node, "link3", where), f"{where}.link3"),
        coupler_cm=_counter(_get(cms, "coupler", cm_where), f"{cm_where}.coupler"),
        link3_cm=_counter(_get(cms, "link3", cm_where), f"{cm_where}.link3"),
        theta_m=None if theta_m is None else math.radians(_num(node, "theta_m_deg", where)),
    )


def params_from_dict(data: Mapping[str, Any], counter_mass_reading: str = "corrected",
                     source: str = "<dict>") -> ModelParams:
    """Build and validate a :class:`ModelParams` from the YAML structure (see params/*.yaml)."""
    if not isinstance(data, Mapping):
        raise ParamsError(f"{source}: top level must be a mapping")
    if counter_mass_reading not in COUNTER_MASS_READINGS:
        raise ParamsError(f"counter_mass_reading: expected one of {COUNTER_MASS_READINGS}, "
                          f"got {counter_mass_reading!r}")
    name = _get(data, "name", "params")
    if not isinstance(name, str) or not name:
        raise ParamsError(f"params.name: expected a non-empty string, got {name!r}")
    cim = _get(data, "cim", "params")
    beams_node = _get(cim, "beams", "cim")
    beams = {b: _beam(_get(beams_node, b, "cim.beams"), f"cim.beams.{b}") for b in CIM_BEAMS}
    for a, b in (("beam_3", "beam_2"), ("beam_4", "beam_1"), ("beam_3s", "beam_2s"),
                 ("beam_4s", "beam_1s")):
        _check_equal(beams[a].length, beams[b].length, f"cim.beams.{a}/{b} (parallelogram)")
    offs = _pair(cim, "counter_angle_offsets_deg", "cim")
    pay = _get(data, "payload", "params")
    payload = Payload(mass=_num(pay, "mass_kg", "payload", minimum=0.0),
                      inertia=_num(pay, "inertia_kgm2", "payload", minimum=0.0),
                      p=_num(pay, "com_p_m", "payload"))
    fbs = _get(data, "four_bars", "params")
    readings = _get(data, "counter_masses", "params")
    reading = counter_mass_reading if counter_mass_reading in readings else "corrected"
    cms = _get(readings, reading, "counter_masses")
    four_bar_1, four_bar_2 = (
        _four_bar(_get(fbs, k, "four_bars"), _get(cms, k, f"counter_masses.{reading}"),
                  f"four_bars.{k}", f"counter_masses.{reading}.{k}")
        for k in ("dof1", "dof2"))
    four_bars = (four_bar_1, four_bar_2)
    act = _get(data, "actuators", "params")
    actuators = Actuators(
        rotor_inertia=_num(act, "rotor_inertia_kgm2", "actuators", minimum=0.0),
        torque_limit=_num(act, "torque_limit_nm", "actuators", positive=True),
        velocity_limit=_num(act, "velocity_limit_rad_s", "actuators", positive=True))
    fr = _get(data, "friction", "params")
    friction = Friction(viscous=_num(fr, "viscous_nms_per_rad", "friction", minimum=0.0),
                        coulomb=_num(fr, "coulomb_nm", "friction", minimum=0.0),
                        smoothing=_num(fr, "smoothing_rad_s", "friction", positive=True))
    lim = _get(data, "limits", "params")
    (a1, b1), (a2, b2) = _pair(lim, "theta1_deg", "limits"), _pair(lim, "theta2_deg", "limits")
    t1, t2 = (math.radians(a1), math.radians(b1)), (math.radians(a2), math.radians(b2))
    for key, rng in (("theta1_deg", t1), ("theta2_deg", t2)):
        if not rng[0] < rng[1]:
            raise ParamsError(f"limits.{key}: expected [min, max] with min < max")
    if not t1[1] < t2[0]:
        raise ParamsError("limits: theta1 range must lie below theta2 range (theta2 > theta1)")
    margin = _num(lim, "min_singularity_margin", "limits", minimum=0.0)
    if margin >= 1.0:
        raise ParamsError("limits.min_singularity_margin: must be < 1")
    limits = Limits(theta1=t1, theta2=t2, min_singularity_margin=margin)
    lc = _get(data, "load_cells", "params")
    ref = _get(lc, "reference_point_m", "load_cells")
    load_cells = LoadCells(
        x_cell_offset=_num(lc, "x_cell_offset_m", "load_cells", positive=True),
        reference_point=None if ref is None else _pair(lc, "reference_point_m", "load_cells"),
        range_n=_num(lc, "range_n", "load_cells", positive=True),
        cell_gains=_triple(lc, "cell_gains", "load_cells", (1.0, 1.0, 1.0)),
        cell_offsets=_triple(lc, "cell_offsets_n", "load_cells", (0.0, 0.0, 0.0)))
    return ModelParams(
        name=name, description=str(data.get("description", "")), beams=beams,
        counter_angle_offsets=(math.radians(offs[0]), math.radians(offs[1])),
        payload=payload, four_bars=four_bars, actuators=actuators, friction=friction,
        limits=limits, load_cells=load_cells, counter_mass_reading=counter_mass_reading,
        source=source)


def load_params(name_or_path: str | Path = "superb",
                counter_mass_reading: str = "corrected") -> ModelParams:
    """Load a built-in set ("superb", "ds4") or a YAML file path, validated.

    ``counter_mass_reading`` selects the Table I reading of the four-bar counter-masses:
    "corrected" (default, errata (docs/model.md)) or "printed" (as printed).
    """
    text: str
    key = str(name_or_path)
    if key in BUILTIN_SETS:
        res = resources.files("superb_kinematics") / "params" / f"{key}.yaml"
        text = res.read_text(encoding="utf-8")
        source = f"builtin:{key}"
    else:
        path = Path(key)
        if not path.is_file():
            raise ParamsError(f"params: {key!r} is neither a built-in set {BUILTIN_SETS} "
                              "nor a readable file")
        text = path.read_text(encoding="utf-8")
        source = str(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParamsError(f"{source}: invalid YAML: {exc}") from exc
    return params_from_dict(data, counter_mass_reading=counter_mass_reading, source=source)


def with_counter_masses(params: ModelParams,
                        counter_masses: tuple[tuple[CounterMass, CounterMass],
                                              tuple[CounterMass, CounterMass]]) -> ModelParams:
    """Copy of ``params`` with ((coupler, link3) for dof1, (coupler, link3) for dof2) replaced."""
    fb1, fb2 = (replace(fb, coupler_cm=cm[0], link3_cm=cm[1])
                for fb, cm in zip(params.four_bars, counter_masses, strict=True))
    return replace(params, four_bars=(fb1, fb2))
