"""PyTorch reference of the Being-H0.7 inference architecture, in plain ops.

Module and parameter names follow the official Being-H checkpoint layout, so `state_dict()` is
the checkpoint. Everything is computed the slow, obvious way: the whole sequence goes through all
layers for every velocity evaluation with a dense mask (no K/V cache), which is what the runtime's
cached computation must reproduce.

Conventions shared with the runtime (see DESIGN.md and include/bh07.h):
  * image: centre crop to a square, /255, bilinear resize (align_corners=False), ImageNet mean/std
  * sequence: segments in config["sequence_template"] order; obs = frames oldest first, then view
    (or the official prompt of official_prompt.py: fixed token runs between the segments, obs
    view-major; set with use_template)
  * positions: 0..L-1 over the whole sample; mask: causal (+ bidirectional actions if configured)
  * flow: t=0 noise, t=1 data; Euler with dt = 1/N; timestep bucket floor(1000 i / N); prefix rows
    are overwritten before and after every step and see bucket 1000
  * rotary and timestep sinusoid tables are computed in float64 and rounded once to float32
"""
import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def official_preprocess(rgb_u8, size, mean=None, std=None):
    """The official policy's frame transform on a PIL image, written from what torchvision does
    with one: Resize(size, BICUBIC, antialias=True) resizes the shorter side to `size` and the
    longer to int(size * long / short) with PIL's own bicubic; CenterCrop(size) crops at
    int(round((new - size) / 2.0)) (Python's round); ToTensor divides by 255; Normalize."""
    from PIL import Image
    mean = IMAGENET_MEAN if mean is None else mean
    std = IMAGENET_STD if std is None else std
    h, w, _ = rgb_u8.shape
    short, long = (w, h) if w <= h else (h, w)
    new_long = int(size * long / short)
    new_w, new_h = (size, new_long) if w <= h else (new_long, size)
    img = Image.fromarray(np.ascontiguousarray(rgb_u8), "RGB")
    if (new_w, new_h) != (w, h):
        img = img.resize((new_w, new_h), Image.BICUBIC)
    top, left = int(round((new_h - size) / 2.0)), int(round((new_w - size) / 2.0))
    img = img.crop((left, top, left + size, top + size))
    t = torch.from_numpy(np.array(img)).permute(2, 0, 1).float().div(255)
    m = torch.tensor(mean, dtype=torch.float32)[:, None, None]
    sd = torch.tensor(std, dtype=torch.float32)[:, None, None]
    return t.sub(m).div(sd)


# ----------------------------------------------------------------------------------- vision

