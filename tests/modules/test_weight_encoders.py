"""Reward-weight encoders: codebook convexity, lookup levels, input validation, registry."""

import pytest
import torch

from pbrl.modules import (
    CodebookWeightEncoder,
    LookupWeightEncoder,
    RawWeightEncoder,
    check_reward_weights,
    make_weight_encoder,
)

K = 5


def dirichlet(n, k=K):
    return torch.distributions.Dirichlet(torch.ones(k)).sample((n,))


def test_codebook_output_is_a_convex_combination_of_codes():
    torch.manual_seed(0)
    enc = CodebookWeightEncoder(K)
    assert enc.codebook.shape == (30, K * 12) and enc.out_features == K * 12
    assert [m.out_features for m in enc.scorer if isinstance(m, torch.nn.Linear)] == [20, 30]
    w = dirichlet(64)
    out = enc(w)
    assert out.shape == (64, K * 12)
    probs = enc.code_probabilities(w)
    assert (probs >= 0).all()
    torch.testing.assert_close(probs.sum(-1), torch.ones(64))
    torch.testing.assert_close(out, probs @ enc.codebook)
    # inside the convex hull: every coordinate within the codes' range
    lo, hi = enc.codebook.min(0).values, enc.codebook.max(0).values
    assert ((out >= lo - 1e-5) & (out <= hi + 1e-5)).all()


def test_codebook_init_is_standard_normal():
    torch.manual_seed(0)
    codes = CodebookWeightEncoder(K, num_codes=300).codebook.detach()
    assert abs(codes.mean().item()) < 0.05 and abs(codes.std().item() - 1) < 0.05


def test_lookup_embeds_integer_levels_per_objective():
    enc = LookupWeightEncoder(3)
    w = torch.tensor([[0.5, 0.3, 0.2], [0.14, 0.16, 0.7], [1.0, 0.0, 0.0]])
    assert enc.integer_weights(w).tolist() == [[5, 3, 2], [1, 2, 7], [10, 0, 0]]
    out = enc(w)
    assert out.shape == (3, 36) and len(enc.tables) == 3
    expected = torch.cat([enc.tables[k](enc.integer_weights(w)[:, k]) for k in range(3)], -1)
    torch.testing.assert_close(out, expected)  # the forward value is exactly the lookup
    # weights that round to the same tenths share an embedding
    torch.testing.assert_close(enc(torch.tensor([[0.51, 0.29, 0.2]])), out[:1])


@pytest.mark.parametrize("name", ["codebook", "lookup", "raw"])
def test_gradient_with_respect_to_w(name):
    enc = make_weight_encoder(name, K)
    w = dirichlet(4).requires_grad_(True)
    enc(w).pow(2).sum().backward()
    assert w.grad is not None and w.grad.abs().sum() > 0


def test_lookup_tables_learn_only_through_the_looked_up_rows():
    enc = LookupWeightEncoder(2)
    enc(torch.tensor([[0.32, 0.68]])).sum().backward()
    rows_with_grad = [set(t.weight.grad.abs().sum(-1).nonzero().flatten().tolist()) for t in enc.tables]
    assert rows_with_grad == [{3}, {7}]


def test_raw_is_identity():
    w = dirichlet(3)
    torch.testing.assert_close(RawWeightEncoder(K)(w), w)


@pytest.mark.parametrize("name", ["codebook", "lookup", "raw"])
@pytest.mark.parametrize(
    "w, match",
    [
        ([0.6, 0.5, -0.1, 0.0, 0.0], "non-negative"),
        ([float("nan"), 0.5, 0.5, 0.0, 0.0], "finite"),
        ([0.5, 0.5, 0.0], "wrong number of objectives"),
        ([0.2, 0.2, 0.2, 0.2, 0.1], "sum to 1"),
    ],
)
def test_invalid_weights_raise(name, w, match):
    enc = make_weight_encoder(name, K)
    with pytest.raises(ValueError, match=match):
        enc(torch.tensor([w]))


def test_check_reward_weights_rejects_integers():
    with pytest.raises(ValueError, match="floating-point"):
        check_reward_weights(torch.tensor([1, 0]))
    check_reward_weights(torch.tensor([[0.25, 0.75]]), 2)


def test_unknown_encoder_name_lists_valid_ones():
    with pytest.raises(ValueError, match="codebook, lookup, none, raw"):
        make_weight_encoder("hypernet", K)
    with pytest.raises(ValueError, match="no option"):
        make_weight_encoder("codebook", K, codes=30)


def test_encoders_run_under_vmap():
    """TorchRL vmaps value networks (e.g. GAE over t and t+1): only static checks run there."""
    w = dirichlet(6)
    for name in ("codebook", "raw"):
        enc = make_weight_encoder(name, K)
        torch.testing.assert_close(torch.vmap(enc)(w), enc(w))
    with pytest.raises(ValueError, match="wrong number of objectives"):
        torch.vmap(make_weight_encoder("raw", K))(w[:, :3])


def test_none_encoder_ignores_the_weights_but_still_checks_them():
    """The baselines' encoder: an empty embedding, whatever w is (still validated on Δ_K)."""
    enc = make_weight_encoder("none", 3)
    assert enc.out_features == 0
    assert enc(torch.tensor([[0.2, 0.3, 0.5], [1.0, 0.0, 0.0]])).shape == (2, 0)
    with pytest.raises(ValueError):
        enc(torch.tensor([0.5, 0.6, 0.1]))
