"""What a campaign was: its plan, dates, commit, simulated plant, settings and run log.

Read from the files the campaign left beside its bags (no ROS, no bag reading): the campaign
script's summary ``campaign.yaml`` (plan, description, start and end, one row per attempt with its
success and message; docs/experiments.md) and every run's ``run.yaml`` (the recorder's document:
git commit, software version, host, start and stop time, the sequencer's ``run:`` metadata with
the profile's SYNC rate and limits and the simulated plant's as-built name and hash;
docs/recording.md). Either may be missing (a campaign copied by hand, a run recorded by
``run_experiment``): what is missing is reported as unknown, never guessed.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from superb_experiments.analysis.campaign import discover_runs

#: profile keys shown as the settings of the runs ("limits" of the motion, the SYNC rate):
#: (key, label with its unit)
PROFILE_SETTINGS = (("sample_rate", "SYNC / setpoint rate [Hz]"),
                    ("max_velocity", "velocity limit [rad/s]"),
                    ("max_acceleration", "acceleration limit [rad/s²]"),
                    ("max_jerk", "jerk limit [rad/s³]"))
#: sequencer configuration keys shown (the rest is in run.yaml), with their labels
SEQUENCER_SETTINGS = (("pre_roll", "sequencer pre_roll [s]"),
                      ("flush_time", "sequencer flush_time [s]"),
                      ("drive_timeout", "sequencer drive_timeout [s]"),
                      ("loadcell_timeout", "sequencer loadcell_timeout [s]"),
                      ("position_tolerance", "sequencer position_tolerance [rad]"),
                      ("auto_confirm_locks", "sequencer auto_confirm_locks"))
RECORDER_SETTINGS = (("storage", "recorder storage"), ("compression", "recorder compression"),
                     ("segment_duration", "recorder segment_duration [s]"),
                     ("fsync", "recorder fsync"))


@dataclass
class Attempt:
    """One row of campaign.yaml: an attempt of a planned run (retries are attempts 2, 3...)."""

    run_id: str
    attempt: int
    success: bool
    message: str
    duration_s: float | None


@dataclass
class RunRecord:
    """The recorder's document of one run folder (``None``: not recorded)."""

    run_id: str
    path: str
    git_commit: str | None = None
    software_version: str | None = None
    host: str | None = None
    start_time: str | None = None
    stop_time: str | None = None
    stop_reason: str | None = None
    as_built: tuple[str, str] | None = None   # (name, sha256) of the simulated plant
    planned_torque_nm: float | None = None    # the planner's peak actuator torque (run.planned)
    settings: dict[str, Any] = field(default_factory=dict)   # label -> value (PROFILE_SETTINGS)
    sequencer: dict[str, Any] = field(default_factory=dict)
    recorder: dict[str, Any] = field(default_factory=dict)
    error: str | None = None                  # run.yaml missing or unreadable


@dataclass
class CampaignInfo:
    """The campaign as its files describe it."""

    name: str
    path: str
    plan: str | None
    description: str | None
    started: str | None
    finished: str | None
    records: list[RunRecord]
    attempts: list[Attempt]
    notes: list[str] = field(default_factory=list)   # what could not be read

    def unique(self, attr: str) -> list[Any]:
        """The distinct known values of a :class:`RunRecord` attribute, in run order."""
        out: list[Any] = []
        for r in self.records:
            v = getattr(r, attr)
            if v is not None and v not in out:
                out.append(v)
        return out

    def settings(self) -> dict[str, list[Any]]:
        """label -> distinct values over the runs (profile settings, sequencer, recorder)."""
        out: dict[str, list[Any]] = {}
        for r in self.records:
            for group in (r.settings, r.sequencer, r.recorder):
                for k, v in group.items():
                    vals = out.setdefault(k, [])
                    if v not in vals:
                        vals.append(v)
        return out

    def record_at(self, path: str) -> RunRecord | None:
        """The record of the run folder ``path``."""
        return next((r for r in self.records if Path(r.path) == Path(path)), None)

    def attempts_of(self, run_id: str) -> Attempt | None:
        return next((a for a in self.attempts if a.run_id == run_id), None)

    @property
    def plan_name(self) -> str | None:
        """The plan's file stem (``thesis`` for ``.../plans/thesis.yaml``), if known."""
        return Path(self.plan).stem if self.plan else None