class VitEmbeddings(nn.Module):
    def __init__(self, c):
        super().__init__()
        d, p, s = c["hidden_size"], c["patch_size"], c["image_size"]
        n = (s // p) ** 2 + 1
        self.class_embedding = nn.Parameter(torch.zeros(1, 1, d))
        self.patch_embedding = nn.Conv2d(3, d, kernel_size=p, stride=p)
        self.position_embedding = nn.Parameter(torch.zeros(1, n, d))

    def forward(self, img):  # img [B, 3, S, S]
        x = self.patch_embedding(img).flatten(2).transpose(1, 2)  # [B, P, D]
        cls = self.class_embedding.expand(x.shape[0], -1, -1)
        return torch.cat([cls, x], dim=1) + self.position_embedding


class VitAttention(nn.Module):
    def __init__(self, d, heads):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)

    def forward(self, x):
        b, n, c = x.shape
        qkv = self.qkv(x).reshape(b, n, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        att = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(c // self.heads), dim=-1)
        return self.proj((att @ v).transpose(1, 2).reshape(b, n, c))


class VitMlp(nn.Module):
    def __init__(self, d, f):
        super().__init__()
        self.fc1 = nn.Linear(d, f)
        self.fc2 = nn.Linear(f, d)

    def forward(self, x):
        return self.fc2(F.gelu(self.fc1(x)))


class VitLayer(nn.Module):
    def __init__(self, c):
        super().__init__()
        d = c["hidden_size"]
        eps = c.get("layer_norm_eps", 1e-6)
        self.norm1 = nn.LayerNorm(d, eps=eps)
        self.attn = VitAttention(d, c["num_attention_heads"])
        self.ls1 = nn.Parameter(torch.ones(d))
        self.norm2 = nn.LayerNorm(d, eps=eps)
        self.mlp = VitMlp(d, c["intermediate_size"])
        self.ls2 = nn.Parameter(torch.ones(d))

    def forward(self, x):
        x = x + self.ls1 * self.attn(self.norm1(x))
        return x + self.ls2 * self.mlp(self.norm2(x))


class VitEncoder(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.layers = nn.ModuleList([VitLayer(c) for _ in range(c["num_hidden_layers"])])


class VitModel(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.embeddings = VitEmbeddings(c)
        self.encoder = VitEncoder(c)

    def forward(self, img):
        x = self.embeddings(img)
        for layer in self.encoder.layers:
            x = layer(x)
        return x  # last layer output, CLS first


# V-JEPA 2.1's encoder, written from what Meta's app/vjepa_2_1 VisionTransformer computes (facts in
# src/model/vision.h), with its module names so state_dict() holds Meta's names under vit_model.

def rope3d_rotate(x, pos, theta=10000.0):
    """x [..., N, r] rotated by pos [N] in adjacent pairs (2j, 2j+1) at frequency
    theta^(-2j/r), in float32 as the official code computes it."""
    r = x.shape[-1]
    omega = 1.0 / theta ** (torch.arange(r // 2, dtype=torch.float32) / (r / 2.0))
    ang = pos.to(torch.float32)[:, None] * omega[None, :]  # [N, r/2]
    cos, sin = ang.cos().repeat_interleave(2, -1), ang.sin().repeat_interleave(2, -1)
    x0, x1 = x[..., 0::2], x[..., 1::2]
    partner = torch.stack((-x1, x0), dim=-1).flatten(-2)  # (x0, x1) -> (-x1, x0)
    return x * cos + partner * sin


class VJepaAttention(nn.Module):
    def __init__(self, d, heads, rope_grid):
        super().__init__()
        self.heads, self.rope_grid = heads, rope_grid
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)

    def forward(self, x, t_len, g):
        b, n, c = x.shape
        hd = c // self.heads
        qkv = self.qkv(x).reshape(b, n, 3, self.heads, hd).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]  # [B, heads, N, hd]
        ids = torch.arange(n)
        t_pos = (ids // (g * g)).float()
        h_pos = ((ids % (g * g)) // g).float()
        w_pos = (ids % g).float()
        if self.rope_grid:
            h_pos = h_pos * (self.rope_grid - 1) / (g - 1)
            w_pos = w_pos * (self.rope_grid - 1) / (g - 1)
        r = 2 * ((hd // 3) // 2)

        def rotate(z):
            parts = [rope3d_rotate(z[..., a * r:(a + 1) * r], p)
                     for a, p in enumerate((t_pos, h_pos, w_pos))]
            return torch.cat(parts + [z[..., 3 * r:]], dim=-1)

        q, k = rotate(q), rotate(k)
        att = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(hd), dim=-1)
        return self.proj((att @ v).transpose(1, 2).reshape(b, n, c))


class VJepaBlock(nn.Module):
    def __init__(self, c):
        super().__init__()
        d, eps = c["hidden_size"], c.get("layer_norm_eps", 1e-6)
        self.norm1 = nn.LayerNorm(d, eps=eps)
        self.attn = VJepaAttention(d, c["num_attention_heads"],
                                   16 if c.get("interpolate_rope", True) else 0)
        self.norm2 = nn.LayerNorm(d, eps=eps)
        self.mlp = VitMlp(d, c["intermediate_size"])

    def forward(self, x, t_len, g):
        x = x + self.attn(self.norm1(x), t_len, g)
        return x + self.mlp(self.norm2(x))


class PatchEmbed3D(nn.Module):
    def __init__(self, d, p, t):
        super().__init__()
        self.proj = nn.Conv3d(3, d, kernel_size=(t, p, p), stride=(t, p, p))

    def forward(self, clip):  # [B, 3, T, S, S] -> [B, T/t * g * g, D], time then rows then columns
        return self.proj(clip).flatten(2).transpose(1, 2)


class VJepaVit(nn.Module):
    """tubelet_size 2: the video tokenizer (patch_embed, video_mod_embed); 1: the image one
    (patch_embed_img, img_mod_embed). Four norms_block as Meta's ViT has; its forward (not
    training) applies the last."""

    def __init__(self, c):
        super().__init__()
        d, p, t = c["hidden_size"], c["patch_size"], c.get("tubelet_size", 2)
        self.tubelet, self.patch = t, p
        if t > 1:
            self.patch_embed = PatchEmbed3D(d, p, t)
        else:
            self.patch_embed_img = PatchEmbed3D(d, p, 1)
        if c.get("modality_embedding", True):
            setattr(self, "video_mod_embed" if t > 1 else "img_mod_embed",
                    nn.Parameter(torch.zeros(1, 1, d)))
        self.blocks = nn.ModuleList([VJepaBlock(c) for _ in range(c["num_hidden_layers"])])
        eps = c.get("layer_norm_eps", 1e-6)
        self.norms_block = nn.ModuleList([nn.LayerNorm(d, eps=eps) for _ in range(4)])

    def forward(self, clip):  # [B, 3, T, S, S], T a multiple of the tubelet
        embed = self.patch_embed if self.tubelet > 1 else self.patch_embed_img
        x = embed(clip)
        mod = getattr(self, "video_mod_embed" if self.tubelet > 1 else "img_mod_embed", None)
        if mod is not None:
            x = x + mod
        g = clip.shape[-1] // self.patch
        for blk in self.blocks:
            x = blk(x, clip.shape[2] // self.tubelet, g)
        return self.norms_block[-1](x)


def pixel_shuffle(x, scale_factor=0.5):
    """InternVL's pixel shuffle (ps_version v2), verbatim in its view/permute steps."""
    n, w, h, c = x.size()
    x = x.view(n, w, int(h * scale_factor), int(c / scale_factor))
    x = x.permute(0, 2, 1, 3).contiguous()
    x = x.view(n, int(h * scale_factor), int(w * scale_factor), int(c / (scale_factor * scale_factor)))
    return x.permute(0, 2, 1, 3).contiguous()


# ----------------------------------------------------------------------------------- MoT

class RMSNorm(nn.Module):
    def __init__(self, d, eps):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(d))
        self.eps = eps

    def forward(self, x):
        var = x.pow(2).mean(-1, keepdim=True)
        return self.weight * (x * torch.rsqrt(var + self.eps))


class SwiGLU(nn.Module):
    def __init__(self, d, f):
        super().__init__()
        self.gate_proj = nn.Linear(d, f, bias=False)
        self.up_proj = nn.Linear(d, f, bias=False)
        self.down_proj = nn.Linear(f, d, bias=False)

    def forward(self, x):
        return self.down_proj(F.silu(self.gate_proj(x)) * self.up_proj(x))


class MotAttention(nn.Module):
    """Both experts' q/k/v/o and QK-norms; suffix _mot_gen is the action expert's."""

    def __init__(self, hu, ha, heads, kv_heads, hd, eps):
        super().__init__()
        self.q_proj = nn.Linear(hu, heads * hd, bias=False)
        self.k_proj = nn.Linear(hu, kv_heads * hd, bias=False)
        self.v_proj = nn.Linear(hu, kv_heads * hd, bias=False)
        self.o_proj = nn.Linear(heads * hd, hu, bias=False)
        self.q_norm = RMSNorm(hd, eps)
        self.k_norm = RMSNorm(hd, eps)
        self.q_proj_mot_gen = nn.Linear(ha, heads * hd, bias=False)
        self.k_proj_mot_gen = nn.Linear(ha, kv_heads * hd, bias=False)
        self.v_proj_mot_gen = nn.Linear(ha, kv_heads * hd, bias=False)
        self.o_proj_mot_gen = nn.Linear(heads * hd, ha, bias=False)
        self.q_norm_mot_gen = RMSNorm(hd, eps)
        self.k_norm_mot_gen = RMSNorm(hd, eps)


class MotLayer(nn.Module):
    def __init__(self, c):
        super().__init__()
        e = c["expert_config"]
        hu, ha, eps = c["hidden_size"], e["hidden_size"], c.get("rms_norm_eps", 1e-6)
        hd = c.get("head_dim", hu // c["num_attention_heads"])
        self.self_attn = MotAttention(hu, ha, c["num_attention_heads"],
                                      c["num_key_value_heads"], hd, eps)
        self.mlp = SwiGLU(hu, c["intermediate_size"])
        self.mlp_mot_gen = SwiGLU(ha, e["intermediate_size"])
        self.input_layernorm = RMSNorm(hu, eps)
        self.post_attention_layernorm = RMSNorm(hu, eps)
        self.input_layernorm_mot_gen = RMSNorm(ha, eps)
        self.post_attention_layernorm_mot_gen = RMSNorm(ha, eps)


class Qwen3MotModel(nn.Module):
    def __init__(self, c):
        super().__init__()
        hu, ha = c["hidden_size"], c["expert_config"]["hidden_size"]
        eps = c.get("rms_norm_eps", 1e-6)
        self.embed_tokens = nn.Embedding(c["vocab_size"], hu)
        self.layers = nn.ModuleList([MotLayer(c) for _ in range(c["num_hidden_layers"])])
        self.norm = RMSNorm(hu, eps)
        self.norm_mot_gen = RMSNorm(ha, eps)


class LanguageModel(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.model = Qwen3MotModel(c)
        self.lm_head = nn.Linear(c["hidden_size"], c["vocab_size"], bias=False)  # unused here


def rope_tables(n_pos, hd, theta):
    i = torch.arange(hd // 2, dtype=torch.float64)
    inv_freq = theta ** (-2.0 * i / hd)
    ang = torch.arange(n_pos, dtype=torch.float64)[:, None] * inv_freq[None, :]
    cos, sin = torch.cos(ang).float(), torch.sin(ang).float()
    return torch.cat([cos, cos], -1), torch.cat([sin, sin], -1)  # [L, hd]


def rotate_half(x):
    h = x.shape[-1] // 2
    return torch.cat([-x[..., h:], x[..., :h]], dim=-1)


def timestep_sinusoid(buckets, dim):
    half = dim // 2
    freqs = torch.exp(-torch.arange(half, dtype=torch.float64) * math.log(10000.0) / half)
    arg = buckets.to(torch.float64)[:, None] * freqs[None, :]
    return torch.cat([torch.sin(arg), torch.cos(arg)], dim=-1).float()


# ----------------------------------------------------------------------------------- heads

class TwoLayer(nn.Module):
    def __init__(self, din, dh, dout):
        super().__init__()
        self.layer1 = nn.Linear(din, dh)
        self.layer2 = nn.Linear(dh, dout)

    def forward(self, x):
        return self.layer2(F.relu(self.layer1(x)))


class ActionEncoder(nn.Module):
    def __init__(self, a, h):
        super().__init__()
        self.W1 = nn.Linear(a, h)
        self.W2 = nn.Linear(2 * h, h)
        self.W3 = nn.Linear(h, h)

    def forward(self, x, buckets):
        tau = timestep_sinusoid(buckets, self.W1.out_features)
        return self.W3(F.silu(self.W2(torch.cat([self.W1(x), tau], dim=-1))))


# ----------------------------------------------------------------------------------- model

class BeingH07(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        v, l = cfg["vit_config"], cfg["llm_config"]
        hu, ha = l["hidden_size"], l["expert_config"]["hidden_size"]
        ratio = cfg.get("downsample_ratio", 0.5)
        shuffled = int(round(v["hidden_size"] / (ratio * ratio)))
        self.vjepa = v.get("model_type") == "vjepa2_1"
        self.tubelet = v.get("tubelet_size", 2) if self.vjepa else 1
        self.vit_model = VJepaVit(v) if self.vjepa else VitModel(v)
        self.connector = nn.Module()
        self.connector.mlp1 = nn.Sequential(
            nn.LayerNorm(shuffled, eps=cfg.get("connector_layer_norm_eps", 1e-5)),
            nn.Linear(shuffled, hu), nn.GELU(), nn.Linear(hu, hu))
        self.language_model = LanguageModel(l)
        A, S = cfg["max_action_dim"], cfg["max_state_dim"]
        self.proprio_encoder_robot = TwoLayer(S, ha, ha)
        self.action_encoder = ActionEncoder(A, ha)
        self.action_decoder = TwoLayer(ha, ha, A)
        if cfg.get("num_latent_queries", 0):  # official Being-H0.5 checkpoints have none
            self.latent_queries = nn.Parameter(torch.zeros(cfg["num_latent_queries"], hu))
        if cfg.get("use_mpg"):  # the official MPG modules (BeingH/model/layers.py MPGEnhancement)
            self.action_to_vlm_proj = nn.Linear(ha, hu)
            self.vlm_to_action_proj = nn.Linear(hu, ha)
            self.mpg = nn.Module()
            self.mpg.obs_proj = nn.Linear(hu, hu)
            self.mpg.action_proj = nn.Linear(ha, hu)
            self.mpg.enhancement_proj = nn.Linear(hu, hu)
        self.template = cfg.get("sequence_template")
        self.obs_view_major = False

    def use_template(self, segments, obs_view_major):
        """Segments: names and ("fixed", ids) runs (official_prompt.official_template)."""
        self.template = segments
        self.obs_view_major = obs_view_major

    # -- observation

    def preprocess(self, rgb_u8):
        """rgb_u8: numpy uint8 [H, W, 3] -> [3, S, S] float. The model's image_resize mode:
        "shorter_bicubic_crop" (the official policy's, the default) or "crop_bilinear"."""
        s = self.cfg["vit_config"]["image_size"]
        mean = self.cfg.get("image_mean", IMAGENET_MEAN)
        std = self.cfg.get("image_std", IMAGENET_STD)
        if self.cfg.get("image_resize", "shorter_bicubic_crop") == "shorter_bicubic_crop":
            return official_preprocess(rgb_u8, s, mean, std)
        h, w, _ = rgb_u8.shape
        side = min(h, w)
        y0, x0 = (h - side) // 2, (w - side) // 2
        crop = torch.from_numpy(rgb_u8[y0:y0 + side, x0:x0 + side].copy()).float() / 255.0
        img = F.interpolate(crop.permute(2, 0, 1)[None], size=(s, s), mode="bilinear",
                            align_corners=False, antialias=False)[0]
        return (img - torch.tensor(mean)[:, None, None]) / torch.tensor(std)[:, None, None]

    def encode_frame(self, img):
        """img [3, S, S] -> (connector tokens [P/4, Hu], ViT output without CLS [P, D])."""
        return self.encode_tubelet([img])

    def encode_tubelet(self, frames):
        """frames: `tubelet` preprocessed [3, S, S] frames, oldest first, encoded as one clip ->
        (connector tokens, ViT output [P, D]: InternViT's without CLS, V-JEPA's final-normed)."""
        assert len(frames) == self.tubelet
        if self.vjepa:
            x = self.vit_model(torch.stack(frames, dim=1)[None])  # [1, 3, t, S, S]
        else:
            x = self.vit_model(frames[0][None])[:, 1:]
        g = int(x.shape[1] ** 0.5)
        ratio = self.cfg.get("downsample_ratio", 0.5)
        shuffled = pixel_shuffle(x.reshape(1, g, g, -1), ratio)
        tokens = self.connector.mlp1(shuffled.reshape(1, -1, shuffled.shape[-1]))
        return tokens[0], x[0]

    # -- transformer

    def embed_sequence(self, text_ids, window, state, x_t, buckets, act_features=None):
        """Segment embeddings in template order. window[h][v] = frame tokens (oldest first).
        Returns (und embeddings, und positions, act embeddings, act positions, latent/action
        position lists, sequence length)."""
        und, und_pos, act, act_pos = [], [], [], []
        pos = 0
        where = {}
        lm = self.language_model.model
        for seg in self.template:
            if isinstance(seg, tuple):  # ("fixed", ids): embedded like text
                rows = [lm.embed_tokens(torch.tensor(seg[1], dtype=torch.long))]
                n = rows[0].shape[0]
                und.extend(rows)
                und_pos.extend(range(pos, pos + n))
                pos += n
                continue
            if seg == "text":
                e = lm.embed_tokens(torch.tensor(text_ids, dtype=torch.long)) if len(text_ids) \
                    else torch.zeros(0, lm.embed_tokens.embedding_dim)
                rows = [e]
            elif seg == "obs" and self.obs_view_major:
                rows = [window[h][v] for v in range(len(window[0])) for h in range(len(window))]
            elif seg == "obs":
                rows = [tok for frame in window for tok in frame]
            elif seg == "latents":
                rows = [self.latent_queries]
            elif seg == "state":
                rows = [self.proprio_encoder_robot(state[None])]
            elif seg == "actions":
                rows = [self.action_encoder(x_t, buckets) if act_features is None
                        else act_features]
            n = sum(r.shape[0] for r in rows)
            where[seg] = list(range(pos, pos + n))
            target, tpos = (act, act_pos) if seg in ("state", "actions") else (und, und_pos)
            target.extend(rows)
            tpos.extend(where[seg])
            pos += n
        return torch.cat(und), und_pos, torch.cat(act), act_pos, where, pos

    def mot(self, xu, iu, xa, ia, n, past=None, keep=False, mask=None, positions=None,
            layer_outputs=None):
        """Joint MoT over n new tokens at absolute positions P .. P+n-1, where P is the length of
        `past` (per-layer K/V of earlier positions, after RoPE; None: P = 0). xu/xa are the
        experts' rows at absolute positions iu/ia. Returns the final-normed hidden states of both
        experts and, with keep=True, every layer's K/V over all P+n positions. The trainer's
        packed sequences (train_ref.py, no past) give their own mask [n, n], position ids [n],
        and a list that collects each layer's understanding-stream output."""
        c = self.cfg["llm_config"]
        heads, kv_heads = c["num_attention_heads"], c["num_key_value_heads"]
        hd = c.get("head_dim", c["hidden_size"] // heads)
        P = 0 if past is None else past[0][0].shape[0]
        total = P + n
        if positions is None:
            cos, sin = rope_tables(total, hd, c.get("rope_theta", 1e6))
            cos, sin = cos[P:], sin[P:]
        else:
            cos, sin = rope_tables(int(positions.max()) + 1, hd, c.get("rope_theta", 1e6))
            cos, sin = cos[positions], sin[positions]
        iu = torch.tensor(iu, dtype=torch.long) - P
        ia = torch.tensor(ia, dtype=torch.long) - P
        qpos, kpos = torch.arange(P, total), torch.arange(total)
        if mask is None:
            mask = kpos[None, :] <= qpos[:, None]
        elif self.cfg.get("action_bidirectional", False):
            raise ValueError("a given mask already says which actions see each other")
        if self.cfg.get("action_bidirectional", False):
            acts = torch.zeros(total, dtype=torch.bool)
            acts[torch.tensor(self.embed_where["actions"])] = True
            mask = mask | (acts[P:, None] & acts[None, :])
        kept = []
        for li, layer in enumerate(self.language_model.model.layers):
            at = layer.self_attn
            q = torch.zeros(n, heads, hd)
            k = torch.zeros(n, kv_heads, hd)
            v = torch.zeros(n, kv_heads, hd)
            for x, ids, norm, qp, kp, vp, qn, kn in (
                    (xu, iu, layer.input_layernorm, at.q_proj, at.k_proj, at.v_proj, at.q_norm, at.k_norm),
                    (xa, ia, layer.input_layernorm_mot_gen, at.q_proj_mot_gen, at.k_proj_mot_gen,
                     at.v_proj_mot_gen, at.q_norm_mot_gen, at.k_norm_mot_gen)):
                h = norm(x)
                q[ids] = qn(qp(h).view(-1, heads, hd))
                k[ids] = kn(kp(h).view(-1, kv_heads, hd))
                v[ids] = vp(h).view(-1, kv_heads, hd)
            q = q * cos[:, None] + rotate_half(q) * sin[:, None]
            k = k * cos[:, None] + rotate_half(k) * sin[:, None]
            if past is not None:
                k, v = torch.cat([past[li][0], k]), torch.cat([past[li][1], v])
            kept.append((k, v))
            group = heads // kv_heads
            kr = k.repeat_interleave(group, dim=1)
            vr = v.repeat_interleave(group, dim=1)
            scores = torch.einsum("qhd,khd->hqk", q, kr) / math.sqrt(hd)
            scores = scores.masked_fill(~mask[None], float("-inf"))
            out = torch.einsum("hqk,khd->qhd", torch.softmax(scores, dim=-1), vr).reshape(n, -1)
            xu = xu + at.o_proj(out[iu])
            xa = xa + at.o_proj_mot_gen(out[ia])
            xu = xu + layer.mlp(layer.post_attention_layernorm(xu))
            xa = xa + layer.mlp_mot_gen(layer.post_attention_layernorm_mot_gen(xa))
            if layer_outputs is not None:
                layer_outputs.append(xu)
        lm = self.language_model.model
        hu, ha = lm.norm(xu), lm.norm_mot_gen(xa)
        return (hu, ha, kept) if keep else (hu, ha)

    def run(self, text_ids, window, state, x_t, buckets, act_features=None):
        """One full-sequence forward: (latents [K, Hu], velocity [T, A])."""
        xu, iu, xa, ia, where, n = self.embed_sequence(text_ids, window, state, x_t, buckets,
                                                       act_features)
        self.embed_where = where
        hu, ha = self.mot(xu, iu, xa, ia, n)
        pos_u = {p: r for r, p in enumerate(iu)}
        pos_a = {p: r for r, p in enumerate(ia)}
        latents = hu[[pos_u[p] for p in where.get("latents", [])]]
        velocity = self.action_decoder(ha[[pos_a[p] for p in where["actions"]]])
        return latents, velocity

    # -- the same algorithm as the runtime: prefix once, then only the action rows per step

    def prefix_cache(self, text_ids, window, state):
        """Runs everything before the actions once. Returns (latents, cache) where the cache
        holds each layer's K/V of the prefix and the action positions."""
        T, A = self.cfg["action_chunk_length"], self.cfg["max_action_dim"]
        xu, iu, xa, ia, where, n = self.embed_sequence(
            text_ids, window, state, torch.zeros(T, A), torch.zeros(T, dtype=torch.long))
        self.embed_where = where
        acts = where["actions"]
        keep_a = [r for r, p in enumerate(ia) if p not in acts]
        P = acts[0]
        hu, _, kv = self.mot(xu, iu, xa[keep_a], [ia[r] for r in keep_a], P, keep=True)
        pos_u = {p: r for r, p in enumerate(iu)}
        latents = hu[[pos_u[p] for p in where.get("latents", [])]]
        return latents, {"kv": kv, "actions": acts}

    def velocity_cached(self, cache, x_t, buckets):
        xa = self.action_encoder(x_t, buckets)
        hu_dim = self.language_model.model.embed_tokens.embedding_dim
        _, ha = self.mot(torch.zeros(0, hu_dim), [], xa, cache["actions"], len(cache["actions"]),
                         past=cache["kv"])
        return self.action_decoder(ha)

    def sample_cached(self, cache, noise, steps, prefix=None):
        return self._euler(lambda x, b: self.velocity_cached(cache, x, b), noise, steps, prefix)

    def sample(self, text_ids, window, state, noise, steps, prefix=None):
        """Euler flow sampling, the whole sequence through all layers at every step."""
        return self._euler(lambda x, b: self.run(text_ids, window, state, x, b)[1], noise, steps,
                           prefix)

    # -- MPG, as the official get_action runs it (facts in src/model/mpg.h)

    def mpg_refine(self, features, pooled, directions):
        """features [T, Ha] -> refined [T, Ha]. pooled [Hu]: the clean actions' pooled LN
        embedding; directions [M, Hu] (unit rows)."""
        hu = pooled.shape[0]
        cfg = self.cfg
        state_row = torch.zeros(1, hu)  # the official code reads the expert model's state from
        suffix = torch.cat([state_row, self.action_to_vlm_proj(features)])  # the und stream: 0
        obs = self.mpg.obs_proj(suffix)
        obs_n = F.layer_norm(obs, (hu,), eps=1e-5)
        target = pooled[None].expand_as(obs_n)
        cost = 0.0
        for d in directions:
            x = torch.sort(obs_n @ d)[0]
            y = torch.sort(target @ d)[0]
            cost = cost + torch.mean((x - y) ** 2)
        gate = torch.exp(-(cost / len(directions)) / cfg.get("mpg_gate_temperature", 2.0))
        enhanced = suffix + cfg["mpg_lambda"] * self.mpg.enhancement_proj(obs * gate)
        return self.vlm_to_action_proj(enhanced[1:])

    def mpg_pool(self, actions):
        clean = self.action_encoder(actions, torch.zeros(actions.shape[0], dtype=torch.long))
        emb = self.mpg.action_proj(clean)
        return F.layer_norm(emb, (emb.shape[-1],), eps=1e-5).mean(dim=0)

    def sample_mpg(self, text_ids, window, state, noises, steps, directions, prefix=None):
        """noises[r]: pass r's noise; directions[r-1][i]: [M, Hu] unit rows for pass r, step i."""
        d = 0 if prefix is None else prefix.shape[0]
        pooled = None
        for r, noise in enumerate(noises):
            def velocity(x, b, r=r):
                feats = self.action_encoder(x, b)
                if r > 0:
                    feats = self.mpg_refine(feats, pooled, directions[r - 1][velocity.i])
                velocity.i += 1
                return self.run(text_ids, window, state, x, b, feats)[1]
            velocity.i = 0
            x = self._euler(velocity, noise, steps, prefix)
            if r + 1 < len(noises):
                pooled = self.mpg_pool(x)
        return x

    def time_buckets(self, i, steps, rows, d):
        """The official get_action's buckets for step i: int(i / steps * B) on its plain path;
        with a prefix and a checkpoint trained with training-time RTC, its RTC path, which runs
        on the bf16 model: (where(prefix, 1.0, t) * B).long() on a bf16 tensor."""
        B = self.cfg.get("num_timestep_buckets", 1000)
        rtc = self.cfg.get("use_training_time_rtc") and self.cfg.get("use_inference_prefix_overwrite")
        if d and rtc:
            t = torch.full((rows,), i / float(steps), dtype=torch.bfloat16)
            t[:d] = 1.0
            return (t * B).long()
        buckets = torch.full((rows,), int(i / float(steps) * B), dtype=torch.long)
        buckets[:d] = B
        return buckets

    def _euler(self, velocity, noise, steps, prefix):
        x = noise.clone()
        d = 0 if prefix is None else prefix.shape[0]
        dt = 1.0 / steps
        for i in range(steps):
            buckets = self.time_buckets(i, steps, x.shape[0], d)
            if d:
                x[:d] = prefix
            x = x + dt * velocity(x, buckets)
            if d:
                x[:d] = prefix
        return x


def init_random(model, seed):
    """Random weights with the runtime's init scheme (uniform, std 1/sqrt(fan_in) for matrices)."""
    g = torch.Generator().manual_seed(seed)

    def uniform(shape, mean, std):
        return mean + (torch.rand(shape, generator=g) * 2 - 1) * std * math.sqrt(3)

    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith(("ls1", "ls2")):
                p.copy_(uniform(p.shape, 0.3, 0.1 / math.sqrt(3)))
            elif p.dim() == 1 and ("norm" in name or "layernorm" in name or "mlp1.0" in name) \
                    and name.endswith("weight"):
                p.copy_(uniform(p.shape, 1.0, 0.1 / math.sqrt(3)))
            elif name.endswith("bias"):
                p.copy_(uniform(p.shape, 0.0, 0.02))
            elif name.endswith(("class_embedding", "position_embedding", "embed_tokens.weight",
                                "latent_queries", "mod_embed")):
                p.copy_(uniform(p.shape, 0.0, 0.5))
            else:
                fan_in = p[0].numel()
                p.copy_(uniform(p.shape, 0.0, 1.0 / math.sqrt(fan_in)))
