"""The trainer's packed dual-branch forward and its loss, in plain PyTorch (autograd gives the
gradients the hand-written backward must match). Written from the paper's method (DESIGN.md,
"Losses" and "Sequence, positions, mask"), not from any training code.

One sample's slots: text, obs, state (shared context), then the prior tokens [Q; a_prior] and the
posterior tokens [Z; a_post]. Positions restart at 0 for each packed sample; Z and a_post take
the positions of Q and a_prior. The mask is causal in slot order, block diagonal over samples, and
the two branches never see each other. Both branches get the same noisy actions
x_t = (1 - t) eps + t a and bucket int(1000 t); the target is a - eps.

  L = L_FM(prior) + L_FM(post) + w_align L_align + w_norm R_norm + w_rank R_rank
  L_align: mean over the last `align_layers` layers of mean((Q_l - Z_l)^2) at the latent rows
           (layer outputs, before the final norm)
  R_norm, R_rank: each the mean over the two branches of the last layer's latent states
           (all samples' K rows together; R_rank with the projection P [Hu, n])

A model without latent queries is a plain VLA: one branch [a_prior] after the context, L = L_FM
(prior) alone, no resampler (train_loss's resampler None), the other terms 0.
"""
import math

import torch


def packed_layout(samples, posterior=True):
    """samples: list of dict(text=n, obs=n, K=n, T=n). Returns dict with per-sample slot lists,
    positions, mask [S, S] (bool), und/act slot lists in row order. posterior False: the plain
    VLA's layout (no [Z; a_post])."""
    slots, pos, owner, branch = [], [], [], []  # branch: 0 context, 1 prior, 2 posterior
    out = []
    at = 0
    for si, s in enumerate(samples):
        seg = {}
        p = 0
        for name, n, br in (("text", s["text"], 0), ("obs", s["obs"], 0), ("state", 1, 0)):
            seg[name] = list(range(at, at + n))
            pos += list(range(p, p + n))
            owner += [si] * n
            branch += [br] * n
            at += n
            p += n
        c = p
        for lat, act, br in (("q", "a_prior", 1), ("z", "a_post", 2))[:2 if posterior else 1]:
            seg[lat] = list(range(at, at + s["K"]))
            pos += list(range(c, c + s["K"]))
            at += s["K"]
            seg[act] = list(range(at, at + s["T"]))
            pos += list(range(c + s["K"], c + s["K"] + s["T"]))
            at += s["T"]
            owner += [si] * (s["K"] + s["T"])
            branch += [br] * (s["K"] + s["T"])
        out.append(seg)
    S = at
    owner, branch = torch.tensor(owner), torch.tensor(branch)
    i, j = torch.arange(S)[:, None], torch.arange(S)[None, :]
    mask = (j <= i) & (owner[:, None] == owner[None, :])
    cross = ((branch[:, None] == 1) & (branch[None, :] == 2)) | ((branch[:, None] == 2) & (branch[None, :] == 1))
    mask &= ~cross
    und, act = [], []
    for seg in out:
        und += seg["text"] + seg["obs"] + seg["q"] + seg.get("z", [])
        act += seg["state"] + seg["a_prior"] + seg.get("a_post", [])
    und_order = sorted(und)
    act_order = sorted(act)
    return dict(samples=out, pos=torch.tensor(pos), mask=mask, S=S, und=und_order, act=act_order)


def mot_layers(model, xu, iu, xa, ia, pos, mask):
    """The reference MoT stack (model.mot) over given rows, positions and mask: (final-normed
    und, final-normed act, each layer's und output)."""
    outs = []
    hu, ha = model.mot(xu, iu, xa, ia, mask.shape[0], mask=mask, positions=pos, layer_outputs=outs)
    return hu, ha, outs


def rank_term(h, P):
    y = h @ P
    yh = y / y.norm(dim=1, keepdim=True)
    G = yh @ yh.T
    lam = torch.linalg.eigvalsh(G)
    lam = torch.where(lam > 1e-12 * torch.trace(G), lam, torch.zeros_like(lam))
    p = lam / lam.sum()
    # log of 1 where p = 0: an untaken branch must not carry log(0) (its 0 * inf gradient is NaN)
    safe = torch.where(p > 0, p, torch.ones_like(p))
    return (p * torch.log(safe)).sum()


