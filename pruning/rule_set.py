"""Rule sets: named lists of rules with their parameters, written as TOML files, and running them on a plant.

A rule-set file::

    name = "default"                  # required
    description = "what it is for"    # optional
    [[rule]]                          # one table per rule, run in this order
    name = "height_limit"             # a registered rule
    max_height_m = 0.55               # any of the rule's parameters; the others keep their defaults
    [[rule]]
    name = "dead_wood"

:func:`load_rule_set` reads one (the shipped ones: ``assets/rules/*.toml``, :func:`default_rule_set`); any
mistake is one :class:`PruningError` line ``FILE:LINE: key 'KEY': what is wrong`` (TOML syntax, a missing
``name``, an unknown rule or parameter, a wrong type, a value out of range). :func:`run_rule_set` runs
every rule, lets rules with an ``adjust`` step (``outward_bud``) move the other rules' cuts, then merges,
drops the subsumed and orders the cuts (:func:`rosebot.pruning.ordering.order_cuts`).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rosebot.pruning.cut import Cut, RuleResult, Tool
from rosebot.pruning.errors import PruningError
from rosebot.pruning.ordering import MERGE_M, DroppedCut, order_cuts
from rosebot.pruning.params import ParamError
from rosebot.pruning.plant import FEATURES, PlantModel, check_plant
from rosebot.pruning.registry import RULES, get_rule, run_rule
from rosebot.pruning.rules import clean_cut_points  # noqa: F401  (registers the built-in rules)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["RuleSet", "RuleSetResult", "default_rule_set", "load_rule_set", "run_rule_set"]

_TOP_KEYS = ("name", "description", "rule")


class _EntryError(Exception):
    """A mistake in a rule set: the rule's index (or None for the top level), the key, and what is wrong."""

    def __init__(self, index: int | None, key: str | None, message: str) -> None:
        super().__init__(message)
        self.index, self.key, self.message = index, key, message


class _EmptyPlant:
    """A plant with no branches and every feature: rules check their parameters on it."""

    branches: tuple = ()
    frame = "plant"
    features = frozenset(FEATURES)


def _type_name(default: object) -> str:
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(type(default),
                                                                                            type(default).__name__)


