import json
from copy import deepcopy

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("Box2D")
pytest.importorskip("pygame")

from safetensors import safe_open  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from cortexdev import io  # noqa: E402
from cortexdev.cli import app  # noqa: E402
from cortexdev.experiments import navigation as experiment  # noqa: E402
from cortexdev.navigation.agent import (  # noqa: E402
    BOUNDARY_TYPES, COVERT_EPOCHS, HEADING_NEIGHBORS, NavigationAgent, road_vector,
)
from cortexdev.navigation.agent import _window_inputs as agent_windows  # noqa: E402
from cortexdev.navigation.collect import Config, collect, load_recording  # noqa: E402
from cortexdev.navigation.road import boundary_types  # noqa: E402
from cortexdev.tree import IHDRRegressor, LBIHDRRegressor  # noqa: E402


def _rms_deg(predicted, truth):
    return float(np.degrees(np.sqrt(np.mean((predicted - truth) ** 2))))


@pytest.fixture(scope="module")
def tracks(tmp_path_factory):
    """Two noisy teacher drives of 200 steps."""
    out = tmp_path_factory.mktemp("agent_recordings")
    collect(Config(n_tracks=2, n_steps=200, seed=3), out)
    tracks = [load_recording(out / f"track_{i:03d}.npz") for i in range(2)]
    for track in tracks:  # the teacher's types for the agent's default ranges, from the recorded edges
        track["boundary_type"] = boundary_types(track["edge_x"], BOUNDARY_TYPES)
    return tracks


def _snapshot(model, path):
    """Everything io.save writes of ``model``: metadata and tensors (the file's key order is not fixed)."""
    io.save(model, path)
    with safe_open(path, "np") as f:
        return f.metadata(), {name: f.get_tensor(name) for name in f.keys()}


def _fit(track, **params):
    agent = NavigationAgent(random_state=0, **params)
    return agent.partial_fit(track["view"], track["path"], track["boundary_type"], track["heading"])


@pytest.fixture(scope="module")
def agent(tracks):
    return _fit(tracks[0])


def test_agent_learns_boundary_types_above_chance_on_an_unseen_track(agent, tracks):
    test = tracks[1]
    truth = test["boundary_type"]
    accuracy = np.mean(agent.attend(test["view"]) == truth)
    majority = max(np.mean(truth == k) for k in range(agent.n_types))
    assert accuracy > max(majority, 0.2) + 0.03, (accuracy, majority)
    positive, negative = agent.covert_rewards_
    assert positive + negative == 6 * len(tracks[0]["heading"]) * agent.covert_epochs
    assert [len(m.ages_) for m in agent.motivation_] == [t.n_prototypes_ for t in agent.windows_]


def test_covert_epochs_revisit_the_same_states_and_raise_accuracy(agent, tracks):
    """Repeated epochs merge each window into its own state (no new states) and make more types right."""
    train, test = tracks
    windows = agent_windows(train["view"])
    distinct = [len(np.unique(windows[:, i], axis=0)) for i in range(6)]
    assert [tree.n_prototypes_ for tree in agent.windows_] == distinct
    once = _fit(train, covert_epochs=1)
    assert [tree.n_prototypes_ for tree in once.windows_] == distinct
    accuracy = {n: np.mean(a.attend(test["view"]) == test["boundary_type"]) for n, a in ((1, once), (COVERT_EPOCHS, agent))}
    assert COVERT_EPOCHS > 1 and accuracy[COVERT_EPOCHS] > accuracy[1] + 0.03, accuracy
    with pytest.raises(ValueError, match="covert_epochs"):
        _fit(train, covert_epochs=0)


