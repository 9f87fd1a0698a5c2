"""The native vector env (envs/vector_env.py): N sub-envs in lockstep agree with N single
envs bit for bit, over whole episodes, failing ones included."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import unwrapped

import space_capture  # noqa: F401
from space_capture.controllers import make_controller
from space_capture.envs.envelope import envelope_suite
from space_capture.envs.generator import random_suite
from space_capture.envs.vector_env import SpaceCaptureVectorEnv
from space_capture.errors import ActionError, EnvError

KEYS = (
    "J",
    "effort",
    "min_clearance",
    "collided",
    "joint_limit_violated",
    "diverged",
    "captured",
    "tracking_error",
    "reward_tracking",
    "reward_effort",
    "reward_penalty",
)


def _scenarios():
    # the paper's two, two random ones, and an envelope tumble the direct reference collides in
    return ["training", "testing", *random_suite(2, 11), envelope_suite(5, 42, duration=10.0)[0]]


def test_make_vec_builds_the_native_vector_env():
    venv = gym.make_vec("SpaceCapture-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, SpaceCaptureVectorEnv)
    assert venv.observation_space.shape == (3, 35) and venv.action_space.shape == (3, 5)
    venv.close()


@pytest.mark.parametrize("nthread", [0, 2])
def test_vector_env_agrees_with_single_envs_over_whole_episodes(nthread):
    scen = _scenarios()
    n = len(scen)
    venv = SpaceCaptureVectorEnv(n, nthread=nthread, divergence_speed=50.0)
    singles = [gym.make("SpaceCapture-v0", scenario=s, divergence_speed=50.0) for s in scen]
    vobs, _ = venv.reset(options={"scenario": scen})
    obs = np.array([e.reset()[0] for e in singles])
    np.testing.assert_array_equal(vobs, obs)
    ctrls = [make_controller("fis-clik") for _ in range(n)]
    for c, e in zip(ctrls, singles, strict=True):
        c.reset(unwrapped(e).scenario)
    done = np.zeros(n, dtype=bool)
    flags = set()
    for _ in range(max(unwrapped(e).scenario.n_steps for e in singles)):
        acts = np.array([c(o) if not dn else np.zeros(5) for c, o, dn in zip(ctrls, obs, done, strict=True)])
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(acts)
        for i, e in enumerate(singles):
            if done[i]:
                continue
            o, r, term, trunc, info = e.step(acts[i])
            assert np.array_equal(vobs[i], o) and vrew[i] == r
            assert (vterm[i], vtrunc[i]) == (term, trunc)
            for k in KEYS:
                assert vinfo["_" + k][i] and vinfo[k][i] == info[k], k
            flags |= {k for k in ("collided", "diverged", "captured") if info[k]}
            obs[i] = o
            done[i] = term or trunc
        if done.all():
            break
    assert done.all()
    assert {"collided", "captured"} <= flags  # failing and successful episodes were compared


def test_sub_envs_autoreset_on_the_next_step():
    venv = SpaceCaptureVectorEnv(2, nthread=0, divergence_speed=1.0)
    first, _ = venv.reset()
    _, _, term, _, info = venv.step(np.array([[0, 0, 0, 0, 1000.0], [0, 0, 0, 0, 0]]))
    assert term[0] and info["diverged"][0] and not term[1]
    obs, rew, term, trunc, info = venv.step(np.zeros((2, 5)))
    np.testing.assert_array_equal(obs[0], first[0])  # reset, its action ignored
    assert rew[0] == 0.0 and not term[0] and not trunc[0] and info["time"][0] == 0.0
    assert info["time"][1] > 0.1


def test_seeds_and_scenarios_per_sub_env():
    venv = SpaceCaptureVectorEnv(2, nthread=0)
    _obs, info = venv.reset(options={"scenario": ["training", "testing"]})
    assert list(info["scenario"]) == ["training", "testing"]
    with pytest.raises(EnvError, match="3 scenarios for 2"):
        venv.reset(options={"scenario": ["training"] * 3})
    with pytest.raises(EnvError, match="num_envs"):
        SpaceCaptureVectorEnv(0)
    with pytest.raises(ActionError, match="actions must have shape"):
        venv.step(np.zeros((3, 5)))


def _vec(n: int = 3, **kwargs):
    return gym.make_vec("SpaceCapture-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def test_vector_step_before_reset_and_after_close_are_errors():
    v = _vec()
    with pytest.raises(EnvError, match=r"step\(\) before reset\(\)"):
        v.step(np.zeros((3, 5)))
    v.reset()
    v.close()
    for call in (v.reset, lambda: v.step(np.zeros((3, 5)))):
        with pytest.raises(EnvError, match="closed"):
            call()


@pytest.mark.parametrize("seed", [2.5, True, -1, [1, 2, 3.5], [None, None, -5], {1, 2, 3}, [1, 2]])
def test_vector_reset_refuses_seeds_that_are_not_whole_numbers_or_a_list_of_n(seed):
    v = _vec()
    with pytest.raises(EnvError, match=r"^seed"):
        v.reset(seed=seed)


def test_vector_reset_takes_numpy_seeds_as_ints():
    a, _ = _vec(reset_noise_scale=0.01).reset(seed=np.array([4, 5, 6]))
    b, _ = _vec(reset_noise_scale=0.01).reset(seed=4)
    assert np.array_equal(a, b)


def test_vector_step_refuses_a_ragged_action_list_in_one_line():
    v = _vec()
    v.reset()
    with pytest.raises(ActionError, match=r"^actions must be an array \(3, 5\), got \[\[0, 0"):
        v.step([[0] * 5, [0] * 5, [0] * 4])


@pytest.mark.parametrize("steps", [0, True, 2.5, "10"])
def test_vector_env_refuses_a_time_limit_that_is_not_a_whole_number_above_zero(steps):
    with pytest.raises(EnvError, match=r"^max_episode_steps="):
        _vec(max_episode_steps=steps)


@pytest.mark.parametrize("nthread", [0, 2])
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_vector_env_steps_like_the_original_across_autoresets(nthread, how):
    import copy
    import pickle

    v = SpaceCaptureVectorEnv(3, nthread=nthread, reset_noise_scale=0.01)
    v.reset(seed=1)
    actions = np.random.default_rng(0).uniform(-50, 50, size=(3, 5))
    for _ in range(7):
        v.step(actions)
    c = pickle.loads(pickle.dumps(v)) if how == "pickle" else copy.deepcopy(v)
    for _ in range(60):  # past the 50-step episodes: the autoresets draw the same noise
        a, b = v.step(actions), c.step(actions)
        for x, y in zip(a[:4], b[:4], strict=True):
            np.testing.assert_array_equal(x, y)


def test_a_sub_env_whose_reset_rows_was_refused_cannot_step_until_reset():
    from space_capture.envs import load_scenario
    from space_capture.errors import ScenarioError

    venv = SpaceCaptureVectorEnv(2, nthread=0)
    venv.reset(seed=0)
    folded = load_scenario("training").with_(q0=(0.0, 0.0, 0.0, 1.5, 2.8))  # link 2 inside the servicer
    with pytest.raises(ScenarioError, match="'q0'"):
        venv.reset_rows([1], [folded])
    with pytest.raises(EnvError, match=r"sub-envs \[1\]: step before a successful reset"):
        venv.step_batch([0, 1], np.zeros((2, 5)))
    venv.step_batch([0], np.zeros((1, 5)))  # the other sub-env steps on
    venv.reset_rows([1], [load_scenario("training")])
    venv.step_batch([0, 1], np.zeros((2, 5)))


def test_a_refused_vector_reset_leaves_every_sub_env_with_the_scenario_it_had():
    """One bad scenario in the list: the sub-envs reset before it go back to their
    scenarios too, and all of them need a reset (before, they kept the new ones)."""
    from space_capture.envs import load_scenario
    from space_capture.errors import ScenarioError

    venv = SpaceCaptureVectorEnv(3, nthread=0)
    venv.reset(seed=0)
    bad = load_scenario("training").with_(q0=(1.5707963267948966, 1.6, 0.0, -0.3, -0.1))  # past the pitch's lock
    with pytest.raises(ScenarioError, match=r"^sub-env 2: .*servicer_pitch") as err:  # the one that refused
        venv.reset(options={"scenario": ["testing", "testing", bad]})
    assert "\n" not in str(err.value)
    assert [e.scenario.name for e in venv.envs] == ["training"] * 3
    with pytest.raises(EnvError, match="reset"):
        venv.step(np.zeros((3, 5)))
    with pytest.raises(ScenarioError, match=r"^sub-env 1: "):
        venv.reset_rows([0, 1], ["testing", bad])
    assert venv.envs[0].scenario.name == "training"
    venv.reset(seed=0)
    assert [e.scenario.name for e in venv.envs] == ["training"] * 3
    venv.step(np.zeros((3, 5)))


@pytest.mark.parametrize(("key", "value"), [("num_envs", 0), ("num_envs", 20_000), ("nthread", 3000), ("nthread", -1)])
def test_vector_env_sizes_outside_their_bounds_are_refused_naming_them(key, value):
    kwargs = {"num_envs": 1, key: value}
    with pytest.raises(EnvError, match=f"{key}={value}"):
        SpaceCaptureVectorEnv(**kwargs)


def test_a_step_that_terminates_at_the_time_limit_is_truncated_too_as_by_gymnasiums_time_limit():
    single = gym.make("SpaceCapture-v0", max_episode_steps=1, divergence_speed=1.0)
    single.reset(seed=0)
    _, _, term, trunc, info = single.step(np.array([0, 0, 0, 0, 1000.0]))  # diverges in its one step
    assert term and trunc and info["diverged"]
    venv = gym.make_vec(
        "SpaceCapture-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        max_episode_steps=1,
        divergence_speed=1.0,
    )
    venv.reset(seed=0)
    _, _, terms, truncs, _ = venv.step(np.array([[0, 0, 0, 0, 1000.0], [0, 0, 0, 0, 0.0]]))
    assert list(terms) == [True, False] and list(truncs) == [True, True]


def test_vector_action_errors_name_the_shape_and_the_bad_sub_env():
    venv = SpaceCaptureVectorEnv(3, nthread=0)
    venv.reset(seed=0)
    with pytest.raises(ActionError, match=r"must have shape \(3, 5\).*got shape \(3,\)"):
        venv.step(np.zeros(3))
    actions = np.zeros((3, 5))
    actions[1, 2] = np.nan
    with pytest.raises(ActionError, match=r"^sub-env 1: action holds non-finite torques"):
        venv.step(actions)


def test_step_batch_refuses_a_list_of_actions_of_another_length_naming_it():
    venv = SpaceCaptureVectorEnv(3, nthread=0)
    venv.reset(seed=0)
    for actions in ([[0.0] * 5] * 2, 5.0, None):
        with pytest.raises(ActionError, match=r"^actions must hold one action per row \(3\), got "):
            venv.step_batch([0, 1, 2], actions)


def test_a_sub_env_reset_between_batch_steps_steps_with_its_new_scenario_limits_and_horizon():
    from space_capture.envs.capture_env import SpaceCaptureEnv
    from space_capture.envs.scenario import load_scenario

    venv = SpaceCaptureVectorEnv(2, nthread=0, torque_limit=[500.0, 500.0, 500.0, 400.0, 400.0])
    venv.reset(seed=0)
    tau = np.full((2, 5), 450.0)  # beyond the two arm motors' range: the limits enter J
    for _ in range(3):  # rows {0, 1} step as one set: their look-ups are kept
        venv.step_batch([0, 1], tau)
    short = load_scenario("testing").with_(name="short", duration=1.0)  # 10 control steps
    venv.reset_rows([1], [short])
    single = SpaceCaptureEnv(scenario=short, torque_limit=[500.0, 500.0, 500.0, 400.0, 400.0])
    single.reset(seed=0)
    for step in range(1, 11):
        obs, reward, _, truncated, info = venv.step_batch([0, 1], tau)
        obs1, reward1, _, _, info1 = single.step(tau[1])
        np.testing.assert_array_equal(obs[1], obs1)
        assert reward[1] == reward1 and info["J"][1] == info1["J"]
        assert truncated[1] == (step == single.episode_steps), step  # the new scenario's horizon


def test_a_vector_env_refused_half_way_through_its_construction_closes_without_an_error():
    import gc
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # pytest reports an error in __del__ as a warning
        with pytest.raises(EnvError, match="max_episode_steps"):
            SpaceCaptureVectorEnv(2, max_episode_steps=10**12)
        gc.collect()
    venv = SpaceCaptureVectorEnv.__new__(SpaceCaptureVectorEnv)
    venv.close_extras()  # nothing built: nothing to close, and no AttributeError


def test_step_batch_of_no_rows_is_a_clear_error_on_every_path():
    env = gym.make_vec("SpaceCapture-v0", num_envs=2, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    venv = env.unwrapped
    assert isinstance(venv, SpaceCaptureVectorEnv)
    with pytest.raises(EnvError, match=r"rows=\[\] names no sub-env"):
        venv.step_batch([], np.zeros((0, 5)))
    assert venv.step_rows([], np.zeros((0, 5))) == []
    env.close()
