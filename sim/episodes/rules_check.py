"""``rosebot rules check``: how a rule set's cuts on what the robot sees agree with its cuts on the ground truth.

For each of N generated plants (plant seed ``seed + k``, placed and surveyed as in an episode) the rule set
runs twice: on the **plant model** (the episode's survey: the wrist camera's views, the vision pipeline, the
views fused in the world frame; or, with ``oracle``, the ground truth itself moved to the world frame and
turned about its crown) and on the **ground truth** (``PlantSkeleton``). Every cut of both is placed on the
ground-truth branch nearest its point; a cut on the model matches one on the ground truth when on the same
branch within 3 cm along it (:func:`rosebot.sim.episodes.plant_models.rule_agreement`, as in episodes).

Per plant and per rule: precision (the share of the model's cuts the ground truth wants too), recall (the
share of the ground truth's cuts found on the model) and F1; per rule and overall, summed over the plants
(matched / chosen, matched / truth). The overall numbers are the rule set's combined cuts
(:func:`rosebot.pruning.run_rule_set`: merged, subsumed dropped). A rule that raises is caught: the report
names the rule, the plant, which plant model and the error with its source line; the other rules go on.
Nothing is cut: only the survey runs. World frame, metres.

With ``season`` every bush grows in that season (a ``plant_generator.SEASONS`` name or a foliage fraction);
by default each draws its own, as in episodes. Each plant's row records its bush's season, and ``by_season``
gives the per-rule and overall figures summed over the plants of each season, as over all plants;
``by_garden`` the same per garden.

Beside the rule agreement, how good the plant model is (with vision): each plant's row has a ``plant_model``
block (:func:`rosebot.sim.episodes.model_quality.plant_model_quality`: 3D branch precision / recall / F1,
accuracy and completeness at 0.5 / 1 / 2 cm, parent correctness, diameter error, phantom wood split by what
the scene has there, the survey's wall time), and ``plant_model`` at the top, in ``by_season`` and in
``by_garden`` sums them (:func:`~rosebot.sim.episodes.model_quality.aggregate_quality`). ``plant_model``
(``per-view`` or ``volumetric``) is how the survey's views become the plant model (``EpisodeConfig.plant_model``).
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rosebot.pruning import RuleSet, Tool, get_rule, run_rule, run_rule_set
from rosebot.sim.episodes.report import season_label, season_order

__all__ = ["DEFAULT_MIN_F1", "FORMAT", "ORACLE_YAW_STEP_RAD", "RuleError", "check_rules", "quality_table",
           "rules_table", "rules_picture"]

FORMAT = "rosebot.rules_check/1"
#: The default least overall F1 for ``rosebot rules check`` to pass.
DEFAULT_MIN_F1 = 0.5
#: With the oracle, plant k is turned by k + 1 times this about its crown (rad): a rule must not depend on the frame.
ORACLE_YAW_STEP_RAD = 2.399963  # the golden angle


@dataclass(frozen=True)
class RuleError:
    """A rule that raised: its label, the plant (index, seed), which plant model, the error and its source line."""

    rule: str
    plant: int
    seed: int
    model: str  # "plant model" or "ground truth"
    error: str
    where: str

    def line(self) -> str:
        """Return the error as one line for the terminal."""
        return (f"rule {self.rule!r} raised on plant {self.plant} (seed {self.seed}), on the {self.model}: "
                f"{self.error} [{self.where}]")

    def to_dict(self) -> dict:
        """Return the error as a JSON-ready dict."""
        return {"rule": self.rule, "plant": self.plant, "seed": self.seed, "model": self.model, "error": self.error,
                "where": self.where}


def _where(e: BaseException, function) -> str:
    """Return 'file:line: source' of the frame that raised ``e``, preferring the rule's own file."""
    frames = traceback.extract_tb(e.__traceback__)
    if not frames:
        return "?"
    own = getattr(getattr(function, "__code__", None), "co_filename", None)
    mine = [f for f in frames if f.filename == own]
    f = mine[-1] if mine else frames[-1]
    return f"{Path(f.filename).name}:{f.lineno}: {(f.line or '').strip()}"


def _labels(rule_set: RuleSet) -> list[str]:
    """Return one label per rule of the set: its name, with #k on the second and later uses of a name."""
    seen: dict[str, int] = {}
    out = []
    for name, _ in rule_set.rules:
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name}#{seen[name]}")
    return out


def _scores(matched: int, chosen: int, truth: int) -> dict:
    precision = matched / chosen if chosen else (1.0 if not truth else 0.0)
    recall = matched / truth if truth else (1.0 if not chosen else 0.0)
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return {"precision": float(precision), "recall": float(recall), "f1": float(f1), "chosen": int(chosen),
            "truth": int(truth), "matched": int(matched)}