def test_boundary_types_of_other_range_counts(tracks):
    """n_types ranges: the road module cuts the window so, and the agent learns and checks that many types."""
    x0 = np.array([23, 23, 23, 57, 57, 57], dtype=float)
    np.testing.assert_array_equal(boundary_types(x0 + [-5, 0, 7.9, 8, 79.9, np.inf], 10), [0, 0, 0, 1, 9, 9])
    np.testing.assert_array_equal(boundary_types(x0 + [15.9, 16, 79.9, 40, 0, -1], 5),
                                  boundary_types(x0 + [15.9, 16, 79.9, 40, 0, -1]))
    with pytest.raises(ValueError, match="n_types"):
        boundary_types(x0, 1)
    train = {key: value[:40] for key, value in tracks[0].items() if key != "track_seed"}
    five = _fit({**train, "boundary_type": boundary_types(train["edge_x"])}, n_types=5)
    assert five.motivation_[0].q_values_.shape[1] == 5
    np.testing.assert_allclose(road_vector(np.full((1, 6), 4.5), np.zeros((1, 10, 2)), 10)[0, :6], 0.0)
    with pytest.raises(ValueError, match="0..4"):  # ten-range types given to a five-type agent
        five.partial_fit(train["view"][:2], train["path"][:2], np.full((2, 6), 7), train["heading"][:2])
    with pytest.raises(ValueError, match="n_types"):
        _fit(train, n_types=1)
    with pytest.raises(ValueError, match="built with 5"):
        five.set_params(n_types=10).learn_covert(train["view"][:2], train["boundary_type"][:2])


@pytest.mark.slow  # 30-40 s; the default run keeps the end-to-end table and drive
def test_heading_error_decreases_with_training(tracks):
    frames = {key: np.concatenate([t[key] for t in tracks]) for key in ("view", "path", "boundary_type", "heading")}
    held = np.arange(len(frames["heading"])) % 6 == 5
    train = {key: value[~held] for key, value in frames.items()}
    agent = NavigationAgent(random_state=1)
    errors = []
    for chunk in np.array_split(np.arange(len(train["heading"])), 3):
        agent.partial_fit(*(train[key][chunk] for key in ("view", "path", "boundary_type", "heading")))
        errors.append(_rms_deg(agent.predict(frames["view"][held], frames["path"][held]), frames["heading"][held]))
    assert errors[-1] < errors[0], errors
    assert errors[-1] < np.degrees(frames["heading"][held].std()), errors  # better than the mean heading


@pytest.mark.slow  # 30-40 s; the default run keeps the end-to-end table and drive
def test_lbihdr_and_ihdr_heading_trees_share_the_covert_level(tracks):
    config = experiment.Config(n_tracks=2, n_test_tracks=1)
    train, test = experiment._split(tracks, "one_in_six", config)
    agents = experiment.train_agents(train, config)
    assert isinstance(agents["LBIHDR"].heading_, LBIHDRRegressor)
    assert isinstance(agents["IHDR"].heading_, IHDRRegressor)
    views = np.concatenate([t["view"] for t in test])
    paths = np.concatenate([t["path"] for t in test])
    headings = np.concatenate([t["heading"] for t in test])
    np.testing.assert_array_equal(agents["LBIHDR"].attend(views), agents["IHDR"].attend(views))
    errors = {name: _rms_deg(a.predict(views, paths), headings) for name, a in agents.items()}
    # Which tree wins differs with the data (see the experiment's report); both must beat the mean heading.
    assert all(0 < e < np.degrees(headings.std()) for e in errors.values()), errors


def test_save_load_gives_identical_predictions_and_learning(agent, tracks, tmp_path):
    path = tmp_path / "agent.safetensors"
    io.save(agent, path)
    loaded = io.load(path)
    test = tracks[1]
    np.testing.assert_array_equal(loaded.predict(test["view"], test["path"]), agent.predict(test["view"], test["path"]))
    more = slice(0, 20)
    args = [test[key][more] for key in ("view", "path", "boundary_type", "heading")]
    copy = io.load(path)
    copy.partial_fit(*args)
    loaded.partial_fit(*args)
    np.testing.assert_array_equal(copy.predict(test["view"], test["path"]), loaded.predict(test["view"], test["path"]))


def test_an_agent_saved_before_n_types_and_covert_epochs_loads_as_it_was(tracks, save_without_params):
    """A file without the two parameters loads with the five types and single epoch it was built with."""
    short = {key: value[:30] for key, value in tracks[0].items() if key != "track_seed"}
    short["boundary_type"] = boundary_types(short["edge_x"], 5)
    old = _fit(short, n_types=5, covert_epochs=1, attend_neighbors=1)
    loaded = io.load(save_without_params(old, ["n_types", "covert_epochs"]))
    assert (loaded.n_types, loaded.covert_epochs) == (5, 1)
    np.testing.assert_array_equal(loaded.predict(short["view"], short["path"]), old.predict(short["view"], short["path"]))


