# JAX-CPU reference throughput of TempDATA's skill-policy update (its third phase), for
# side-by-side ratios against `tempdata bench train --agents tempdata --phases policy`. Not part
# of tempdata: a yardstick only, run in a venv with jax, flax and optax.
#
# Workload, as tempdata's policy phase on state observations (obs 29, act 8, skill_dim 32):
# the intrinsic reward (phi(s') - phi(s)) . z from phi member 0 held constant (29 -> h x L -> 32,
# GELU + LayerNorm); the skill value V(s, z), two critics Q_i(s, z, a) and their target copies
# (LayerNorm MLPs -> 1); the value by expectile 0.9 on min_i Qbar_i(s, z, a) - V(s, z); the
# critics toward r + 0.99 * V(s', z) held constant; the actor, a ReLU MLP (output activated)
# with a mean layer and a state-independent log-std on [s; z], by AWR with beta 3 on the
# value's advantage, weights clipped at 100. One Adam (3e-4) over value, critics and actor;
# Polyak 0.005 on the critics.
#
# Usage: python skill_policy_bench.py H L B [updates]   -> prints "policy H L B updates_per_s"
import sys, time
import jax, jax.numpy as jnp, flax.linen as nn, optax, numpy as np
from nets import LnMlp, Gaussian

H, L, B = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
N = int(sys.argv[4]) if len(sys.argv) > 4 else 50
OBS, ACT, Z = 29, 8, 32


phi, value, actor = LnMlp(H, L, Z), LnMlp(H, L, 1), Gaussian(H, L, ACT)
critics = nn.vmap(LnMlp, variable_axes={"params": 0}, split_rngs={"params": True},
                  in_axes=None, out_axes=0, axis_size=2)(H, L, 1)
keys = jax.random.split(jax.random.PRNGKey(0), 4)
phi_params = phi.init(keys[0], jnp.zeros((1, OBS)))
params = {
    "value": value.init(keys[1], jnp.zeros((1, OBS + Z))),
    "critics": critics.init(keys[2], jnp.zeros((1, OBS + Z + ACT))),
    "actor": actor.init(keys[3], jnp.zeros((1, OBS + Z))),
}
target = params["critics"]
opt = optax.adam(3e-4)
state = opt.init(params)


def loss(p, tp, s, s2, a, z):
    b = s.shape[0]
    pp = jax.lax.stop_gradient(phi.apply(phi_params, jnp.concatenate([s, s2], 0)))
    reward = ((pp[b:] - pp[:b]) * z).sum(-1)
    sza = jnp.concatenate([s, z, a], -1)
    tq = jax.lax.stop_gradient(critics.apply(tp, sza)[..., 0]).min(0)
    vv = value.apply(p["value"], jnp.concatenate([jnp.concatenate([s, z], -1),
                                                  jnp.concatenate([s2, z], -1)], 0))[:, 0]
    v = vv[:b]
    adv = tq - v
    value_loss = (jnp.where(adv > 0, 0.9, 0.1) * adv ** 2).mean()
    y = reward + 0.99 * jax.lax.stop_gradient(vv[b:])
    q = critics.apply(p["critics"], sza)[..., 0]
    critic_loss = ((q - y) ** 2).mean(-1).sum()
    mean, log_std = actor.apply(p["actor"], jnp.concatenate([s, z], -1))
    zz = (a - mean) / jnp.exp(log_std)
    lp = (-0.5 * zz ** 2 - log_std).sum(-1) - 0.5 * jnp.log(2 * jnp.pi) * ACT
    w = jnp.minimum(jnp.exp(3.0 * jax.lax.stop_gradient(adv)), 100.0)
    return value_loss + critic_loss - (w * lp).mean()


@jax.jit
def step(p, tp, st, s, s2, a, z):
    l, gr = jax.value_and_grad(loss)(p, tp, s, s2, a, z)
    up, st = opt.update(gr, st, p)
    p = optax.apply_updates(p, up)
    tp = jax.tree_util.tree_map(lambda x, y: 0.005 * x + 0.995 * y, p["critics"], tp)
    return p, tp, st, l


rng = np.random.default_rng(0)
s, s2 = (jnp.asarray(rng.standard_normal((B, OBS)), jnp.float32) for _ in range(2))
a = jnp.asarray(rng.uniform(-1, 1, (B, ACT)), jnp.float32)
z = rng.standard_normal((B, Z)); z = jnp.asarray(z / np.linalg.norm(z, axis=1, keepdims=True), jnp.float32)
for _ in range(3):
    params, target, state, l = step(params, target, state, s, s2, a, z)
l.block_until_ready()
t = time.perf_counter()
for _ in range(N):
    params, target, state, l = step(params, target, state, s, s2, a, z)
l.block_until_ready()
print("policy", H, L, B, round(N / (time.perf_counter() - t), 2))
