import json

import numpy as np
import pytest
from typer.testing import CliRunner

from cortexdev.cli import app
from cortexdev.experiments.pathway import Config, correlation_diagnostics, correlation_summary, run
from cortexdev.experiments.protocol import sequential_folds, shuffled_folds
from cortexdev.pathway.scenes import CLASS_SETS, GARMENT_CLASSES, TWO_CLASSES, RadarNoise, SceneConfig, class_set_scene, simulate


@pytest.fixture(scope="module")
def small_set():
    return simulate(SceneConfig(n_environments=3, sequences_per_environment=4, seed=3))


def test_simulated_windows_in_time_order(small_set):
    data = small_set
    assert data.windows.shape == (len(data), 56, 56) and data.X.shape == (len(data), 3136)
    assert 0.0 <= data.windows.min() and data.windows.max() <= 1.0
    assert np.all(np.diff(data.sequence) >= 0) and np.all(np.diff(data.environment) >= 0)
    for s in np.unique(data.sequence):
        frames = data.sequence == s
        assert len(np.unique(data.labels[frames])) == 1 and len(np.unique(data.item[frames])) == 1
        assert np.all(np.diff(data.distance[frames]) < 0)  # the object approaches
    assert set(data.class_names) == {"vehicle", "other object"}
    # Windows of one sequence are alike, but not the same.
    a, b = data.windows[0].ravel(), data.windows[1].ravel()
    assert 0.0 < np.mean(np.abs(a - b)) and np.corrcoef(a, b)[0, 1] > 0.2


def test_simulation_is_seeded(small_set):
    again = simulate(SceneConfig(n_environments=3, sequences_per_environment=4, seed=3))
    np.testing.assert_array_equal(again.windows, small_set.windows)


def test_radar_noise_within_table_4_1_bounds():
    rng = np.random.default_rng(0)
    d = np.array([10.0] * 5000 + [60.0] * 5000)
    noisy_d, noisy_a = RadarNoise().perturb(d, np.zeros_like(d), rng)
    error = np.abs(noisy_d - d)
    assert error[:5000].max() <= 1.0 and error[:5000].max() > 0.95  # max(5 % of 10 m, 1 m) = 1 m
    assert error[5000:].max() <= 3.0 and error[5000:].max() > 2.9  # 5 % of 60 m
    assert np.abs(noisy_a).max() <= 0.3


def test_sequential_folds_hold_whole_sequences_out():
    sequence = np.repeat(np.arange(30), np.random.default_rng(0).integers(5, 15, 30))
    folds = sequential_folds(sequence, 10)
    assert np.array_equal(np.concatenate(folds), np.arange(len(sequence)))
    for fold in folds:
        inside = set(sequence[fold])
        outside = set(sequence[np.setdiff1d(np.arange(len(sequence)), fold)])
        assert not inside & outside
    with pytest.raises(ValueError, match="sequences"):
        sequential_folds(np.zeros(50, dtype=int), 10)
    shuffled = shuffled_folds(100, 10, np.random.default_rng(0))
    assert sorted(np.concatenate(shuffled).tolist()) == list(range(100))


def test_correlation_summary_separates_within_and_cross():
    rng = np.random.default_rng(0)
    prototypes = rng.random((4, 50))
    sequence = np.repeat(np.arange(4), 5)
    X = prototypes[sequence] + 0.05 * rng.random((20, 50))
    summary = correlation_summary(X, sequence)
    assert summary["within_object"] > 0.9 and abs(summary["cross_object"]) < 0.5
    assert summary["separation"] > 1.0 and summary["cosine_within_object"] > summary["cosine_cross_object"]


def test_class_sets_are_named_and_default_is_narrow():
    assert SceneConfig().classes == TWO_CLASSES == CLASS_SETS["narrow"][0]
    assert Config().class_set == "narrow" and "garments" in Config().compare_class_sets
    garments = class_set_scene("garments")
    assert garments.classes == GARMENT_CLASSES and sorted(garments.classes[1][1]) == [0, 1, 2, 3, 4, 6, 8]
    ten = class_set_scene("ten", SceneConfig(seed=4))
    assert len(ten.classes) == 10 and ten.class_fractions is None and ten.seed == 4
    with pytest.raises(ValueError, match="class set"):
        class_set_scene("wide")
    with pytest.raises(ValueError, match="class set"):
        run(Config(compare_class_sets=("wide",)))