def _coerce(rule: str, key: str, value: object, default: object) -> object:
    """Return ``value`` in the type of the parameter's default (ints for floats); raise ParamError otherwise."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, (tuple, list)):
        ok = isinstance(value, (tuple, list))
        value = tuple(value) if ok else value
    else:
        ok = True
    if not ok:
        raise ParamError(rule, key, f"must be {_type_name(default)}, got {value!r} ({type(value).__name__})")
    return value


def _check_rule(index: int, entry: object) -> tuple[str, dict]:
    """Return (rule name, params with their types) of the ``index``-th rule entry; raise _EntryError."""
    if not isinstance(entry, dict):
        raise _EntryError(index, None, f"rule {index + 1} must be a table of name and parameters, got "
                                       f"{type(entry).__name__}")
    if "name" not in entry:
        raise _EntryError(index, "name", f"rule {index + 1} has no 'name' (the rule to run; rules are "
                                       f"{', '.join(sorted(RULES))})")
    name = entry["name"]
    if not isinstance(name, str) or name not in RULES:
        raise _EntryError(index, "name", f"rule {index + 1}: no rule named {name!r}; rules are "
                                         f"{', '.join(sorted(RULES))}")
    spec = RULES[name]
    params = {}
    for key, value in entry.items():
        if key == "name":
            continue
        if key not in spec.defaults:
            raise _EntryError(index, key, f"rule {index + 1} ({name}): no parameter {key!r}; its parameters are "
                                          f"{', '.join(sorted(spec.defaults)) or 'none'}")
        try:
            params[key] = _coerce(name, key, value, spec.defaults[key])
        except ParamError as e:
            raise _EntryError(index, key, f"rule {index + 1} ({name}): {e.detail}") from None
    try:  # the rule checks its own ranges first thing; an empty plant gives it nothing else to do
        spec.function(_EmptyPlant(), Tool(0.014), **params)
    except ParamError as e:
        raise _EntryError(index, e.param if e.param in params else None, f"rule {index + 1} ({name}): {e.detail}"
                          ) from None
    except PruningError as e:
        key = next((k for k in params if re.search(rf"\b{re.escape(k)}\b", str(e))), None)
        raise _EntryError(index, key, f"rule {index + 1} ({name}): {e}") from None
    except Exception:  # noqa: BLE001 - a rule that cannot run on an empty plant is checked when it runs
        pass
    return name, params


def _check_data(data: object) -> tuple[str, str, tuple[tuple[str, dict], ...]]:
    """Return (name, description, rules) of a parsed rule set; raise _EntryError."""
    if not isinstance(data, dict):
        raise _EntryError(None, None, f"a rule set must be a table, got {type(data).__name__}")
    for key in data:
        if key not in _TOP_KEYS:
            raise _EntryError(None, key, f"unknown key {key!r}; a rule set has name, description and [[rule]] tables")
    if "name" not in data:
        raise _EntryError(None, "name", "missing key 'name' (the rule set's name)")
    name, description = data["name"], data.get("description", "")
    if not isinstance(name, str) or not name.strip():
        raise _EntryError(None, "name", f"the rule set's name must be a non-empty string, got {name!r}")
    if not isinstance(description, str):
        raise _EntryError(None, "description", f"description must be a string, got {description!r}")
    rules = data.get("rule")
    if rules is None:
        raise _EntryError(None, "rule", "no [[rule]] tables: a rule set runs at least one rule")
    if not isinstance(rules, list):
        raise _EntryError(None, "rule", "rule must be [[rule]] tables (an array of tables), not a single [rule]")
    if not rules:
        raise _EntryError(None, "rule", "no [[rule]] tables: a rule set runs at least one rule")
    return name, description, tuple(_check_rule(i, entry) for i, entry in enumerate(rules))


_RULE_HEADER = re.compile(r"^\s*\[\[\s*rule\s*\]\]")
_TABLE_HEADER = re.compile(r"^\s*\[")


def _key_line(text: str, index: int | None, key: str | None) -> int:
    """Return the 1-based line of ``key`` in the ``index``-th [[rule]] table (None: top level) of ``text``.

    tomllib gives no positions for keys: the lines are scanned for the table headers and ``key =``. Falls
    back to the table's header line (or line 1).
    """
    lines = text.splitlines()
    table, header_line = -1, 1
    pattern = None if key is None else re.compile(rf"^\s*(?:{re.escape(key)}|\"{re.escape(key)}\"|'{re.escape(key)}')"
                                                  r"\s*[=.]")
    other_table = False
    for n, line in enumerate(lines, start=1):
        if _RULE_HEADER.match(line):
            table, other_table = table + 1, False
            if table == index:
                header_line = n
            continue
        if _TABLE_HEADER.match(line):
            other_table = True
            if index is None and key is not None and re.match(rf"^\s*\[+\s*{re.escape(key)}\s*\]", line):
                return n
            continue
        in_place = (index is None and table == -1 and not other_table) or (index is not None and table == index
                                                                            and not other_table)
        if in_place and pattern is not None and pattern.match(line):
            return n
    return header_line if index is not None else 1


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise PruningError(f"cannot write {v!r} ({type(v).__name__}) to TOML")


@dataclass(frozen=True)
class RuleSet:
    """A named, ordered list of (rule name, parameters); ``source`` is the file it came from (or None)."""

    name: str
    rules: tuple[tuple[str, dict], ...]
    source: str | None = None
    description: str = ""

    def __post_init__(self) -> None:
        data = {"name": self.name, "description": self.description,
                "rule": [{"name": n, **dict(p)} for n, p in self.rules] if isinstance(self.rules, (tuple, list))
                else self.rules}
        try:
            name, description, rules = _check_data(data)
        except _EntryError as e:
            raise PruningError(f"rule set {self.name!r}: {e.message}") from None
        object.__setattr__(self, "rules", rules)
        object.__setattr__(self, "source", None if self.source is None else str(self.source))

    @classmethod
    def from_toml_text(cls, text: str, source: str = "<text>") -> RuleSet:
        """Return the rule set written in TOML ``text``; errors name ``source``, the line and the key."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            line = getattr(e, "lineno", None)
            msg = str(getattr(e, "msg", e))
            found = re.search(r"\(at line (\d+), column (\d+)\)", str(e))
            if line is None and found:
                line = int(found.group(1))
            msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", msg)
            key = None
            if line and 0 < line <= len(text.splitlines()):
                m = re.match(r"^\s*([A-Za-z0-9_\-\"']+)\s*=", text.splitlines()[line - 1])
                key = m.group(1).strip("\"'") if m else None
            where = f" key {key!r}:" if key else ""
            raise PruningError(f"{source}:{line or 1}:{where} TOML syntax error: {msg}") from None
        try:
            name, description, rules = _check_data(data)
        except _EntryError as e:
            line = _key_line(text, e.index, e.key)
            where = f" key {e.key!r}:" if e.key else ""
            raise PruningError(f"{source}:{line}:{where} {e.message}") from None
        return cls(name, rules, source, description)

    def to_toml_text(self) -> str:
        """Return the rule set as TOML text that :meth:`from_toml_text` reads back to an equal rule set."""
        lines = [f"name = {_toml_value(self.name)}"]
        if self.description:
            lines.append(f"description = {_toml_value(self.description)}")
        for name, params in self.rules:
            lines += ["", "[[rule]]", f"name = {_toml_value(name)}"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in params.items()]
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        """Return the rule set as a JSON-ready dict."""
        return {"name": self.name, "description": self.description, "source": self.source,
                "rules": [{"name": n, "params": {k: list(v) if isinstance(v, tuple) else v for k, v in p.items()}}
                          for n, p in self.rules]}

    @classmethod
    def from_dict(cls, d: dict) -> RuleSet:
        """Return a RuleSet from :meth:`to_dict`'s dict (checked like a file, without line numbers)."""
        try:
            rules = tuple((r["name"], dict(r.get("params", {}))) for r in d["rules"])
            return cls(d["name"], rules, d.get("source"), d.get("description", ""))
        except (KeyError, TypeError, AttributeError) as e:
            raise PruningError(f"not a rule-set dict: {e!r}") from None