def _strip_short_leaf(agent, tmp_path):
    """The agent saved as a file written before ``short_leaf`` existed: gone from its parameters and its trees'."""
    import safetensors.numpy

    io.save(agent, tmp_path / "new.safetensors")
    with safe_open(tmp_path / "new.safetensors", "np") as f:
        metadata, tensors = f.metadata(), {name: f.get_tensor(name) for name in f.keys()}
    params, state = json.loads(metadata["params"]), json.loads(metadata["state"])
    del params["short_leaf"]
    for tree in state["windows_"]:
        del tree["params"]["short_leaf"]
    metadata["params"], metadata["state"] = json.dumps(params), json.dumps(state)
    metadata["checksum"] = io._checksum(metadata, tensors)
    safetensors.numpy.save_file(tensors, tmp_path / "old.safetensors", metadata)
    return tmp_path / "old.safetensors"


def test_short_leaf_reaches_the_window_trees_and_an_older_file_keeps_the_whole_tree(tracks, tmp_path):
    """The default window trees search a young leaf's ancestor; a file saved before the parameter searched every
    state, and loads so; a parameter that disagrees with the trees built is refused."""
    short = {key: value[:40] for key, value in tracks[0].items() if key != "track_seed"}
    args = [short[key] for key in ("view", "path", "boundary_type", "heading")]
    new = _fit(short)
    assert new.short_leaf == "ancestor" and {tree.short_leaf for tree in new.windows_} == {"ancestor"}
    old = _fit(short, short_leaf="tree")
    loaded = io.load(_strip_short_leaf(old, tmp_path))
    assert loaded.short_leaf == "tree" and {tree.short_leaf for tree in loaded.windows_} == {"tree"}
    np.testing.assert_array_equal(loaded.predict(short["view"], short["path"]), old.predict(short["view"], short["path"]))
    loaded.set_params(short_leaf="ancestor")
    with pytest.raises(ValueError, match="window trees were built with 'tree'"):
        loaded.predict(short["view"], short["path"])
    with pytest.raises(ValueError, match="short_leaf must be one of"):
        NavigationAgent(short_leaf="root").partial_fit(*args)
    forged = deepcopy(old)
    forged.windows_[2].set_params(short_leaf="ancestor")
    io.save(forged, tmp_path / "forged.safetensors")
    with pytest.raises(ValueError, match=r"windows_\[2\] searches a short leaf by 'ancestor'"):
        io.load(tmp_path / "forged.safetensors")


def test_equal_seeds_give_equal_agents(tracks):
    short = {key: value[:30] for key, value in tracks[0].items() if key != "track_seed"}
    a, b = _fit(short), _fit(short)
    np.testing.assert_array_equal(a.predict(short["view"], short["path"]), b.predict(short["view"], short["path"]))
    np.testing.assert_array_equal(a.motivation_[0].q_values_, b.motivation_[0].q_values_)


def test_bad_input_raises_and_leaves_the_agent_unchanged(agent, tracks, tmp_path):
    test = tracks[1]
    metadata, tensors = _snapshot(agent, tmp_path / "before.safetensors")
    view, path, types, heading = (test[key][:5] for key in ("view", "path", "boundary_type", "heading"))
    bad_types = types.copy()
    bad_types[-1, 0] = agent.n_types
    cases = [
        (view[:, :40], path, types, heading),
        (view.astype(np.float32), path, types, heading),
        (view, path[:4], types, heading),
        (view, path, bad_types, heading),
        (view, path, types, np.full(5, np.nan)),
    ]
    for case in cases:
        with pytest.raises(ValueError):
            agent.partial_fit(*case)
        with pytest.raises(ValueError):
            agent.fit(*case)
    with pytest.raises(ValueError, match="heading_tree"):
        NavigationAgent(heading_tree="cart").partial_fit(view, path, types, heading)
    with pytest.raises(ValueError, match="learned nothing"):
        NavigationAgent().predict(view, path)
    metadata_after, tensors_after = _snapshot(agent, tmp_path / "after.safetensors")
    assert metadata_after == metadata
    assert tensors_after.keys() == tensors.keys()
    for name, value in tensors.items():
        np.testing.assert_array_equal(tensors_after[name], value)


