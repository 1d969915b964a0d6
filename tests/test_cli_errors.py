"""Bad command-line input stops the command before any work: exit status 2 and one line naming the option."""

import time

import numpy as np
import pytest
from typer.testing import CliRunner

from cortexdev.cli import app


@pytest.fixture()
def places(tmp_path):
    (tmp_path / "a_file").write_text("not a folder")
    texts = tmp_path / "texts"
    texts.mkdir()
    for name in ("a.txt", "b.txt"):
        (texts / name).write_text("hello")
    fakes = tmp_path / "fakes"
    fakes.mkdir()
    for name in ("a.png", "b.png"):
        (fakes / name).write_text("not a png")
    for name in ("a", "b"):  # two classes of instances, the second with no images
        (tmp_path / "classes" / name).mkdir(parents=True)
    np.save(tmp_path / "classes" / "a" / "not_an_image.npy", np.zeros(3))
    return tmp_path


CASES = [
    (["wwn", "--objects", "{tmp}/missing"], "--objects"),
    (["wwn", "--objects", "{tmp}/texts"], "--objects"),
    (["wwn", "--objects", "{tmp}/fakes"], "--objects"),
    (["wwn", "--objects", "{tmp}/a_file"], "--objects"),
    (["wwn", "--objects", "{tmp}/classes"], "--objects"),
    (["wwn", "--epochs", "1", "--out", "{tmp}/a_file"], "--out"),
    (["wwn", "--out", "{tmp}/a_file/under"], "--out"),
    (["wwn-validate", "--objects", "{tmp}/missing"], "--objects"),
    (["wwn-validate", "--photographs", "nowhere"], "--photographs"),
    (["demo", "--out", "{tmp}/a_file"], "--out"),
    (["filters", "--out", "{tmp}/a_file"], "--out"),
    (["pathway", "--out", "{tmp}/a_file"], "--out"),
    (["pathway", "--scene-seeds", "1", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
    (["trees", "--out", "{tmp}/a_file"], "--out"),
    (["suite", "--out", "{tmp}/a_file"], "--out"),
    (["suite", "--datasets", "cifar"], "--datasets"),
    (["suite", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
    (["wwn", "--epochs", "0"], "--epochs"),  # click's own range check
    (["wwn", "--it-grid", "forty"], "--it-grid"),
    (["navigation", "drive", "--teach-take-over", "0"], "--teach-take-over"),
    (["navigation", "drive", "--teach-off-road", "skip"], "--teach-off-road"),
    (["navigation", "drive", "--short-leaf", "root"], "--short-leaf"),
    (["navigation", "table", "--short-leaf", "leaf"], "--short-leaf"),
    (["wwn-validate", "--it-grid", "0x20"], "--it-grid"),
    (["navigation", "table", "--tracks", "-1"], "--tracks"),
    (["demo", "--no-such-option"], "--no-such-option"),
    (["navigation", "collect", "--out", "{tmp}/a_file"], "--out"),
    (["navigation", "table", "--recordings", "{tmp}/missing"], "--recordings"),
    (["navigation", "table", "--recordings", "{tmp}/texts"], "--recordings"),
    (["navigation", "drive", "--out", "{tmp}/a_file/under"], "--out"),
    # unwritable even for root: the kernel's /proc takes no new folders
    (["wwn", "--epochs", "1", "--out", "/proc/cortexdev-out"], "--out"),
    (["pathway", "--out", "/proc/cortexdev-out/deeper"], "--out"),
    (["teach", "--state", "/proc/cortexdev-state"], "--state"),
    (["teach", "--token", "short"], "--token"),
    (["teach", "--port", "0"], "--port"),
    (["teach", "--images", "{tmp}/texts"], "--images"),
    (["teach", "--images", "{tmp}/missing"], "--images"),
]


@pytest.mark.parametrize("args, option", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_option_exits_2_with_one_line_before_any_work(places, args, option):
    args = [a.format(tmp=places) for a in args]
    start = time.perf_counter()
    result = CliRunner().invoke(app, args)
    assert time.perf_counter() - start < 20, "the command worked before it checked its options"
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"Error: {option}: "), result.output
    assert not (places / "runs").exists()


def test_it_grid_reaches_the_network():
    from cortexdev.cli.wwn import _network_params
    from cortexdev.wwn import WhereWhatNetwork

    for text in ("20x20", "20X20", " 20 , 20 "):
        params = _network_params(None, None, None, None, None, it_grid=text)
        assert params == {"it_grid": (20, 20)}
    assert _network_params(None, None, None, None, None) == {}
    net = WhereWhatNetwork(n_types=5, **_network_params(None, None, None, None, None, it_grid="3x4"))
    assert net.it_grid == (3, 4)
