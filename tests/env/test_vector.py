"""The batched env: N single envs' trajectories, Gymnasium's vector API and SB3's VecEnv."""

import math

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from gridresponder.cyber.channel import DosChannel
from gridresponder.env.batch import DosTelemetry, GridBatch
from gridresponder.env.reward import RewardWeights
from gridresponder.env.vector import EpisodeSummary, VoltVarVecEnv
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

N = 3


def _injection_file(tmp_path):
    path = tmp_path / "inject.toml"
    path.write_text(
        'name = "inject-oltc"\ndescription = "OLTC 1-4 forced to +6 from 05:00"\n'
        '[[event]]\nkind = "setpoint_injection"\ndevice = "OLTC 1-4"\nvalue = 6.0\n'
        "start_hour = 5\nend_hour = 20\n",
        encoding="utf-8",
    )
    return str(path)


def _step_both(venv, singles, actions):
    """Step the batch and each single env; returns the per-step differences and episode ends."""
    obs, rew, term, trunc, info = venv.step(actions)
    ends = []
    for i, env in enumerate(singles):
        o, r, te, tr, step_info = env.step(actions[i])
        assert (te, tr) == (term[i], trunc[i])
        assert r == rew[i]
        if te or tr:
            np.testing.assert_array_equal(info["final_obs"][i], o)
            assert info["_final_obs"][i] and info["final_info"]["_summary"][i]
            ends.append((i, step_info, info["final_info"]["summary"][i]))
            o, _ = env.reset()
        np.testing.assert_array_equal(obs[i], o)
    return ends


@pytest.mark.parametrize(
    ("case", "scenario", "comms", "battery"),
    [
        ("wscc9", "normal", "ideal", "discrete"),
        ("wscc9", "dos-battery1", "dos", "discrete"),
        ("wscc9", "line-outage", "ideal", "continuous"),
        ("ieee24", "uc1", "ideal", "discrete"),
        ("wscc9", "inject", "ideal", "discrete"),
    ],
)
def test_batch_follows_n_single_envs_exactly(tmp_path, case, scenario, comms, battery):
    """Env i seeded seed + i: the single env's rewards, observations and resets, bit for bit."""
    if scenario == "inject":
        scenario = _injection_file(tmp_path)
    venv = VoltVarVecEnv(case, scenario, N, comms=comms, battery=battery)
    singles = [VoltVarEnv(case, scenario, comms=comms, battery=battery) for _ in range(N)]
    obs, _ = venv.reset(seed=11)
    np.testing.assert_array_equal(
        obs, np.array([e.reset(seed=11 + i)[0] for i, e in enumerate(singles)])
    )
    rng = np.random.default_rng(0)
    n_ends = 0
    for _ in range(60):  # 2.5 days: every env resets twice
        if battery == "continuous":
            actions = rng.uniform(-1.0, 1.0, size=(N, venv.layout.size)).astype(np.float32)
        else:
            actions = rng.integers(0, venv.layout.nvec, size=(N, venv.layout.size))
        n_ends += len(_step_both(venv, singles, actions))
    assert n_ends == 2 * N


