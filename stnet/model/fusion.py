"""Cross-modal attention (CMA): each modality's tokens attend to the other's, the two results summed.

For maps f^v, f^a (B, d, n, n): F_m = LN(LN1(f_m) + PE) as tokens (B, N, d), N = n * n row-major
(y, then x); out_v = LN(F_v + MHA(q = F_a, k = v = F_v)), out_a = LN(F_a + MHA(q = F_v, k = v = F_a));
f^av = LN_av(out_v + out_a). The switches of `STNetConfig` choose shared or separate attention weights,
where the positional encoding enters, the LayerNorm extent and whether LN_av exists: the paper's text and
the reference code differ on each (docs/decisions.md, D6-D9); the defaults are the code's.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn
from torch.nn.functional import scaled_dot_product_attention

from .config import STNetConfig
from .layers import layer_norm


def sine_position_encoding(size: int, dim: int, *, temperature: float = 1e4, dtype: torch.dtype = torch.float32,
                           device: torch.device | str | None = None) -> Tensor:
    """DETR's sine encoding (not normalised) of an n x n grid as tokens (n * n, dim), row-major.

    Positions are 1..n. Channels 0..dim/2-1 encode y, dim/2..dim-1 encode x; within each half, channel
    2j is sin(pos / temperature^(2j / (dim/2))) and 2j + 1 the cos of the same argument.
    """
    half = dim // 2
    pos = torch.arange(1, size + 1, dtype=torch.float64, device=device)
    freq = temperature ** (2 * (torch.arange(half, dtype=torch.float64, device=device) // 2) / half)
    angle = pos[:, None] / freq  # (n, half)
    axis = torch.where(torch.arange(half, device=device) % 2 == 0, angle.sin(), angle.cos())
    y = axis[:, None, :].expand(size, size, half)
    x = axis[None, :, :].expand(size, size, half)
    return torch.cat([y, x], -1).reshape(size * size, dim).to(dtype)


class ScaledDotProductAttention(nn.Module):
    """softmax(q k^T / sqrt(d_k)) v with dropout on the attention weights while training.

    q (B, h, Nq, d_k), k (B, h, Nk, d_k), v (B, h, Nk, d_v) -> (B, h, Nq, d_v).
    """

    def __init__(self, dropout: float) -> None:
        super().__init__()
        self.dropout = dropout

    def forward(self, q: Tensor, k: Tensor, v: Tensor) -> Tensor:
        return scaled_dot_product_attention(q, k, v, dropout_p=self.dropout if self.training else 0.0)


class MultiHeadAttention(nn.Module):
    """LN(value + Dropout(W_o Attention(W_q query, W_k key, W_v value))), bias-free projections.

    The residual is the value input (the reference's: its keys and values are the same tokens).
    query (B, N, d), key and value (B, N, d) -> (B, N, d); the token counts must agree.
    """

    def __init__(self, config: STNetConfig) -> None:
        super().__init__()
        d = config.width
        self.heads = config.heads
        self.w_q, self.w_k, self.w_v, self.w_o = (nn.Linear(d, d, bias=False) for _ in range(4))
        self.attention = ScaledDotProductAttention(config.dropout)
        self.dropout = nn.Dropout(config.dropout)
        self.norm = nn.LayerNorm(d, eps=config.ln_eps)

    def forward(self, query: Tensor, key: Tensor, value: Tensor) -> Tensor:
        b, n, d = query.shape

        def split(x: Tensor) -> Tensor:
            return x.reshape(b, -1, self.heads, d // self.heads).transpose(1, 2)

        att = self.attention(split(self.w_q(query)), split(self.w_k(key)), split(self.w_v(value)))
        return self.norm(value + self.dropout(self.w_o(att.transpose(1, 2).reshape(b, n, d))))


class FusedTokens(NamedTuple):
    """Tokens (B, N, d) of the cross-modal attention: F_v, F_a (its inputs) and f^av (its output)."""

    visual: Tensor
    audio: Tensor
    fused: Tensor


class CrossModalAttention(nn.Module):
    """CMA over two (B, d, n, n) maps, n = ``size``; see the module docstring.

    Switches (docs/decisions.md, D6-D9): ``share_mha`` one MHA for both directions (else ``mha`` is the
    visual direction and ``mha_audio`` the audio one); ``pe_in`` "qkv" adds the encoding before LN_v /
    LN_a, so F_m carry it into queries, keys, values and the QAM; "qk" adds it to queries and keys only;
    ``layernorm`` whole-block or per-token LayerNorms (per-token: any n works); ``ln_after_sum`` LN_av.
    """

    def __init__(self, config: STNetConfig, size: int) -> None:
        super().__init__()
        d, tokens = config.width, size * size
        self.config = config
        self.norm1_visual = layer_norm(config, (d, size, size))
        self.norm1_audio = layer_norm(config, (d, size, size))
        self.norm_visual = layer_norm(config, (tokens, d))
        self.norm_audio = layer_norm(config, (tokens, d))
        self.mha = MultiHeadAttention(config)
        self.mha_audio = None if config.share_mha else MultiHeadAttention(config)
        self.norm_fused = layer_norm(config, (tokens, d)) if config.ln_after_sum else None
        self.register_buffer("pe", sine_position_encoding(size, d), persistent=False)

    def forward(self, visual: Tensor, audio: Tensor) -> FusedTokens:
        pe = self._encoding(visual.shape[-1], visual.dtype)
        fv = self._tokens(visual, self.norm1_visual, self.norm_visual, pe)
        fa = self._tokens(audio, self.norm1_audio, self.norm_audio, pe)
        qv, qa = (fv + pe, fa + pe) if self.config.pe_in == "qk" else (fv, fa)
        mha_audio = self.mha if self.mha_audio is None else self.mha_audio
        fused = self.mha(qa, qv, fv) + mha_audio(qv, qa, fa)
        if self.norm_fused is not None:
            fused = self.norm_fused(fused)
        return FusedTokens(fv, fa, fused)

    def _tokens(self, x: Tensor, norm1: nn.LayerNorm, norm: nn.LayerNorm, pe: Tensor) -> Tensor:
        """F_m (B, N, d) from a map (B, d, n, n): LN1, (+ PE for "qkv"), LN."""
        if self.config.layernorm == "whole":
            x = norm1(x).flatten(2).transpose(1, 2)
        else:
            x = norm1(x.flatten(2).transpose(1, 2))
        return norm(x + pe if self.config.pe_in == "qkv" else x)

    def _encoding(self, size: int, dtype: torch.dtype) -> Tensor:
        if self.pe.shape[0] != size * size:  # per-token LayerNorms accept any map size
            return sine_position_encoding(size, self.config.width, dtype=dtype, device=self.pe.device)
        return self.pe.to(dtype)