def _survey(seed: int, survey_views: int, season=None, plant_model: str = "per-view") -> dict:
    """Return the ground truth, its pose, the fused world-frame plant model of an episode's survey and its quality."""
    from rosebot.sim.episodes.episode import Episode, EpisodeConfig

    episode = Episode(EpisodeConfig(seed=seed, season=season, max_cuts=1, video=False, survey_views=survey_views,
                                    plant_model=plant_model), log=lambda *a, **k: None)
    try:
        episode.begin()
    finally:
        episode.state.close()
    ep = episode.state
    return {"skeleton": ep.initial_skeleton, "T": ep.T_wp, "model": ep.model, "tool": ep.tool,
            "env": ep.config.environment, "views": len(ep.views), "problems": list(episode.problems),
            "events": list(ep.events), "quality": episode.plant_model_quality()}


def _oracle(seed: int, k: int, tool: Tool, season=None) -> dict:
    """Return the ground truth, its pose (turned about the crown) and its world-frame copy as the plant model."""
    from rosebot.pruning.testing import moved
    from rosebot.sim.seeds import run_seeds
    from rosebot.sim.world.plant_generator import generate_plant
    from rosebot.sim.world.plant_skeleton import plant_pose

    skeleton = generate_plant(run_seeds(seed).rng("plant"), season=season)
    T = plant_pose((0.55, 0.0, 0.0), float(((k + 1) * ORACLE_YAW_STEP_RAD) % (2 * np.pi)))
    return {"skeleton": skeleton, "T": T, "model": moved(skeleton, T, "world"), "tool": tool, "env": None,
            "views": 0, "problems": [], "events": [], "quality": None}


def _run_one(label: str, name: str, params: dict, plant, tool: Tool, k: int, seed: int, model: str,
             errors: list[RuleError]):
    try:
        return run_rule(name, plant, tool, **params)
    except Exception as e:  # noqa: BLE001 - a rule author's bug is reported, not fatal
        errors.append(RuleError(label, k, seed, model, f"{type(e).__name__}: {e}", _where(e, get_rule(name).function)))
        return None


def _check_plant(rule_set: RuleSet, k: int, seed: int, got: dict, pictures: Path | None) -> dict:
    """Return the JSON-ready check of one plant: per-rule and overall agreement, errors, picture."""
    from rosebot.sim.episodes.plant_models import rule_agreement

    skeleton, T, model, tool = got["skeleton"], got["T"], got["model"], got["tool"]
    row = {"plant": k, "seed": seed, "env": got["env"], "season": skeleton.params.get("season"),
           "views": got["views"],
           "truth_branches": len(skeleton.branches), "model_branches": 0 if model is None else len(model.branches),
           "model_features": [] if model is None else sorted(model.features), "problems": got["problems"],
           "events": got["events"], "plant_model": got["quality"]}
    if model is None:  # the survey met a physics instability before it could fuse a plant model
        return {**row, "rules": {label: {"error": True} for label in _labels(rule_set)}, "overall": None,
                "disagree": [], "errors": [], "picture": None}

    def world(cuts):
        return [c.transformed(T, "world") for c in cuts]

    errors: list[RuleError] = []
    per_rule, ok_rules, cut_sets = {}, [], {}
    for label, (name, params) in zip(_labels(rule_set), rule_set.rules, strict=True):
        on_model = _run_one(label, name, params, model, tool, k, seed, "plant model", errors)
        on_truth = _run_one(label, name, params, skeleton, tool, k, seed, "ground truth", errors)
        if on_model is None or on_truth is None:
            per_rule[label] = {"error": True}
            continue
        ok_rules.append((name, params))
        chosen, truth = list(on_model.cuts), world(on_truth.cuts)
        a = rule_agreement(chosen, truth, skeleton, T)
        per_rule[label] = {**{key: a[key] for key in ("precision", "recall", "f1", "chosen", "truth", "matched")},
                           "missing_features": list(on_model.missing_features)}
        cut_sets[label] = (chosen, truth)
    overall, chosen_all, truth_all = None, [], []
    if ok_rules:
        subset = rule_set if len(ok_rules) == len(rule_set.rules) else RuleSet(rule_set.name, tuple(ok_rules),
                                                                                rule_set.source)
        try:
            chosen_all = list(run_rule_set(subset, model, tool).cuts)
            truth_all = world(run_rule_set(subset, skeleton, tool).cuts)
            a = rule_agreement(chosen_all, truth_all, skeleton, T)
            overall = {key: a[key] for key in ("precision", "recall", "f1", "chosen", "truth", "matched")}
        except Exception as e:  # noqa: BLE001 - an adjust step or the ordering of a rule's cuts failed
            errors.append(RuleError("(combining the rule set)", k, seed, "plant models", f"{type(e).__name__}: {e}",
                                    _where(e, None)))
    disagree = [label for label, r in per_rule.items() if not r.get("error") and r["f1"] < 1.0]
    picture = None
    if pictures is not None and (disagree or errors):
        picture = str(rules_picture(pictures / f"plant_{k}_seed_{seed}.png", skeleton, T, model, cut_sets,
                                    f"plant {k} (seed {seed}): rule set {rule_set.name!r}"))
    return {**row, "rules": per_rule, "overall": overall, "disagree": disagree,
            "errors": [e.to_dict() for e in errors], "picture": picture}


