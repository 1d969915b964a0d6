import json

import pytest
from typer.testing import CliRunner

from cortexdev import io
from cortexdev.cli import app

runner = CliRunner()


def test_filters_command_writes_metrics_figures_and_bank(tmp_path):
    out = tmp_path / "filters"
    result = runner.invoke(
        app, ["filters", "--n-samples", "20000", "--n-neurons", "48", "--n-keep", "40", "--patch-size", "8", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n_kept"] == 40
    rf = metrics["statistics"]["receptive_field"]
    # Developed filters are oriented far more often than the 5 % of random filters past the null's 95th percentile.
    assert rf["orientation_index_median"] > rf["orientation_index_null_median"] and rf["fraction_oriented"] > 0.2
    assert (out / "filters.png").stat().st_size > 1000
    assert "dissertation" in (out / "report.md").read_text()
    assert io.load(out / "filter_bank.safetensors").weights_.shape[0] == 40


def test_help_lists_jobs():
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    assert "filters" in result.output and "demo" in result.output


def test_bad_option_is_rejected():
    result = runner.invoke(app, ["filters", "--n-samples", "0"])
    assert result.exit_code != 0


@pytest.mark.slow
def test_demo_runs_the_where_what_network(tmp_path):
    result = runner.invoke(app, ["demo", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert len(metrics["epochs"]) == 10
    assert metrics["epochs"][-1]["free"]["recognition"] > 0.8
    assert "dissertation" in result.output


@pytest.mark.slow
def test_filters_at_the_dissertation_size(tmp_path):
    result = runner.invoke(app, ["filters", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["n_kept"] == 431
    assert metrics["statistics"]["receptive_field"]["fraction_oriented"] > 0.8
