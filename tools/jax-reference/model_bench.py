# JAX-CPU reference throughput of TempDATA's model update (its second phase), for side-by-side
# ratios against `tempdata bench train --agents tempdata --phases model`. Not part of tempdata:
# a yardstick only, run in a venv with jax, flax and optax.
#
# Workload, as tempdata's model phase on state observations (obs 29, act 8, skill_dim 32):
# phi member 0 held constant (29 -> h x L -> 32, GELU + LayerNorm) on [s; s'] gives z and z';
# the decoder (a LayerNorm MLP 32 -> h x L -> 29) regresses s from z; the latent dynamics (a
# ReLU MLP on [z; a], output activated, with a mean layer and a state-independent log-std)
# maximises the likelihood of z'. Loss = decoder MSE + dynamics NLL, one Adam (3e-4). Besides
# the loss, each update decodes the dynamics mean for the one-step fidelity diagnostic, as
# tempdata's does.
#
# Usage: python model_bench.py H L B [updates]   -> prints "model H L B updates_per_s"
import sys, time
import jax, jax.numpy as jnp, optax, numpy as np
from nets import LnMlp, Gaussian

H, L, B = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
N = int(sys.argv[4]) if len(sys.argv) > 4 else 50
OBS, ACT, Z = 29, 8, 32


phi, decoder, dynamics = LnMlp(H, L, Z), LnMlp(H, L, OBS), Gaussian(H, L, Z)
keys = jax.random.split(jax.random.PRNGKey(0), 3)
phi_params = phi.init(keys[0], jnp.zeros((1, OBS)))
params = {
    "decoder": decoder.init(keys[1], jnp.zeros((1, Z))),
    "dynamics": dynamics.init(keys[2], jnp.zeros((1, Z + ACT))),
}
opt = optax.adam(3e-4)
state = opt.init(params)


def loss(p, s, s2, a):
    b = s.shape[0]
    zz = jax.lax.stop_gradient(phi.apply(phi_params, jnp.concatenate([s, s2], 0)))
    z, z2 = zz[:b], zz[b:]
    recon = ((decoder.apply(p["decoder"], z) - s) ** 2).mean()
    mean, log_std = dynamics.apply(p["dynamics"], jnp.concatenate([z, a], -1))
    u = (z2 - mean) / jnp.exp(log_std)
    nll = -((-0.5 * u ** 2 - log_std).sum(-1) - 0.5 * jnp.log(2 * jnp.pi) * Z).mean()
    predicted = jax.lax.stop_gradient(decoder.apply(p["decoder"], mean))
    fidelity = jnp.sqrt(((predicted - s2) ** 2).mean())
    return recon + nll, fidelity


@jax.jit
def step(p, st, s, s2, a):
    (l, f), gr = jax.value_and_grad(loss, has_aux=True)(p, s, s2, a)
    up, st = opt.update(gr, st, p)
    return optax.apply_updates(p, up), st, l + 0.0 * f


rng = np.random.default_rng(0)
s, s2 = (jnp.asarray(rng.standard_normal((B, OBS)), jnp.float32) for _ in range(2))
a = jnp.asarray(rng.uniform(-1, 1, (B, ACT)), jnp.float32)
for _ in range(3):
    params, state, l = step(params, state, s, s2, a)
l.block_until_ready()
t = time.perf_counter()
for _ in range(N):
    params, state, l = step(params, state, s, s2, a)
l.block_until_ready()
print("model", H, L, B, round(N / (time.perf_counter() - t), 2))
