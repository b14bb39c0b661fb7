"""The plant model's measurements (rosebot.vision.model_metrics) on hand-made plants whose answers are exact."""

import numpy as np
import pytest

from rosebot.vision.errors import VisionError
from rosebot.vision.model_metrics import PlainBranch, PlainPlant, model_scores, plant_from_arrays


def _line(a, b, n=60):
    return np.linspace(np.asarray(a, float), np.asarray(b, float), n)


def _truth():
    """A cane (root, parent 0 = crown) with two laterals, one with a sub-lateral; ids 1..4 as the simulator's."""
    cane = _line([0, 0, 0.0], [0, 0, 0.5])
    lat_a = _line([0, 0, 0.2], [0.2, 0, 0.35])
    lat_b = _line([0, 0, 0.35], [-0.15, 0.05, 0.5])
    sub = _line([0.1, 0, 0.275], [0.15, 0.15, 0.3])
    points = [cane, lat_a, lat_b, sub]
    radii = [np.full(len(p), r) for p, r in zip(points, (0.006, 0.004, 0.003, 0.002), strict=True)]
    return plant_from_arrays(points, radii, parents=[0, 1, 1, 2], ids=[1, 2, 3, 4])


def _as_model(plant, shift=(0.0, 0.0, 0.0), parents=None, drop=(), ids_from=10):
    """Return a model-like copy of ``plant``: new ids, roots as None, moved by ``shift`` (m), some branches dropped."""
    new = {b.id: ids_from + k for k, b in enumerate(plant.branches)}
    out = []
    for b in plant.branches:
        if b.id in drop:
            continue
        parent = new.get(b.parent) if parents is None else parents.get(b.id, new.get(b.parent))
        out.append(PlainBranch(new[b.id], np.asarray(b.points) + np.asarray(shift), b.radii, parent))
    return PlainPlant(tuple(out)), new


def test_an_identical_model_scores_perfectly():
    truth = _truth()
    model, new = _as_model(truth)
    s = model_scores(model, truth)
    assert (s.precision, s.recall, s.f1) == (1.0, 1.0, 1.0)
    assert s.parent_correctness == 1.0 and s.parent_correct == 4
    assert all(v == 1.0 for v in s.accuracy.values()) and all(v == 1.0 for v in s.completeness.values())
    assert s.diameter_error_m == pytest.approx(0.0, abs=1e-12)
    assert s.phantom_m == 0.0 and s.phantom_by_label == {}
    assert s.matches == {tid: new[tid] for tid in (1, 2, 3, 4)}
    assert s.to_dict()["accuracy"] == {"5mm": 1.0, "10mm": 1.0, "20mm": 1.0}


def test_a_model_two_centimetres_off_finds_nothing_and_is_all_phantom():
    truth = _truth()
    model, _ = _as_model(truth, shift=(0.02, 0.0, 0.0))
    s = model_scores(model, truth)
    assert s.f1 == 0.0 and s.found == 0 and s.correct_model_branches == 0
    # Lateral a runs partly along x: a few cm of it (and the junctions) stay near some truth wood.
    assert s.accuracy[0.01] < 0.1 and s.completeness[0.01] < 0.1
    assert s.parent_correctness is None
    assert s.phantom_m == pytest.approx((1 - s.accuracy[0.01]) * s.model_length_m)


def test_a_missing_branch_lowers_recall_exactly():
    truth = _truth()
    model, _ = _as_model(truth, drop=(3,))
    s = model_scores(model, truth)
    assert s.recall == pytest.approx(3 / 4) and s.precision == 1.0
    assert s.f1 == pytest.approx(2 * 0.75 / 1.75)
    assert 3 not in s.matches and s.parent_correctness == 1.0


def test_a_swapped_parent_lowers_parent_correctness_exactly():
    truth = _truth()
    model, new = _as_model(truth, parents={4: None})
    model_swapped, _ = _as_model(truth, parents={4: new[3]})  # the sub-lateral hung from the wrong lateral
    for m in (model, model_swapped):
        s = model_scores(m, truth)
        assert s.f1 == 1.0 and s.parent_correctness == pytest.approx(3 / 4)


