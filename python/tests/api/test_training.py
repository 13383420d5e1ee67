"""Training, stopping, resuming, loading and evaluating from Python."""

import os
import threading
import tomllib

import numpy as np
import pytest

import imbue

SHORT = {"train.iterations": 40, "train.test_interval": 10, "train.checkpoint_interval": 20}


def probe(run, n=64, seed=0):
    """The policies' distributions on fixed random observations: a run's fingerprint."""
    rng = np.random.default_rng(seed)
    sizes = run.spec["observation_sizes"]
    return [p.probabilities(rng.normal(size=(n, sizes[i])).astype(np.float32)) for i, p in enumerate(run.policies)]


def test_train_load_evaluate_round_trip(tmp_path, config_path):
    out = tmp_path / "run"
    run = imbue.train(config_path("paper-single.toml"), overrides=SHORT, out=out, progress=False)
    assert run.outcome["iteration"] == 40 and not run.outcome["stopped"]
    assert run.summary["iterations"] == 40
    metrics = run.metrics()
    assert len(metrics["iteration"]) == 40 and metrics["iteration"][-1] == 40

    loaded = imbue.load(out)
    assert loaded.num_agents == 1 and loaded.priors == [[0.0, 0.6, 0.4]]
    assert loaded.action_names == ["left", "straight", "right"]
    for a, b in zip(probe(run), probe(loaded)):
        np.testing.assert_array_equal(a, b)

    policy = loaded.policies[0]
    x = np.random.default_rng(1).normal(size=(33, 8)).astype(np.float32)
    p = policy.probabilities(x)
    assert p.shape == (33, 3) and p.dtype == np.float32
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(policy.act(x), p.argmax(axis=1))
    # One observation gives one distribution and one action. A batch of one
    # may take Eigen's matrix-vector product, which can round the last bit
    # differently from the batched product: equal to float precision.
    np.testing.assert_allclose(policy.probabilities(x[3]), p[3], rtol=1e-5, atol=1e-9)
    assert policy.act(x[3]) == int(p[3].argmax())
    with pytest.raises(ValueError, match=r"\[batch, 8\]"):
        policy.probabilities(np.zeros((4, 7), dtype=np.float32))

    report = imbue.evaluate(out, episodes=50, seed=3, trajectories=True)
    assert report["episodes"] == 50 and report["env"] == "grid" and report["policy"] == "argmax"
    agent = report["agents"][0]
    assert sum(agent["action_counts"]) > 0 and len(agent["mean_policy"]) == 3
    assert len(report["trajectories"]) == 50
    assert report == imbue.evaluate(out, episodes=50, seed=3, trajectories=True)


@pytest.mark.parametrize("matmul", ["auto", "bf16"])
def test_the_loaded_policy_takes_the_actions_evaluation_recorded(tmp_path, config_path, matmul):
    # Replay evaluate's trajectories (argmax policy) through the numpy grid,
    # which follows the C++ grid's rules exactly: at every state the Python
    # policy's act must choose the action the C++ evaluation took. On the bf16
    # kernel both act from bf16 copies of the actors' weights (the "act" role).
    from numpy_grid import NumpyGridEnv

    overrides = dict(SHORT, **{"train.iterations": 30, "train.matmul": matmul})
    try:
        run = imbue.train(config_path("paper-dual.toml"), overrides=overrides, out=tmp_path / "r", progress=False)
    except ValueError as error:
        if matmul == "bf16" and "AVX512-BF16" in str(error):
            pytest.skip("this build has no bf16 kernel")
        raise
    if matmul == "bf16":
        # A batch is acted on one observation at a time, as the agents act: the same bits as single calls.
        x = np.random.default_rng(2).normal(size=(9, run.spec["observation_sizes"][0])).astype(np.float32)
        batch = run.policies[0].probabilities(x)
        np.testing.assert_array_equal(batch, np.stack([run.policies[0].probabilities(row) for row in x]))
    report = imbue.evaluate(run, episodes=20, seed=8, trajectories=True)
    env = NumpyGridEnv.from_config(config_path("paper-dual.toml"))
    checked = 0
    for record in report["trajectories"]:
        agents = record["agents"]
        observations, _ = env.reset_to([a["start"] for a in agents], [a["start_heading"] for a in agents],
                                       [a["destination"] for a in agents])
        for step in range(record["steps"]):
            actions = {}
            for i, a in enumerate(agents):
                name = env.possible_agents[i]
                if name in env.agents:
                    assert run.policies[i].act(observations[name]) == a["actions"][step]
                    actions[name] = a["actions"][step]
                    checked += 1
            observations, *_ = env.step(actions)
    assert checked > 200


