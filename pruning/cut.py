"""What rules return: a ``Cut`` (where and how to cut, and why), the ``Tool`` it is for, a ``RuleResult``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rosebot.pruning.errors import PruningError

__all__ = ["Cut", "RuleResult", "Tool"]


def _vec(name: str, v: object, unit: bool = False) -> np.ndarray:
    a = np.array(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise PruningError(f"{name} must be a finite 3-vector, got {v!r}")
    if unit:
        n = float(np.linalg.norm(a))
        if n < 1e-9:
            raise PruningError(f"{name} must be a non-zero direction, got {v!r}")
        if abs(n - 1.0) > 1e-12:  # a unit vector is kept as it is, so JSON round trips are exact
            a = a / n
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Tool:
    """The cutter a rule chooses cuts for: jaw opening (m) and the least lateral tolerance worth cutting with (m).

    A branch of diameter d fits when ``(jaw_opening_m - d) / 2 >= min_tolerance_m``.
    """

    jaw_opening_m: float
    min_tolerance_m: float = 0.0015

    def __post_init__(self) -> None:
        if not (np.isfinite(self.jaw_opening_m) and self.jaw_opening_m > 0):
            raise PruningError(f"Tool.jaw_opening_m must be > 0 (m), got {self.jaw_opening_m!r}")
        if not (np.isfinite(self.min_tolerance_m) and 0 <= self.min_tolerance_m < self.jaw_opening_m / 2):
            raise PruningError(f"Tool.min_tolerance_m must be in [0, jaw_opening_m / 2) (m), got "
                               f"{self.min_tolerance_m!r}")

    @property
    def max_diameter_m(self) -> float:
        """Return the thickest branch (m) the tool cuts with ``min_tolerance_m`` to spare."""
        return self.jaw_opening_m - 2 * self.min_tolerance_m

    def to_dict(self) -> dict:
        """Return the tool as a JSON-ready dict (m)."""
        return {"jaw_opening_m": float(self.jaw_opening_m), "min_tolerance_m": float(self.min_tolerance_m)}

    @classmethod
    def from_dict(cls, d: dict) -> Tool:
        """Return a Tool from :meth:`to_dict`'s dict."""
        return cls(float(d["jaw_opening_m"]), float(d.get("min_tolerance_m", 0.0015)))


@dataclass(frozen=True)
class Cut:
    """One cut a rule asks for, in the plant model's frame (m).

    ``point`` on the centreline of branch ``branch_id`` at arc length ``s_m`` from its base; ``normal`` is the
    cutting plane's normal, the branch tangent (base to tip); ``approach`` the preferred direction the jaws move
    in (unit, roughly across the branch) or None to let the robot choose; ``diameter_m`` the branch there;
    ``rule`` the rule's registered name and ``reason`` why, for a person. ``window_m`` (before, after) is how far
    along the branch (m; negative towards its base) the cut may move and still do what the rule wants: where
    the jaws cannot reach the point itself, the robot may cut there instead.
    """

    branch_id: int
    point: np.ndarray
    normal: np.ndarray
    diameter_m: float
    rule: str
    reason: str
    frame: str
    s_m: float = 0.0
    approach: np.ndarray | None = None
    window_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "branch_id", int(self.branch_id))
        object.__setattr__(self, "point", _vec("Cut.point", self.point))
        object.__setattr__(self, "normal", _vec("Cut.normal", self.normal, unit=True))
        if self.approach is not None:
            object.__setattr__(self, "approach", _vec("Cut.approach", self.approach, unit=True))
        if not (np.isfinite(self.diameter_m) and self.diameter_m > 0):
            raise PruningError(f"Cut.diameter_m must be > 0 (m), got {self.diameter_m!r}")
        if not (np.isfinite(self.s_m) and self.s_m >= 0):
            raise PruningError(f"Cut.s_m must be >= 0 (m), got {self.s_m!r}")
        for name in ("rule", "reason", "frame"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise PruningError(f"Cut.{name} must be a non-empty string, got {getattr(self, name)!r}")
        try:
            lo, hi = (float(x) for x in self.window_m)
        except (TypeError, ValueError):
            raise PruningError(f"Cut.window_m must be (before, after) in m, got {self.window_m!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= 0.0 <= hi):
            raise PruningError(f"Cut.window_m must hold 0: (before <= 0, after >= 0) m, got {self.window_m!r}")
        object.__setattr__(self, "window_m", (lo, hi))

    def transformed(self, T: np.ndarray, frame: str) -> Cut:
        """Return this cut in another frame: ``T`` (4x4) maps points of this cut's frame into ``frame``."""
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4):
            raise PruningError(f"T must be a 4x4 transform, got shape {T.shape}")
        R, t = T[:3, :3], T[:3, 3]
        return Cut(self.branch_id, R @ self.point + t, R @ self.normal, self.diameter_m, self.rule, self.reason,
                   frame, self.s_m, None if self.approach is None else R @ self.approach, self.window_m)

    def to_dict(self) -> dict:
        """Return the cut as a JSON-ready dict (m)."""
        return {"branch_id": self.branch_id, "point_m": self.point.tolist(), "normal": self.normal.tolist(),
                "approach": None if self.approach is None else self.approach.tolist(),
                "diameter_m": float(self.diameter_m), "s_m": float(self.s_m), "rule": self.rule,
                "reason": self.reason, "frame": self.frame, "window_m": list(self.window_m)}

    @classmethod
    def from_dict(cls, d: dict) -> Cut:
        """Return a Cut from :meth:`to_dict`'s dict."""
        try:
            return cls(int(d["branch_id"]), d["point_m"], d["normal"], float(d["diameter_m"]), d["rule"], d["reason"],
                       d["frame"], float(d.get("s_m", 0.0)), d.get("approach"), tuple(d.get("window_m", (0.0, 0.0))))
        except (KeyError, TypeError) as e:
            raise PruningError(f"not a cut dict: {e!r} (keys {sorted(d) if isinstance(d, dict) else type(d)})") from e


@dataclass(frozen=True)
class RuleResult:
    """A rule's answer: the cuts it wants, and notes for the branches (or the plant, id None) it left alone."""

    rule: str
    cuts: tuple[Cut, ...] = ()
    notes: tuple[tuple[int | None, str], ...] = field(default=())
    #: Plant features the rule needed and the plant lacked (the rule then did what it could without them).
    missing_features: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "cuts", tuple(self.cuts))
        object.__setattr__(self, "notes", tuple((None if b is None else int(b), str(t)) for b, t in self.notes))
        object.__setattr__(self, "missing_features", tuple(self.missing_features))
        for c in self.cuts:
            if not isinstance(c, Cut):
                raise PruningError(f"RuleResult.cuts must hold Cut objects, got {type(c).__name__}")

    def to_dict(self) -> dict:
        """Return the result as a JSON-ready dict."""
        return {"rule": self.rule, "cuts": [c.to_dict() for c in self.cuts],
                "notes": [{"branch_id": b, "note": t} for b, t in self.notes],
                "missing_features": list(self.missing_features)}

    @classmethod
    def from_dict(cls, d: dict) -> RuleResult:
        """Return a RuleResult from :meth:`to_dict`'s dict."""
        return cls(d["rule"], tuple(Cut.from_dict(c) for c in d.get("cuts", [])),
                   tuple((n["branch_id"], n["note"]) for n in d.get("notes", [])), tuple(d.get("missing_features", ())))