def _load_yaml(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, f"{path}: missing"
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as err:
        return None, f"{path}: unreadable ({err})"
    if not isinstance(doc, dict):
        return None, f"{path}: not a mapping"
    return doc, None


def _mapping(v: Any) -> dict[str, Any]:
    return v if isinstance(v, dict) else {}


def _pick(doc: Any, keys: Iterable[tuple[str, str]]) -> dict[str, Any]:
    """label -> value of the ``(key, label)`` pairs present in ``doc``."""
    if not isinstance(doc, dict):
        return {}
    return {label: doc[k] for k, label in keys if doc.get(k) is not None}


def run_record(run_dir: Path) -> RunRecord:
    """The recorder's document of ``run_dir`` (run.yaml)."""
    doc, err = _load_yaml(run_dir / "run.yaml")
    if doc is None:
        return RunRecord(run_id=run_dir.name, path=str(run_dir), error=err)
    run = _mapping(doc.get("run"))
    profile = _mapping(run.get("profile"))
    plant = run.get("simulated_plant")
    as_built = None
    if isinstance(plant, dict) and plant.get("as_built_name"):
        as_built = (str(plant["as_built_name"]), str(plant.get("as_built_sha256") or ""))
    settings = _pick(profile, PROFILE_SETTINGS)
    if run.get("settle_time") is not None:
        settings["settle time [s]"] = run["settle_time"]

    torque = _mapping(run.get("planned")).get("planned_peak_torque_nm")

    def text(key: str) -> str | None:
        return str(doc[key]) if doc.get(key) not in (None, "") else None

    return RunRecord(
        run_id=str(doc.get("run_id") or run_dir.name), path=str(run_dir),
        git_commit=text("git_commit"), software_version=text("software_version"),
        host=text("host"), start_time=text("start_time"), stop_time=text("stop_time"),
        stop_reason=text("stop_reason"), as_built=as_built, settings=settings,
        planned_torque_nm=float(torque) if isinstance(torque, (int, float)) else None,
        sequencer=_pick(run.get("sequencer"), SEQUENCER_SETTINGS),
        recorder=_pick(doc.get("recorder"), RECORDER_SETTINGS))


def _attempts(doc: dict[str, Any]) -> list[Attempt]:
    out = []
    for row in doc.get("runs") or []:
        if not isinstance(row, dict) or "run_id" not in row:
            continue
        dur = row.get("duration_s")
        out.append(Attempt(run_id=str(row["run_id"]), attempt=int(row.get("attempt") or 1),
                           success=bool(row.get("success")), message=str(row.get("message") or ""),
                           duration_s=float(dur) if isinstance(dur, (int, float)) else None))
    return out


def campaign_info(path: str | Path) -> CampaignInfo:
    """Describe the campaign folder ``path`` (a run folder works too: a campaign of one).

    Raises ``superb_experiments.analysis.BagError`` when ``path`` holds no run folder.
    """
    path = Path(path)
    runs = discover_runs(path)
    records = [run_record(d) for d in runs]
    notes = [r.error for r in records if r.error]
    summary: dict[str, Any] | None = None
    for folder in dict.fromkeys([path, *(d.parent for d in runs)]):
        if (folder / "campaign.yaml").is_file():
            summary, err = _load_yaml(folder / "campaign.yaml")
            if err:
                notes.append(err)
            break
    else:
        notes.append(f"{path}: no campaign.yaml (the campaign script's summary): plan, retries "
                     "and messages unknown")
    summary = summary or {}
    starts = sorted(r.start_time for r in records if r.start_time)
    stops = sorted(r.stop_time for r in records if r.stop_time)
    name = str(summary.get("campaign") or path.resolve().name)
    return CampaignInfo(
        name=name, path=str(path), plan=str(summary["plan"]) if summary.get("plan") else None,
        description=str(summary["description"]) if summary.get("description") else None,
        started=str(summary.get("started") or (starts[0] if starts else "")) or None,
        finished=str(summary.get("finished") or (stops[-1] if stops else "")) or None,
        records=records, attempts=_attempts(summary), notes=notes)
