"""The thesis's question for a deep agent: does an intrinsic reward lead PPO to the far goal?

On the two-goals world (Fig 3.4) a near target T1 pays +10 after 4 steps and a far one T0 pays
+100 after 19. A PureJaxRL-style PPO (an actor-critic MLP on the one-hot state, clipped
surrogate, GAE) trains on ``jaxim.gymnax.make("two-goals")`` wrapped by
:class:`jaxim.rewards.IntrinsicWrapper`, with no intrinsic reward and with each of the thesis's
IM, CM, CPM (c = -100, theta = 10) and the count bonus. Every (method, seed) pair is one agent of
**one** ``jit(vmap(train))`` call: the method is a traced index that picks the rule with
``lax.switch``, each parallel environment keeps its own reward state in the wrapper's state
(the networks are initialised before it, one agent after another: see ``init`` in
:func:`make_train`).

Reported per method, over seeds: the final return (the mean external return of the episodes
finished in the last 20% of training, the window of docs/design.md §3.10) and the fraction of seeds whose
greedy policy reaches T0 from S, with 95% intervals (Student-t, Wilson) and n.

Run: ``pip install 'jaxim[ppo]'`` then ``python examples/ppo_intrinsic.py`` (defaults: 8 seeds,
2^17 steps per agent; a few minutes on 2 CPU cores). ``--seeds``, ``--steps`` and ``--out``
(where the figure goes) change it.
"""

from __future__ import annotations

import argparse
import sys
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

try:
    import flax.linen as nn
    import optax
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise SystemExit("examples/ppo_intrinsic.py needs flax and optax: "
                     "pip install 'jaxim[ppo]'") from err

import jaxim.gymnax
from jaxim import rewards, stats, thesis

METHODS = ("none", "im", "cm", "cpm", "count")


class Config(NamedTuple):
    total_steps: int = 2 ** 17      # environment steps per agent
    num_envs: int = 8
    num_steps: int = 64             # rollout length per update
    epochs: int = 4
    minibatches: int = 4
    lr: float = 2.5e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    reward_scale: float = 0.01      # r = (r_e + r_i) * scale for the update (returns reported raw)
    horizon: int = 100              # steps before a time-out

    @property
    def num_updates(self) -> int:
        return self.total_steps // (self.num_envs * self.num_steps)


class ActorCritic(nn.Module):
    num_actions: int

    @nn.compact
    def __call__(self, x):
        init = nn.initializers.orthogonal

        def mlp(x, out, scale):
            for _ in range(2):
                x = nn.tanh(nn.Dense(64, kernel_init=init(np.sqrt(2)))(x))
            return nn.Dense(out, kernel_init=init(scale))(x)

        return mlp(x, self.num_actions, 0.01), mlp(x, 1, 1.0)[..., 0]


def mixed_reward(index):
    """The rule ``METHODS[index]`` for a traced ``index`` (all branches share one state)."""
    rules = [rewards.get(m) for m in METHODS]
    return lambda rs, tr: jax.lax.switch(index, rules, rs, tr)


