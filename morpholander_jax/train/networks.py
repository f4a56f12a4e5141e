"""PPO networks for a team of followers that share one policy.

The policy is a 9 -> 3 MLP applied to each follower's own Delta s: brax sees obs['state']
[batch, F * 9] and a distribution over [batch, F * 3]; this factory folds the followers into the
batch, so the same weights act on every follower and the exported network serves any F.
The observation normaliser brax keeps per element is pooled over followers before use (one
mean and std per Delta s component), so that the shared policy also shares its input scaling.
The critic sees obs['privileged_state'] with brax's standard value MLP.

Mirrored policy (`mirror`, e.g. "x"): the task looks the same in a mirror that flips a
horizontal world axis (the drones, their controller and the leader are symmetric, the terrain
and the relocation are drawn symmetrically), but every training approach comes from +x, so a
plain MLP learns a set-point that need not be zero right above the pad. With `mirror` the
policy is the average over the mirror group G (each sign combination of the listed axes):
loc(s) = mean_g g loc_mlp(g s) and scale(s) = mean_g scale_mlp(g s), so loc(g s) = g loc(s)
exactly and a follower straight above its target gets no push along a mirrored axis. A mirror
of y as well would force the two crossing followers onto mirror-image paths that meet, since
each sees only its own Delta s; "x" keeps them free to pass. `branches_as_one_mlp` writes the
averaged network as one MLP |G| times as wide (block-diagonal), so exported policies keep the
plain MLP format.

Anchored policy (`anchor`): the horizontal set-point is the MLP's minus the MLP's at the same
input with its horizontal parts (of position, velocity and acceleration) zeroed:
loc_xy(s) = loc_mlp_xy(s) - loc_mlp_xy(P s). A follower horizontally on its target and at rest
horizontally gets no horizontal push, at any height; elsewhere the policy is any MLP. A plain MLP
trained from the paper's layout pushes 0.08-0.25 m/s toward +x right above its pad, which drifts
`relocated` followers 3-9 cm as they descend (docs/training.md).

Turned policy (`turns`, 2 or 4): the average over the turns about the vertical by multiples of
360 / turns degrees, loc(s) = mean_R R^-1 loc_mlp(R s), so loc(R s) = R loc(s): a gain learned
along x is the gain along y, and with 2 or 4 a follower horizontally on its target and still gets
no horizontal push (a turn by 180 degrees leaves that input as it is and flips the push). Every
training approach of the paper's layout comes from +x, so a plain MLP lines up along y about half
as fast as along x, and `relocated`, whose glide takes any direction, trails by that (docs/training.md).
Turns do not compose with a mirror (a 180 degree turn after the x mirror is the y mirror).

Zoomed policy (`zoom` z > 1): the mean of the MLP at Delta s and at Delta s with its horizontal
position times z, loc(s) = (loc_mlp(s) + loc_mlp(Z s)) / 2. The plain MLP's set-point is close to
linear in the last 10 cm (a gain of 1.5-2.5 m/s per m: the observation normaliser scales Delta x
by the whole approach's spread), so a `relocated` follower trails the gliding pad by its speed
over that gain; zoomed, the same weights set (1 + z) / 2 times that gain near the target, while
far from it the zoomed half saturates toward the target.

Mirror, turns, anchor and zoom compose as branches: the policy is (loc, scale) = sum_b W_b mlp(A_b s)
(`policy_branches`), written as one MLP B times as wide.
"""
from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from brax.training import distribution, networks, types
from brax.training.agents.ppo.networks import PPONetworks
from flax import linen

from morpholander_jax.train.config import MIRROR_AXES

OBS_PER_FOLLOWER = 9
ACT_PER_FOLLOWER = 3