def test_road_vector_centres_the_attended_locations():
    x = road_vector(np.full((1, 6), 2), np.zeros((1, 10, 2)), 5)
    np.testing.assert_allclose(x, 0.0)
    assert road_vector(np.array([[0, 4, 2, 2, 2, 2]]), np.zeros((1, 10, 2)), 5)[0, :2].tolist() == [-2.0, 2.0]


def test_cli_table_and_drive_end_to_end(tmp_path):
    runner = CliRunner()
    out = tmp_path / "table"
    result = runner.invoke(app, ["navigation", "table", "--out", str(out), "--tracks", "2", "--steps", "30",
                                 "--test-tracks", "1", "--seed", "2"])
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    for protocol in experiment.PROTOCOLS:
        methods = metrics["table_2_1"][protocol]["methods"]
        assert np.isfinite(methods["LBIHDR"]["rms_deg"]) and np.isfinite(methods["IHDR"]["rms_deg"])
        assert "linear (ridge)" in methods and "CNN (ALVINN-style)" in methods
        assert np.isfinite(methods["LBIHDR, literal"]["rms_deg"])  # the dissertation's agent beside
        assert np.isfinite(methods["IHDR, literal"]["rms_deg"])
        assert np.isfinite(methods["linear (ridge) on the agent's road vector"]["rms_deg"])
        assert np.isfinite(methods["linear (ridge) on the literal agent's road vector"]["rms_deg"])
    assert metrics["convergence"]["speedup"] >= 3
    assert {"report.md", "table_2_1.png", "convergence.png", "held_out_headings.png", "agent.safetensors"} <= {
        p.name for p in out.iterdir()}
    assert (out / "report.md").stat().st_size > 0
    assert isinstance(io.load(out / "agent.safetensors"), NavigationAgent)

    out = tmp_path / "drive"
    result = runner.invoke(app, ["navigation", "drive", "--out", str(out), "--tracks", "2", "--steps", "20",
                                 "--drive-tracks", "1", "--drive-steps", "15"])
    assert result.exit_code == 0, result.output
    closed = json.loads((out / "metrics.json").read_text())["closed_loop"]
    assert closed["agent"]["drives"][0]["steps"] == 15 and closed["teacher"]["mean_tiles_fraction"] > 0
    assert closed["agent_literal"]["drives"][0]["steps"] == 15
    ridge = closed["peers"]["linear (ridge)"]
    assert ridge["drives"][0]["steps"] == 15 and ridge["drives"][0]["track_seed"] == closed["agent"]["drives"][0]["track_seed"]
    assert "CNN (ALVINN-style)" in closed["peers"] and (out / "report.md").stat().st_size > 0


def test_heading_neighbors_reach_the_heading_tree(tracks):
    """heading_neighbors = k: the agent's heading is its heading tree's k-nearest-prototype answer (default 5)."""
    train, test = tracks
    for k, agent in ((3, _fit(train, heading_neighbors=3)), (HEADING_NEIGHBORS, _fit(train))):
        assert agent.heading_.n_neighbors == k
        x = road_vector(agent.locate(test["view"][:20]), test["path"][:20])
        np.testing.assert_allclose(agent.heading_.predict(x), agent.predict(test["view"][:20], test["path"][:20]))
    # The default averages: its answers are not the nearest prototype's.
    nearest = deepcopy(agent.heading_).set_params(n_neighbors=1).predict(x)
    assert HEADING_NEIGHBORS == 5 and not np.allclose(nearest, agent.heading_.predict(x))
    with pytest.raises(ValueError, match="heading_neighbors"):
        _fit(train, heading_neighbors=0)


@pytest.mark.slow  # 30-40 s; the default run keeps the end-to-end table and drive
def test_attend_neighbors_average_the_nearest_states_types(tracks):
    """attend_neighbors = k: each window reads the mean largest-Q type of its k nearest states."""
    from cortexdev.navigation.agent import _window_inputs

    train, test = tracks
    agent = _fit(train, attend_neighbors=4)
    views = test["view"][:15]
    located = agent.locate(views)
    windows = _window_inputs(views)
    for i, (tree, motivation) in enumerate(zip(agent.windows_, agent.motivation_)):
        for t in range(len(views)):
            ids = tree.kneighbors(windows[t, i][None], n_neighbors=4, return_distance=False)[0]
            assert located[t, i] == pytest.approx(np.mean([motivation.predict([j])[0] for j in ids]))
    every = agent.locate(test["view"])
    assert not np.allclose(every, np.round(every))  # it falls between the ranges
    np.testing.assert_allclose(agent.predict(views, test["path"][:15]),
                               agent.heading_.predict(road_vector(located, test["path"][:15])))
    one = _fit(train, attend_neighbors=1)
    np.testing.assert_array_equal(one.locate(views), one.attend(views))
    with pytest.raises(ValueError, match="attend_neighbors"):
        _fit(train, attend_neighbors=0)
    with pytest.raises(ValueError, match=f"0..{one.n_types - 1}"):
        one.learn_overt(np.full((2, 6), one.n_types - 0.5), test["path"][:2], test["heading"][:2])