def check_rules(rule_set: RuleSet, plants: int, seed: int, *, oracle: bool = False, min_f1: float = DEFAULT_MIN_F1,
                pictures: Path | None = None, survey_views: int = 3, season: str | float | None = None,
                plant_model: str = "per-view", log=print) -> dict:
    """Return the JSON-ready report of ``rule_set`` on ``plants`` plants (seeds seed..seed+plants-1); see the module.

    ``ok`` is True when the overall F1 is at least ``min_f1`` and no rule raised; ``pictures`` (a folder) gets
    a picture of every plant where a rule disagrees or raised; ``season`` (a ``SEASONS`` name or a foliage
    fraction) the bushes' season, None: each bush's own; ``plant_model`` how the survey's views become the
    plant model (``per-view`` or ``volumetric``; vision only).
    """
    from rosebot.sim.episodes.model_quality import PLANT_MODELS, aggregate_quality, quality_line
    from rosebot.sim.episodes.plant_models import MATCH_ALONG_M
    from rosebot.sim.errors import SimError
    from rosebot.sim.world.plant_generator import season_foliage

    if plant_model not in PLANT_MODELS:
        raise SimError(f"plant_model={plant_model!r} is not a plant model; expected one of {PLANT_MODELS}")

    if season is not None:
        season_foliage(season)  # one line naming the season, before any plant is grown
        season = season if isinstance(season, str) else float(season)
    t0 = time.perf_counter()
    tool = None
    if oracle:
        from rosebot.control.cutter import load_cutter_geometry

        tool = Tool(load_cutter_geometry().jaw_opening_m)
    rows = []
    for k in range(plants):
        s = seed + k
        t = time.perf_counter()
        got = _oracle(s, k, tool, season) if oracle else _survey(s, survey_views, season, plant_model)
        row = _check_plant(rule_set, k, s, got, pictures)
        row["wall_s"] = round(time.perf_counter() - t, 2)
        rows.append(row)
        o = row["overall"]
        log(f"  plant {k} (seed {s}{', ' + row['env'] if row['env'] else ''}, {season_label(row['season'])}): "
            f"{row['model_branches']} model "
            f"branches" + (f" from {row['views']} views" if not oracle else " (oracle)")
            + (f", F1 {o['f1']:.2f}" if o else "") + (f", {len(row['errors'])} rule errors" if row["errors"] else "")
            + f", {row['wall_s']:.1f} s" + (f"; plant model: {quality_line(row['plant_model'])}"
                                            if row["plant_model"] else ""))
    labels = _labels(rule_set)
    rules, overall = _sums(rows, labels)
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(season_label(r["season"]), []).append(r)
    by_season = {}
    for name in sorted(groups, key=season_order):
        g_rules, g_overall = _sums(groups[name], labels)
        by_season[name] = {"plants": len(groups[name]), "seeds": [r["seed"] for r in groups[name]],
                           "overall": g_overall, "rules": g_rules,
                           "plant_model": aggregate_quality([r["plant_model"] for r in groups[name]])}
    gardens: dict[str, list[dict]] = {}
    for r in rows:
        gardens.setdefault(r["env"] or "(oracle)", []).append(r)
    by_garden = {}
    for name in sorted(gardens):
        g_rules, g_overall = _sums(gardens[name], labels)
        by_garden[name] = {"plants": len(gardens[name]), "seeds": [r["seed"] for r in gardens[name]],
                           "overall": g_overall, "rules": g_rules,
                           "plant_model": aggregate_quality([r["plant_model"] for r in gardens[name]])}
    errors = [e for r in rows for e in r["errors"]]
    threshold = float(min_f1)
    problems = [f"plant {r['plant']} (seed {r['seed']}): {p}" for r in rows for p in r["problems"]]
    ok = overall is not None and overall["f1"] >= threshold and not errors and not problems
    disagreements = []
    for r in rows:
        for label in r["disagree"]:
            x = r["rules"][label]
            disagreements.append({"plant": r["plant"], "seed": r["seed"], "rule": label, "f1": x["f1"],
                                  "precision": x["precision"], "recall": x["recall"], "chosen": x["chosen"],
                                  "truth": x["truth"], "matched": x["matched"], "below_min_f1": x["f1"] < threshold,
                                  "missing_features": x["missing_features"], "picture": r["picture"]})
    return {"format": FORMAT, "frame": "world (m)", "mode": "oracle" if oracle else "vision",
            "rule_set": rule_set.to_dict(), "plants": plants, "seed": seed, "seeds": [seed + k for k in range(plants)],
            "min_f1": threshold, "match_along_m": MATCH_ALONG_M, "ok": bool(ok), "overall": overall, "rules": rules,
            "season": season, "by_season": by_season, "by_garden": by_garden,
            "plant_model_method": None if oracle else plant_model,
            "plant_model": aggregate_quality([r["plant_model"] for r in rows]),
            "errors": errors, "problems": problems, "disagreements": disagreements, "per_plant": rows,
            "pictures": [r["picture"] for r in rows if r["picture"]], "wall_s": round(time.perf_counter() - t0, 2)}