def mirror_signs(mirror: str) -> np.ndarray:
    """[G, 3] the action signs (x, y, z) of each element of the mirror group of `mirror` (a string
    of MIRROR_AXES letters, "" for none), the identity first; an observation's signs are these
    tiled over its position, velocity and acceleration: `np.tile(signs, 3)`."""
    signs = [np.ones(ACT_PER_FOLLOWER)]
    for axis in mirror:
        flipped = [g.copy() for g in signs]
        for g in flipped:
            g[MIRROR_AXES.index(axis)] = -1.0
        signs += flipped
    return np.stack(signs)


def turn_matrices(turns: int) -> np.ndarray:
    """[turns, 3, 3] the turns about the vertical by k * 360 / turns degrees, k = 0 .. turns - 1
    (turns 1, 2 or 4: entries 0 and +-1), the identity first."""
    out = []
    for k in range(turns):
        c, s = round(np.cos(2 * np.pi * k / turns)), round(np.sin(2 * np.pi * k / turns))
        out.append(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))
    return np.stack(out)


def symmetry_group(mirror: str = "", turns: int = 1) -> np.ndarray:
    """[G, 3, 3] the maps of the policy's symmetry group: each turn of `turn_matrices` after each
    mirror of `mirror_signs`, the identity first."""
    return np.stack([r @ np.diag(g) for r in turn_matrices(turns) for g in mirror_signs(mirror)])


VERTICAL_ONLY = np.diag([0.0, 0.0, 1.0] * 3)  # [9, 9] zeroes an observation's horizontal parts


def zoom_map(zoom: float) -> np.ndarray:
    """[9, 9] scales an observation's horizontal position by `zoom` (velocity, acceleration kept)."""
    return np.diag([zoom, zoom] + [1.0] * 7)


