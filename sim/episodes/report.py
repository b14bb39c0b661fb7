"""What a run of the robot reports: a ``CutOutcome`` per chosen cut and the ``EpisodeReport`` that sums them up.

Frames and units: every point is in the world frame (z up, ground at z = 0), metres; times are seconds of
simulated time (``sim_s``) or of wall-clock time (``wall_s``). A cut counts as within tolerance only when
the branch it aimed at is the one severed (the one definition of ``rosebot.control.accuracy``).
``report.json`` is ``EpisodeReport.to_dict()``; ``EpisodeReport.from_dict`` reads it back.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rosebot.pruning.cut import Cut
from rosebot.sim.errors import SimError

__all__ = ["FAILURE_KINDS", "REPORT_FORMAT", "SUMMARY_KEYS", "CutOutcome", "EpisodeReport", "EpisodeSummary",
           "plant_contact_summary", "season_label", "season_order"]

REPORT_FORMAT = "rosebot.report/1"
#: Why a chosen cut was not attempted, or failed once attempted.
FAILURE_KINDS = ("ik", "planning", "lost_from_view", "given_up", "sim_budget", "no_closing", "physics")
#: The summary keys other tools read (``report.json["summary"]``).
SUMMARY_KEYS = ("cuts_planned", "cuts_attempted", "cuts_within_tolerance", "cut_success_rate", "mean_lateral_error_m",
                "rule_precision", "rule_recall", "unplanned_cuts", "collisions", "contacts", "branches_cut_again",
                "ik_failures", "physics_instabilities", "wall_s", "sim_s")
#: Summary keys added after the first reports were written, with the value an older report stands for.
_LATER_SUMMARY_KEYS = {"contacts": 0, "branches_cut_again": 0}


def _opt_float(v) -> float | None:
    return None if v is None else float(v)


def season_label(season: str | float | None) -> str:
    """Return the name a season is grouped under: its name, a foliage fraction as ``%g``, ``unknown`` for None."""
    if season is None:
        return "unknown"  # a report written before reports recorded the season
    return season if isinstance(season, str) else f"{float(season):g}"


def season_order(label: str) -> tuple:
    """Return the sort key of a :func:`season_label`: the generator's names in order, then fractions, then the rest."""
    from rosebot.sim.world.plant_generator import SEASONS

    names = list(SEASONS)
    if label in names:
        return (0, names.index(label), "")
    try:
        return (1, float(label), "")
    except ValueError:
        return (2, 0.0, label)


