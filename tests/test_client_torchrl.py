"""TorchRL 0.15's PettingZooWrapper on the env as made: reset, rollout (drones crashing), the
global state, and a few iterations of its multi-agent PPO tutorial's MAPPO recipe.

The wrapper infers ``parallel`` from the env (a ParallelEnv); agents ``cf1..cfN`` do not follow
its ``name_index`` grouping convention, so the recipe puts them in one group
(``MarlGroupMapType.ALL_IN_ONE_GROUP``: one shared policy, as in the tutorial).
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from tensordict.nn.distributions import NormalParamExtractor
from torch import nn
from torchrl.collectors import Collector
from torchrl.data.replay_buffers import ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.data.replay_buffers.storages import LazyTensorStorage
from torchrl.envs import PettingZooWrapper, RewardSum, TransformedEnv
from torchrl.envs.utils import MarlGroupMapType, check_env_specs
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

import cdeform_env
from cdeform_env.flight.env.events import EVENT_CODES
from tests.clients import LOW, SHORT

GROUP = "agents"  # ALL_IN_ONE_GROUP's name


def _wrap(scenario, **options) -> PettingZooWrapper:
    return PettingZooWrapper(
        cdeform_env.make_env(scenario, **options),
        return_state=True,
        group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
    )


def test_reset_rollout_and_state_on_the_default_env() -> None:
    env = _wrap(SHORT)
    td = env.reset()
    assert td[GROUP, "observation"].shape == (
        6,
        env.observation_spec[GROUP, "observation"].shape[-1],
    )
    assert td["state"].shape == env.observation_spec["state"].shape  # env.state_space
    assert set(td[GROUP, "info"].keys()) == {
        "t",
        "tracking_error",
        "nearest_distance",
        "position",
        "event",
        "other",
    }
    # the reference as the setpoint (obs starts ref_pos, ref_vel, ref_acc; yaw 0), as `pid`
    reference = TensorDictModule(
        lambda obs: torch.cat([obs[..., :9], torch.zeros_like(obs[..., :1])], dim=-1),
        in_keys=[(GROUP, "observation")],
        out_keys=[(GROUP, "action")],
    )
    rollout = env.rollout(300, policy=reference)  # the whole 4.2 s episode (210 steps)
    assert rollout.shape == (210,) and bool(rollout["next", "done"][-1])
    assert not rollout["next", GROUP, "info", "event"].any()  # nobody crashed
    assert rollout["next", GROUP, "info", "tracking_error"].max() < SHORT.delta
    env.close()


def test_rollout_with_crashing_drones_needs_no_mask() -> None:
    env = _wrap(LOW, action_type="velocity")
    torch.manual_seed(0)
    rollout = env.rollout(200)  # random actions: some drones hit the floor
    events = rollout["next", GROUP, "info", "event"]
    assert (events == EVENT_CODES["crash"]).any()
    crashed = (events[-1] == EVENT_CODES["crash"]).nonzero().flatten()
    first = int((events[:, crashed[0]] != 0).nonzero()[0])
    assert not rollout["next", GROUP, "observation"][first + 1 :, crashed[0]].any()  # frozen
    assert bool(rollout["next", "done"][-1]) and not rollout["next", "done"][:-1].any()
    env.close()


def test_mappo_recipe_iterations() -> None:
    """The tutorial's pattern: shared MultiAgentMLP policy (TanhNormal), centralised critic
    (MAPPO), Collector, GAE, ClipPPOLoss, a replay buffer of the batch; three iterations."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    base = _wrap(SHORT, action_type="velocity")
    env = TransformedEnv(base, RewardSum(in_keys=[base.reward_key], out_keys=[(GROUP, "ret")]))
    check_env_specs(env)
    n_agents = len(base.group_map[GROUP])
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    act_dim = env.full_action_spec[GROUP, "action"].shape[-1]
    actor_net = nn.Sequential(
        MultiAgentMLP(
            obs_dim,
            2 * act_dim,
            n_agents,
            centralised=False,
            share_params=True,
            depth=2,
            num_cells=32,
            activation_class=nn.Tanh,
        ),
        NormalParamExtractor(),
    )
    spec = env.full_action_spec_unbatched[GROUP, "action"]
    policy = ProbabilisticActor(
        TensorDictModule(
            actor_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")]
        ),
        spec=env.full_action_spec_unbatched,
        in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": spec.space.low, "high": spec.space.high},
        return_log_prob=True,
    )
    critic = TensorDictModule(
        MultiAgentMLP(
            obs_dim,
            1,
            n_agents,
            centralised=True,
            share_params=True,
            depth=2,
            num_cells=32,
            activation_class=nn.Tanh,
        ),
        in_keys=[(GROUP, "observation")],
        out_keys=[(GROUP, "state_value")],
    )
    frames, minibatch = 120, 60
    collector = Collector(env, policy, frames_per_batch=frames, total_frames=3 * frames)
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(frames), sampler=SamplerWithoutReplacement(), batch_size=minibatch
    )
    loss = ClipPPOLoss(actor_network=policy, critic_network=critic, entropy_coeff=1e-4)
    loss.set_keys(
        reward=base.reward_key,
        action=(GROUP, "action"),
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.9)
    optim = torch.optim.Adam(loss.parameters(), 3e-4)
    before = [p.detach().clone() for p in policy.parameters()]
    iterations = 0
    for batch in collector:
        assert batch.numel() == frames
        with torch.no_grad():
            loss.value_estimator(
                batch,
                params=loss.critic_network_params,
                target_params=loss.target_critic_network_params,
            )
        buffer.extend(batch.reshape(-1))
        for _ in range(frames // minibatch):
            out = loss(buffer.sample())
            total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
            assert torch.isfinite(total)
            total.backward()
            optim.step()
            optim.zero_grad()
        iterations += 1
    collector.shutdown()
    assert iterations == 3
    assert any((p - q).abs().max() > 0 for p, q in zip(policy.parameters(), before, strict=True))
