import json

from typer.testing import CliRunner

from cortexdev.cli import app

runner = CliRunner()


def test_trees_command_writes_metrics_figures_and_report(tmp_path):
    out = tmp_path / "trees"
    result = runner.invoke(
        app,
        ["trees", "--out", str(out), "--n-timing", "250", "--timing-repeats", "1", "--max-prototypes", "600",
         "--n-queries", "10", "--n-test", "40", "--two-class-dim", "60", "--n-train", "300"],
    )
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    timing = metrics["update_times"]
    assert timing["n_updates"] == 250 and timing["input_dim"] == 4800
    assert timing["balance_steps"] > 0 and timing["redistributions"] > 0
    (row,) = metrics["retrieval"]
    assert row["n_prototypes"] == 600 and row["speedup"] > 0
    # The tree's coarse-to-fine search answers as brute-force 1-NN does on most queries, and as accurately.
    assert row["agreement"] > 0.8 and row["lbihdr_accuracy"] >= row["knn_accuracy"] - 0.1
    assert set(metrics["accuracy"]) == {"digits", "two_class_high_dim", "regression_stream"}
    assert metrics["accuracy"]["digits"]["methods"]["LBIHDR"]["score"] > 0.8
    for name in ("update_times.png", "retrieval.png"):
        assert (out / name).stat().st_size > 5000
    report = (out / "report.md").read_text()
    assert "12.8" in report and "3-4" in report