def _sums(rows: list[dict], labels: list[str]) -> tuple[dict, dict | None]:
    """Return (per rule, overall) scores summed over the plant rows ``rows`` (overall None when none had a model)."""
    rules = {}
    for label in labels:
        ok = [r["rules"][label] for r in rows if not r["rules"][label].get("error")]
        rules[label] = {**_scores(sum(x["matched"] for x in ok), sum(x["chosen"] for x in ok),
                                  sum(x["truth"] for x in ok)),
                        "plants": len(ok), "errors": len(rows) - len(ok)}
    ok_rows = [r["overall"] for r in rows if r["overall"] is not None]
    overall = _scores(sum(x["matched"] for x in ok_rows), sum(x["chosen"] for x in ok_rows),
                      sum(x["truth"] for x in ok_rows)) if ok_rows else None
    return rules, overall


def _fmt(x: dict | None) -> str:
    if x is None:
        return f"{'-':>6}{'-':>6}{'-':>8}{'-':>7}{'-':>7}{'-':>6}"
    return (f"{x['chosen']:>6}{x['truth']:>6}{x['matched']:>8}{x['precision']:>7.2f}{x['recall']:>7.2f}"
            f"{x['f1']:>6.2f}")


def rules_table(report: dict) -> str:
    """Return the report as a text table: per plant and rule, per rule over all plants, overall, the set per season."""
    labels = list(report["rules"])
    w = max([12] + [len(x) for x in labels]) + 2
    head = (f"{'plant':<6}{'seed':>6}  {'rule':<{w}}{'chosen':>6}{'truth':>6}{'matched':>8}{'prec':>7}{'recall':>7}"
            f"{'F1':>6}")
    rows = [head]
    for r in report["per_plant"]:
        for label in labels:
            x = r["rules"][label]
            why = "  no plant model (the survey failed)" if r["model_branches"] == 0 and r["problems"] else \
                "  raised (see below)"
            rows.append(f"{r['plant']:<6}{r['seed']:>6}  {label:<{w}}" + (why if x.get("error") else _fmt(x)))
        rows.append(f"{r['plant']:<6}{r['seed']:>6}  {'(rule set)':<{w}}{_fmt(r['overall'])}")
    rows.append("-" * len(head))
    for label in labels:
        x = report["rules"][label]
        rows.append(f"{'all':<6}{'':>6}  {label:<{w}}{_fmt(x)}" + (f"  ({x['errors']} raised)" if x["errors"] else ""))
    rows.append(f"{'all':<6}{'':>6}  {'(rule set)':<{w}}{_fmt(report['overall'])}")
    if report.get("by_season"):
        rows.append("-" * len(head))
    for name, g in report.get("by_season", {}).items():  # the rule set's figures over each season's plants
        what = f"{name} ({g['plants']} plant{'s' if g['plants'] != 1 else ''})"
        rows.append(f"{what:<{14 + w}}{_fmt(g['overall'])}")
    if report.get("plant_model") is not None:
        rows += ["", quality_table(report)]
    return "\n".join(rows)