def make_train(cfg: Config):
    base, params = jaxim.gymnax.make("two-goals", observation="onehot",
                                     max_steps_in_episode=cfg.horizon)
    world = base.world
    rs0 = rewards.init(world.optimal_steps, c=thesis.C, theta=thesis.THETA,
                       num_states=world.num_states)
    net = ActorCritic(base.num_actions)
    batch = cfg.num_envs * cfg.num_steps
    mb = batch // cfg.minibatches

    def init(keys):
        """Every agent's initial network, one agent after another: the orthogonal
        initialiser's QR must not run batched inside a jitted program. jaxlib's CPU LAPACK
        kernel splits a batched QR into chunks on XLA's intra-op thread pool and blocks its pool
        thread until they finish; the actor's and the critic's QRs run at once, so on a 2-core
        machine both pool threads block and the chunks never run (the run hangs, every thread
        in futex_wait). One matrix per call runs inline, with the same numbers."""
        def one(key):
            k_net = jax.random.split(key, 3)[0]  # the key train's split gives the network
            return net.init(k_net, jnp.zeros(world.num_states))

        return jax.jit(lambda ks: jax.lax.map(one, ks))(keys)

    def train(key, method, net_params):
        env = rewards.IntrinsicWrapper(base, mixed_reward(method), rewards.read_jaxim(base), rs0)
        _, k_env, key = jax.random.split(key, 3)
        sched = optax.linear_schedule(cfg.lr, 0.0, cfg.num_updates * cfg.epochs * cfg.minibatches)
        tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm),
                         optax.adam(sched, eps=1e-5))
        opt = tx.init(net_params)
        obs, state = jax.vmap(env.reset, (0, None))(jax.random.split(k_env, cfg.num_envs), params)
        ep_ret = jnp.zeros(cfg.num_envs)

        def env_step(carry, key):
            net_params, obs, state, ep_ret = carry
            k_a, k_s = jax.random.split(key)
            logits, value = net.apply(net_params, obs)
            action = jax.random.categorical(k_a, logits)
            logp = jax.nn.log_softmax(logits)[jnp.arange(cfg.num_envs), action]
            obs2, state, r, term, trunc, info = jax.vmap(env.step, (0, 0, 0, None))(
                jax.random.split(k_s, cfg.num_envs), state, action, params)
            done = term | trunc
            ep_ret = ep_ret + info["r_e"]
            out = dict(obs=obs, action=action, logp=logp, value=value,
                       reward=r * cfg.reward_scale, done=done, term=term,
                       ended=jnp.where(done, ep_ret, jnp.nan),
                       t0=done & (info["terminal"] == 0))
            return (net_params, obs2, state, jnp.where(done, 0.0, ep_ret)), out

        def gae(traj, last_value):
            def back(carry, t):
                adv, next_value = carry
                # a terminal does not bootstrap; a time-out bootstraps from the value of where
                # it ended, approximated here by the next state's value (a new episode's S)
                nonterminal = 1.0 - t["term"]
                delta = t["reward"] + cfg.gamma * next_value * nonterminal - t["value"]
                adv = delta + cfg.gamma * cfg.gae_lambda * nonterminal * adv * (1.0 - t["done"])
                return (adv, t["value"]), adv

            _, adv = jax.lax.scan(back, (jnp.zeros_like(last_value), last_value), traj,
                                  reverse=True)
            return adv, adv + traj["value"]

        def loss_fn(p, b):
            logits, value = net.apply(p, b["obs"])
            logp_all = jax.nn.log_softmax(logits)
            logp = jnp.take_along_axis(logp_all, b["action"][:, None], 1)[:, 0]
            ratio = jnp.exp(logp - b["logp"])
            adv = (b["adv"] - b["adv"].mean()) / (b["adv"].std() + 1e-8)
            actor = -jnp.minimum(ratio * adv,
                                 jnp.clip(ratio, 1 - cfg.clip, 1 + cfg.clip) * adv).mean()
            v_clip = b["value"] + jnp.clip(value - b["value"], -cfg.clip, cfg.clip)
            critic = 0.5 * jnp.maximum((value - b["target"]) ** 2,
                                       (v_clip - b["target"]) ** 2).mean()
            entropy = -(jnp.exp(logp_all) * logp_all).sum(-1).mean()
            return actor + cfg.vf_coef * critic - cfg.ent_coef * entropy

        def update(carry, key):
            net_params, opt, obs, state, ep_ret = carry
            k_roll, k_epochs = jax.random.split(key)
            (net_params, obs, state, ep_ret), traj = jax.lax.scan(
                env_step, (net_params, obs, state, ep_ret),
                jax.random.split(k_roll, cfg.num_steps))
            adv, target = gae(traj, net.apply(net_params, obs)[1])
            flat = {k: traj[k].reshape((batch,) + traj[k].shape[2:])
                    for k in ("obs", "action", "logp", "value")}
            flat["adv"], flat["target"] = adv.reshape(batch), target.reshape(batch)

            def epoch(carry, key):
                def minibatch(carry, idx):
                    p, o = carry
                    g = jax.grad(loss_fn)(p, jax.tree.map(lambda x: x[idx], flat))
                    upd, o = tx.update(g, o, p)
                    return (optax.apply_updates(p, upd), o), None

                perm = jax.random.permutation(key, batch).reshape(cfg.minibatches, mb)
                return jax.lax.scan(minibatch, carry, perm)[0], None

            (net_params, opt), _ = jax.lax.scan(epoch, (net_params, opt),
                                                jax.random.split(k_epochs, cfg.epochs))
            ended = traj["ended"]
            metrics = dict(ret_sum=jnp.nansum(ended), episodes=jnp.sum(traj["done"]),
                           t0=jnp.sum(traj["t0"]))
            return (net_params, opt, obs, state, ep_ret), metrics

        carry = (net_params, opt, obs, state, ep_ret)
        (net_params, *_), metrics = jax.lax.scan(update, carry,
                                                 jax.random.split(key, cfg.num_updates))
        return metrics, greedy_reaches_t0(net_params)

    def greedy_reaches_t0(net_params):
        """Whether the greedy policy's first episode from S ends at T0 (within the horizon)."""
        obs, state = base.reset(jax.random.key(0), params)

        def step(carry, key):
            obs, state, done, hit = carry
            action = jnp.argmax(net.apply(net_params, obs)[0])
            obs, state, _, term, trunc, info = base.step(key, state, action, params)
            hit = hit | (~done & term & (info["terminal"] == 0))
            return (obs, state, done | term | trunc, hit), None

        init = (obs, state, jnp.zeros((), bool), jnp.zeros((), bool))
        (_, _, _, hit), _ = jax.lax.scan(step, init,
                                         jax.random.split(jax.random.key(1), cfg.horizon))
        return hit

    return init, train