def policy_branches(mirror: str = "", anchor: bool = False, turns: int = 1,
                    symmetry_weight: float = 1.0, zoom: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The policy as a sum of branches, (loc, scale) = sum_b W_b mlp(A_b s): (A [B, 9, 9], W [B, 6, 6]).
    Symmetry (`symmetry_group`): one branch per group element g, A = g on position, velocity and
    acceleration alike, W = (g^-1 on the locations, |g^-1| on the scales) / |G|, so that
    loc(g s) = g loc(s) and each scale follows its axis. symmetry_weight w < 1 keeps 1 - w of the
    plain MLP beside w of that average (the identity's branch weighs 1 - w + w / |G|): a prior
    toward the symmetry, not a constraint. Anchor: each branch also subtracts its horizontal
    locations at the input with its horizontal parts zeroed. Zoom z != 1: each symmetry branch
    splits in two of half its weight, at A and at A Z (`zoom_map`); the anchor's branch, on an input
    without horizontal parts that Z leaves as it is, keeps the whole weight. The plain MLP is the
    one branch (I, I)."""
    A, W = [], []
    group = symmetry_group(mirror, turns)
    for i, g in enumerate(group):
        back = g.T  # g^-1: every element is orthogonal
        share = symmetry_weight / len(group) + (1.0 - symmetry_weight) * (i == 0)
        a = np.kron(np.eye(3), g)
        w = np.block([[back, np.zeros((3, 3))], [np.zeros((3, 3)), np.abs(back)]]) * share
        if zoom == 1.0:
            A.append(a)
            W.append(w)
        else:
            A += [a, a @ zoom_map(zoom)]
            W += [w / 2, w / 2]
        if anchor:
            A.append(a @ VERTICAL_ONLY)
            W.append(-np.diag([1.0, 1.0, 0.0, 0.0, 0.0, 0.0]) @ w)
    return np.stack(A), np.stack(W)


def branches_as_one_mlp(layers: list, mean: np.ndarray, std: np.ndarray, mirror: str = "",
                        anchor: bool = False, turns: int = 1, symmetry_weight: float = 1.0,
                        zoom: float = 1.0) -> list:
    """The policy of `layers` [(kernel [in, out], bias [out])] (the last gives 3 locs, then 3
    scales) under the normaliser (mean, std) [9] with the branches of `policy_branches`, as one
    plain MLP on the same normalised input n = (s - mean) / std: branch b reads A_b s normalised,
    (A_b s - mean) / std = M_b n + (A_b mean - mean) / std with M_b = diag(1 / std) A_b diag(std),
    so its first layer is M_b^T times the kernel, with that shift in its bias; the hidden layers
    are block-diagonal; the last sums the branches' outputs mapped by W_b. Same activations; B
    times the hidden widths."""
    A, W = policy_branches(mirror, anchor, turns, symmetry_weight, zoom)
    n_b = len(A)
    layers = [(np.asarray(w, np.float64), np.asarray(b, np.float64)) for w, b in layers]
    if n_b == 1:
        return layers
    (w0, b0), last = layers[0], layers[-1]
    M = A * std[None, None, :] / std[None, :, None]
    branch_w = [m.T @ w0 for m in M]  # branch b's first layer on n
    branch_b = [b0 + ((a @ mean - mean) / std) @ w0 for a in A]
    if len(layers) == 1:  # one linear layer: the mapped sum of the branches is one kernel
        return [(sum(k @ o.T for k, o in zip(branch_w, W)), sum(c @ o.T for c, o in zip(branch_b, W)))]
    out = [(np.concatenate(branch_w, axis=1), np.concatenate(branch_b))]
    for w, b in layers[1:-1]:
        block = np.zeros((n_b * w.shape[0], n_b * w.shape[1]))
        for i in range(n_b):
            block[i * w.shape[0]:(i + 1) * w.shape[0], i * w.shape[1]:(i + 1) * w.shape[1]] = w
        out.append((block, np.tile(b, n_b)))
    w, b = last
    out.append((np.concatenate([w @ o.T for o in W], axis=0), np.sum([b @ o.T for o in W], axis=0)))
    return out


def pool_stats(mean, std, n_followers: int):
    """Per-element statistics [F * 9] -> one mean and std [9] pooled over followers:
    mean_k = mean_f m_fk, var_k = mean_f (s_fk^2 + (m_fk - mean_k)^2). numpy or jnp arrays."""
    mean = mean.reshape(n_followers, OBS_PER_FOLLOWER)
    std = std.reshape(n_followers, OBS_PER_FOLLOWER)
    m = mean.mean(axis=0)
    return m, ((std ** 2 + (mean - m) ** 2).mean(axis=0)) ** 0.5


def pooled_normalizer(params, n_followers: int):
    """brax running statistics for obs['state'] [F * 9] -> the same with the followers pooled
    (`pool_stats`), tiled back to [F * 9]."""
    sel = networks.normalizer_select(params, "state")
    m, s = pool_stats(sel.mean, sel.std, n_followers)
    return sel.replace(mean=jnp.tile(m, n_followers), std=jnp.tile(s, n_followers))


def make_team_networks(n_followers: int, policy_hidden: Sequence[int] = (64, 64),
                       value_hidden: Sequence[int] = (256, 256), activation=linen.swish, noise_scale: float = 1.0,
                       init_scale: float = 1.0, mirror: str = "", anchor: bool = False, turns: int = 1,
                       symmetry_weight: float = 1.0, zoom: float = 1.0):
    """A brax `network_factory` for the shared follower policy and a privileged critic.
    noise_scale multiplies the policy's action std (brax's `var_scale`; its initial std before
    the tanh is about 0.69 x noise_scale). init_scale multiplies the policy's output layer at
    initialisation: near 0, the untrained policy's mean set-point is near 0 (hover where it is)
    and its std the same for every input. mirror: the axes of the mirrored policy, anchor: the
    anchored policy, turns: the turned policy, symmetry_weight: the share of the mirrored / turned
    average, zoom: the zoomed policy (module docstring); "", False, 1, 1 and 1: a plain MLP."""
    in_maps, out_maps = (jnp.asarray(v, jnp.float32)  # [B, 9, 9], [B, 6, 6]
                         for v in policy_branches(mirror, anchor, turns, symmetry_weight, zoom))
    # maps without off-diagonal entries (no turns) act as elementwise factors: the same program, to
    # the last bit, as a policy built from factors, so that a run reproduces its earlier results
    diagonal = turns == 1

    def factory(observation_size, action_size: int,
                preprocess_observations_fn: types.PreprocessObservationFn = types.identity_observation_preprocessor
                ) -> PPONetworks:
        F = n_followers
        if action_size != F * ACT_PER_FOLLOWER or observation_size["state"][-1] != F * OBS_PER_FOLLOWER:
            raise ValueError(f"team networks for {F} followers need obs 'state' {F * OBS_PER_FOLLOWER} and "
                             f"{F * ACT_PER_FOLLOWER} actions, got {observation_size['state']} and {action_size}")
        dist = distribution.NormalTanhDistribution(event_size=action_size, var_scale=noise_scale)
        mlp = networks.MLP(layer_sizes=list(policy_hidden) + [2 * ACT_PER_FOLLOWER], activation=activation,
                           kernel_init=jax.nn.initializers.lecun_uniform())

        def follower_outputs(processor_params, policy_params, obs):
            """[..., F, 6] loc 3, scale 3 per follower."""
            norm = pooled_normalizer(processor_params, F)
            state = obs["state"]
            if len(in_maps) == 1:
                x = preprocess_observations_fn(state, norm)
                return mlp.apply(policy_params, x.reshape(x.shape[:-1] + (F, OBS_PER_FOLLOWER)))
            if diagonal:  # mirrors, the anchor and the zoom: factors, elementwise
                factors = jnp.tile(jnp.diagonal(in_maps, axis1=1, axis2=2), (1, F))  # [B, F * 9]
                x = jax.vmap(lambda g: preprocess_observations_fn(state * g, norm))(factors)  # [B, ..., F * 9]
            else:
                per = state.reshape(state.shape[:-1] + (F, OBS_PER_FOLLOWER))
                mapped = jnp.einsum("bij,...j->b...i", in_maps, per)  # [B, ..., F, 9]
                x = jax.vmap(lambda m: preprocess_observations_fn(m.reshape(state.shape), norm))(mapped)  # [B, ..., F * 9]
            out = mlp.apply(policy_params, x.reshape(x.shape[:-1] + (F, OBS_PER_FOLLOWER)))  # [B, ..., F, 6]
            if diagonal:
                w = jnp.diagonal(out_maps, axis1=1, axis2=2)
                return jnp.sum(w.reshape((len(w),) + (1,) * (out.ndim - 2) + (2 * ACT_PER_FOLLOWER,)) * out, axis=0)
            return jnp.einsum("bij,b...j->...i", out_maps, out)

        def apply(processor_params, policy_params, obs):
            out = follower_outputs(processor_params, policy_params, obs)
            loc = out[..., :ACT_PER_FOLLOWER].reshape(out.shape[:-2] + (-1,))
            scale = out[..., ACT_PER_FOLLOWER:].reshape(out.shape[:-2] + (-1,))
            return jnp.concatenate([loc, scale], axis=-1)  # brax's layout: all locs, then all scales

        def init(key):
            params = mlp.init(key, jnp.zeros((1, OBS_PER_FOLLOWER)))
            last = f"hidden_{len(policy_hidden)}"
            out = params["params"][last]
            return {**params, "params": {**params["params"], last: {**out, "kernel": init_scale * out["kernel"]}}}

        policy = networks.FeedForwardNetwork(init=init, apply=apply)
        value = networks.make_value_network(observation_size, preprocess_observations_fn=preprocess_observations_fn,
                                            hidden_layer_sizes=value_hidden, activation=activation,
                                            obs_key="privileged_state")
        return PPONetworks(policy_network=policy, value_network=value, parametric_action_distribution=dist)

    return factory
