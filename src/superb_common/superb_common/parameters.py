"""Node parameters that mean what they say: each one read-only or applied at run time.

ROS 2 accepts a ``SetParameters`` of any declared parameter unless told otherwise, so a node
that reads its parameters once at start-up answers "successful" to a change it then ignores.
Here every parameter of a node is declared with :class:`NodeParameters` as either

- **read-only** (``ParameterDescriptor.read_only``): rclpy refuses a change with the reason
  "Trying to set a read-only parameter" (a bus interface, a node id, a rate fixed at start-up);
- **run time**: a change is validated before it is accepted (the descriptor's range by rclpy;
  ``choices`` and the node's cross-parameter ``check`` here) and refused with a reason when
  bad; once rclpy has stored it, the node's ``apply`` makes it take effect.

The same ``check`` runs on the start-up values (overrides, parameter files): a node whose
parameters it refuses raises :class:`ParameterError` and does not start.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

#: ``check(values, changed)``: a reason to refuse (or raise ValueError), None to accept
Check = Callable[[Mapping[str, Any], Collection[str]], str | None]
#: ``apply(values, changed)``: make the stored values take effect (must not fail: ``check``
#: has accepted them)
Apply = Callable[[Mapping[str, Any], Collection[str]], None]


class ParameterError(ValueError):
    """Start-up parameter values a node refuses (the node does not start)."""


@dataclass(frozen=True)
class Param:
    """One parameter: default (its type is the parameter's type), description, and how it may
    change: ``read_only``, ``bounds`` (inclusive, a range rclpy enforces), ``choices``."""

    default: Any
    description: str
    bounds: tuple[float, float] | None = None
    read_only: bool = False
    choices: tuple[Any, ...] | None = None

    def descriptor(self) -> ParameterDescriptor:
        desc = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.bounds is not None:
            lo, hi = self.bounds
            if isinstance(self.default, bool) or not isinstance(self.default, int | float):
                raise TypeError(f"bounds need a numeric default, not {self.default!r}")
            if isinstance(self.default, int):
                desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
            else:
                desc.floating_point_range = [
                    FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        if self.choices is not None:
            desc.additional_constraints = "one of: " + ", ".join(map(str, self.choices))
        return desc


def _refused(reason: str) -> SetParametersResult:
    return SetParametersResult(successful=False, reason=reason)


class NodeParameters:
    """The parameters of one node: declared from :class:`Param` entries, then validated and
    applied at run time by :meth:`on_change` (see the module docstring)."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.params: dict[str, Param] = {}
        self._check: Check | None = None
        self._apply: Apply | None = None

    # --- declaring -------------------------------------------------------------------------------
    def declare(self, name: str, default: Any, description: str, *,
                bounds: tuple[float, float] | None = None, read_only: bool = False,
                choices: tuple[Any, ...] | None = None) -> Any:
        """Declare one parameter; returns its value (the override, else the default)."""
        return self.declare_all({name: Param(default, description, bounds, read_only,
                                             choices)})[name]

    def declare_all(self, table: Mapping[str, Param],
                    defaults: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Declare every parameter of ``table``; returns their values. ``defaults`` replace the
        table's defaults of those names (an embedding's values, e.g. the simulated rig's): a
        parameter file or ``-p`` for the node still wins over them. An override outside a
        range is refused by rclpy (InvalidParameterValueException), one outside ``choices``
        here (:class:`ParameterError`)."""
        out = {}
        defaults = defaults or {}
        for name, param in table.items():
            default = defaults.get(name, param.default)
            value = self.node.declare_parameter(name, default, param.descriptor()).value
            if param.choices is not None and value not in param.choices:
                raise ParameterError(self._not_a_choice(name, value, param.choices))
            self.params[name] = param
            out[name] = value
        return out

    @staticmethod
    def _not_a_choice(name: str, value: Any, choices: tuple[Any, ...]) -> str:
        return f"{name} must be one of {', '.join(map(str, choices))}, not {value!r}"

    # --- reading ---------------------------------------------------------------------------------
    def value(self, name: str) -> Any:
        return self.node.get_parameter(name).value

    def values(self) -> dict[str, Any]:
        """Current values of every parameter declared here."""
        return {name: self.node.get_parameter(name).value for name in self.params}

    def runtime_names(self) -> list[str]:
        return [n for n, p in self.params.items() if not p.read_only]

    # --- run-time changes ------------------------------------------------------------------------
    def on_change(self, apply: Apply | None = None, check: Check | None = None) -> None:
        """Validate-then-apply for the run-time parameters; call after every declaration.

        ``check`` is run at once on the start-up values (refused: :class:`ParameterError`),
        then on every change with the values as they would be after it (all of them, so that
        cross-parameter checks see the rest); ``apply`` is called after rclpy stored an accepted
        change (a change of parameters not declared here, e.g. ``use_sim_time``, calls neither).
        """
        self._check, self._apply = check, apply
        if check is not None:
            reason = self._run_check(self.values(), list(self.params))
            if reason is not None:
                raise ParameterError(reason)
        self.node.add_on_set_parameters_callback(self._validate)
        self.node.add_post_set_parameters_callback(self._applied)

    def _run_check(self, values: Mapping[str, Any], changed: Collection[str]) -> str | None:
        if self._check is None:
            return None
        try:
            return self._check(values, changed)
        except ValueError as exc:
            return str(exc)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        values = self.values()
        changed = []
        for p in params:
            spec = self.params.get(p.name)
            if spec is None:
                continue  # someone else's (use_sim_time): not ours to refuse
            if spec.choices is not None and p.value not in spec.choices:
                return _refused(self._not_a_choice(p.name, p.value, spec.choices))
            values[p.name] = p.value
            changed.append(p.name)
        if changed:
            reason = self._run_check(values, changed)
            if reason is not None:
                return _refused(reason)
        return SetParametersResult(successful=True)

    def _applied(self, params: list[Parameter]) -> None:
        changed = [p.name for p in params if p.name in self.params]
        if not changed:
            return
        if self._apply is not None:
            self._apply(self.values(), changed)
        self.node.get_logger().info(
            "parameters set: " + ", ".join(f"{p.name}={p.value!r}" for p in params
                                           if p.name in self.params))
