"""What an episode tells those who record it: phases, views, plant models and outcomes, as they happen.

An :class:`EpisodeObserver` receives every event of a running episode (the video, the 3D replay and the
narration that overlays the video are observers); each method is a no-op by default, so an observer
implements only what it records, and an episode with none costs nothing. Frames: world (z up, m), poses as
4x4 matrices of the named frame in the world; times are simulated seconds (``data.time``).

:class:`Narration` is the observer that keeps the episode's current state (phase, cut, target, last
outcome) for whoever draws it; while a plan runs, the phase follows the plan's segment at the scene's clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PHASES", "EpisodeObserver", "Narration", "phase_of_segment"]

#: The phases of an episode, in the order they first happen.
PHASES = ("survey", "choose", "look", "approach", "cut", "retreat", "done")


def phase_of_segment(name: str, looking: bool) -> str:
    """Return the phase a plan segment named ``name`` belongs to (``looking``: the plan brings a close look)."""
    if name in ("to_precut", "approach"):
        return "approach"
    if name in ("close_jaws", "open_jaws"):
        return "cut"
    if name.startswith(("retreat", "out")) or name == "fold_home":  # retreat, retreat_out (the planner's names)
        return "retreat"
    if name.startswith("survey"):
        return "survey"
    return "look" if looking else "approach"


class EpisodeObserver:
    """Receives an episode's events; every method returns None and does nothing unless overridden."""

    def phase(self, name: str, sim_time_s: float, cut_index: int | None = None, cut=None, note: str = "") -> None:
        """Return None; the episode entered phase ``name`` (one of PHASES) at ``sim_time_s`` (s).

        ``cut_index`` (1-based, as in the report) and ``cut`` (a world-frame :class:`rosebot.pruning.Cut`) name
        the cut being worked on, when there is one; ``note`` says why (a survey view's purpose, a rule's reason).
        """

    def executing(self, plan, t0_s: float, looking: bool) -> None:
        """Return None; ``plan`` (a :class:`rosebot.control.segments.Plan`) starts at sim time ``t0_s`` (s)."""

    def view(self, purpose: str, sim_time_s: float, frame, result, T_world_cam: np.ndarray, reconstruction) -> None:
        """Return None; a stereo look: ``frame`` (StereoFrame), ``result`` (PipelineResult), the left optical frame's
        pose by forward kinematics (4x4, world) and the view's Reconstruction in the world frame."""

    def close_view(self, role: str, sim_time_s: float, frame, T_world_cam: np.ndarray, view, result) -> None:
        """Return None; a view of the close look (``role``: find, sweep or close): ``frame`` (StereoFrame), the left
        optical frame's pose by forward kinematics (4x4, world), ``view`` (a vision.close_look.LookView: both
        eyes' branch probabilities) and ``result`` (the LocalisedSegment of the views so far, world frame)."""

    def model(self, model, sim_time_s: float, truth, T_world_plant: np.ndarray, round_index: int) -> None:
        """Return None; the plant model the rules read in round ``round_index`` (a world-frame Reconstruction, or
        None with the oracle), beside the ground truth now (PlantSkeleton in the plant frame at ``T_world_plant``)."""

    def localised(self, cut_index: int, cut, points_world: np.ndarray | None, sim_time_s: float) -> None:
        """Return None; the close look localised cut ``cut_index`` as ``cut`` (world) on the branch whose
        centreline ``points_world`` (N x 3, m) it saw; ``cut`` is None when the branch was lost from view."""

    def outcome(self, cut_index: int, outcome, sim_time_s: float) -> None:
        """Return None; cut ``cut_index`` ended as ``outcome`` (a CutOutcome, world frame)."""

    def close(self) -> None:
        """Return None; the episode is over (finished or interrupted): flush and free."""


@dataclass
class _CutState:
    """The cut worked on: its report number, the Cut (world), its rule and reason, and the branch it aims at.

    ``target_branch_id`` is the ground-truth branch nearest the cut's point (refined after a close look), the one
    the report judges it on, ``target_distance_m`` (m) how far the cut's point is from it; ``model_branch_id`` the
    plant model's branch the rules chose (a reconstruction's id in vision mode, the same as the target with the
    oracle).
    """

    index: int
    cut: object
    rule: str
    reason: str
    target_branch_id: int | None
    model_branch_id: int | None = None
    #: How far (m) the cut's point is from the target branch's centreline (vision can put it beside any branch).
    target_distance_m: float | None = None