def load_rule_set(path: str | Path) -> RuleSet:
    """Return the rule set in the TOML file ``path``; one PruningError line (file, line, key) if it is malformed."""
    p = Path(path)
    if not p.is_file():
        raise PruningError(f"rule-set file {str(p)!r} does not exist")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise PruningError(f"rule-set file {str(p)!r} cannot be read: {e}") from None
    return RuleSet.from_toml_text(text, str(p))


def default_rule_set() -> RuleSet:
    """Return the shipped default rule set (``assets/rules/default.toml``: the paper's rules)."""
    from rosebot.assets import asset_path

    return load_rule_set(asset_path("rules", "default.toml"))


@dataclass(frozen=True)
class RuleSetResult:
    """What a rule set asks for: each rule's result, the combined cuts in order, the cuts dropped, the notes.

    ``notes`` are (rule, branch id or None for the plant, text): every rule's notes, then those of the
    steps that adjusted the cuts (e.g. ``outward_bud``).
    """

    rule_set: str
    frame: str
    results: tuple[RuleResult, ...]
    cuts: tuple[Cut, ...]
    dropped: tuple[DroppedCut, ...] = ()
    notes: tuple[tuple[str, int | None, str], ...] = field(default=())

    def __post_init__(self) -> None:
        object.__setattr__(self, "results", tuple(self.results))
        object.__setattr__(self, "cuts", tuple(self.cuts))
        object.__setattr__(self, "dropped", tuple(self.dropped))
        object.__setattr__(self, "notes", tuple((str(r), None if b is None else int(b), str(t))
                                                for r, b, t in self.notes))

    def to_dict(self) -> dict:
        """Return the result as a JSON-ready dict (m)."""
        return {"rule_set": self.rule_set, "frame": self.frame, "results": [r.to_dict() for r in self.results],
                "cuts": [c.to_dict() for c in self.cuts], "dropped": [d.to_dict() for d in self.dropped],
                "notes": [{"rule": r, "branch_id": b, "note": t} for r, b, t in self.notes]}

    @classmethod
    def from_dict(cls, d: dict) -> RuleSetResult:
        """Return a RuleSetResult from :meth:`to_dict`'s dict."""
        try:
            return cls(d["rule_set"], d["frame"], tuple(RuleResult.from_dict(r) for r in d["results"]),
                       tuple(Cut.from_dict(c) for c in d["cuts"]), tuple(DroppedCut.from_dict(x) for x in d["dropped"]),
                       tuple((n["rule"], n["branch_id"], n["note"]) for n in d.get("notes", [])))
        except (KeyError, TypeError) as e:
            raise PruningError(f"not a rule-set result dict: {e!r}") from None


def run_rule_set(rule_set: RuleSet, plant: PlantModel, tool: Tool, *, merge_m: float = MERGE_M) -> RuleSetResult:
    """Return every rule's result and the combined, ordered cuts (the plant's frame, m) of ``rule_set`` on ``plant``."""
    if not isinstance(rule_set, RuleSet):
        raise PruningError(f"rule_set must be a RuleSet (load_rule_set), got {type(rule_set).__name__}")
    check_plant(plant)
    results = tuple(run_rule(name, plant, tool, **params) for name, params in rule_set.rules)
    cuts = [c for r in results for c in r.cuts]
    notes = [(r.rule, b, t) for r in results for b, t in r.notes]
    for name, params in rule_set.rules:
        spec = get_rule(name)
        adjust: Callable[..., tuple] | None = spec.adjust
        if adjust is None:
            continue
        mine = [c for c in cuts if c.rule == name]
        others, more = adjust([c for c in cuts if c.rule != name], plant, tool, **{**spec.defaults, **params})
        cuts = list(others) + mine
        notes += [(name, b, t) for b, t in more]
    ordered, dropped = order_cuts(cuts, plant, merge_m=merge_m)
    return RuleSetResult(rule_set.name, str(plant.frame), results, ordered, dropped, tuple(notes))
