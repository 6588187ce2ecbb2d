"""mcs.baselines.sb3: SB3 PPO on CentralizedEnv behind the policy protocol."""

import numpy as np
import pytest

from mcs.baselines.sb3 import CentralizedVecEnv, SB3Policy, joint_observation, train_sb3_ppo
from mcs.envs.centralized_env import CentralizedEnv
from mcs.envs.evaluate import RandomPolicy, evaluate
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig

CFG = ScenarioConfig()
K, U, N = CFG.num_users, CFG.num_uavs, CFG.num_slots


@pytest.fixture(scope="module")
def trained():
    # 2 rollouts of 8 environments x 8 episodes x 20 slots
    return train_sb3_ppo(CFG, total_env_steps=2560, seed=0, num_envs=8)


@pytest.mark.parametrize(
    "cfg",
    [
        CFG,
        ScenarioConfig(num_users=4, num_uavs=3, user_relative_features=True, uav_sees_association=True),
        ScenarioConfig(num_users=3, num_uavs=2, state_time_feature=False),
    ],
)
def test_joint_observation_equals_env_state_exactly(cfg):
    env = VectorUAVMCS(cfg, num_envs=3, seed=5)
    user_obs, uav_obs = env.reset()
    policy = RandomPolicy(cfg, seed=0)
    for slot in range(cfg.num_slots):
        state = joint_observation(user_obs, uav_obs, slot, cfg)
        assert state.dtype == np.float32 and state.shape == (3, env.state_dim)
        assert np.array_equal(state, env.state())
        step = env.step(*policy.act(user_obs, uav_obs))
        user_obs, uav_obs = step.user_obs, step.uav_obs


def test_centralized_env_observation_is_the_state():
    env = CentralizedEnv(CFG)
    obs, _ = env.reset(seed=11)
    vector = VectorUAVMCS(CFG, num_envs=1, seed=11)
    user_obs, uav_obs = vector.reset(seed=11)
    assert np.array_equal(obs, joint_observation(user_obs, uav_obs, 0, CFG)[0])


def test_vec_env_of_one_copy_is_centralized_env_step_by_step():
    """Two episodes (auto-reset included) with random joint actions: bitwise the same MDP."""
    cfg = ScenarioConfig(num_users=6, num_uavs=2)
    central = CentralizedEnv(cfg)
    vec = CentralizedVecEnv(cfg, num_envs=1, seed=None)
    vec.seed(17)
    obs_c, _ = central.reset(seed=17)
    obs_v = vec.reset()
    assert obs_v.shape == (1, central.observation_space.shape[0]) and obs_v.dtype == np.float32
    rng = np.random.default_rng(0)
    returns = 0.0
    for t in range(2 * cfg.num_slots):  # noqa: B007 (t is checked after the loop)
        assert np.array_equal(obs_v[0], obs_c)
        action = rng.uniform(-1, 1, central.action_space.shape).astype(np.float32)
        obs_c, reward_c, terminated, truncated, _ = central.step(action)
        returns += reward_c
        obs_v, reward_v, done_v, infos = vec.step(action[None])
        assert reward_v.shape == (1,) and reward_v[0] == pytest.approx(reward_c, rel=1e-6)
        assert done_v[0] == truncated and not terminated
        if truncated:  # the vec env has moved on to the next episode; the terminal state is in info
            assert np.array_equal(infos[0]["terminal_observation"], obs_c)
            assert infos[0]["TimeLimit.truncated"] is True
            assert infos[0]["episode"]["l"] == cfg.num_slots
            assert infos[0]["episode"]["r"] == pytest.approx(returns, rel=1e-12)
            returns = 0.0
            obs_c, _ = central.reset()
        else:
            assert infos == [{}]
    assert t == 2 * cfg.num_slots - 1


def test_vec_env_copies_are_independent_and_checked():
    vec = CentralizedVecEnv(CFG, num_envs=3, seed=4)
    obs = vec.reset()
    assert obs.shape == (3, vec.observation_space.shape[0])
    assert not np.array_equal(obs[0], obs[1])  # each copy draws its own users
    _, rewards, dones, _ = vec.step(np.zeros((3,) + vec.action_space.shape, np.float32))
    assert rewards.shape == (3,) and not dones.any() and np.isfinite(rewards).all()
    assert vec.get_attr("num_users") == [K, K, K] and vec.env_is_wrapped(object) == [False] * 3
    with pytest.raises(ValueError, match="actions must have shape"):
        vec.step(np.zeros((2,) + vec.action_space.shape, np.float32))
    bad = np.zeros((3,) + vec.action_space.shape)
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="user_0"):
        vec.step(bad)


def test_training_returns_a_policy_that_acts_and_evaluates(trained):
    assert trained.model.num_timesteps == 2560
    env = VectorUAVMCS(CFG, num_envs=3, seed=1)
    user_obs, uav_obs = env.reset()
    trained.reset(3)
    user_a, uav_a = trained.act(user_obs, uav_obs)
    assert user_a.shape == (3, K, 2 + U) and uav_a.shape == (3, U, 3 + 2 * K)
    assert np.abs(user_a).max() <= 1.0 and np.abs(uav_a).max() <= 1.0
    result = evaluate(trained, CFG, episodes=4)
    assert np.isfinite(result["processed_mbit_mean"]) and result["processed_mbit_mean"] > 0.0
    assert 0.0 <= result["violation_rate"] <= 1.0


