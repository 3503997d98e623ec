import numpy as np

from gridresponder.agents.envs import TapDelta, agent_view, rid_spec_for
from gridresponder.env.voltvar import VoltVarEnv


def test_relative_actions_hold_and_move():
    env = VoltVarEnv("wscc9", "dos-battery1")
    view = TapDelta(env, 2, toggle_caps=True)
    assert view.action_space.nvec.tolist() == [2, 2, 5, 5, 5, 33]
    env.reset(seed=0, options={"day": 4})
    hold = env.hold_action()
    rel = np.array([0, 0, 2, 2, 2, hold[-1]])
    assert np.array_equal(view.action(rel), hold)
    moved = view.action(np.array([1, 0, 4, 0, 2, hold[-1]]))
    assert moved[0] == 1 - hold[0] and moved[1] == hold[1]
    assert moved[2] == hold[2] + 2 and moved[3] == hold[3] - 2
    mask = view.action_masks()
    assert mask.shape == (int(view.action_space.nvec.sum()),) and mask[:4].all()
    for _ in range(7):  # into the DoS (06:00): the battery block allows only hold
        view.step(rel)
    bat = view.action_masks()[-33:]
    assert bat.sum() == 1


def test_agent_view_with_rid():
    env = VoltVarEnv("wscc9", "dos-battery1")
    rid = rid_spec_for("wscc9", "dos-battery1")
    view = agent_view(env, rid, 2, True)
    env.reset(seed=0, options={"day": 4})
    a = view.action_space.sample()
    full = view.env.full_action(view.action(a))
    assert env.action_space.contains(full)


def test_rid_spec_keeps_the_oltcs_on_ieee24_uc2() -> None:
    """The agent's RID asks for taps: OLTCs act (ranked by RID, or all of them as fallback)."""
    from gridresponder.agents.envs import ReducedSpace, rid_spec_for
    from gridresponder.cases import load_case

    spec = rid_spec_for("ieee24", "uc2")
    oltcs = {o.name for o in load_case("ieee24").oltcs}
    assert oltcs & set(spec.acting) and spec.taps in ("rid", "all")
    assert spec.taps == "rid" or oltcs <= set(spec.acting)
    assert 0 < spec.action_space_reduction_percent < 100
    assert ReducedSpace.from_dict(spec.to_dict()) == spec
    old = {k: v for k, v in spec.to_dict().items() if k != "taps"}  # sidecars before taps
    assert ReducedSpace.from_dict(old).taps == "excluded"


def test_tap_delta_uses_the_policy_coding():
    from gridresponder.policy.transforms import TapDeltaCoding

    env = VoltVarEnv("wscc9", "normal")
    view = TapDelta(env, 3)
    assert view.coding == TapDeltaCoding.of(env.layout, range(6), 3, False)
    assert view.action_space.nvec.tolist() == [2, 2, 7, 7, 7, 33]