def test_road_vector_peer_is_ridge_on_the_heading_trees_input(agent, tracks):
    """The peer reads exactly what the heading tree reads: road_vector(locate(views), paths)."""
    from sklearn.linear_model import Ridge

    from cortexdev.navigation.baselines import RoadVectorHeading

    train, test = tracks
    peer = RoadVectorHeading(agent, alpha=3.0).fit(train["view"], train["path"], train["heading"])
    reference = Ridge(alpha=3.0).fit(road_vector(agent.locate(train["view"]), train["path"]), train["heading"])
    np.testing.assert_allclose(peer.predict(test["view"], test["path"]),
                               reference.predict(road_vector(agent.locate(test["view"]), test["path"])))
    with pytest.raises(ValueError, match="paths must have shape"):
        peer.predict(test["view"][:3], test["path"][:2])


@pytest.mark.slow
def test_default_table_orders_the_trees_and_beats_the_linear_peer_on_held_out_tracks():
    """The default experiment (seed 0, about 7 minutes without the CNN): the orderings issue 6 asks for.

    LBIHDR's disjoint heading error below IHDR's on both protocols, and below
    the ridge regression on the view on held-out tracks; top-5 updating
    converges at least 3x faster than top-1.
    """
    result = experiment.run(experiment.Config(cnn=False, literal=False))
    table = result.metrics["table_2_1"]
    for protocol in ("one_in_six", "held_out_tracks"):
        methods = table[protocol]["methods"]
        assert methods["LBIHDR"]["rms_deg"] < methods["IHDR"]["rms_deg"], (protocol, methods)
    held_out = table["held_out_tracks"]["methods"]
    assert held_out["LBIHDR"]["rms_deg"] < held_out["linear (ridge)"]["rms_deg"], held_out
    assert result.metrics["convergence"]["speedup"] >= 3


def test_locate_and_attend_read_the_neighbours_kneighbors_finds(agent, tracks):
    """The behaviour reads each window tree by neighbor_ids (the bytes of the windows); kneighbors gives the same states."""
    from cortexdev.navigation.agent import _window_inputs

    views = tracks[1]["view"][:40]
    windows = _window_inputs(views)
    located, attended = np.empty((len(views), 6)), np.empty((len(views), 6), dtype=np.int64)
    for i, (tree, motivation) in enumerate(zip(agent.windows_, agent.motivation_)):
        for t in range(len(views)):
            ids = tree.kneighbors(windows[t:t + 1, i], n_neighbors=agent.attend_neighbors, return_distance=False)[0]
            located[t, i] = motivation.predict(ids).mean()
            nearest = tree.kneighbors(windows[t:t + 1, i], n_neighbors=1, return_distance=False)[0]
            attended[t, i] = motivation.predict(nearest)[0]
    np.testing.assert_array_equal(np.concatenate([agent.locate(views[t:t + 1]) for t in range(len(views))]), located)
    np.testing.assert_array_equal(np.concatenate([agent.attend(views[t:t + 1]) for t in range(len(views))]), attended)


def test_the_unchecked_read_of_the_q_table_still_refuses_an_unknown_state(agent):
    """``locate``'s fast read of the best actions is ``MotivationalSystem.predict``, and keeps its error."""
    from cortexdev.navigation.agent import _best_actions

    motivation = agent.motivation_[0]
    n = len(motivation.q_values_)
    ids = np.random.default_rng(0).integers(0, n, (7, 5))
    np.testing.assert_array_equal(_best_actions(motivation, ids), motivation.predict(ids.ravel()).reshape(7, 5))
    with pytest.raises(ValueError, match=f"state {n} was never observed"):
        _best_actions(motivation, np.array([[0, n]]))
