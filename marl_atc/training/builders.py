"""Build the TorchRL pieces of a training job: device, env, actor, critic (fresh or warm-started),
KL anchor, loss, optimiser, collector.

The networks are the plain ``GraphNet`` modules of :mod:`marl_atc.models`; this module wraps them
as TensorDict modules on the keys of :mod:`marl_atc.rl.keys`:

* actor: ``GraphNet -> ("aircraft", "logits")`` then a ``ProbabilisticActor`` with a
  ``MaskedCategorical`` (mask = ``("aircraft", "action_mask")``) writing
  ``("aircraft", "action")`` and ``("aircraft", "action_log_prob")``;
* critic: ``GraphNet -> ("aircraft", "state_value")`` ``[B, M, 1]``, one value per aircraft.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import torch
from tensordict.nn import InteractionType, TensorDictModule
from torchrl.modules import MaskedCategorical, ProbabilisticActor, ValueOperator
from torchrl.objectives import A2CLoss, ClipPPOLoss, LossModule, ValueEstimators

from marl_atc.checkpoint import load_checkpoint
from marl_atc.models import GraphNet, ModelConfig, build_net
from marl_atc.rl import keys as K
from marl_atc.sim import N_ACTIONS
from marl_atc.sim.config import AirspaceConfig
from marl_atc.training.config import TrainConfig, TrainingConfig

__all__ = [
    "ADVANTAGE_KEY",
    "LOG_PROB_KEY",
    "LOGITS_KEY",
    "NET_IN_KEYS",
    "VALUE_KEY",
    "VALUE_TARGET_KEY",
    "Modules",
    "build_collector",
    "build_env",
    "build_loss",
    "build_modules",
    "build_optimizer",
    "frozen_copy",
    "obs_and_action_dims",
    "resolve_device",
    "warm_start",
]

GROUP = K.GROUP
LOGITS_KEY = (GROUP, "logits")
LOG_PROB_KEY = (GROUP, "action_log_prob")
VALUE_KEY = (GROUP, "state_value")
ADVANTAGE_KEY = (GROUP, "advantage")
VALUE_TARGET_KEY = (GROUP, "value_target")
#: Positional inputs of ``GraphNet.forward``, in order.
NET_IN_KEYS = [K.OBS_KEY, K.MASK_KEY, *K.ADJ_KEYS]


@dataclass
class Modules:
    """The trainable networks and their TensorDict wrappers."""

    actor_net: GraphNet
    critic_net: GraphNet
    policy: ProbabilisticActor
    critic: TensorDictModule


def resolve_device(name: str) -> torch.device:
    """``"auto"``: CUDA if available else CPU; ``"cuda[:N]"`` must be available."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(name)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"device={name!r} requested but CUDA is not available "
                           "(use device=cpu or device=auto)")
    return dev


def build_env(cfg: TrainConfig, seed: int):
    """The batched TorchRL airspace env (``B = training.n_airspaces``) on ``cfg.device``,
    observed as ``cfg.obs`` says."""
    from marl_atc.rl import AirspaceGraphEnv

    return AirspaceGraphEnv(cfg.sim, n_airspaces=cfg.training.n_airspaces,
                            max_slots=cfg.training.max_slots, device=cfg.device, seed=seed,
                            task=cfg.task)


def build_imitation_env(cfg: TrainConfig, seed: int):
    """The ``AirspaceGraphEnv`` the imitation data is collected in (``training.imitation``):
    the run's training scenario, or Poisson traffic at ``density`` in ``episode_s`` episodes
    (slots as for the evaluation day, ``default_max_slots``)."""
    im = cfg.training.imitation
    sim = cfg.sim
    training = dataclasses.replace(cfg.training,
                                   n_airspaces=im.n_airspaces or cfg.training.n_airspaces)
    if im.traffic == "poisson":
        traffic = dataclasses.replace(sim.traffic, mode="poisson", density=float(im.density),
                                      duration_s=float(im.episode_s))
        sim = dataclasses.replace(sim, traffic=traffic)
        training = dataclasses.replace(training, max_slots=None)
    return build_env(dataclasses.replace(cfg, sim=sim, training=training), seed)


