# JAX-CPU reference throughput of HIQL's update, for side-by-side ratios against
# `tempdata bench train --agents hiql` (phase "policy"). Not part of tempdata: a yardstick only,
# run in a venv with jax, flax and optax.
#
# Workload (HIQL `src/agents/hiql.py` with `use_waypoints 1`, `use_rep 1`, `rep_type concat`, as
# tempdata implements it): obs 29, act 8, rep 10. The goal representation psi(target, base) is a
# LayerNorm MLP (Dense, GELU tanh, LayerNorm) on [target; base] -> 10, scaled to length sqrt(10).
# The value is an ensemble of 2 LayerNorm MLPs on [s; psi(g, s)] -> 1, trained by the expectile
# 0.7 double-V loss toward -1 + 0.99 * min target V(s', psi(g, s')), the targets and the
# advantage reading psi held constant; psi learns through the online value only. The low actor
# (ReLU MLP, mean layer, log-std) acts on [s; psi(g_low, s)] by AWR with V(s', g_low) - V(s, g_low);
# the high actor on [s; g_high] regresses psi(s_target, s) by AWR with V(s_target, g) - V(s, g);
# both advantages from the current value held constant, beta 1, weights clipped at 100. One Adam
# (3e-4) over everything, Polyak 0.005 on the value MLPs.
#
# Usage: python hiql_bench.py H L B [updates]   -> prints "hiql H L B updates_per_s"
import sys, time
import jax, jax.numpy as jnp, flax.linen as nn, optax, numpy as np
from nets import LnMlp, Gaussian, gaussian_log_prob

H, L, B = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
N = int(sys.argv[4]) if len(sys.argv) > 4 else 50
OBS, ACT, REP = 29, 8, 10


rep_net = LnMlp(H, L, REP)
values = nn.vmap(LnMlp, variable_axes={"params": 0}, split_rngs={"params": True},
                 in_axes=None, out_axes=0, axis_size=2)(H, L, 1)
low, high = Gaussian(H, L, ACT), Gaussian(H, L, REP)
ks = jax.random.split(jax.random.PRNGKey(0), 4)
params = {
    "rep": rep_net.init(ks[0], jnp.zeros((1, 2 * OBS))),
    "value": values.init(ks[1], jnp.zeros((1, OBS + REP))),
    "low": low.init(ks[2], jnp.zeros((1, OBS + REP))),
    "high": high.init(ks[3], jnp.zeros((1, 2 * OBS))),
}
target = params["value"]
opt = optax.adam(3e-4)
state = opt.init(params)


def psi(p, t, b):
    y = rep_net.apply(p, jnp.concatenate([t, b], -1))
    return y / jnp.maximum(jnp.linalg.norm(y, axis=-1, keepdims=True), 1e-12) * jnp.sqrt(REP)


def v(p, s, z):
    return values.apply(p, jnp.concatenate([s, z], -1))[..., 0]


def loss(p, tp, s, s2, a, g, gh, gl, st):
    b = s.shape[0]
    fixed = psi(jax.lax.stop_gradient(p["rep"]),
                jnp.concatenate([g, g, gl, gl, gh, gh, st], 0),
                jnp.concatenate([s2, s, s2, s, st, s, s], 0))
    blk = lambda i, n=1: fixed[i * b:(i + n) * b]
    online = v(p["value"], s, psi(p["rep"], g, s))
    tv = v(tp, jnp.concatenate([s2, s], 0), blk(0, 2))
    q = -1.0 + 0.99 * tv[:, :b].min(0)
    adv = q - tv[:, b:].mean(0)
    qi = -1.0 + 0.99 * tv[:, :b]
    w = jnp.where(adv >= 0, 0.7, 0.3)
    value_loss = (w * (qi - online) ** 2).mean(-1).sum()
    cv = v(jax.lax.stop_gradient(p["value"]), jnp.concatenate([s2, s, st, s], 0), blk(2, 4)).mean(0)
    adv_low, adv_high = cv[:b] - cv[b:2 * b], cv[2 * b:3 * b] - cv[3 * b:]
    low_lp = gaussian_log_prob(low, p["low"], jnp.concatenate([s, blk(3)], -1), a)
    high_lp = gaussian_log_prob(high, p["high"], jnp.concatenate([s, gh], -1), blk(6))
    low_loss = -(jnp.minimum(jnp.exp(adv_low), 100.0) * low_lp).mean()
    high_loss = -(jnp.minimum(jnp.exp(adv_high), 100.0) * high_lp).mean()
    return value_loss + low_loss + high_loss


@jax.jit
def step(p, tp, st_, *batch):
    l, gr = jax.value_and_grad(loss)(p, tp, *batch)
    up, st_ = opt.update(gr, st_, p)
    p = optax.apply_updates(p, up)
    tp = jax.tree_util.tree_map(lambda x, y: 0.005 * x + 0.995 * y, p["value"], tp)
    return p, tp, st_, l


rng = np.random.default_rng(0)
s, s2, g, gh, gl, st = (jnp.asarray(rng.standard_normal((B, OBS)), jnp.float32) for _ in range(6))
a = jnp.asarray(rng.uniform(-1, 1, (B, ACT)), jnp.float32)
batch = (s, s2, a, g, gh, gl, st)
for _ in range(3):
    params, target, state, l = step(params, target, state, *batch)
l.block_until_ready()
t = time.perf_counter()
for _ in range(N):
    params, target, state, l = step(params, target, state, *batch)
l.block_until_ready()
print("hiql", H, L, B, round(N / (time.perf_counter() - t), 2))