def run(num_seeds: int = 8, cfg: Config = Config(), seed: int = 0):
    """Every method x seed in one compiled call (after the networks' initialisation, see
    ``init`` in :func:`make_train`): ``(metrics, reached)`` as NumPy arrays ``[methods, seeds,
    updates]`` and ``[methods, seeds]``."""
    init, train = make_train(cfg)
    methods = jnp.repeat(jnp.arange(len(METHODS)), num_seeds)
    keys = jax.random.split(jax.random.key(seed), len(METHODS) * num_seeds)
    metrics, reached = jax.jit(jax.vmap(train))(keys, methods, init(keys))
    shape = (len(METHODS), num_seeds)
    metrics = {k: np.asarray(v).reshape(shape + v.shape[1:]) for k, v in metrics.items()}
    return metrics, np.asarray(reached).reshape(shape)


def summarise(metrics, reached):
    """Per method: final return (last 20% of updates, per seed, then a Student-t interval over
    seeds) and the fraction of seeds whose greedy policy reaches T0 (Wilson interval)."""
    n_up = metrics["episodes"].shape[-1]
    last = slice(n_up - max(1, round(thesis.FINAL_FRACTION * n_up)), n_up)
    rows = []
    for i, m in enumerate(METHODS):
        per_seed = (metrics["ret_sum"][i, :, last].sum(-1)
                    / np.maximum(metrics["episodes"][i, :, last].sum(-1), 1))
        rows.append((m, stats.mean_interval(per_seed), stats.fraction_interval(reached[i])))
    return rows


def curves(metrics):
    """Mean external return per episode of each update, ``[methods, seeds, updates]``."""
    return metrics["ret_sum"] / np.maximum(metrics["episodes"], 1)


