"""The 14 structures of thesis §4.5.3 and their batched forward pass (icrcage.learn.networks)."""

import numpy as np
import pytest
import torch

from icrcage.errors import UserError
from icrcage.learn import networks

EXPECTED_HIDDEN = {
    "1": [1], "3": [3, 3, 3], "5": [5] * 5, "11": [11] * 11, "5d": [5, 3, 2],
    "10d": [10, 8, 6, 4, 2], "20d": [20, 17, 14, 11, 8, 5, 2],
}


def test_fourteen_structures_in_thesis_order():
    assert len(networks.STRUCTURES) == 14
    assert networks.STRUCTURES[:7] == tuple(f"N_t{s}" for s in EXPECTED_HIDDEN)
    assert networks.STRUCTURES[7:] == tuple(f"N_m{s}" for s in EXPECTED_HIDDEN)


@pytest.mark.parametrize("name", networks.STRUCTURES)
def test_layer_sizes_and_activations(name):
    st = networks.structure(name)
    size = name[3:]
    assert list(st.hidden) == EXPECTED_HIDDEN[size]
    assert st.layer_sizes(8) == (8, *EXPECTED_HIDDEN[size], 1)
    if name.startswith("N_t"):
        assert set(st.activations) == {"tanh"}
    else:  # alternating, linear first
        assert list(st.activations) == ["linear" if k % 2 == 0 else "tanh"
                                        for k in range(len(st.hidden))]
    sizes = st.layer_sizes(8)
    assert st.n_params(8) == sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))


def test_forward_matches_a_plain_torch_network():
    """The flat-vector batched pass equals nn.Linear layers with the same weights."""
    st = networks.structure("N_m5d")
    gen = torch.Generator().manual_seed(3)
    pop = networks.init_population(st, 4, 3, gen)
    pop += torch.randn(pop.shape, generator=gen, dtype=pop.dtype) * 0.1  # non-zero biases
    x = torch.randn((7, 4), generator=gen, dtype=pop.dtype)
    out = networks.forward(st, pop, x)
    assert out.shape == (3, 7)
    for p in range(3):
        h = x
        for (w, b, a, c), act in zip(networks.layer_slices(st, 4), (*st.activations, "out")):
            h = h @ pop[p, w].reshape(a, c) + pop[p, b]
            if act == "tanh":
                h = torch.tanh(h)
        expected = torch.sigmoid(2 * h[:, 0])  # (1 + tanh z) / 2 == sigmoid(2 z)
        assert torch.allclose(out[p], expected, atol=1e-12)
        assert torch.allclose(networks.forward(st, pop[p], x), expected, atol=1e-12)


def test_output_lies_in_unit_interval():
    st = networks.structure("N_t3")
    gen = torch.Generator().manual_seed(0)
    pop = networks.init_population(st, 2, 5, gen) * 50  # saturating weights
    out = networks.forward(st, pop, torch.randn((100, 2), generator=gen, dtype=pop.dtype) * 10)
    assert (out >= 0).all() and (out <= 1).all()


@pytest.mark.parametrize("name", ["N_x5", "N_t4", "t20d", "N_t20"])
def test_unknown_structure_is_a_one_line_error(name):
    with pytest.raises(UserError, match="unknown network structure") as exc:
        networks.structure(name)
    assert "\n" not in str(exc.value)
    assert np.all([s in str(exc.value) for s in ("N_t1", "N_m20d")])