def wrap_policy(actor_net: torch.nn.Module) -> ProbabilisticActor:
    """``ProbabilisticActor`` sampling masked per-aircraft actions from ``actor_net``'s logits.

    Also used by evaluation-style callers that load a bare actor network (``load_actor``).
    """
    logits = TensorDictModule(actor_net, in_keys=NET_IN_KEYS, out_keys=[LOGITS_KEY])
    return ProbabilisticActor(
        module=logits,
        in_keys={"logits": LOGITS_KEY, "mask": K.ACTION_MASK_KEY},
        out_keys=[K.ACTION_KEY],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        log_prob_key=LOG_PROB_KEY,
        default_interaction_type=InteractionType.RANDOM,
    )


def build_modules(model: ModelConfig, obs_dim: int, n_actions: int,
                  device: str | torch.device = "cpu",
                  airspace: AirspaceConfig | None = None) -> Modules:
    """Actor and critic with the same architecture and separate weights (docs/model.md §6).

    ``airspace``: the airspace the run flies in; ``edge_gat`` normalises its edge features with
    its constants (``None``: the default airspace)."""
    actor_net = build_net(obs_dim, n_actions, model, airspace).to(device)
    critic_net = build_net(obs_dim, 1, model, airspace).to(device)
    critic = ValueOperator(critic_net, in_keys=NET_IN_KEYS, out_keys=[VALUE_KEY])
    return Modules(actor_net, critic_net, wrap_policy(actor_net), critic)


def obs_and_action_dims(env) -> tuple[int, int]:
    """``(obs_dim, n_actions)`` of a graph env's specs (the networks' input and output widths)."""
    obs_dim = int(env.observation_spec[K.OBS_KEY].shape[-1])
    spec = env.full_action_spec[K.ACTION_KEY]
    n = getattr(spec, "n", None) or getattr(getattr(spec, "space", None), "n", None)
    return obs_dim, int(n or N_ACTIONS)


def warm_start(modules, path: str, device: torch.device) -> None:
    """Load the actor and critic of checkpoint ``path`` into ``modules`` (optimiser untouched).

    Evaluation-only exports (``export_policy``) carry both networks, so committed checkpoints
    warm-start too.  Observation widening is allowed: when this run observes more features than
    the source (``obs.n_intruders`` raised; the own features stay a prefix of the observation),
    the source's input weights fill the first columns and the new columns start at zero, so the
    warm-started network computes exactly the source's function until it learns to use them.

    Raises:
        FileNotFoundError / ValueError: missing or corrupt checkpoint, or weights that do not fit
            this run's model (e.g. another layer type); the message names it.
    """
    state = load_checkpoint(path, map_location=device)
    for name, net in (("actor", modules.actor_net), ("critic", modules.critic_net)):
        src = dict(state[name])
        own = net.state_dict()
        first = next(iter(own))          # the input layer's weight, [hidden, obs_dim]
        if first in src and src[first].ndim == 2 and own[first].ndim == 2:
            w_src, w_own = src[first], own[first]
            if w_src.shape[0] == w_own.shape[0] and w_src.shape[1] < w_own.shape[1]:
                widened = torch.zeros_like(w_own)
                widened[:, :w_src.shape[1]] = w_src
                src[first] = widened
        try:
            net.load_state_dict(src)
        except RuntimeError as err:
            raise ValueError(f"training.init_from={path}: its {name} does not fit this run's "
                             f"model/observation settings: {err}") from err


def frozen_copy(net: torch.nn.Module) -> torch.nn.Module:
    """A frozen copy of ``net`` (the anchor of ``training.anchor_kl_coef``)."""
    anchor = copy.deepcopy(net).eval()
    anchor.requires_grad_(False)
    return anchor