def test_stop_from_the_callback_then_resume_is_bit_identical(tmp_path, config_path):
    whole = imbue.train(config_path("paper-single.toml"), overrides=SHORT, out=tmp_path / "whole", progress=False)

    seen = []

    def stop_at_25(progress):
        seen.append(progress["iteration"])
        assert progress["iterations"] == 40
        return progress["iteration"] < 25

    stopped = imbue.train(config_path("paper-single.toml"), overrides=SHORT, out=tmp_path / "split",
                          progress=stop_at_25)
    assert stopped.outcome["stopped"] and stopped.outcome["iteration"] == 25
    assert seen == list(range(1, 26))
    assert stopped.summary is None  # not complete
    resumed = imbue.resume(tmp_path / "split", progress=False)
    assert resumed.outcome["resumed_from"] == 25 and resumed.outcome["iteration"] == 40
    for a, b in zip(probe(whole), probe(resumed)):
        np.testing.assert_array_equal(a, b)
    # Every metric but the timings, row by row.
    m1, m2 = whole.metrics(), resumed.metrics()
    assert m1.keys() == m2.keys()
    for column in m1:
        if "seconds" not in column:
            np.testing.assert_array_equal(m1[column], m2[column], err_msg=column)


def test_an_exception_in_the_callback_stops_the_run_and_comes_through(tmp_path, config_path):
    class Stop(Exception):
        pass

    def explode(progress):
        if progress["iteration"] == 3:
            raise Stop("from the callback")
        return True

    with pytest.raises(Stop, match="from the callback"):
        imbue.train(config_path("paper-single.toml"), overrides=SHORT, out=tmp_path / "r", progress=explode)
    # The run was checkpointed at the stop and resumes.
    assert (tmp_path / "r" / "checkpoint.bin").exists()
    assert imbue.resume(tmp_path / "r", progress=False).outcome["iteration"] == 40