def figure(metrics, rows, cfg: Config):
    """Return and T0 fraction per update, mean over seeds with a Student-t 95% band per
    method; a curve that a later one covers (jaxim.plots.covered) has that one dashed over it,
    and the legend names both."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxim.plots import covered, method_colour, method_label
    c = curves(metrics)
    t0 = metrics["t0"] / np.maximum(metrics["episodes"], 1)
    x = (np.arange(c.shape[-1]) + 1) * cfg.num_envs * cfg.num_steps
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.4))
    names = [m for m, _, _ in rows]
    bands = {m: (stats.mean_ci(c[i]), stats.mean_ci(t0[i])) for i, m in enumerate(names)}
    # at each panel's scale, which the bands set (the T0 panel spans 0 to 1)
    spans = (max(float(np.max(m + np.nan_to_num(h))) for (m, h), _ in bands.values())
             - min(float(np.min(m - np.nan_to_num(h))) for (m, h), _ in bands.values()), 1.0)
    under = [covered({m: bands[m][k][0] for m in names}, span=spans[k]) for k in range(2)]
    over = [[m for m in names if m in set(u.values())] for u in under]
    dashes = ((0, (5, 3)), (0, (2, 2)), (0, (8, 3, 2, 3)), (3, (3, 5)))  # one each, all show
    for i, (m, ret, reach) in enumerate(rows):
        colour = method_colour(m if m != "none" else "ppo")
        notes = [f"{panel} under {method_label(under[k][m])}"
                 for k, panel in enumerate(("return", "T0")) if m in under[k]]
        label = (f"{method_label(m)}: final {ret.value:.1f}, greedy reaches T0 in "
                 f"{round(reach.value * reach.n)}/{reach.n} seeds"
                 + (f" ({'; '.join(notes)}, dashed)" if notes else ""))
        for k, ax in enumerate((a, b)):
            (mean, half), lim = bands[m][k], (None if k == 0 else (0.0, 1.0))
            half = np.nan_to_num(half)
            lo, hi = mean - half, mean + half
            if lim is not None:
                lo, hi = np.clip(lo, *lim), np.clip(hi, *lim)
            ax.plot(x, mean, label=label, color=colour, lw=1.4, zorder=2 + i,
                    ls=dashes[over[k].index(m) % len(dashes)] if m in over[k] else "-")
            ax.fill_between(x, lo, hi, color=colour, alpha=0.15, lw=0)
    n = c.shape[1]
    a.set(xlabel="environment steps per agent", ylabel="external return per episode",
          title=f"return (mean of {n} seeds, 95% t-interval)")
    b.set(xlabel="environment steps per agent", ylabel="fraction of episodes ending at T0",
          title=f"T0 (+100, 19 steps) reached (mean of {n} seeds, 95% t-interval)",
          ylim=(-0.02, 1.02))
    fig.legend(*a.get_legend_handles_labels(), loc="lower center", ncol=2, frameon=False,
               fontsize=8, bbox_to_anchor=(0.5, -0.02))
    fig.suptitle("PPO on two goals (T1: +10 after 4 steps), with each intrinsic reward")
    fig.tight_layout(rect=(0, 0.17, 1, 1))
    return fig


def plot(metrics, rows, cfg: Config, path: str):
    """:func:`figure`, saved at ``path``."""
    from jaxim.plots import save_figure

    save_figure(figure(metrics, rows, cfg), path)


def table(rows) -> str:
    lines = ["| method | final return (95% CI) | seeds whose greedy policy reaches T0 (95% CI) | n |",
             "|---|---|---|---|"]
    for m, ret, t0 in rows:
        lines.append(f"| {m} | {ret.value:.1f} [{ret.low:.1f}, {ret.high:.1f}] | "
                     f"{t0.value:.2f} [{t0.low:.2f}, {t0.high:.2f}] | {ret.n} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    ap.add_argument("--seeds", type=int, default=8, help="seeds per method (default 8)")
    ap.add_argument("--steps", type=int, default=Config().total_steps,
                    help="environment steps per agent (default 2^17)")
    ap.add_argument("--out", default="ppo_intrinsic.png", help="the figure's path")
    a = ap.parse_args(argv)
    if a.seeds < 2:
        ap.error(f"--seeds must be at least 2 (an interval needs two), got {a.seeds}")
    cfg = Config(total_steps=a.steps)
    if cfg.num_updates < 1:
        ap.error(f"--steps must be at least {cfg.num_envs * cfg.num_steps}, got {a.steps}")
    metrics, reached = run(a.seeds, cfg)
    rows = summarise(metrics, reached)
    plot(metrics, rows, cfg, a.out)
    print(table(rows))
    print(f"figure: {a.out}")
    return rows


if __name__ == "__main__":
    sys.exit(main() and 0)