def _quality_row(name: str, q: dict | None) -> str:
    if q is None:
        return f"{name:<26}  no plant model"
    pc = "-" if q["parent_correctness"] is None else f"{q['parent_correctness']:.2f}"
    de = "-" if q["diameter_error_m"] is None else f"{1000 * q['diameter_error_m']:.1f}"
    acc = "/".join(f"{v:.2f}" for v in q["accuracy"].values())
    comp = "/".join(f"{v:.2f}" for v in q["completeness"].values())
    split = "/".join(f"{v:.2f}" for v in q["phantom_by_label"].values())
    return (f"{name:<26}{q['precision']:>6.2f}{q['recall']:>6.2f}{q['f1']:>6.2f}{pc:>8}{acc:>16}{comp:>16}{de:>8}"
            f"{q['phantom_m']:>10.2f}  {split}")


def quality_table(report: dict) -> str:
    """Return the plant model's quality (vision) as a text table: per plant, overall, per season and garden."""
    q = report.get("plant_model")
    labels = "/".join(q["phantom_by_label"]) if q else ""
    head = (f"{'plant model (' + str(report.get('plant_model_method')) + ')':<26}{'P':>6}{'R':>6}{'F1':>6}"
            f"{'parents':>8}{'acc .5/1/2cm':>16}{'compl .5/1/2cm':>16}{'diam mm':>8}{'phantom m':>10}  {labels}")
    rows = [head]
    walls = []
    for r in report["per_plant"]:
        rows.append(_quality_row(f"plant {r['plant']} (seed {r['seed']})", r.get("plant_model")))
        if r.get("plant_model"):
            walls.append(r["plant_model"]["survey_wall_s"])
    rows.append("-" * len(head))
    rows.append(_quality_row("all", q))
    for key in ("by_season", "by_garden"):
        for name, g in report.get(key, {}).items():
            rows.append(_quality_row(f"{name} ({g['plants']})", g.get("plant_model")))
    if walls:
        rows.append(f"survey wall time: mean {np.mean(walls):.1f} s, max {np.max(walls):.1f} s a plant "
                    f"({report.get('plant_model_method')})")
    return "\n".join(rows)


def rules_picture(path: Path, skeleton, T_world_plant: np.ndarray, model, cut_sets: dict, title: str) -> Path:
    """Return ``path`` after drawing the plant model over the ground truth with every rule's cuts (PNG; world, m).

    Front (x, z) and side (y, z): the ground truth grey, the plant model blue; each rule's cuts on the model as
    numbered crosses (red where the ground truth's rules have no such cut) and on the ground truth as green
    circles; the legend numbers the rules with their F1.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rosebot.sim.episodes.plant_models import rule_agreement

    T = np.asarray(T_world_plant, dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(11, 6.5), dpi=90)
    legend = []
    agreements = {label: rule_agreement(ch, tr, skeleton, T) for label, (ch, tr) in cut_sets.items()}
    for col, (view, k) in enumerate((("front (x, z)", 0), ("side (y, z)", 1))):
        ax = axes[col]
        for b in skeleton.branches:
            w = np.asarray(b.points, dtype=float) @ T[:3, :3].T + T[:3, 3]
            ax.plot(w[:, k], w[:, 2], color="0.65", lw=1.0 + 120 * float(np.mean(b.radii)))
        for b in model.branches:
            p = np.asarray(b.points, dtype=float)
            ax.plot(p[:, k], p[:, 2], color="tab:blue", lw=0.9, alpha=0.7)
        for n, (label, (chosen, truth)) in enumerate(cut_sets.items(), 1):
            a = agreements[label]
            hit_c = {i for i, _ in a["matches"]}
            hit_t = {j for _, j in a["matches"]}
            for j, c in enumerate(truth):
                ax.plot(c.point[k], c.point[2], "o", mfc="none", mec="tab:green" if j in hit_t else "tab:orange",
                        ms=9, mew=1.5)
            for i, c in enumerate(chosen):
                ax.plot(c.point[k], c.point[2], "x", color="tab:purple" if i in hit_c else "tab:red", ms=7, mew=2)
                ax.annotate(str(n), (c.point[k], c.point[2]), textcoords="offset points", xytext=(4, 3), fontsize=7,
                            color="tab:red")
            if col == 0:
                legend.append(f"{n} {label}: F1 {a['f1']:.2f} ({a['matched']}/{a['chosen']} chosen, "
                              f"{a['matched']}/{a['truth']} truth)")
        ax.set_title(f"{view}: truth grey, model blue; model's cuts x (red: not on the truth), truth's o "
                     "(orange: missed)", fontsize=7)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    fig.suptitle(title + "\n" + "\n".join(legend), fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