def test_two_trainers_in_one_process_each_bit_exact(tmp_path, config_path):
    def settings(seed):
        return dict(SHORT, seed=seed)

    alone = [imbue.train(config_path("paper-dual.toml"), overrides=dict(settings(s), **{"train.iterations": 6,
                         "algo.hidden_width": 64}), out=tmp_path / f"alone{s}", progress=False) for s in (1, 2)]
    results = {}

    def worker(s):
        results[s] = imbue.train(config_path("paper-dual.toml"), overrides=dict(settings(s), **{
            "train.iterations": 6, "algo.hidden_width": 64}), out=tmp_path / f"together{s}", progress=False)

    threads = [threading.Thread(target=worker, args=(s,)) for s in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for s, run in zip((1, 2), alone):
        for a, b in zip(probe(run), probe(results[s])):
            np.testing.assert_array_equal(a, b)
    assert not np.array_equal(probe(alone[0])[0], probe(alone[1])[0])


def test_a_config_dict_trains_as_its_file_does(tmp_path, config_path):
    with open(config_path("paper-single.toml"), "rb") as f:
        as_dict = tomllib.load(f)
    as_dict["train"].update(iterations=20, test_interval=10, checkpoint_interval=20)
    from_dict = imbue.train(as_dict, out=tmp_path / "d", progress=False)
    from_file = imbue.train(config_path("paper-single.toml"), overrides={"train.iterations": 20,
                            "train.test_interval": 10, "train.checkpoint_interval": 20}, out=tmp_path / "f",
                            progress=False)
    for a, b in zip(probe(from_dict), probe(from_file)):
        np.testing.assert_array_equal(a, b)
    # Overrides as "key=value" strings, as --set takes them.
    listed = imbue.train(config_path("paper-single.toml"), overrides=["train.iterations=20", "train.test_interval=10",
                         "train.checkpoint_interval=20"], out=tmp_path / "l", progress=False)
    for a, b in zip(probe(listed), probe(from_file)):
        np.testing.assert_array_equal(a, b)


def test_bad_arguments_raise_with_imbues_message(tmp_path, config_path):
    with pytest.raises(imbue.Error, match="did you mean 'train.iterations'"):
        imbue.train(config_path("paper-single.toml"), overrides={"train.iteratons": 3}, out=tmp_path / "a")
    with pytest.raises(imbue.Error, match=r"agents\[0\]\.prior"):
        imbue.train(config_path("paper-single.toml"), overrides={"agents[0].prior": [0.5, 0.6, 0.4]},
                    out=tmp_path / "b")
    with pytest.raises(FileNotFoundError, match="no such config file"):
        imbue.train(tmp_path / "missing.toml")
    with pytest.raises(imbue.Error, match="not a run directory"):
        imbue.load(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="episodes"):
        imbue.evaluate(tmp_path / "nowhere", episodes=0)
    with pytest.raises(ValueError, match="policy"):
        imbue.evaluate(config_path("paper-single.toml"), policy="argmax")
    imbue.train(config_path("paper-single.toml"), overrides=SHORT, out=tmp_path / "c", progress=False)
    with pytest.raises(imbue.Error, match="already holds a run"):
        imbue.train(config_path("paper-single.toml"), overrides=SHORT, out=tmp_path / "c", progress=False)
    assert imbue.train(config_path("paper-single.toml"), overrides=SHORT, out=tmp_path / "c", progress=False,
                       overwrite=True).outcome["iteration"] == 40
    assert not os.path.exists(tmp_path / "a")  # refused before anything was written


def test_baselines_from_a_config_file(config_path):
    random = imbue.evaluate(config_path("spread.toml"), episodes=40, policy="random")
    scripted = imbue.evaluate(config_path("spread.toml"), episodes=40, policy="scripted")
    assert random["policy"] == "random" and scripted["policy"] == "scripted"
    assert scripted["mean_return"] > random["mean_return"] + 5


def test_text_progress_draws_a_bar(tmp_path, config_path):
    import io

    stream = io.StringIO()
    imbue.train(config_path("paper-single.toml"), overrides=SHORT, out=tmp_path / "p",
                progress=imbue.TextProgress(stream=stream, min_interval=0))
    text = stream.getvalue()
    assert "40/40 100.0%" in text and text.endswith("\n") and "\r" in text


# A stopping rule that every check passes (train.stop_when, docs/algorithm.md): the run ends at its second check.
LENIENT_STOP = {"train.stop_when": "characterized", "train.stop_interval": 5, "train.stop_patience": 2,
                "train.stop_min_success": 0, "train.stop_min_optimal": 0, "train.stop_max_forbidden": 100000}


def test_the_stopping_rule_from_overrides_and_from_a_config_dict(tmp_path, config_path):
    seen = []
    run = imbue.train(config_path("paper-single.toml"), overrides=dict(SHORT, **LENIENT_STOP), out=tmp_path / "o",
                      progress=lambda p: seen.append((p["iteration"], p["last_check"], p["stops_characterized"])))
    assert run.outcome["characterized"] and not run.outcome["stopped"] and run.outcome["iteration"] == 10
    assert seen[-1][0] == 10 and seen[-1][2] and "passed (2/2)" in seen[-1][1]
    assert seen[3] == (4, None, False) and "passed (1/2)" in seen[4][1]
    assert run.summary["iterations"] == 10 and run.summary["iteration_budget"] == 40
    assert run.summary["stop"]["characterized"] and run.summary["stop"]["iteration"] == 10
    assert len(run.metrics()["iteration"]) == 10
    with open(tmp_path / "o" / "config.toml", "rb") as f:
        assert tomllib.load(f)["train"]["stop_patience"] == 2
    # Complete: a resume trains nothing.
    again = imbue.resume(tmp_path / "o", progress=False)
    assert again.outcome["already_complete"] and again.outcome["characterized"] and again.outcome["iteration"] == 10

    # The same keys in a config dict's [train] table; a setting without the rule names its key.
    with open(config_path("paper-single.toml"), "rb") as f:
        config = tomllib.load(f)
    config["train"].update({k.split(".")[1]: v for k, v in dict(SHORT, **LENIENT_STOP).items()})
    from_dict = imbue.train(config, out=tmp_path / "d", progress=False)
    for a, b in zip(probe(run), probe(from_dict)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(imbue.Error, match=r"train\.stop_patience"):
        imbue.train(config_path("paper-single.toml"), overrides={"train.stop_patience": 3}, out=tmp_path / "bad",
                    progress=False)