def test_episode_summary_sums_the_single_env_infos():
    venv = VoltVarVecEnv("wscc9", "dos-battery1", 2)
    singles = [VoltVarEnv("wscc9", "dos-battery1") for _ in range(2)]
    venv.reset(seed=3)
    for i, e in enumerate(singles):
        e.reset(seed=3 + i)
    rng = np.random.default_rng(1)
    sums = [
        dict(reward=0.0, viol=0, viol_h=0, switches=0, f_volt=0.0, losses=0.0, dev=0.0, vm=[])
        for _ in singles
    ]
    summaries: list[EpisodeSummary] = []
    for _ in range(24):
        actions = rng.integers(0, venv.layout.nvec, size=(2, venv.layout.size))
        _, _, _, _, info = venv.step(actions)
        for i, e in enumerate(singles):
            _, r, _, _, inf = e.step(actions[i])
            s = sums[i]
            s["reward"] += r
            s["viol"] += inf["violations"]
            s["viol_h"] += inf["violations"] > 0
            s["switches"] += inf["switches"]
            s["f_volt"] += inf["f_volt"]
            s["losses"] += inf["losses_mw"]
            s["dev"] = max(s["dev"], inf["max_dev_pu"])
            s["vm"].append(e.last_vm())
        if info:
            summaries = [info["final_info"]["summary"][i] for i in range(2)]
    assert len(summaries) == 2
    for i, got in enumerate(summaries):
        s = sums[i]
        assert got.env_index == i and got.length_h == 24 and not got.diverged
        assert got.reward == pytest.approx(s["reward"], abs=1e-12)
        assert (got.violations, got.violation_hours, got.switches) == (
            s["viol"],
            s["viol_h"],
            s["switches"],
        )
        assert got.terms["f_volt"] == pytest.approx(s["f_volt"], abs=1e-12)
        assert got.losses_mwh == pytest.approx(s["losses"], rel=1e-12)
        assert got.max_dev_pu == pytest.approx(s["dev"], abs=1e-15)
        np.testing.assert_allclose(got.mean_vm_pu, np.mean(s["vm"], axis=0), rtol=0, atol=1e-12)


def test_gymnasium_vector_api():
    venv = VoltVarVecEnv("wscc9", "dos-battery1", 4, seed=5)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, info = venv.reset()
    assert info == {} and obs.shape == (4, venv.obs_layout.size) and obs.dtype == np.float32
    assert obs in venv.observation_space
    actions = venv.action_space.sample()
    assert actions.shape == (4, venv.layout.size)
    obs2, rew, term, trunc, info = venv.step(actions)
    assert obs2 in venv.observation_space and rew.shape == term.shape == trunc.shape == (4,)
    obs_again, _ = VoltVarVecEnv("wscc9", "dos-battery1", 4, seed=5).reset()
    np.testing.assert_array_equal(obs, obs_again)  # the constructor's seed reproduces
    with pytest.raises(InputError, match="seeds must be integers >= 0"):
        venv.reset(seed=-1)
    obs_np, _ = VoltVarVecEnv("wscc9", "dos-battery1", 4).reset(seed=np.int64(5))
    np.testing.assert_array_equal(obs_np, obs_again)  # a numpy integer seeds like an int
    masks = venv.action_masks()
    assert masks.shape == (4, int(venv.layout.nvec.sum()))
    single = VoltVarEnv("wscc9", "dos-battery1")
    single.reset(seed=5)
    single.step(actions[0])
    np.testing.assert_array_equal(masks[0], single.action_masks())


def test_bad_inputs_are_one_line_errors():
    with pytest.raises(InputError, match="n_envs must be >= 1"):
        VoltVarVecEnv("wscc9", "normal", 0)
    with pytest.raises(InputError, match="ideal channel"):
        VoltVarVecEnv("wscc9", "dos-battery1", 2, comms="ideal")
    with pytest.raises(InputError, match="comms must be"):
        VoltVarVecEnv("wscc9", "normal", 2, comms="dnp3")
    venv = VoltVarVecEnv("wscc9", "normal", 2)
    with pytest.raises(InputError, match="call reset"):
        venv.step(np.zeros((2, venv.layout.size), dtype=np.int64))
    venv.reset(seed=0)
    with pytest.raises(InputError, match="outside MultiDiscrete"):
        venv.step(np.full((2, venv.layout.size), 99))
    with pytest.raises(InputError):
        venv.step(np.zeros((2, venv.layout.size + 1), dtype=np.int64))