def test_correlation_diagnostics_find_silent_columns():
    rng = np.random.default_rng(0)
    windows = np.full((6, 4), 0.5)
    windows[:, :2] = rng.random((6, 2))
    codes = np.zeros((6, 4 * 3))
    codes[:, :6] = rng.random((6, 6))  # columns 2 and 3 silent everywhere
    g = correlation_diagnostics(windows, codes, np.repeat(np.arange(3), 2), n_columns=4)
    assert g["mean_silent_columns"] == pytest.approx(2.0) and g["code_fraction_negative"] == 0.0
    assert g["pixel_fraction_grey_padding"] == pytest.approx(0.5) and g["n_windows_without_padding"] == 0


def test_pathway_command_end_to_end(tmp_path):
    out = tmp_path / "pathway"
    result = CliRunner().invoke(
        app,
        [
            "pathway", "--out", str(out), "--n-filter-samples", "20000", "--n-filter-neurons", "80", "--n-filters", "64",
            "--environments", "4", "--sequences", "3", "--continual-sequences", "2", "--grid", "5", "--folds", "3",
            "--compare-class-sets", "garments,ten", "--scene-seeds", "1",
        ],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    m = json.loads((out / "metrics.json").read_text())
    for name in ("pathway", "knn", "sgd_svm"):
        row = m["table_4_3"][name]
        assert 0.0 <= row["accuracy_mean"] <= 1.0 and row["train_ms"] > 0 and row["test_ms"] > 0
    assert m["table_4_3"]["pathway"]["storage"] <= 25
    assert "status" in m["table_4_3"]["ihdr"]
    assert set(m["cv10"]) == {"sparse", "raw"} and set(m["top_down"]) >= {"on", "off"}
    assert {"pathway", "sgd_svm"} <= set(m["continual"])
    assert m["fig_4_7"]["pixel"]["within_object"] > m["fig_4_7"]["pixel"]["cross_object"]
    for png in ("fig_4_7_correlation.png", "fig_4_10_learning.png", "fig_4_11_cv.png", "scenes.png"):
        assert (out / png).stat().st_size > 1000
    text = (out / "report.md").read_text()
    assert "dissertation" in text and "chosen *after* a pilot" in text and "silent" in text
    assert set(m["class_sets"]) == {"narrow", "garments", "ten"} and m["class_set"] == "narrow"
    assert m["class_sets"]["garments"]["data"]["class_labels"]["other object"] == [0, 1, 2, 3, 4, 6, 8]
    assert m["class_sets"]["narrow"]["table_4_3"] == m["table_4_3"]
    assert len(m["class_sets"]["ten"]["data"]["class_counts"]) == 10
    assert {"knn", "sgd_svm", "pathway"} <= {k for k, v in m["class_sets"]["ten"]["table_4_3"].items() if v.get("status") == "ok"}
    assert "Ten classes" in text
    assert "separation" in m["fig_4_7"]["sparse"] and "diagnostics" in m["fig_4_7"]
    # Balanced accuracy is each fold's mean per-class recall; the majority rate sits beside it.
    for name in ("pathway", "knn", "sgd_svm"):
        row = m["table_4_3"][name]
        np.testing.assert_allclose(row["balanced_accuracy_folds"], np.nanmean(np.array(row["per_class_folds"], dtype=float), axis=1))
    assert m["majority"] == m["class_sets"]["narrow"]["majority"]
    # The majority answer is one class per fold: its per-class recalls are 1 for that class and 0 for the others.
    for recalls in m["majority"]["per_class_folds"]:
        present = [r for r in recalls if r is not None and not np.isnan(r)]
        assert set(present) <= {0.0, 1.0} and present.count(1.0) <= 1
    assert "majority class of the training folds" in text and "balanced" in text and "Against the dissertation" in text
    # Scene seeds: seed 0 is the main run, seed 1 new windows; the summary averages them.
    seeds = m["scene_seeds"]
    assert seeds["seeds"] == [0, 1] and set(seeds["class_sets"]) == {"narrow", "garments", "ten"}
    narrow = seeds["class_sets"]["narrow"]
    assert narrow["per_seed"][0]["pathway"]["accuracy"] == m["table_4_3"]["pathway"]["accuracy_mean"]
    assert narrow["pathway"]["accuracy"]["mean"] == pytest.approx(np.mean([r["pathway"]["accuracy"] for r in narrow["per_seed"]]))
    wins = sum(p > k for p, k in zip(narrow["pathway"]["accuracy"]["seeds"], narrow["knn"]["accuracy"]["seeds"]))
    assert narrow["pathway"]["beats_knn"] == wins and "Table 4.3 over scene seeds 0, 1" in text
