# JAX-CPU reference throughput of the flat agents' update (GC-IQL, GCBC), for side-by-side ratios
# against `tempdata bench train --agents gciql gcbc` (phase "policy"). Not part of tempdata: a
# yardstick only, run in a venv with jax, flax and optax.
#
# Workload (HIQL's flat GC-IQL as tempdata implements it): obs 29, act 8, goal = a full state.
# Value: an ensemble of 2 LayerNorm MLPs (Dense, GELU tanh, LayerNorm) on [s; g] -> 1, trained
# by the expectile 0.9 double-V loss toward r + 0.99 * mask * min target V(s', g) with weights
# from the advantage against the target's mean V(s, g); Polyak 0.005. Actor: a ReLU MLP (output
# activated) on [s; g_a], a mean layer and a state-independent log-std, trained by AWR with the
# advantage mean_i V_i(s', g_a) - V_i(s, g_a) from the current value held constant, beta 3,
# weights clipped at 100. GCBC: the actor's log-likelihood alone. One Adam (3e-4) over all.
#
# Usage: python flat_bench.py AGENT H L B [updates [AH AL]]   -> prints "AGENT H L B updates_per_s"
# (AH x AL: the actor's width and depth where they differ from the value's, as at the paper size:
# value 512x3, actor 256x2, batch 1024).
import sys, time
import jax, jax.numpy as jnp, flax.linen as nn, optax, numpy as np

AGENT, H, L, B = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
N = int(sys.argv[5]) if len(sys.argv) > 5 else 50
AH, AL = (int(sys.argv[6]), int(sys.argv[7])) if len(sys.argv) > 7 else (H, L)
OBS, ACT = 29, 8


class Value(nn.Module):
    @nn.compact
    def __call__(self, x):
        for _ in range(L):
            x = nn.LayerNorm()(nn.gelu(nn.Dense(H)(x)))
        return nn.Dense(1)(x)[..., 0]


class Actor(nn.Module):
    @nn.compact
    def __call__(self, x):
        for _ in range(AL):
            x = nn.relu(nn.Dense(AH)(x))
        mean = nn.Dense(ACT)(x)
        log_std = self.param("log_std", nn.initializers.zeros, (ACT,))
        return mean, jnp.clip(log_std, -5.0, 2.0)


values = nn.vmap(Value, variable_axes={"params": 0}, split_rngs={"params": True},
                 in_axes=None, out_axes=0, axis_size=2)()
actor = Actor()
k1, k2 = jax.random.split(jax.random.PRNGKey(0))
params = {"actor": actor.init(k2, jnp.zeros((1, 2 * OBS)))}
if AGENT == "gciql":
    params["value"] = values.init(k1, jnp.zeros((1, 2 * OBS)))
target = params.get("value")
opt = optax.adam(3e-4)
state = opt.init(params)


def log_prob(p, x, a):
    mean, log_std = actor.apply(p, x)
    z = (a - mean) / jnp.exp(log_std)
    return (-0.5 * z ** 2 - log_std).sum(-1) - 0.5 * jnp.log(2 * jnp.pi) * ACT


def loss(p, tp, s, s2, g, ga, a, r, m):
    lp = log_prob(p["actor"], jnp.concatenate([s, ga], -1), a)
    if AGENT == "gcbc":
        return -lp.mean()
    b = s.shape[0]
    tv = values.apply(tp, jnp.concatenate([jnp.concatenate([s2, g], -1),
                                           jnp.concatenate([s, g], -1)], 0))
    q = r + 0.99 * m * tv[:, :b].min(0)
    adv = q - tv[:, b:].mean(0)
    v = values.apply(p["value"], jnp.concatenate([s, g], -1))
    qi = r + 0.99 * m * tv[:, :b]
    w = jnp.where(adv > 0, 0.9, 0.1)
    value_loss = (w * (qi - v) ** 2).mean(-1).sum()
    cur = jax.lax.stop_gradient(p["value"])
    va = values.apply(cur, jnp.concatenate([jnp.concatenate([s2, ga], -1),
                                            jnp.concatenate([s, ga], -1)], 0))
    adv_a = (va[:, :b] - va[:, b:]).mean(0)
    weight = jnp.minimum(jnp.exp(3.0 * adv_a), 100.0)
    return value_loss - (weight * lp).mean()


@jax.jit
def step(p, tp, st, s, s2, g, ga, a, r, m):
    l, gr = jax.value_and_grad(loss)(p, tp, s, s2, g, ga, a, r, m)
    up, st = opt.update(gr, st, p)
    p = optax.apply_updates(p, up)
    if tp is not None:
        tp = jax.tree_util.tree_map(lambda x, y: 0.005 * x + 0.995 * y, p["value"], tp)
    return p, tp, st, l


rng = np.random.default_rng(0)
s, s2, g, ga = (jnp.asarray(rng.standard_normal((B, OBS)), jnp.float32) for _ in range(4))
a = jnp.asarray(rng.uniform(-1, 1, (B, ACT)), jnp.float32)
r = -jnp.ones(B); m = jnp.ones(B)
for _ in range(3):
    params, target, state, l = step(params, target, state, s, s2, g, ga, a, r, m)
l.block_until_ready()
t = time.perf_counter()
for _ in range(N):
    params, target, state, l = step(params, target, state, s, s2, g, ga, a, r, m)
l.block_until_ready()
print(AGENT, H, L, B, round(N / (time.perf_counter() - t), 2))