def test_sb3_face_trains_and_reports_episodes():
    from stable_baselines3 import PPO

    venv = VoltVarVecEnv("wscc9", "normal", 4).as_sb3(reward_scale=100.0)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (4, venv.observation_space.shape[0])
    infos_seen = []
    for _ in range(24):
        venv.step_async(np.array([venv.action_space.sample() for _ in range(4)]))
        _, rewards, dones, infos = venv.step_wait()
        infos_seen.append(infos)
    assert dones.all() and rewards.dtype == np.float32
    last = infos_seen[-1]
    assert all("terminal_observation" in i and i["episode"]["l"] == 24 for i in last)
    assert last[0]["episode"]["r"] == pytest.approx(100.0 * last[0]["summary"].reward)
    assert all(not i for infos in infos_seen[:-1] for i in infos)  # nothing inside an episode
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, device="cpu", seed=0)
    model.learn(64)
    assert model.num_timesteps == 64


def test_dos_telemetry_matches_the_dos_channel():
    """The batch's view through the DoS channel is DosChannel's, poll for poll."""
    from gridresponder.cases import load_case

    case = load_case("wscc9")
    batch = GridBatch(case, 1, RewardWeights())
    tel = DosTelemetry(batch)
    names = case.devices.names
    ch = DosChannel()
    ch.reset(names, np.random.default_rng(0))
    tel.reset(np.array([0]))
    rng = np.random.default_rng(2)
    cols = batch.cols
    for t in range(40):
        attacked = rng.random(len(names)) < (0.0 if t == 0 else 0.4)
        batch.setting[0] = np.concatenate(
            [rng.integers(0, 2, cols.n_cap), rng.integers(-5, 6, cols.n_oltc),
             rng.uniform(-1, 1, cols.n_bat)]
        )  # fmt: skip
        batch.soc[0] = rng.uniform(0.2, 0.8, cols.n_bat)
        dt = 0.0 if t == 0 else 3600.0
        tel.poll(None, attacked[None], dt)
        ch.set_attacked([n for n, a in zip(names, attacked, strict=True) if a])
        truth = {}
        for k, n in enumerate(names):
            if k < cols.n_cap:
                truth[n] = {"status": float(batch.setting[0, k])}
            elif k < cols.n_cap + cols.n_oltc:
                truth[n] = {"tap_pos": float(batch.setting[0, k])}
            else:
                truth[n] = {"soc": float(batch.soc[0, k - cols.n_cap - cols.n_oltc])}
        got = ch.poll(truth, dt)
        for k, n in enumerate(names):
            g = got[n]
            assert tel.reachable[0, k] == (0.0 if g.timed_out else 1.0)
            assert tel.rtt_ms[0, k] == g.rtt_ms
            assert tel.age_s[0, k] == g.age_s or (
                math.isinf(g.age_s) and math.isinf(tel.age_s[0, k])
            )
            ((point, value),) = g.values.items()
            if math.isnan(value):  # never heard: the nominal state
                value = {"status": 0.0, "tap_pos": 0.0, "soc": float(batch.bank.soc_init[0])}[point]
            seen = tel.soc[0, k - cols.n_cap - cols.n_oltc] if point == "soc" else tel.setting[0, k]
            assert seen == value


def test_gymnasium_make_vec_builds_the_batched_env():
    import gymnasium as gym

    import gridresponder  # noqa: F401  (registers the id)

    venv = gym.make_vec(
        "gridresponder/VoltVar-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        case="wscc9",
        scenario="dos-battery1",
    )
    assert isinstance(venv, VoltVarVecEnv) and venv.num_envs == 2 and venv.comms == "dos"


def test_episode_ends_are_laid_out_as_gymnasiums_sync_vector_env():
    """``final_info`` is a dict of per-env arrays with ``_key`` masks (Gymnasium 1.x)."""
    venv = VoltVarVecEnv("wscc9", "normal", 3, seed=0)
    venv.reset()
    for _ in range(24):
        _, _, term, trunc, info = venv.step(venv.action_space.sample())
    assert (term | trunc).all()
    fi = info["final_info"]
    assert fi["_summary"].all() and fi["TimeLimit.truncated"].tolist() == [True] * 3
    assert fi["episode"]["l"].tolist() == [24] * 3 and fi["episode"]["_r"].all()
    assert [s.env_index for s in fi["summary"]] == [0, 1, 2]
    assert info["_final_obs"].all() and info["final_obs"][0].shape == (venv.obs_layout.size,)