@dataclass(frozen=True)
class CutOutcome:
    """One chosen cut (world frame) and what became of it.

    ``branch_id`` in the dict is the aimed ground-truth branch, ``model_branch_id`` the cut's branch in the
    plant model the rules read. ``attempted`` when the robot executed its plan; ``failure_kind`` /
    ``failure`` say why it was not attempted (``ik``: no cut pose; ``planning``: no collision-free
    sequence; ``lost_from_view``: the close look did not find it; ``given_up``: the close look found it but not
    surely enough to cut, its uncertainty above the tolerance; ``sim_budget``: its plan would have run past
    ``max_sim_s``) or why it
    failed (``no_closing``: the jaws never closed; ``physics``: the simulation went unstable, so nothing after
    it is trusted). Errors (m) are the jaw centre against the aimed branch's ground-truth centreline.
    """

    cut: Cut
    attempted: bool
    #: The ground-truth branch the cut aimed at (nearest to the cut point when it was chosen); defaults to
    #: the cut's own branch id, which is a ground-truth id when the rules ran on the ground truth.
    aimed_branch_id: int | None = -1
    lateral_error_m: float | None = None
    along_error_m: float | None = None
    within_tolerance: bool = False
    severed_branch_id: int | None = None
    jaw_centre_m: np.ndarray | None = None
    tracking_max_error_m: float | None = None
    collisions: tuple[str, ...] = ()
    failure_kind: str | None = None
    failure: str = ""
    sim_time_s: float | None = None
    #: The report's number (1-based) of an earlier cut of the same run that had already severed the aimed
    #: branch: this cut cut it again, and it counts once toward ``cuts_within_tolerance``.
    repeat_of: int | None = None
    #: How far (m) the chosen cut point lay from the aimed branch's ground-truth centreline (None: not judged).
    aim_distance_m: float | None = None
    #: What the close look did (views, costs in s, its result; world frame, m), or None without one.
    close_look: dict | None = None
    #: The jaw centre's error split along the cut frame (m): across the jaws, and along the approach.
    across_jaws_error_m: float | None = None
    approach_error_m: float | None = None
    #: The aimed branch's true diameter (m) where the jaws closed on it.
    branch_diameter_m: float | None = None
    #: With compliant wood: what the arm did to the plant during this cut
    #: (:meth:`rosebot.sim.robot.plant_contact.PlantContactMeter.summary`: N, m, branches touched) and the push
    #: its plan expected (``planned_push``: ``CollisionWorld.push_path``); None with rigid wood.
    plant_contact: dict | None = None
    #: Not attempted for want of a plan: what its last plan ran into, by kind
    #: (:func:`rosebot.sim.episodes.blocked.blocked_by`: the target's cane, thick wood, thin wood, the robot,
    #: scenery; obstacle names), or None (attempted, or no collision ruled it out).
    blocked_by: dict | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.cut, Cut):
            raise SimError(f"CutOutcome.cut must be a rosebot.pruning.Cut, got {type(self.cut).__name__}")
        if self.aimed_branch_id == -1:
            object.__setattr__(self, "aimed_branch_id", self.cut.branch_id)
        if self.failure_kind is not None and self.failure_kind not in FAILURE_KINDS:
            raise SimError(f"CutOutcome.failure_kind={self.failure_kind!r} is not one of {FAILURE_KINDS}")
        if (self.failure_kind is None) != (not self.failure):
            raise SimError("CutOutcome.failure must say why exactly when failure_kind is set")
        if self.within_tolerance and (self.severed_branch_id is None or self.severed_branch_id != self.aimed_branch_id):
            raise SimError("CutOutcome.within_tolerance needs the aimed branch to be the one severed")
        if self.jaw_centre_m is not None:
            c = np.asarray(self.jaw_centre_m, dtype=float)
            if c.shape != (3,):
                raise SimError(f"CutOutcome.jaw_centre_m must be a 3-vector (m), got shape {c.shape}")
            object.__setattr__(self, "jaw_centre_m", c)
        object.__setattr__(self, "collisions", tuple(str(c) for c in self.collisions))

    @property
    def succeeded(self) -> bool:
        """Return True when the aimed branch was severed (whatever the lateral error)."""
        return (self.attempted and self.severed_branch_id is not None
                and self.severed_branch_id == self.aimed_branch_id)

    def to_dict(self) -> dict:
        """Return the outcome as a JSON-ready dict: the contract keys first, then the details (m, s)."""
        return {
            "rule": self.cut.rule, "reason": self.cut.reason, "branch_id": self.aimed_branch_id,
            "target_m": self.cut.point.tolist(), "lateral_error_m": _opt_float(self.lateral_error_m),
            "along_error_m": _opt_float(self.along_error_m), "within_tolerance": bool(self.within_tolerance),
            "severed_branch_id": self.severed_branch_id, "attempted": bool(self.attempted),
            "failure_kind": self.failure_kind, "failure": self.failure,
            "jaw_centre_m": None if self.jaw_centre_m is None else self.jaw_centre_m.tolist(),
            "tracking_max_error_m": _opt_float(self.tracking_max_error_m), "collisions": list(self.collisions),
            "sim_time_s": _opt_float(self.sim_time_s), "repeat_of": self.repeat_of,
            "model_branch_id": self.cut.branch_id, "cut": self.cut.to_dict(),
            "aim_distance_m": _opt_float(self.aim_distance_m), "close_look": self.close_look,
            "across_jaws_error_m": _opt_float(self.across_jaws_error_m),
            "approach_error_m": _opt_float(self.approach_error_m),
            "branch_diameter_m": _opt_float(self.branch_diameter_m),
            "plant_contact": self.plant_contact, "blocked_by": self.blocked_by,
        }

    @classmethod
    def from_dict(cls, d: dict) -> CutOutcome:
        """Return a CutOutcome from :meth:`to_dict`'s dict."""
        return cls(cut=Cut.from_dict(d["cut"]), attempted=bool(d["attempted"]), aimed_branch_id=d.get("branch_id"),
                   lateral_error_m=d.get("lateral_error_m"), along_error_m=d.get("along_error_m"),
                   within_tolerance=bool(d.get("within_tolerance", False)),
                   severed_branch_id=d.get("severed_branch_id"), jaw_centre_m=d.get("jaw_centre_m"),
                   tracking_max_error_m=d.get("tracking_max_error_m"), collisions=tuple(d.get("collisions", ())),
                   failure_kind=d.get("failure_kind"), failure=d.get("failure", ""), sim_time_s=d.get("sim_time_s"),
                   repeat_of=d.get("repeat_of"), aim_distance_m=d.get("aim_distance_m"),
                   close_look=d.get("close_look"), across_jaws_error_m=d.get("across_jaws_error_m"),
                   approach_error_m=d.get("approach_error_m"), branch_diameter_m=d.get("branch_diameter_m"),
                   plant_contact=d.get("plant_contact"), blocked_by=d.get("blocked_by"))

    def shortfall(self) -> str | None:
        """Return why this cut is less than was asked of it (not made, missed, wrong branch), or None if made."""
        if self.within_tolerance:
            return None
        where = f"{self.cut.rule} on branch {'-' if self.aimed_branch_id is None else self.aimed_branch_id}"
        if not self.attempted:
            return f"{where}: not attempted ({self.failure_kind}: {self.failure[:120]})"
        if self.failure_kind is not None:
            return f"{where}: failed ({self.failure_kind}: {self.failure[:120]})"
        if self.severed_branch_id != self.aimed_branch_id:
            return f"{where}: severed branch {self.severed_branch_id}, not the aimed one"
        lat = "?" if self.lateral_error_m is None else f"{self.lateral_error_m * 1e3:.1f}"
        return f"{where}: outside tolerance (lateral {lat} mm)"