def build_loss(training: TrainingConfig, modules: Modules) -> LossModule:
    """A2C (or clipped PPO) loss on nested per-aircraft keys, with a masked GAE estimator.

    * ``loss_mask_key = ("aircraft", "mask")``: every loss term is a mean over present aircraft
      only (TorchRL's ``_reduce_loss``), so absent slots contribute nothing.
    * GAE ``valid = ("aircraft", "mask")``: absent slots get advantage and target 0 and cut the
      recursion; done / terminated stay separate, so truncation bootstraps from V(s').
    * TorchRL's own advantage normalisation would include absent slots; it is off and
      ``losses.normalize_advantage`` does it over present aircraft.
    """
    common = dict(entropy_coeff=training.entropy_coef, critic_coeff=training.critic_coef,
                  loss_critic_type=training.critic_loss, functional=False)
    if training.algorithm == "a2c":
        loss = A2CLoss(modules.policy, modules.critic, **common)
    else:
        loss = ClipPPOLoss(modules.policy, modules.critic, clip_epsilon=training.clip_epsilon,
                           normalize_advantage=False, **common)
    loss.set_keys(reward=K.REWARD_KEY, done=K.DONE_KEY, terminated=K.TERMINATED_KEY,
                  value=VALUE_KEY, advantage=ADVANTAGE_KEY, value_target=VALUE_TARGET_KEY,
                  action=K.ACTION_KEY, sample_log_prob=LOG_PROB_KEY)
    loss.loss_mask_key = K.MASK_KEY
    # value_pass="shared": losses.fill_values writes the values before GAE runs, so the
    # estimator gets no value network and only does the recursion.
    shared = training.value_pass == "shared"
    loss.make_value_estimator(ValueEstimators.GAE, gamma=training.gamma,
                              lmbda=training.gae_lambda,
                              deactivate_vmap=training.deactivate_vmap,
                              **({"value_network": None} if shared else {}))
    loss.value_estimator.set_keys(valid=K.MASK_KEY)
    return loss


def build_optimizer(training: TrainingConfig, modules: Modules) -> torch.optim.Adam:
    """Adam with one param group per network (docs/model.md §7: lr 3e-4 actor, 1e-3 critic)."""
    return torch.optim.Adam([
        {"params": list(modules.actor_net.parameters()), "lr": training.lr_actor,
         "name": "actor"},
        {"params": list(modules.critic_net.parameters()), "lr": training.lr_critic,
         "name": "critic"},
    ])


def build_collector(cfg: TrainConfig, env_maker, policy: ProbabilisticActor,
                    reuse_batch: bool = False):
    """A synchronous collector yielding ``[B, T]`` batches (``T = training.steps_per_batch``).

    ``sync`` runs in this process over the batched env (one ``env.step`` advances all B
    airspaces).  ``ray`` hands ``num_collectors`` env constructors to TorchRL's Ray collector
    (``Collector(backend="ray", sync=True)``); each worker then steps its own batched env.

    ``reuse_batch`` (``sync`` only): yield the collector's own rollout buffer, which the next
    batch overwrites, instead of a copy of it (TorchRL's ``return_same_td``) - for a caller
    that is done with each batch before it asks for the next, as the training loop is.  The
    copy is of every ``[B, T, M, M]`` adjacency, root and next (M = 128 slots on Poisson
    training traffic), so skipping it saves a large part of collection.
    """
    from torchrl.collectors import Collector

    training = cfg.training
    frames = training.n_airspaces * training.steps_per_batch
    kwargs = dict(frames_per_batch=frames, total_frames=-1, device=cfg.device,
                  storing_device=cfg.device, exploration_type=InteractionType.RANDOM,
                  auto_register_policy_transforms=False)
    if training.collector_backend == "sync":
        return Collector(env_maker(), policy, return_same_td=reuse_batch, **kwargs)
    # frames_per_batch is the total over workers; the Ray collector splits it evenly.
    kwargs["frames_per_batch"] = frames * training.num_collectors
    # RayCollector does not take the single collector's options itself: they go to the Collector
    # each Ray worker builds (collector_kwargs).
    kwargs["collector_kwargs"] = {
        "auto_register_policy_transforms": kwargs.pop("auto_register_policy_transforms")}
    # RayCollector reads total_frames=-1 literally (it stops before the first batch), not as
    # "endless" like Collector: the training loop decides when to stop.
    kwargs["total_frames"] = float("inf")
    collector = Collector([env_maker] * training.num_collectors, policy, backend="ray", sync=True,
                          **kwargs)
    # The workers start with a pickled copy of the policy; one explicit sync sets up the weight
    # transfer that the training loop's update_policy_weights_() calls then use.
    collector.update_policy_weights_()
    return collector