def test_visibility_restricts_recall_and_completeness_to_what_was_seen():
    truth = _truth()
    model, _ = _as_model(truth, drop=(3,))
    visible = np.concatenate([np.full(len(b.points), b.id != 3) for b in truth.branches])
    s = model_scores(model, truth, visible=visible)
    assert s.recall == 1.0 and s.truth_branches == 3 and s.completeness[0.01] == 1.0
    with pytest.raises(VisionError, match="visible"):
        model_scores(model, truth, visible=visible[:-1])


def test_phantom_wood_is_measured_and_split_by_the_callers_labels():
    truth = _truth()
    model, _ = _as_model(truth)
    far = PlainBranch(99, _line([0.3, 0.3, 0.1], [0.3, 0.3, 0.2], 11), np.full(11, 0.003), None)
    leafy = PlainBranch(98, _line([-0.3, 0.3, 0.1], [-0.3, 0.3, 0.15], 11), np.full(11, 0.003), None)
    model = PlainPlant(model.branches + (far, leafy))
    s = model_scores(model, truth, phantom_labels=lambda p: np.where(p[:, 0] > 0, "neighbour", "foliage"))
    assert s.phantom_m == pytest.approx(0.15, abs=1e-9)
    assert s.phantom_by_label == pytest.approx({"neighbour": 0.1, "foliage": 0.05}, abs=1e-9)
    assert s.precision == pytest.approx(4 / 6) and s.recall == 1.0
    per_sample = ["wood"] * sum(len(b.points) for b in model.branches[:4]) + ["background"] * 22
    s2 = model_scores(model, truth, phantom_labels=per_sample)
    assert s2.phantom_by_label == pytest.approx({"background": 0.15}, abs=1e-9)


def test_diameter_error_is_the_median_difference():
    truth = _truth()
    model = PlainPlant(tuple(PlainBranch(b.id + 10, b.points, b.radii + 0.001, None if b.parent == 0 else b.parent + 10)
                             for b in truth.branches))
    assert model_scores(model, truth).diameter_error_m == pytest.approx(0.002)


def test_a_tip_continuing_its_parent_is_right_inside_one_model_branch():
    cane = _line([0, 0, 0], [0, 0, 0.4])
    tip = _line([0, 0, 0.4], [0, 0.02, 0.5], 20)  # a dieback tip: starts at the cane's last point
    truth = plant_from_arrays([cane, tip], [np.full(60, 0.005), np.full(20, 0.004)], [0, 1], ids=[1, 2])
    whole = plant_from_arrays([np.vstack([cane, tip[1:]])], [np.full(79, 0.005)], [None])
    s = model_scores(whole, truth)
    assert s.f1 == 1.0 and s.parent_correctness == 1.0


def test_a_truth_in_the_plant_frame_is_moved_into_the_models():
    truth = _truth()
    T = np.eye(4)
    T[:3, 3] = (0.55, 0.0, 0.0)
    model, _ = _as_model(truth, shift=(0.55, 0.0, 0.0))
    assert model_scores(model, truth, T_truth=T).f1 == 1.0
    assert model_scores(model, truth).f1 == 0.0


def test_bad_input_is_refused_with_the_argument_named():
    truth = _truth()
    with pytest.raises(VisionError, match="model must be a plant"):
        model_scores(object(), truth)
    with pytest.raises(VisionError, match="T_truth"):
        model_scores(truth, truth, T_truth=np.eye(3))
    with pytest.raises(VisionError, match="found_share"):
        model_scores(truth, truth, found_share=0.0)
    with pytest.raises(VisionError, match="phantom_labels"):
        model_scores(truth, truth, phantom_labels=["x"])
    with pytest.raises(VisionError, match="one entry per branch"):
        plant_from_arrays([np.zeros((2, 3))], [], [None])