def plant_contact_summary(cuts: tuple[CutOutcome, ...] | list[CutOutcome]) -> dict | None:
    """Return what the run's cuts did to compliant wood, aggregated (N, m), or None when no cut measured it.

    The most contact force of any cut, the largest deflection of any branch and of a cut's target branch, every
    branch touched, how many cuts touched the plant and how many planned to push thin wood aside.
    """
    metered = [c.plant_contact for c in cuts if c.attempted and c.plant_contact is not None]
    if not metered:
        return None
    return {"cuts_metered": len(metered),
            "max_contact_force_n": max(m["max_contact_force_n"] for m in metered),
            "max_deflection_m": max(m["max_deflection_m"] for m in metered),
            "max_target_deflection_m": max((m["target_deflection_m"] or 0.0) for m in metered),
            "branches_touched": sorted({b for m in metered for b in m["branches_touched"]}),
            "cuts_touching": sum(bool(m["branches_touched"]) for m in metered),
            "cuts_planned_to_push": sum(m.get("planned_push") is not None for m in metered)}


@dataclass(frozen=True)
class EpisodeSummary:
    """The numbers of one run (see ``SUMMARY_KEYS``); rates are fractions, errors metres, times seconds.

    ``cuts_planned``: cuts the rules chose; ``cuts_attempted``: executed; ``cuts_within_tolerance``: aimed
    branches severed within tolerance, each branch once however often it was cut (``branches_cut_again``:
    cuts whose aimed branch an earlier cut had already severed); ``unplanned_cuts``: chosen but not
    attempted; ``ik_failures``: cut points with no valid cut pose; ``collisions``: executed cuts whose
    tracked path touched an obstacle, ``contacts``: the touching samples of all those paths (every 10 ms of
    tracking, robot geom against plant or scenery); ``rule_precision`` / ``rule_recall``: the rules'
    decisions against the same rules on the ground truth (None when the run chose cuts on the ground truth itself).
    """

    cuts_planned: int
    cuts_attempted: int
    cuts_within_tolerance: int
    cut_success_rate: float
    mean_lateral_error_m: float | None
    unplanned_cuts: int
    collisions: int
    contacts: int
    branches_cut_again: int
    ik_failures: int
    physics_instabilities: int
    wall_s: float
    sim_s: float
    rule_precision: float | None = None
    rule_recall: float | None = None

    @classmethod
    def of(cls, cuts: tuple[CutOutcome, ...] | list[CutOutcome], ik_failures: int, wall_s: float, sim_s: float,
           rule_precision: float | None = None, rule_recall: float | None = None) -> EpisodeSummary:
        """Return the summary of the outcomes ``cuts`` (the cut success rate is over attempted cuts)."""
        attempted = [c for c in cuts if c.attempted]
        laterals = [c.lateral_error_m for c in attempted if c.lateral_error_m is not None]
        return cls(
            cuts_planned=len(cuts), cuts_attempted=len(attempted),
            cuts_within_tolerance=len({c.aimed_branch_id for c in attempted if c.within_tolerance}),
            cut_success_rate=float(sum(c.succeeded for c in attempted) / len(attempted)) if attempted else 0.0,
            mean_lateral_error_m=float(np.mean(laterals)) if laterals else None,
            unplanned_cuts=len(cuts) - len(attempted), collisions=sum(bool(c.collisions) for c in attempted),
            contacts=sum(len(c.collisions) for c in attempted),
            branches_cut_again=sum(c.repeat_of is not None for c in attempted),
            ik_failures=int(ik_failures), physics_instabilities=sum(c.failure_kind == "physics" for c in cuts),
            wall_s=float(wall_s), sim_s=float(sim_s), rule_precision=rule_precision, rule_recall=rule_recall)

    def to_dict(self) -> dict:
        """Return the summary as a JSON-ready dict with exactly ``SUMMARY_KEYS``."""
        return {k: getattr(self, k) for k in SUMMARY_KEYS}

    @classmethod
    def from_dict(cls, d: dict) -> EpisodeSummary:
        """Return an EpisodeSummary from :meth:`to_dict`'s dict."""
        d = {**_LATER_SUMMARY_KEYS, **d}
        missing = [k for k in SUMMARY_KEYS if k not in d]
        if missing:
            raise SimError(f"summary is missing keys {missing}")
        return cls(**{k: d[k] for k in SUMMARY_KEYS})


