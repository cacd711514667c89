# Golden values for tempdata's loss tests: the goal-conditioned expectile double-V loss (HIQL
# `src/agents/hiql.py` compute_value_loss), the AWR actor loss (HIQL compute_actor_loss) and
# TempDATA's phi value loss with its transition (smoothing) term (DongsuLeeTech/TempDATA
# `src/agents/TempDATA.py` compute_value_loss), each computed in JAX (float32) on fixed inputs
# after the network calls, as the reference code computes it. Not part of tempdata: a reference
# only, run in a venv with jax, flax and numpy.
#
# The inputs are drawn with numpy from a fixed seed and written, with every output, into
# golden_losses.json beside this script, so the Rust tests read the very same numbers. The phi
# networks are nets.LnMlp (Dense, GELU tanh, LayerNorm per hidden layer, a plain output layer).
#
# Usage: python golden_losses.py   -> writes golden_losses.json and prints a summary
import json, math, pathlib
import jax, jax.numpy as jnp, numpy as np
from nets import LnMlp

rng = np.random.default_rng(20261223)
f32 = lambda *shape, lo=-1.0, hi=1.0: rng.uniform(lo, hi, shape).astype(np.float32)
nrm = lambda *shape, s=1.0: (s * rng.standard_normal(shape)).astype(np.float32)
lst = lambda x: np.asarray(x, np.float32).tolist()  # float32 -> exact Python floats
num = lambda x: float(np.float32(x))


def expectile_loss(adv, diff, expectile):
    return jnp.where(adv >= 0, expectile, 1 - expectile) * diff**2


def double_v(online, next_target, target, success, reward, discount, expectile):
    mask = 1.0 - success
    reward = success - 1.0 if reward is None else reward
    q = reward + discount * mask * jnp.minimum(next_target[0], next_target[1])
    adv = q - (target[0] + target[1]) / 2
    loss = sum(expectile_loss(adv, reward + discount * mask * next_target[i] - online[i], expectile).mean()
               for i in range(2))
    return loss, adv


# A. double_v: V values look like negative distances; success rows 2 and 5.
dv_cases = []
for name, explicit, expectile in [("implicit_reward", False, 0.9), ("explicit_reward", True, 0.7)]:
    success = np.array([0, 0, 1, 0, 0, 1, 0, 0], np.float32)
    next_target = f32(2, 8, lo=-12.0, hi=-1.0)
    target = next_target + f32(2, 8, lo=-2.5, hi=1.5)  # around V(s', g) - 1, both adv signs
    online = target + f32(2, 8, lo=-1.0, hi=1.0)
    reward = f32(8, lo=-1.5, hi=0.5) if explicit else None
    args = [jnp.asarray(a) if a is not None else None for a in (online, next_target, target, success, reward)]
    loss, adv = double_v(*args, 0.99, expectile)
    assert (adv >= 0).any() and (adv < 0).any(), name
    dv_cases.append({
        "name": name, "discount": 0.99, "expectile": expectile,
        "inputs": {"online": lst(online), "next_target": lst(next_target), "target": lst(target),
                   "success": lst(success), "reward": None if reward is None else lst(reward)},
        "outputs": {"loss": num(loss), "v_mean": num(((args[2][0] + args[2][1]) / 2).mean()),
                    "hiql_v_mean": num(args[0][0].mean()), "adv": lst(adv), "adv_mean": num(adv.mean())},
    })

# B. awr: adv 2.0 and 5.5 put exp(3 adv) over 100; 5.5 also clips at beta 1.
awr_cases = []
for name, beta in [("beta3_clipped", 3.0), ("beta1", 1.0)]:
    adv = np.array([-1.2, -0.3, 0.0, 0.4, 0.9, 2.0, 5.5, -2.5], np.float32) + nrm(8, s=0.05)
    log_prob = f32(8, lo=-6.0, hi=2.0)
    w = jnp.minimum(jnp.exp(jnp.asarray(adv) * beta), 100.0)
    assert (w == 100.0).any(), name
    awr_cases.append({
        "name": name, "temperature": beta, "inputs": {"adv": lst(adv), "log_prob": lst(log_prob)},
        "outputs": {"loss": num(-(w * log_prob).mean()), "weight_mean": num(w.mean()),
                    "adv_mean": num(adv.mean()), "weight": lst(w)},
    })

# C. repr: two phi members 4 -> 8 x 2 -> 3, online and target (online + a small perturbation).
OBS, WIDTH, DEPTH, SKILL, B, GAMMA, EXPECTILE, COEF, D0 = 4, 8, 2, 3, 8, 0.99, 0.95, 0.5, 0.4
phi_def = LnMlp(WIDTH, DEPTH, SKILL)
shapes = {}
for l in range(DEPTH + 1):
    fan_in, fan_out = (OBS if l == 0 else WIDTH), (SKILL if l == DEPTH else WIDTH)
    shapes[f"layer{l}.weight"], shapes[f"layer{l}.bias"] = (fan_in, fan_out), (fan_out,)
    if l < DEPTH:
        shapes[f"norm{l}.scale"], shapes[f"norm{l}.bias"] = (WIDTH,), (WIDTH,)


