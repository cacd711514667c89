# The two network kinds of the JAX yardsticks, as tempdata builds them: the LayerNorm MLP
# (Dense, GELU tanh, LayerNorm per hidden layer, then a plain output layer) and the Gaussian
# head (a ReLU MLP with activated output, a mean layer and a state-independent log-std clipped
# to [-5, 2]). Imported by the *_bench.py scripts beside it; not part of tempdata.
import flax.linen as nn, jax.numpy as jnp


class LnMlp(nn.Module):
    width: int
    depth: int
    out: int

    @nn.compact
    def __call__(self, x):
        for _ in range(self.depth):
            x = nn.LayerNorm()(nn.gelu(nn.Dense(self.width)(x)))
        return nn.Dense(self.out)(x)


class Gaussian(nn.Module):
    width: int
    depth: int
    out: int

    @nn.compact
    def __call__(self, x):
        for _ in range(self.depth):
            x = nn.relu(nn.Dense(self.width)(x))
        log_std = self.param("log_std", nn.initializers.zeros, (self.out,))
        return nn.Dense(self.out)(x), jnp.clip(log_std, -5.0, 2.0)


def gaussian_log_prob(net, params, x, y):
    """Log-density of y under the head's diagonal Gaussian, summed over dimensions."""
    mean, log_std = net.apply(params, x)
    z = (y - mean) / jnp.exp(log_std)
    return (-0.5 * z ** 2 - log_std).sum(-1) - 0.5 * jnp.log(2 * jnp.pi) * y.shape[-1]
