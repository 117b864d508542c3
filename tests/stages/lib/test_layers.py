import pytest
import torch

from stages.lib.layers import Dropout


def test_dropout_zeroes_a_fraction_p_and_keeps_the_mean():
    x = torch.ones(200_000)
    y = Dropout(0.3).train()(x)
    assert (y == 0).float().mean().item() == pytest.approx(0.3, abs=0.005)
    assert torch.unique(y).tolist() == [0.0, pytest.approx(1 / 0.7)]
    assert y.mean().item() == pytest.approx(1.0, abs=0.01)


def test_dropout_is_the_identity_in_eval_and_repeats_under_a_seed():
    x = torch.randn(64, 9)
    drop = Dropout(0.5)
    assert drop.eval()(x) is x
    drop.train()
    torch.manual_seed(3)
    a = drop(x)
    torch.manual_seed(3)
    assert torch.equal(a, drop(x))


def test_dropout_gradient_is_its_mask_scaled():
    x = torch.randn(1000, requires_grad=True)
    y = Dropout(0.25).train()(x)
    y.sum().backward()
    kept = y.detach() != 0
    assert torch.allclose(x.grad, kept.float() / 0.75)


def test_dropout_rejects_p_of_one():
    with pytest.raises(ValueError, match="dropout probability"):
        Dropout(1.0)