def draw(name, shape):
    if name.endswith("weight"):  # the output layer is scaled up so distances span several steps
        return nrm(*shape, s=(4.0 if shape[1] == SKILL else 1.0) / math.sqrt(shape[0]))
    return 1.0 + nrm(*shape, s=0.2) if name.endswith("scale") else nrm(*shape, s=0.1)


online = {f"phi{k}.{n}": draw(n, s) for k in range(2) for n, s in shapes.items()}
target = {n: (w + nrm(*w.shape, s=0.05)).astype(np.float32) for n, w in online.items()}


def to_flax(ws, k):
    p = lambda n: jnp.asarray(ws[f"phi{k}.{n}"])
    params = {f"Dense_{l}": {"kernel": p(f"layer{l}.weight"), "bias": p(f"layer{l}.bias")} for l in range(DEPTH + 1)}
    params.update({f"LayerNorm_{l}": {"scale": p(f"norm{l}.scale"), "bias": p(f"norm{l}.bias")} for l in range(DEPTH)})
    return {"params": params}


phi = lambda ws, k, x: phi_def.apply(to_flax(ws, k), x)
value = lambda ws, k, x, g: -jnp.sqrt(jnp.maximum(((phi(ws, k, x) - phi(ws, k, g)) ** 2).sum(-1), 1e-6))

s = nrm(B, OBS)
s2 = s + nrm(B, OBS, s=0.15) * np.linspace(0.2, 1.8, B, dtype=np.float32)[:, None]  # varied step sizes
success = np.array([0, 1, 0, 0, 0, 1, 0, 0], np.float32)
g = np.where(success[:, None] > 0, s, nrm(B, OBS)).astype(np.float32)
g[6] = s2[6]  # goal = the next state (not a success): a big step toward it gives adv > 0
mask, reward = 1.0 - success, success - 1.0
tn = [value(target, k, s2, g) for k in range(2)]
tc = [value(target, k, s, g) for k in range(2)]
q = reward + GAMMA * mask * jnp.minimum(tn[0], tn[1])
adv = q - (tc[0] + tc[1]) / 2
v = [value(online, k, s, g) for k in range(2)]
value_loss = sum(expectile_loss(adv, reward + GAMMA * mask * tn[k] - v[k], EXPECTILE).mean() for k in range(2))
delta = phi(online, 0, s2) - jax.lax.stop_gradient(phi(online, 0, s))
row_norm = jnp.sqrt((delta**2).sum(-1) + 1e-12)
hinge = jax.nn.relu(row_norm - D0)
smoothing = {"batch_frobenius": jax.nn.relu(jnp.sqrt((delta**2).sum() + 1e-12) - D0),
             "per_sample": hinge.mean(), "squared": (hinge**2).mean()}
assert (hinge > 0).any() and not (hinge > 0).all() and smoothing["batch_frobenius"] > 0
assert adv[6] > 0 and (adv < 0).any()
weights = lambda ws: {n: {"shape": list(w.shape), "data": lst(w.reshape(-1))} for n, w in ws.items()}
repr_case = {
    "obs_dim": OBS, "width": WIDTH, "depth": DEPTH, "skill_dim": SKILL, "discount": GAMMA,
    "expectile": EXPECTILE, "smoothing_coef": COEF, "smoothing_threshold": D0,
    "inputs": {"s": lst(s), "s_next": lst(s2), "g": lst(g), "success": lst(success)},
    "online": weights(online), "target": weights(target),
    "outputs": {"value_loss": num(value_loss), "v_mean": num(((v[0] + v[1]) / 2).mean()),
                "adv": lst(adv), "adv_mean": num(adv.mean()), "row_norm": lst(row_norm),
                "smoothing": {k: num(x) for k, x in smoothing.items()},
                "total": {k: num(value_loss + COEF * x) for k, x in smoothing.items()}},
}

out = {"seed": 20261223, "double_v": dv_cases, "awr": awr_cases, "repr": repr_case}
path = pathlib.Path(__file__).with_name("golden_losses.json")
path.write_text(json.dumps(out, indent=1) + "\n")
for c in dv_cases:
    print(f"double_v {c['name']}: loss {c['outputs']['loss']:.6f} v_mean {c['outputs']['v_mean']:.6f}")
for c in awr_cases:
    print(f"awr {c['name']}: loss {c['outputs']['loss']:.6f} weight_mean {c['outputs']['weight_mean']:.6f}")
print(f"repr: value_loss {float(value_loss):.6f}, row norms {np.round(np.asarray(row_norm), 3)}, d0 {D0}")
for k in smoothing:
    print(f"  {k}: smoothing {float(smoothing[k]):.6f} total {repr_case['outputs']['total'][k]:.6f}")
print(f"wrote {path}")
