"""The token-boundary blend: a jump between tokens becomes r equal steps, each token's last
frame stays as decoded, nothing looks ahead, and a stream blended token by token equals
the whole sequence blended at once."""

from __future__ import annotations

import torch

from marrs.model.blend import blend

R = 4


def staircase(tokens: int = 5, d: int = 3) -> torch.Tensor:
    """(1, tokens * R, d): constant within each token, stepping by 1.0 between tokens."""
    return torch.arange(tokens, dtype=torch.float64).repeat_interleave(R)[None, :, None].expand(1, -1, d).clone()


def test_a_staircase_becomes_equal_steps_and_token_ends_stay():
    x = staircase()
    out, _ = blend({"body": x}, R)
    y = out["body"][0, :, 0]
    assert torch.equal(y[:R], x[0, :R, 0])  # the first token has nothing before it
    assert torch.equal(y[R - 1::R], x[0, R - 1::R, 0])  # every token's last frame as decoded
    steps = y.diff()[R - 1:]  # from the first boundary on
    assert torch.allclose(steps, torch.full_like(steps, 1.0 / R))  # 1.0 jumps -> r steps of 1/r


def test_straight_motion_is_left_alone():
    x = torch.linspace(0, 3, 5 * R, dtype=torch.float64)[None, :, None]
    out, _ = blend({"hands": x}, R)
    assert torch.allclose(out["hands"], x)


def test_causal_and_streamed_equals_whole():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 6 * R, 7, generator=g, dtype=torch.float64)
    whole, _ = blend({"body": x}, R)
    later = x.clone()
    later[:, 3 * R:] += 1.0  # change tokens 3.. only
    changed, _ = blend({"body": later}, R)
    assert torch.equal(changed["body"][:, :3 * R], whole["body"][:, :3 * R])
    tail, parts = None, []
    for i in range(6):
        o, tail = blend({"body": x[:, i * R:(i + 1) * R]}, R, tail)
        parts.append(o["body"])
    assert torch.equal(torch.cat(parts, 1), whole["body"])