def train_loss(model, resampler, batch, w):
    """batch: list of dict(text ids, frames [n_obs, Hu], future [Nf, Hu], state [Sd], a [T, A],
    eps [T, A], t (float), mask [T, A]); w: dict(align, norm, rank, tau, align_layers, P).
    Returns dict of loss terms and the total."""
    lm = model.language_model.model
    post = resampler is not None
    K = model.latent_queries.shape[0] if post else 0
    shapes = [dict(text=len(b["text"]), obs=b["frames"].shape[0], K=K, T=b["a"].shape[0])
              for b in batch]
    lay = packed_layout(shapes, post)
    und_rows, act_rows = {}, {}
    for b, seg in zip(batch, lay["samples"]):
        # Training-time RTC: the first `delay` rows are the known prefix, at t = 1, with no loss.
        d = b.get("delay", 0)
        t_rows = torch.full((b["a"].shape[0], 1), float(b["t"]))
        t_rows[:d] = 1.0
        x_t = (1 - t_rows) * b["eps"] + t_rows * b["a"]
        bucket = (t_rows[:, 0].double() * 1000).long()
        enc = model.action_encoder(x_t, bucket)
        for s, row in zip(seg["text"], lm.embed_tokens(torch.tensor(b["text"]))):
            und_rows[s] = row
        for s, row in zip(seg["obs"], b["frames"]):
            und_rows[s] = row
        if post:
            for s, row in zip(seg["q"], model.latent_queries):
                und_rows[s] = row
            for s, row in zip(seg["z"], resampler(b["future"])):
                und_rows[s] = row
        act_rows[seg["state"][0]] = model.proprio_encoder_robot(b["state"][None])[0]
        for key in ("a_prior", "a_post")[:2 if post else 1]:
            for s, row in zip(seg[key], enc):
                act_rows[s] = row
    xu = torch.stack([und_rows[s] for s in lay["und"]])
    xa = torch.stack([act_rows[s] for s in lay["act"]])
    hu, ha, layer_outs = mot_layers(model, xu, lay["und"], xa, lay["act"], lay["pos"], lay["mask"])
    urow = {s: r for r, s in enumerate(lay["und"])}
    arow = {s: r for r, s in enumerate(lay["act"])}
    v = {}
    for key in ("a_prior", "a_post")[:2 if post else 1]:
        rows = [arow[s] for seg in lay["samples"] for s in seg[key]]
        v[key] = model.action_decoder(ha[rows])
    u = torch.cat([b["a"] - b["eps"] for b in batch])
    m = torch.cat([b["mask"] * (torch.arange(b["a"].shape[0]) >= b.get("delay", 0))[:, None]
                   for b in batch])
    fm = {k: (m * (v[k] - u) ** 2).sum() / (m.sum() + 1e-8) for k in v}
    if not post:
        zero = torch.zeros(())
        return dict(fm_prior=fm["a_prior"], fm_post=zero, align=zero, norm=zero, rank=zero,
                    total=fm["a_prior"])
    qrows = [urow[s] for seg in lay["samples"] for s in seg["q"]]
    zrows = [urow[s] for seg in lay["samples"] for s in seg["z"]]
    L = w["align_layers"]
    align = sum(((o[qrows] - o[zrows]) ** 2).mean() for o in layer_outs[-L:]) / L
    last = layer_outs[-1]
    norm = 0.5 * sum((torch.relu(w["tau"] - last[r].norm(dim=1)) ** 2).mean() for r in (qrows, zrows))
    rank = 0.5 * sum(rank_term(last[r], w["P"]) for r in (qrows, zrows))
    total = fm["a_prior"] + fm["a_post"] + w["align"] * align + w["norm"] * norm + w["rank"] * rank
    return dict(fm_prior=fm["a_prior"], fm_post=fm["a_post"], align=align, norm=norm, rank=rank,
                total=total)


def future_encoder(model):
    """A frozen copy of the context ViT and connector (the posterior's future encoder)."""
    import copy
    vit, conn = copy.deepcopy(model.vit_model), copy.deepcopy(model.connector)
    for p in list(vit.parameters()) + list(conn.parameters()):
        p.requires_grad_(False)
    return vit, conn


def encode(model, vit, conn, clip):
    """A clip (the model's tubelet of frames [3, S, S], oldest first) through a copy of the ViT
    and connector: InternViT's output without CLS, V-JEPA's final-normed."""
    from model import pixel_shuffle
    x = vit(torch.stack(clip, dim=1)[None]) if model.vjepa else vit(clip[0][None])[:, 1:]
    g = int(x.shape[1] ** 0.5)
    shuffled = pixel_shuffle(x.reshape(1, g, g, -1))
    return conn.mlp1(shuffled.reshape(1, -1, shuffled.shape[-1]))[0]


def tubelets(images, t, views):
    """bh07_train.h's order: images oldest first, then by view; view c's consecutive t frames
    j*t .. j*t+t-1 are one clip, placed at j * views + c (the runtime window's order)."""
    if t == 1:
        return [[img] for img in images]
    return [[images[((i // views) * t + k) * views + i % views] for k in range(t)]
            for i in range(len(images) // t)]


def hf_cosine_with_min_lr(step, warmup, total, base, min_lr):
    """transformers' get_cosine_with_min_lr_schedule_with_warmup, as a multiplier of base."""
    if step < warmup:
        return step / max(1, warmup)
    progress = (step - warmup) / max(1, total - warmup)
    factor = 0.5 * (1.0 + math.cos(math.pi * 0.5 * 2.0 * progress))
    rate = min_lr / base
    return max(0.0, factor * (1 - rate) + rate)


def ref_train(model, res, fut, batch, w, steps, lr, wd, clip, warmup_steps=2000, min_lr=1e-7):
    """The trainer's loop in PyTorch: every step the same batch (images in, frames and future
    tokens encoded), the loss of train_loss, torch.optim.AdamW (decay on >= 2-D tensors),
    clip_grad_norm_, transformers' cosine schedule. Returns the per-step loss totals."""
    params = [p for p in list(model.parameters()) + list(res.parameters()) if p.requires_grad]
    decay = [p for p in params if p.dim() >= 2]
    rest = [p for p in params if p.dim() < 2]
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": wd},
                             {"params": rest, "weight_decay": 0.0}], lr=lr, betas=(0.9, 0.999),
                            eps=1e-8, foreach=False)
    warmup = min(0.05 * steps, warmup_steps)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: hf_cosine_with_min_lr(k, warmup, steps, lr, min_lr))
    vit, conn = fut
    t, views = model.tubelet, model.cfg.get("num_views", 1)
    totals = []
    for _ in range(steps):
        opt.zero_grad()
        step_batch = []
        for b in batch:
            frames = torch.cat([model.encode_tubelet(c)[0] for c in tubelets(b["images"], t, views)])
            future = torch.cat([encode(model, vit, conn, c)
                                for c in tubelets(b["future_images"], t, views)])
            step_batch.append(dict(b, frames=frames, future=future))
        terms = train_loss(model, res, step_batch, w)
        terms["total"].backward()
        torch.nn.utils.clip_grad_norm_(params, clip)
        opt.step()
        sched.step()
        totals.append(float(terms["total"]))
    return totals
