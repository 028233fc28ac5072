"""The 14 network structures of thesis §4.5.3 and a batched forward pass over a population of them.

A structure is a type and a size:

* type ``t`` (N_t): every hidden layer is ``tanh``; type ``m`` (N_m): the hidden layers alternate
  ``linear`` and ``tanh``, starting with ``linear`` (hidden layer 1 linear, 2 tanh, 3 linear, ...);
* sizes ``1`` (one layer of one node), ``3`` (3x3), ``5`` (5x5), ``11`` (11x11), ``5d`` (5-3-2),
  ``10d`` (10-8-6-4-2), ``20d`` (20-17-14-11-8-5-2),

named ``N_t1`` ... ``N_m20d``. The input layer has one node per selected feature; the output is one
node whose value lies in [0, 1]: the range is enforced by a *scaled tanh*,
``q = (1 + tanh(z)) / 2`` of the output node's affine sum ``z`` (a logistic sigmoid of ``2 z``).

Weights are kept as one flat vector per network (``n_params(...)`` floats: for each layer the
``(fan_in, fan_out)`` weight matrix row-major, then its bias), so that a population of ``P``
networks is a ``(P, n_params)`` tensor and :func:`forward` evaluates all of them with batched
matrix products (``torch.baddbmm``) — the evolutionary initialisation of :mod:`.train` needs no
Python loop over individuals.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from icrcage.errors import UserError

#: hidden layer sizes of each size name (thesis §4.5.3)
SIZES: dict[str, tuple[int, ...]] = {
    "1": (1,),
    "3": (3, 3, 3),
    "5": (5, 5, 5, 5, 5),
    "11": (11,) * 11,
    "5d": (5, 3, 2),
    "10d": (10, 8, 6, 4, 2),
    "20d": (20, 17, 14, 11, 8, 5, 2),
}
#: structure types: N_t (tanh everywhere), N_m (linear/tanh alternating)
TYPES = ("t", "m")
#: the 14 structures in the thesis's order (Table 6)
STRUCTURES: tuple[str, ...] = tuple(f"N_{t}{s}" for t in TYPES for s in SIZES)

_NAME = re.compile(r"^N_(?P<type>[tm])(?P<size>[0-9]+d?)$")


@dataclass(frozen=True)
class Structure:
    """One network structure: its name, hidden layer sizes and hidden activations."""

    name: str
    hidden: tuple[int, ...]
    activations: tuple[str, ...]  # one per hidden layer: "tanh" or "linear"

    def layer_sizes(self, n_inputs: int) -> tuple[int, ...]:
        """``(n_inputs, *hidden, 1)``."""
        return (int(n_inputs), *self.hidden, 1)

    def n_params(self, n_inputs: int) -> int:
        """Number of weights and biases of the network with ``n_inputs`` inputs."""
        sizes = self.layer_sizes(n_inputs)
        return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))


def structure(name: str) -> Structure:
    """The structure called ``name`` (``N_t20d``, ``N_m3``, ...); UserError for an unknown name."""
    match = _NAME.match(str(name))
    if not match or match["size"] not in SIZES:
        raise UserError(f"unknown network structure {name!r} (choose from: {', '.join(STRUCTURES)})")
    hidden = SIZES[match["size"]]
    if match["type"] == "t":
        acts = ("tanh",) * len(hidden)
    else:
        acts = tuple("linear" if k % 2 == 0 else "tanh" for k in range(len(hidden)))
    return Structure(name=str(name), hidden=hidden, activations=acts)


def layer_slices(struct: Structure, n_inputs: int) -> list[tuple[slice, slice, int, int]]:
    """For each layer: the slices of its weight matrix and its bias in the flat vector, and
    ``(fan_in, fan_out)``."""
    out = []
    pos = 0
    sizes = struct.layer_sizes(n_inputs)
    for a, b in zip(sizes[:-1], sizes[1:]):
        w = slice(pos, pos + a * b)
        pos += a * b
        bias = slice(pos, pos + b)
        pos += b
        out.append((w, bias, a, b))
    return out


def init_population(struct: Structure, n_inputs: int, size: int, generator, dtype=None):
    """``(size, n_params)`` random networks: Glorot-uniform weights, zero biases.

    ``generator`` is a seeded ``torch.Generator``.
    """
    import torch

    dtype = dtype or torch.float64
    flat = torch.zeros((size, struct.n_params(n_inputs)), dtype=dtype)
    for w, _, a, b in layer_slices(struct, n_inputs):
        limit = (6.0 / (a + b)) ** 0.5
        flat[:, w] = (torch.rand((size, a * b), generator=generator, dtype=dtype) * 2 - 1) * limit
    return flat


def forward(struct: Structure, params, x):
    """Quality predicted by each network of a population.

    Parameters
    ----------
    struct : Structure
    params : torch.Tensor, (P, n_params) or (n_params,)
      Flat weight vectors (one network when 1-D).
    x : torch.Tensor, (n, n_inputs)
      Inputs, the same for every network.

    Returns
    -------
    torch.Tensor, (P, n) — or (n,) for a 1-D ``params`` — values in [0, 1].
    """
    import torch

    single = params.dim() == 1
    p = params.unsqueeze(0) if single else params
    n_inputs = x.shape[1]
    layers = layer_slices(struct, n_inputs)
    acts = (*struct.activations, "output")
    h = None
    for (w, b, a, c), act in zip(layers, acts):
        weight = p[:, w].reshape(-1, a, c)
        bias = p[:, b].unsqueeze(1)
        # first layer: the shared inputs times every network's weights in one product
        h = torch.matmul(x, weight) + bias if h is None else torch.baddbmm(bias, h, weight)
        if act == "tanh":
            h = torch.tanh(h)
        elif act == "output":
            h = 0.5 * (1.0 + torch.tanh(h))  # scaled tanh: the quality lies in [0, 1]
    out = h.squeeze(-1)
    return out[0] if single else out