def test_act_is_the_model_on_the_env_state_through_an_episode(trained):
    """The slot counter and the reconstruction: act == predict(env.state()), split users first."""
    env = VectorUAVMCS(CFG, num_envs=2, seed=3)
    user_obs, uav_obs = env.reset()
    trained.reset(2)
    for _ in range(N + 3):  # past the end of one episode: the counter wraps with a new episode
        if env.slot == N:
            user_obs, uav_obs = env.reset()
        joint, _ = trained.model.predict(env.state(), deterministic=True)
        user_a, uav_a = trained.act(user_obs, uav_obs)
        assert np.array_equal(user_a.reshape(2, -1), joint[:, : K * (2 + U)])
        assert np.array_equal(uav_a.reshape(2, -1), joint[:, K * (2 + U) :])
        step = env.step(user_a, uav_a)
        user_obs, uav_obs = step.user_obs, step.uav_obs


def test_split_matches_centralized_env_action_order(trained):
    """The same joint action through CentralizedEnv and through the split gives the same slot."""
    central = CentralizedEnv(CFG)
    obs, _ = central.reset(seed=21)
    vector = VectorUAVMCS(CFG, num_envs=1, seed=21)
    user_obs, uav_obs = vector.reset(seed=21)
    trained.reset(1)
    for _ in range(3):
        joint, _ = trained.model.predict(obs, deterministic=True)
        obs, reward, _, _, info = central.step(joint)
        step = vector.step(*trained.act(user_obs, uav_obs))
        user_obs, uav_obs = step.user_obs, step.uav_obs
        assert info["processed_mbit"] == step.info["processed_mbit"][0]
        team = (step.user_rewards.sum() + step.uav_rewards.sum()) / (K + U)
        assert reward == pytest.approx(team, rel=1e-12)


def test_save_and_load_round_trip(trained, tmp_path):
    path = tmp_path / "ppo.zip"
    trained.save(path)
    loaded = SB3Policy.load(path)
    assert loaded.cfg == CFG
    env = VectorUAVMCS(CFG, num_envs=2, seed=9)
    user_obs, uav_obs = env.reset()
    trained.reset(2)
    loaded.reset(2)
    for a, b in zip(trained.act(user_obs, uav_obs), loaded.act(user_obs, uav_obs), strict=True):
        assert np.array_equal(a, b)


def test_bad_arguments():
    with pytest.raises(ValueError, match="total_env_steps"):
        train_sb3_ppo(CFG, total_env_steps=0)
    with pytest.raises(ValueError, match="num_envs"):
        train_sb3_ppo(CFG, total_env_steps=10, num_envs=0)
    with pytest.raises(ValueError, match="cfg"):
        train_sb3_ppo("paper", total_env_steps=10)
    with pytest.raises(ValueError, match="normalize_reward"):
        train_sb3_ppo(CFG, total_env_steps=10, normalize_reward="yes")


def test_bench_sb3_times_both_environments(capsys, tmp_path):
    import json

    from benchmarks.bench import bench_sb3

    rows = bench_sb3(
        num_envs=2,
        step_episodes=1,
        train_steps=320,
        cfg=ScenarioConfig(num_users=4, num_uavs=2),
        out=tmp_path / "bench_sb3.json",
    )
    report = json.loads((tmp_path / "bench_sb3.json").read_text())
    assert report["rows"] == rows and report["settings"]["train_steps"] == 320
    assert report["machine"]["threads"] == 1 and report["commit"]
    assert (tmp_path / "bench_sb3.txt").read_text().count("ratio") == 2
    assert set(rows) == {"DummyVecEnv", "CentralizedVecEnv"}
    for row in rows.values():
        assert set(row) == {"step_env_steps_per_s", "train_env_steps_per_s"}
        assert all(np.isfinite(v) and v > 0 for v in row.values())
    assert "ratio" in capsys.readouterr().out


def test_training_is_reproducible_from_the_seed():
    cfg = ScenarioConfig(num_users=4, num_uavs=2)
    runs = [train_sb3_ppo(cfg, total_env_steps=320, seed=seed, num_envs=2) for seed in (3, 3, 4)]
    env = VectorUAVMCS(cfg, num_envs=2, seed=0)
    user_obs, uav_obs = env.reset()
    actions = []
    for policy in runs:
        policy.reset(2)
        actions.append(np.concatenate([a.reshape(2, -1) for a in policy.act(user_obs, uav_obs)], axis=1))
    assert np.array_equal(actions[0], actions[1])
    assert not np.array_equal(actions[0], actions[2])


def test_sb3_tuning_candidates_and_report(tmp_path):
    import json

    from benchmarks.sb3_tuning import SB3_CANDIDATES, _candidate_kwargs, tune_sb3
    from mcs.baselines.sb3 import DEFAULT_LOG_STD_INIT

    assert len(SB3_CANDIDATES) == 11 and SB3_CANDIDATES["default"] == {}
    assert _candidate_kwargs("hidden layers 256 x 256")["policy_kwargs"] == {
        "log_std_init": DEFAULT_LOG_STD_INIT,
        "net_arch": [256, 256],
    }
    assert _candidate_kwargs("SB3's initial std 1.0")["policy_kwargs"] == {"log_std_init": 0.0}
    rows = tune_sb3(episodes=16, jobs=1, out=tmp_path / "tune.json", names=("default", "5 epochs"))
    report = json.loads((tmp_path / "tune.json").read_text())
    assert [r["name"] for r in report["rows"]] == ["default", "5 epochs"] == [r["name"] for r in rows]
    assert report["best"] in ("default", "5 epochs") and all(r["processed_mbit"] > 0 for r in rows)
    with pytest.raises(ValueError, match="unknown SB3 candidate"):
        tune_sb3(episodes=16, names=("bogus",))
