"""The posterior branch's Perceiver resampler (training only), in plain PyTorch ops: the
reference for src/train/resampler.h, whose comment fixes the architecture the paper leaves open.
Parameter names are those the trainer stores (posterior.resampler.*)."""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F


def attend(q, k, v, heads):
    """Unmasked multi-head attention of q [Sq, W] over k, v [Sk, W]."""
    sq, w = q.shape
    sk = k.shape[0]
    hd = w // heads
    qh = q.view(sq, heads, hd).transpose(0, 1)
    kh = k.view(sk, heads, hd).transpose(0, 1)
    vh = v.view(sk, heads, hd).transpose(0, 1)
    att = torch.softmax(qh @ kh.transpose(1, 2) / math.sqrt(hd), dim=-1)
    return (att @ vh).transpose(0, 1).reshape(sq, w)


class ResamplerBlock(nn.Module):
    def __init__(self, hu, fr):
        super().__init__()
        self.ln_q, self.ln_kv = nn.LayerNorm(hu, eps=1e-5), nn.LayerNorm(hu, eps=1e-5)
        self.cross_q, self.cross_k = nn.Linear(hu, hu), nn.Linear(hu, hu)
        self.cross_v, self.cross_o = nn.Linear(hu, hu), nn.Linear(hu, hu)
        self.ln_s = nn.LayerNorm(hu, eps=1e-5)
        self.self_qkv, self.self_o = nn.Linear(hu, 3 * hu), nn.Linear(hu, hu)
        self.ln_m = nn.LayerNorm(hu, eps=1e-5)
        self.fc1, self.fc2 = nn.Linear(hu, fr), nn.Linear(fr, hu)

    def forward(self, z, f, heads):
        lf = self.ln_kv(f)
        z = z + self.cross_o(attend(self.cross_q(self.ln_q(z)), self.cross_k(lf),
                                    self.cross_v(lf), heads))
        q, k, v = self.self_qkv(self.ln_s(z)).chunk(3, dim=-1)
        z = z + self.self_o(attend(q, k, v, heads))
        return z + self.fc2(F.gelu(self.fc1(self.ln_m(z))))


class Resampler(nn.Module):
    def __init__(self, k, hu, heads, fr, blocks):
        super().__init__()
        self.heads = heads
        self.queries = nn.Parameter(torch.zeros(k, hu))
        self.blocks = nn.ModuleList([ResamplerBlock(hu, fr) for _ in range(blocks)])
        self.ln_out = nn.LayerNorm(hu, eps=1e-5)

    def forward(self, future):
        z = self.queries
        for b in self.blocks:
            z = b(z, future, self.heads)
        return self.ln_out(z)
