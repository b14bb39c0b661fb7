"""The generator's distributions over seeds, as the README's table gives them.

``python -m rosebot.sim.world.plant_stats [N]`` prints the table's rows for N seeds (default 100).

Every quantity is measured on ``generate_plant(numpy.random.default_rng(seed))`` for seeds 0..n-1 (each bush in
its own drawn season); leaves by season are measured on the same seeds with the season set, so that they
compare like for like. Reported as p10 / median / p90 (nearest observed values).
"""

from __future__ import annotations

import sys

import numpy as np

from rosebot.sim.errors import SimError

__all__ = ["generator_distributions", "markdown_rows"]


def _pct(values) -> tuple[float, float, float]:
    v = np.asarray(list(values), dtype=float)
    return tuple(float(x) for x in np.percentile(v, [10, 50, 90], method="nearest")) if len(v) else (0.0, 0.0, 0.0)


def generator_distributions(n: int = 100) -> dict[str, tuple[float, float, float]]:
    """Return {quantity: (p10, median, p90)} over ``n`` seeds (lengths in mm or cm as the key says)."""
    from rosebot.sim.world.plant_generator import SEASONS, generate_plant
    from rosebot.sim.world.plant_mesh import plant_prickles
    from rosebot.sim.world.plant_skeleton import CROWN

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise SimError(f"n must be a positive integer (seeds), got {n!r}")
    rows: dict[str, list] = {k: [] for k in (
        "height_m", "basal_canes", "cane_base_diameter_mm", "max_order", "sub_laterals", "fourth_order",
        "stubs", "dieback_tips", "prickles", "prickle_length_mm", "flowers", "bloom_diameter_cm", "bloom_petals")}
    for seed in range(n):
        p = generate_plant(np.random.default_rng(seed))
        canes = [b for b in p.branches if b.parent == CROWN and b.kind == "shoot"]
        rows["height_m"].append(p.height)
        rows["basal_canes"].append(len(canes))
        rows["cane_base_diameter_mm"].extend(2000.0 * b.radii[0] for b in canes)
        rows["max_order"].append(p.max_order)
        rows["sub_laterals"].append(sum(b.order == 2 and b.kind == "shoot" for b in p.branches))
        rows["fourth_order"].append(sum(b.order == 3 and b.kind == "shoot" for b in p.branches))
        rows["stubs"].append(sum(b.kind == "stub" for b in p.branches))
        rows["dieback_tips"].append(sum(b.kind == "dieback" for b in p.branches))
        pr = plant_prickles(p)
        rows["prickles"].append(len(pr["s"]))
        rows["prickle_length_mm"].extend(1000.0 * pr["length"])
        rows["flowers"].append(len(p.flowers))
        blooms = [f for f in p.flowers if f.kind == "bloom"]
        rows["bloom_diameter_cm"].extend(200.0 * f.radius for f in blooms)
        rows["bloom_petals"].extend(f.petals for f in blooms)
    out = {k: _pct(v) for k, v in rows.items()}
    for season in SEASONS:
        out[f"leaves_{season}"] = _pct(len(generate_plant(np.random.default_rng(seed), season=season).leaves)
                                       for seed in range(n))
    return out


def markdown_rows(stats: dict[str, tuple[float, float, float]]) -> list[str]:
    """Return the README table's rows (``| quantity | p10 / median / p90 |``) of :func:`generator_distributions`."""
    def fmt(v: tuple[float, float, float]) -> str:
        return " / ".join(f"{x:.0f}" if max(abs(y) for y in v) >= 10 else f"{x:.2g}" for x in v)
    return [f"| {k} | {fmt(v)} |" for k, v in stats.items()]


if __name__ == "__main__":
    for row in markdown_rows(generator_distributions(int(sys.argv[1]) if len(sys.argv) > 1 else 100)):
        print(row)