class Narration(EpisodeObserver):
    """The episode's current state for overlays: phase, sim clock, the cut worked on and the last outcome."""

    def __init__(self) -> None:
        self._phase = "survey"
        self.note = ""
        self.current: _CutState | None = None
        self.localised_points: np.ndarray | None = None
        self.localised_cut = None
        self.last_outcome: str = ""
        self.last_outcome_ok: bool | None = None
        self._plan = None
        self._t0 = 0.0
        self._looking = False
        self.round_index = 0
        self.model_points: list[np.ndarray] = []
        #: The ground truth of the last round (PlantSkeleton, plant frame) and its world pose (4x4, m).
        self.truth = None
        self.T_world_plant: np.ndarray | None = None
        #: Every cut's ending so far: (report number, words, within tolerance).
        self.history: list[tuple[int, str, bool]] = []

    def phase(self, name, sim_time_s, cut_index=None, cut=None, note="") -> None:
        """Return None; remember the phase and, when given, the cut worked on."""
        self._phase, self.note, self._plan = name, note, None
        if cut_index is not None and cut is not None and (self.current is None or self.current.index != cut_index):
            target, distance = self._aim(cut)
            self.current = _CutState(cut_index, cut, str(cut.rule), str(cut.reason), target,
                                     getattr(cut, "branch_id", None), distance)
            self.localised_points, self.localised_cut = None, None
            self.last_outcome, self.last_outcome_ok = "", None

    def executing(self, plan, t0_s, looking) -> None:
        """Return None; follow ``plan``'s segments from sim time ``t0_s`` (s)."""
        self._plan, self._t0, self._looking = plan, float(t0_s), bool(looking)

    def model(self, model, sim_time_s, truth, T_world_plant, round_index) -> None:
        """Return None; remember the round and the ground truth the next cut aims at."""
        self.round_index = int(round_index)
        self.truth, self.T_world_plant = truth, np.asarray(T_world_plant, dtype=float)

    def _aim(self, cut) -> tuple[int | None, float | None]:
        """Return (id, distance m) of the ground-truth branch ``cut``'s point (world) is nearest; Nones without one."""
        from rosebot.sim.episodes.plant_models import aim_at

        if cut is None or self.truth is None:
            return None, None
        aim = aim_at(self.truth, self.T_world_plant, np.asarray(cut.point, dtype=float))
        return aim.branch_id, (aim.distance_m if aim.branch_id is not None else None)

    def localised(self, cut_index, cut, points_world, sim_time_s) -> None:
        """Return None; remember the localised centreline (world) for the wrist overlay."""
        self.localised_cut = cut
        self.localised_points = None if points_world is None else np.asarray(points_world, dtype=float)
        if cut is not None and self.current is not None and self.current.index == cut_index:
            # the episode judges the refined cut on this branch
            self.current.target_branch_id, self.current.target_distance_m = self._aim(cut)
        if cut is None:
            self.last_outcome, self.last_outcome_ok = "lost from view", False

    def outcome(self, cut_index, outcome, sim_time_s) -> None:
        """Return None; remember how the cut ended, in words, and the ground-truth branch the report judged it on."""
        if self.current is not None and self.current.index == cut_index:
            self.current.target_branch_id = outcome.aimed_branch_id
        self.last_outcome_ok = bool(outcome.within_tolerance)
        if outcome.within_tolerance:
            self.last_outcome = f"within tolerance ({outcome.lateral_error_m * 1e3:.2f} mm)"
        elif not outcome.attempted:
            self.last_outcome = {"lost_from_view": "lost from view", "given_up": "given up (unsure where it is)",
                                 "ik": "unreachable (no cut pose)",
                                 "planning": "unreachable (no collision-free path)"}.get(
                outcome.failure_kind, outcome.failure_kind or "not attempted")
        elif outcome.lateral_error_m is not None:
            wrong = outcome.severed_branch_id is not None and outcome.severed_branch_id != outcome.aimed_branch_id
            self.last_outcome = (f"missed ({outcome.lateral_error_m * 1e3:.2f} mm"
                                 + (f", severed branch {outcome.severed_branch_id} instead)" if wrong else ")"))
        else:
            self.last_outcome = f"failed ({outcome.failure_kind or 'missed'})"
        self.history.append((int(cut_index), self.last_outcome, self.last_outcome_ok))

    def phase_at(self, sim_time_s: float) -> str:
        """Return the phase at sim time ``sim_time_s`` (s): the running plan's segment, else the last phase set."""
        if self._plan is not None and self._plan.segments and self._phase != "survey":
            t = sim_time_s - self._t0
            if t >= 0.0:  # after the plan's end, its last segment's phase until the next phase begins
                seg = self._plan.segments[self._plan.segment_index(min(t, self._plan.duration))]
                return phase_of_segment(seg.name, self._looking)
        return self._phase