@dataclass(frozen=True)
class EpisodeReport:
    """A whole run: what was run (kind, seed, environment, settings), its summary, one outcome per chosen cut.

    ``problems`` says where the physics failed or the run could not go on; ``shortfalls`` where it did less
    than asked (a chosen cut not made within tolerance, a budget spent with cuts still wanted). ``ok`` is
    True only with neither: the commands exit 3 otherwise.
    ``rule_notes`` are the rules' reasons for the branches they chose no cut on (branch id, or None for
    the plant, and the reason). ``season`` is the bush's (``plant_generator.SEASONS`` name or foliage
    fraction): the one asked for, or the one the generator drew; None in reports written before it was recorded.
    ``plant_model`` is how good the survey's plant model was against the ground truth
    (:func:`rosebot.sim.episodes.model_quality.plant_model_quality`; None with the oracle or without a survey).
    """

    kind: str
    seed: int
    env: str
    summary: EpisodeSummary
    cuts: tuple[CutOutcome, ...]
    settings: dict = field(default_factory=dict)
    problems: tuple[str, ...] = ()
    rule_notes: tuple[tuple[int | None, str], ...] = ()
    shortfalls: tuple[str, ...] = ()
    season: str | float | None = None
    plant_model: dict | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "cuts", tuple(self.cuts))
        object.__setattr__(self, "problems", tuple(self.problems))
        object.__setattr__(self, "shortfalls", tuple(self.shortfalls))
        object.__setattr__(self, "rule_notes", tuple((None if b is None else int(b), str(n))
                                                     for b, n in self.rule_notes))

    @property
    def ok(self) -> bool:
        """Return True when the run did all it was asked (no shortfall), on a stable simulation (no problem)."""
        return not self.problems and not self.shortfalls

    def to_dict(self) -> dict:
        """Return the report as the JSON-ready ``report.json`` dict (world frame, m, s)."""
        return {"format": REPORT_FORMAT, "kind": self.kind, "seed": int(self.seed), "env": self.env,
                "season": self.season, "frame": "world: z up, ground at z = 0; metres, seconds", "ok": self.ok,
                "problems": list(self.problems), "shortfalls": list(self.shortfalls), "summary": self.summary.to_dict(),
                "cuts": [c.to_dict() for c in self.cuts],
                "rule_notes": [{"branch_id": b, "note": n} for b, n in self.rule_notes], "settings": self.settings,
                "plant_model": self.plant_model, "plant_contact": plant_contact_summary(self.cuts)}

    @classmethod
    def from_dict(cls, d: dict) -> EpisodeReport:
        """Return an EpisodeReport from :meth:`to_dict`'s dict."""
        if not isinstance(d, dict) or d.get("format") != REPORT_FORMAT:
            raise SimError(f"not a {REPORT_FORMAT} report (format {d.get('format') if isinstance(d, dict) else d!r})")
        return cls(kind=d["kind"], seed=int(d["seed"]), env=d["env"], summary=EpisodeSummary.from_dict(d["summary"]),
                   cuts=tuple(CutOutcome.from_dict(c) for c in d["cuts"]), settings=d.get("settings", {}),
                   problems=tuple(d.get("problems", ())), shortfalls=tuple(d.get("shortfalls", ())),
                   rule_notes=tuple((n["branch_id"], n["note"]) for n in d.get("rule_notes", ())),
                season=d.get("season"), plant_model=d.get("plant_model"))
