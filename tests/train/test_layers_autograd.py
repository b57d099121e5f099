"""The trainer's forward/backward pieces (src/train/) against PyTorch autograd, each bitwise the
same with 1 and 3 threads:
  * single layers and losses: autograd in float64 on the same f32 inputs, rel L2 <= 1e-5, and
    float64 finite differences for R_norm and R_rank;
  * the optimiser: 20 steps of torch.optim.AdamW with the official schedule and clipping;
  * composed blocks (the heads, two MoT layers, the ViT and connector): the reference model of
    tests/reference/model.py in f32 autograd, rel L2 <= 1e-4 per tensor (the trainer issue's
    tiny bar)."""
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

TOOL = os.environ.get("BH07_TRAIN_GRADCHECK")
WORK = Path(os.environ.get("BH07_WORKDIR", "/tmp/bh07_train_layers"))


def rel(a, b):
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-30))


def run(op, dims, inputs, threads=2):
    d = WORK / op
    d.mkdir(parents=True, exist_ok=True)
    for f in d.glob("out_*.f32"):
        f.unlink()
    for name, a in inputs.items():
        a.tofile(d / f"{name}.bin")
    (d / "manifest.json").write_text(json.dumps(dims))
    subprocess.run([TOOL, op, str(d), str(threads)], check=True)
    return {f.stem[4:]: np.fromfile(f, dtype=np.float32) for f in d.glob("out_*.f32")}


def check(op, dims, inputs, ref, bar=1e-5, per_tensor=True):
    """ref: name -> reference tensor; every one must match within bar, and the thread count must
    not change a bit. Returns the worst relative error."""
    out = run(op, dims, inputs, threads=1)
    again = run(op, dims, inputs, threads=3)
    worst = 0.0
    for name, want in ref.items():
        got = out[name]
        w = want.detach().double().numpy().reshape(-1)
        if np.linalg.norm(w) < 1e-5:
            # Zero in exact arithmetic (e.g. a key bias: it shifts every score of a query alike,
            # which softmax ignores); both sides then hold rounding noise, compared absolutely.
            assert np.linalg.norm(got) < 1e-4, f"{op} {name}: {np.linalg.norm(got)} vs ~0"
            assert np.array_equal(got, again[name]), f"{op} {name} depends on the thread count"
            continue
        err = rel(got, w)
        if err > bar:
            print(f"  {op} {name}: rel L2 {err:.2e}")
        worst = max(worst, err)
        if per_tensor:
            print(f"{op:16s} {name:4s} rel L2 {err:.2e}")
        assert np.array_equal(got, again[name]), f"{op} {name} depends on the thread count"
    assert worst <= bar, f"{op}: worst rel L2 {worst} over {bar}"
    if not per_tensor:
        print(f"{op}: {len(ref)} tensors, worst rel L2 {worst:.2e}")
    return worst


def f32(rng, *shape, scale=1.0):
    return (rng.standard_normal(shape) * scale).astype(np.float32)


def t64(a, grad=True):
    return torch.tensor(a, dtype=torch.float64, requires_grad=grad)


@pytest.fixture(autouse=True)
def need_tool():
    if not TOOL:
        pytest.skip("BH07_TRAIN_GRADCHECK not set (run through ctest)")


def test_linear():
    rng = np.random.default_rng(1)
    M, K, N = 13, 37, 29
    x, W, b, dy = f32(rng, M, K), f32(rng, N, K, scale=0.2), f32(rng, N), f32(rng, M, N)
    tx, tW, tb = t64(x), t64(W), t64(b)
    y = F.linear(tx, tW, tb)
    y.backward(torch.tensor(dy, dtype=torch.float64))
    check("linear", dict(M=M, K=K, N=N), dict(x=x, W=W, b=b, dy=dy),
          dict(y=y, dx=tx.grad, dW=tW.grad, db=tb.grad))


@pytest.mark.parametrize("op", ["rmsnorm", "layernorm", "layernorm_plain"])
def test_norms(op):
    rng = np.random.default_rng(2)
    M, K, eps = 11, 48, 1e-6
    x = f32(rng, M, K, scale=3.0) + 0.5
    w, b, dy = 1 + f32(rng, K, scale=0.1), f32(rng, K, scale=0.1), f32(rng, M, K)
    tx, tw, tb = t64(x), t64(w), t64(b)
    if op == "rmsnorm":
        y = tx * torch.rsqrt((tx * tx).mean(-1, keepdim=True) + eps) * tw
    elif op == "layernorm":
        y = F.layer_norm(tx, (K,), tw, tb, eps)
    else:
        y = F.layer_norm(tx, (K,), None, None, eps)
    y.backward(torch.tensor(dy, dtype=torch.float64))
    ref = dict(y=y, dx=tx.grad)
    if op != "layernorm_plain":
        ref["dw"] = tw.grad
    if op == "layernorm":
        ref["db"] = tb.grad
    check(op, dict(M=M, K=K, eps=eps), dict(x=x, w=w, b=b, dy=dy), ref)


def test_swiglu_and_gelu():
    rng = np.random.default_rng(3)
    g, u, dy = f32(rng, 300, scale=3), f32(rng, 300), f32(rng, 300)
    tg, tu = t64(g), t64(u)
    h = F.silu(tg) * tu
    h.backward(torch.tensor(dy, dtype=torch.float64))
    check("swiglu", {}, dict(g=g, u=u, dy=dy), dict(y=h, dg=tg.grad, du=tu.grad))
    tx = t64(g)
    y = F.gelu(tx)
    y.backward(torch.tensor(dy, dtype=torch.float64))
    check("gelu", {}, dict(x=g, dy=dy), dict(y=y, dx=tx.grad))


def test_rope():
    rng = np.random.default_rng(4)
    S, H, D, P = 9, 3, 16, 40
    pos = rng.integers(0, P, size=S).astype(np.int32)
    ang = np.arange(P)[:, None] * (1e6 ** (-np.arange(0, D, 2) / D))[None]
    cos, sin = np.cos(ang).astype(np.float32), np.sin(ang).astype(np.float32)
    x, dy = f32(rng, S, H, D), f32(rng, S, H, D)
    tx = t64(x)
    c = torch.tensor(cos[pos], dtype=torch.float64)[:, None]
    s = torch.tensor(sin[pos], dtype=torch.float64)[:, None]
    x1, x2 = tx[..., :D // 2], tx[..., D // 2:]
    y = torch.cat([x1 * c - x2 * s, x2 * c + x1 * s], -1)
    y.backward(torch.tensor(dy, dtype=torch.float64))
    check("rope", dict(S=S, H=H, D=D), dict(x=x, dy=dy, cos=cos, sin=sin, pos=pos),
          dict(y=y, dx=tx.grad))


def attention_ref(q, k, v, mask, H, Hk, D):
    Sq, Sk = mask.shape
    qh = q.view(Sq, H, D).transpose(0, 1)
    kh = k.view(Sk, Hk, D).transpose(0, 1).repeat_interleave(H // Hk, 0)
    vh = v.view(Sk, Hk, D).transpose(0, 1).repeat_interleave(H // Hk, 0)
    scores = qh @ kh.transpose(1, 2) / np.sqrt(D)
    scores = scores.masked_fill(~torch.tensor(mask, dtype=torch.bool)[None], float("-inf"))
    return (torch.softmax(scores, -1) @ vh).transpose(0, 1).reshape(Sq, H * D)


@pytest.mark.parametrize("cross", [False, True])
def test_attention_with_gqa_and_a_packed_mask(cross):
    rng = np.random.default_rng(5)
    H, Hk, D = 4, 2, 8
    if cross:  # 5 queries over 12 keys, each query sees a random half (at least one)
        Sq, Sk = 5, 12
        mask = (rng.random((Sq, Sk)) < 0.5).astype(np.uint8)
        mask[np.arange(Sq), rng.integers(0, Sk, Sq)] = 1
    else:  # two packed samples (block diagonal), causal inside each, and a bidirectional pair
        Sq = Sk = 12
        mask = np.zeros((Sq, Sk), dtype=np.uint8)
        for a, b in ((0, 7), (7, 12)):
            for i in range(a, b):
                mask[i, a:i + 1] = 1
        mask[3, 4] = 1
    q, k, v = f32(rng, Sq, H * D), f32(rng, Sk, Hk * D), f32(rng, Sk, Hk * D)
    dy = f32(rng, Sq, H * D)
    tq, tk, tv = t64(q), t64(k), t64(v)
    out = attention_ref(tq, tk, tv, mask, H, Hk, D)
    out.backward(torch.tensor(dy, dtype=torch.float64))
    check("attention", dict(Sq=Sq, Sk=Sk, H=H, Hk=Hk, D=D),
          dict(q=q, k=k, v=v, dy=dy, mask=mask), dict(y=out, dq=tq.grad, dk=tk.grad, dv=tv.grad))


# ---------------------------------------------------------------------------------- losses

def flow_ref(v, u, m):
    return (m * (v - u) ** 2).sum() / (m.sum() + 1e-8)


def norm_ref(h, tau):
    return (torch.relu(tau - h.norm(dim=1)) ** 2).mean()


def rank_ref(h, P):
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from train_ref import rank_term
    return rank_term(h, P)


def finite_differences(f, x, h=1e-6):
    """Central differences of a float64 function at every element of x (numpy)."""
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        xp, xm = x.copy(), x.copy()
        xp[idx] += h
        xm[idx] -= h
        g[idx] = (f(xp) - f(xm)) / (2 * h)
    return g


def test_flow_and_align_losses():
    rng = np.random.default_rng(6)
    v, u = f32(rng, 8, 20), f32(rng, 8, 20)
    m = (rng.random((8, 20)) > 0.3).astype(np.float32)
    tv, tu = t64(v), t64(u, grad=False)
    L = flow_ref(tv, tu, torch.tensor(m, dtype=torch.float64))
    L.backward()
    check("flow_loss", {}, dict(a=v, b=u, m=m), dict(value=L.reshape(1), da=tv.grad))
    p, q = f32(rng, 4, 16), f32(rng, 4, 16)
    tp, tq = t64(p), t64(q)
    L = ((tp - tq) ** 2).mean()
    L.backward()
    check("align", {}, dict(a=p, b=q), dict(value=L.reshape(1), da=tp.grad, db=tq.grad))


def test_norm_regulariser_against_autograd_and_finite_differences():
    rng = np.random.default_rng(7)
    M, D, tau = 10, 12, 3.5
    h = f32(rng, M, D)  # norms around sqrt(12) = 3.46: some rows inside tau, some outside
    th = t64(h)
    L = norm_ref(th, tau)
    L.backward()
    check("norm_reg", dict(M=M, D=D, tau=tau), dict(h=h), dict(value=L.reshape(1), dh=th.grad))
    fd = finite_differences(lambda x: float(norm_ref(torch.tensor(x), tau)), h.astype(np.float64))
    got = run("norm_reg", dict(M=M, D=D, tau=tau), dict(h=h))["dh"]
    err = rel(got, fd.reshape(-1))
    print(f"norm_reg finite differences rel L2 {err:.2e}")
    assert err <= 1e-5


@pytest.mark.parametrize("M,n", [(6, 8), (12, 5)])  # full rank, and more rows than dimensions
def test_rank_regulariser_against_autograd_and_finite_differences(M, n):
    rng = np.random.default_rng(8)
    D = 16
    h = f32(rng, M, D)
    P = f32(rng, D, n, scale=1 / np.sqrt(n))
    th = t64(h)
    L = rank_ref(th, torch.tensor(P, dtype=torch.float64))
    L.backward()
    inputs = dict(h=h, P=P)
    check("rank_reg", dict(M=M, D=D, n=n), inputs, dict(value=L.reshape(1), dh=th.grad))
    fd = finite_differences(
        lambda x: float(rank_ref(torch.tensor(x), torch.tensor(P, dtype=torch.float64))),
        h.astype(np.float64))
    got = run("rank_reg", dict(M=M, D=D, n=n), inputs)["dh"]
    err = rel(got, fd.reshape(-1))
    print(f"rank_reg finite differences rel L2 {err:.2e}")
    assert err <= 1e-5


# ---------------------------------------------------------------------------------- optimiser

def test_adamw_schedule_and_clipping_against_torch():
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from train_ref import hf_cosine_with_min_lr
    rng = np.random.default_rng(9)
    steps, lr, wd, clip = 20, 1e-2, 0.1, 1.0
    warmup = min(0.05 * steps, 2000)  # the official rule: 1 step here
    W, b = f32(rng, 6, 5), f32(rng, 5)
    tW, tb = f32(rng, 6, 5), f32(rng, 5)
    pW, pb = torch.tensor(W, requires_grad=True), torch.tensor(b, requires_grad=True)
    opt = torch.optim.AdamW([{"params": [pW], "weight_decay": wd},
                             {"params": [pb], "weight_decay": 0.0}],
                            lr=lr, betas=(0.9, 0.999), eps=1e-8, foreach=False)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: hf_cosine_with_min_lr(k, warmup, steps, lr, 1e-7))
    lrs = []
    for _ in range(steps):
        opt.zero_grad()
        pW.grad = pW.detach() - torch.tensor(tW)
        pb.grad = pb.detach() - torch.tensor(tb)
        torch.nn.utils.clip_grad_norm_([pW, pb], clip)
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    out = run("adamw", dict(steps=steps, warmup=2000, lr=lr, wd=wd, clip=clip),
              dict(W=W, b=b, tW=tW, tb=tb))
    for name, got, want in (("W", out["W"], pW.detach().numpy()), ("b", out["b"], pb.detach().numpy()),
                            ("lr", out["lr"], np.array(lrs, dtype=np.float32))):
        err = rel(got, want.reshape(-1))
        print(f"adamw {name} after {steps} steps: rel L2 {err:.2e}")
        assert err <= 1e-6, (name, err)


# ---------------------------------------------------------------------------------- MoT stack

def test_mot_stack_against_the_reference_model():
    """Two MoT layers and the final norms of the tiny reference model (tests/reference/model.py,
    the runtime's proven forward), over a sequence where the action expert's rows sit between
    the understanding rows; every weight's gradient and both experts' input gradients."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from model import BeingH07, init_random, rope_tables
    from presets import config_for
    cfg = config_for("tiny")
    model = BeingH07(cfg)
    init_random(model, 3)
    lm = model.language_model.model
    c = cfg["llm_config"]
    H, Hk, D = c["num_attention_heads"], c["num_key_value_heads"], c["head_dim"]
    S = 14
    ia = [5, 10, 11, 12, 13]
    iu = [i for i in range(S) if i not in ia]
    rng = np.random.default_rng(10)
    xu = torch.tensor(f32(rng, len(iu), c["hidden_size"]), requires_grad=True)
    xa = torch.tensor(f32(rng, len(ia), c["expert_config"]["hidden_size"]), requires_grad=True)
    hu, ha = model.mot(xu, iu, xa, ia, S)
    dyu, dya = f32(rng, *hu.shape), f32(rng, *ha.shape)
    ((hu * torch.tensor(dyu)).sum() + (ha * torch.tensor(dya)).sum()).backward()

    cos, sin = rope_tables(S, D, c.get("rope_theta", 1e6))
    inputs = dict(x0=xu.detach().numpy(), x1=xa.detach().numpy(), dy0=dyu, dy1=dya,
                  slot0=np.array(iu, np.int32), slot1=np.array(ia, np.int32),
                  pos=np.arange(S, dtype=np.int32), cos=cos[:, :D // 2].numpy().copy(),
                  sin=sin[:, :D // 2].numpy().copy(),
                  mask=np.tril(np.ones((S, S), np.uint8)),
                  final0=lm.norm.weight.detach().numpy(), final1=lm.norm_mot_gen.weight.detach().numpy())
    ref = dict(y0=hu, y1=ha, dx0=xu.grad, dx1=xa.grad, final0=lm.norm.weight.grad,
               final1=lm.norm_mot_gen.weight.grad)
    for l, layer in enumerate(lm.layers):
        at = layer.self_attn
        for e, sfx in ((0, ""), (1, "_mot_gen")):
            mods = dict(in_norm=getattr(layer, "input_layernorm" + sfx),
                        q=getattr(at, "q_proj" + sfx), k=getattr(at, "k_proj" + sfx),
                        v=getattr(at, "v_proj" + sfx), o=getattr(at, "o_proj" + sfx),
                        q_norm=getattr(at, "q_norm" + sfx), k_norm=getattr(at, "k_norm" + sfx),
                        post_norm=getattr(layer, "post_attention_layernorm" + sfx),
                        gate=getattr(layer, "mlp" + sfx).gate_proj,
                        up=getattr(layer, "mlp" + sfx).up_proj,
                        down=getattr(layer, "mlp" + sfx).down_proj)
            for name, mod in mods.items():
                key = f"L{l}E{e}_{name}"
                inputs[key] = mod.weight.detach().numpy()
                ref[key] = mod.weight.grad
    dims = dict(S=S, H=H, Hk=Hk, D=D, eps=c["rms_norm_eps"], L=len(lm.layers),
                Mu=len(iu), Wu=c["hidden_size"], Fu=c["intermediate_size"],
                Ma=len(ia), Wa=c["expert_config"]["hidden_size"],
                Fa=c["expert_config"]["intermediate_size"])
    # f32 against f32 autograd through two layers: the tiny bar, 1e-4
    check("mot", dims, inputs, ref, bar=1e-4, per_tensor=False)


def test_heads_against_the_reference_model():
    """The state encoder, action encoder (with its timestep sinusoid) and action decoder of the
    tiny reference model, gradients of every weight and input."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from model import BeingH07, init_random
    from presets import config_for
    cfg = config_for("tiny")
    model = BeingH07(cfg)
    init_random(model, 4)
    rng = np.random.default_rng(11)
    T, A, Sd = cfg["action_chunk_length"], cfg["max_action_dim"], cfg["max_state_dim"]
    Ha = cfg["llm_config"]["expert_config"]["hidden_size"]
    state = torch.tensor(f32(rng, 1, Sd), requires_grad=True)
    x = torch.tensor(f32(rng, T, A), requires_grad=True)
    h = torch.tensor(f32(rng, T, Ha), requires_grad=True)
    bucket = np.array([0, 250, 500, 750, 999, 1000, 3, 17][:T], dtype=np.int32)
    ys = model.proprio_encoder_robot(state)
    ye = model.action_encoder(x, torch.tensor(bucket, dtype=torch.long))
    yd = model.action_decoder(h)
    dys, dye, dyd = f32(rng, *ys.shape), f32(rng, *ye.shape), f32(rng, *yd.shape)
    ((ys * torch.tensor(dys)).sum() + (ye * torch.tensor(dye)).sum()
     + (yd * torch.tensor(dyd)).sum()).backward()
    mods = dict(s1=model.proprio_encoder_robot.layer1, s2=model.proprio_encoder_robot.layer2,
                e1=model.action_encoder.W1, e2=model.action_encoder.W2, e3=model.action_encoder.W3,
                d1=model.action_decoder.layer1, d2=model.action_decoder.layer2)
    inputs = dict(state=state.detach().numpy(), x=x.detach().numpy(), h=h.detach().numpy(),
                  bucket=bucket, dys=dys, dye=dye, dyd=dyd)
    ref = dict(ys=ys, ye=ye, yd=yd, dstate=state.grad, dx=x.grad, dh=h.grad)
    for k, m in mods.items():
        inputs[k + "w"], inputs[k + "b"] = m.weight.detach().numpy(), m.bias.detach().numpy()
        ref[k + "w"], ref[k + "b"] = m.weight.grad, m.bias.grad
    check("heads", dict(T=T, A=A, Sd=Sd, Ha=Ha), inputs, ref, bar=1e-4)


def vision_dims(cfg, **layout):
    """The gradcheck tool's manifest for a config's ViT and connector (layout: V-JEPA's keys)."""
    v = cfg["vit_config"]
    return dict(S=v["image_size"], p=v["patch_size"], D=v["hidden_size"],
                F=v["intermediate_size"], heads=v["num_attention_heads"],
                layers=v["num_hidden_layers"], Hu=cfg["llm_config"]["hidden_size"],
                ln_eps=v.get("layer_norm_eps", 1e-6),
                conn_eps=cfg.get("connector_layer_norm_eps", 1e-5), **layout)


def test_vision_and_connector_against_the_reference_model():
    """The tiny model's ViT (CLS, positions, 2 layers with layer scale), pixel shuffle and
    connector: every weight's gradient and the image's."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from model import BeingH07, init_random
    from presets import config_for
    cfg = config_for("tiny")
    model = BeingH07(cfg)
    init_random(model, 5)
    v = cfg["vit_config"]
    rng = np.random.default_rng(12)
    img = torch.tensor(f32(rng, 3, v["image_size"], v["image_size"]), requires_grad=True)
    tokens, _ = model.encode_frame(img)
    dy = f32(rng, *tokens.shape)
    (tokens * torch.tensor(dy)).sum().backward()
    vm, emb = model.vit_model, model.vit_model.embeddings
    conn = model.connector.mlp1
    params = dict(cls=emb.class_embedding, patch_w=emb.patch_embedding.weight,
                  patch_b=emb.patch_embedding.bias, pos=emb.position_embedding,
                  cln_w=conn[0].weight, cln_b=conn[0].bias, c1w=conn[1].weight, c1b=conn[1].bias,
                  c2w=conn[3].weight, c2b=conn[3].bias)
    for l, layer in enumerate(vm.encoder.layers):
        for k, prm in dict(n1w=layer.norm1.weight, n1b=layer.norm1.bias, qkvw=layer.attn.qkv.weight,
                           qkvb=layer.attn.qkv.bias, projw=layer.attn.proj.weight,
                           projb=layer.attn.proj.bias, ls1=layer.ls1, n2w=layer.norm2.weight,
                           n2b=layer.norm2.bias, fc1w=layer.mlp.fc1.weight, fc1b=layer.mlp.fc1.bias,
                           fc2w=layer.mlp.fc2.weight, fc2b=layer.mlp.fc2.bias,
                           ls2=layer.ls2).items():
            params[f"L{l}_{k}"] = prm
    inputs = {k: p.detach().numpy() for k, p in params.items()}
    inputs.update(image=img.detach().numpy(), dy=dy)
    ref = {k: p.grad for k, p in params.items()}
    ref.update(y=tokens, dimage=img.grad)
    check("vision", vision_dims(cfg), inputs, ref, bar=1e-4, per_tensor=False)


@pytest.mark.parametrize("side", [64, 96])
def test_vjepa_vision_and_connector_against_the_reference_model(side):
    """The paper's V-JEPA 2.1 encoder (tiny_vjepa): a tubelet of two frames through the 3-D patch
    conv, modality embedding, 2 blocks with 3-D RoPE (interpolated from the 16 x 16 grid, some
    head dimensions unrotated), the final LayerNorm, pixel shuffle and connector: every weight's
    gradient and both frames'. At the model's side and at another (the same weights on a 6 x 6
    grid: what the frozen future encoder does at its own resolution)."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from model import BeingH07, init_random
    from presets import config_for
    cfg = config_for("tiny_vjepa")
    cfg["vit_config"]["image_size"] = side
    model = BeingH07(cfg)
    init_random(model, 6)
    v = cfg["vit_config"]
    rng = np.random.default_rng(13)
    clip = torch.tensor(f32(rng, 2, 3, v["image_size"], v["image_size"]), requires_grad=True)
    tokens, _ = model.encode_tubelet([clip[0], clip[1]])
    dy = f32(rng, *tokens.shape)
    (tokens * torch.tensor(dy)).sum().backward()
    vm, conn = model.vit_model, model.connector.mlp1
    params = dict(patch_w=vm.patch_embed.proj.weight, patch_b=vm.patch_embed.proj.bias,
                  modality=vm.video_mod_embed, fn_w=vm.norms_block[3].weight,
                  fn_b=vm.norms_block[3].bias, cln_w=conn[0].weight, cln_b=conn[0].bias,
                  c1w=conn[1].weight, c1b=conn[1].bias, c2w=conn[3].weight, c2b=conn[3].bias)
    for l, blk in enumerate(vm.blocks):
        for k, prm in dict(n1w=blk.norm1.weight, n1b=blk.norm1.bias, qkvw=blk.attn.qkv.weight,
                           qkvb=blk.attn.qkv.bias, projw=blk.attn.proj.weight,
                           projb=blk.attn.proj.bias, n2w=blk.norm2.weight, n2b=blk.norm2.bias,
                           fc1w=blk.mlp.fc1.weight, fc1b=blk.mlp.fc1.bias,
                           fc2w=blk.mlp.fc2.weight, fc2b=blk.mlp.fc2.bias).items():
            params[f"L{l}_{k}"] = prm
    inputs = {k: p.detach().numpy() for k, p in params.items()}
    inputs.update(image=clip.detach().numpy(), dy=dy)
    ref = {k: p.grad for k, p in params.items()}
    ref.update(y=tokens, dimage=clip.grad)
    dims = vision_dims(cfg, vjepa=1, t=v["tubelet_size"], modality=1, rope_grid=16)
    check("vision", dims, inputs, ref, bar=1e-4, per_tensor=False)


def test_resampler_against_its_reference():
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from posterior import Resampler
    torch.manual_seed(0)
    K, Nf, Hu, heads, Fr, blocks = 4, 10, 32, 4, 48, 2
    r = Resampler(K, Hu, heads, Fr, blocks)
    with torch.no_grad():
        for name, prm in r.named_parameters():  # LayerNorm weights near 1, the rest random
            prm.copy_(torch.randn_like(prm) * 0.3 + (1.0 if name.endswith("ln_q.weight") or
                                                     ".ln_" in name and "weight" in name else 0.0))
        r.queries.copy_(torch.randn(K, Hu))
    rng = np.random.default_rng(13)
    future = torch.tensor(f32(rng, Nf, Hu), requires_grad=True)
    Z = r(future)
    dy = f32(rng, *Z.shape)
    (Z * torch.tensor(dy)).sum().backward()
    named = dict(r.named_parameters())
    inputs = {k: p.detach().numpy() for k, p in named.items()}
    inputs.update(future=future.detach().numpy(), dy=dy)
    ref = {k: p.grad for k, p in named.items()}
    ref.update(y=Z, dfuture=future.grad)
    check("resampler", dict(K=K, Nf=Nf, Hu=Hu, heads=heads, Fr=Fr, blocks=blocks), inputs, ref,
          bar=1e-4, per_tensor=False)


# ---------------------------------------------------------------------------------- the step

def random_resampler(res):
    """Random weights: LayerNorm weights near 1, everything else N(0, 0.2), queries N(0, 1)."""
    with torch.no_grad():
        for name, prm in res.named_parameters():
            prm.copy_(torch.randn_like(prm) * 0.2 + (1.0 if ".ln_" in name and "weight" in name else 0.0))
        res.queries.copy_(torch.randn_like(res.queries))
        res.ln_out.weight.fill_(1.0)


@pytest.mark.parametrize("preset,rtc", [("tiny", False), ("tiny", True), ("wide1", False),
                                        ("tiny-plain", False)])
def test_packed_dual_branch_step_against_the_reference(preset, rtc):
    """Two packed samples through the whole policy step of tests/reference/train_ref.py (the
    tiny model with two MoT layers, or the wide widths with one, a one-block resampler, every
    loss term on; or tiny without latent queries, the plain VLA's single branch): the loss terms
    and every parameter's gradient, plus the frame tokens' gradients for the vision backward.
    Bars: the issue's, 1e-4 on tiny and 1e-3 on wide-1."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from model import BeingH07, init_random
    from posterior import Resampler
    from presets import config_for
    from train_ref import train_loss
    plain = preset == "tiny-plain"
    cfg = config_for("wide" if preset == "wide1" else "tiny")
    if plain:
        cfg["num_latent_queries"] = 0
    if preset == "wide1":
        cfg["llm_config"]["num_hidden_layers"] = cfg["vit_config"]["num_hidden_layers"] = 1
    model = BeingH07(cfg)
    init_random(model, 6)
    c, e = cfg["llm_config"], cfg["llm_config"]["expert_config"]
    Hu, K, T, A, Sd = c["hidden_size"], cfg["num_latent_queries"], cfg["action_chunk_length"], \
        cfg["max_action_dim"], cfg["max_state_dim"]
    torch.manual_seed(1)
    r_heads, r_Fr = (16, 2 * Hu) if preset == "wide1" else (4, 96)
    res = None if plain else Resampler(K, Hu, r_heads, r_Fr, 1)
    if res is not None:
        random_resampler(res)
    rng = np.random.default_rng(14)
    batch = []
    for i, (n_text, n_obs, nf, t) in enumerate(((3, 4, 6, 0.37), (5, 8, 4, 0.81))):
        mask = (rng.random((T, A)) < 0.8).astype(np.float32)
        batch.append(dict(delay=(3 if i == 1 else 0) if rtc else 0,
                          text=[int(x) for x in rng.integers(0, c["vocab_size"], n_text)],
                          frames=torch.tensor(f32(rng, n_obs, Hu), requires_grad=True),
                          future=torch.tensor(f32(rng, nf, Hu)), state=torch.tensor(f32(rng, Sd)),
                          a=torch.tensor(f32(rng, T, A)), eps=torch.tensor(f32(rng, T, A)), t=t,
                          mask=torch.tensor(mask)))
    n = 6 if preset == "tiny" else 16  # tiny: 8 rows over 6 dimensions, a rank-deficient Gram
    P = torch.tensor(f32(rng, Hu, n) / np.sqrt(n))
    tau = 9.0 if preset == "tiny" else 50.0
    w = dict(align=0.3, norm=0.2, rank=0.1, tau=tau, align_layers=min(2, c["num_hidden_layers"]), P=P)
    terms = train_loss(model, res, batch, w)
    terms["total"].backward()
    assert plain or float(terms["norm"]) > 0, "tau below every latent norm: R_norm would test nothing"

    params = {k: p for k, p in model.named_parameters()}
    if res is not None:
        params.update({"posterior.resampler." + k: p for k, p in res.named_parameters()})
    inputs = {k: p.detach().numpy() for k, p in params.items()}
    for i, b in enumerate(batch):
        inputs.update({f"text{i}": np.array(b["text"], np.int32), f"frames{i}": b["frames"].detach().numpy(),
                       f"future{i}": b["future"].numpy(), f"state{i}": b["state"].numpy(),
                       f"a{i}": b["a"].numpy(), f"eps{i}": b["eps"].numpy(), f"mask{i}": b["mask"].numpy(),
                       f"t{i}": np.array([b["t"]], np.float32)})
    inputs["P"] = P.numpy()
    dims = dict(Hu=Hu, Ha=e["hidden_size"], Fu=c["intermediate_size"], Fa=e["intermediate_size"],
                H=c["num_attention_heads"], Hk=c["num_key_value_heads"], D=c["head_dim"],
                L=c["num_hidden_layers"], K=K, T=T, A=A, Sd=Sd, eps=c["rms_norm_eps"],
                theta=c["rope_theta"], r_heads=r_heads, r_Fr=r_Fr, r_blocks=1, B=len(batch),
                vocab=c["vocab_size"], w_align=w["align"], w_norm=w["norm"], w_rank=w["rank"],
                tau=w["tau"], align_layers=w["align_layers"], n=n,
                **{f"delay{i}": b["delay"] for i, b in enumerate(batch)})
    # Every parameter the step reaches (the vision and lm_head tensors are not in it, and the
    # understanding stream's final norm feeds no loss term).
    ref = {k: p.grad for k, p in params.items() if p.grad is not None}
    ref["terms"] = torch.stack([terms[k] for k in ("fm_prior", "fm_post", "align", "norm", "rank", "total")])
    for i, b in enumerate(batch):
        ref[f"dframes{i}"] = b["frames"].grad
    print("loss terms:", {k: round(float(v), 6) for k, v in terms.items()})
    check("policy", dims, inputs, ref, bar=1e-3 if preset == "wide1" else 1e-4, per_tensor=False)


def tiny_trainer_setup(seed=8, preset="tiny"):
    """The tiny reference model (or toy: tiny with one view and 7-pixel patches), a one-block
    resampler and a frozen future encoder with random weights, one batch of two samples with
    images, and the trainer's manifest: what the trainer tests share."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from model import BeingH07, init_random
    from posterior import Resampler
    from presets import config_for
    from train_ref import future_encoder
    vjepa = preset == "tiny_vjepa"
    cfg = config_for(preset if vjepa else "tiny")
    if preset == "toy":  # tools/presets.cpp's toy
        cfg["vit_config"]["patch_size"], cfg["num_views"] = 7, 1
    model = BeingH07(cfg)
    # Seed 8: worst 3.4e-6. (Seed 7 ends at 8.6e-5 in the patch embedding, whose gradient
    # entries near zero Adam's normalisation turns into lr-sized steps either way: still within
    # the bar, but with little room on a machine whose BLAS rounds otherwise.)
    init_random(model, seed)
    c, e, v = cfg["llm_config"], cfg["llm_config"]["expert_config"], cfg["vit_config"]
    Hu, K, T, A, Sd = c["hidden_size"], cfg["num_latent_queries"], cfg["action_chunk_length"], \
        cfg["max_action_dim"], cfg["max_state_dim"]
    torch.manual_seed(2)
    res = Resampler(K, Hu, 4, 96, 1)
    random_resampler(res)
    fut = future_encoder(model)
    with torch.no_grad():  # its own weights, not the context ViT's
        for p in list(fut[0].parameters()) + list(fut[1].parameters()):
            p.mul_(1.1)
    names = {k: p for k, p in model.named_parameters()}
    names.update({"posterior.resampler." + k: p for k, p in res.named_parameters()})
    names.update({"posterior.future_encoder.vit_model." + k: p for k, p in fut[0].named_parameters()})
    names.update({"posterior.future_encoder.connector." + k: p for k, p in fut[1].named_parameters()})
    # V-JEPA's hierarchical norms_block.0-2 run in no forward: neither trainer nor runtime has them.
    names = {k: p for k, p in names.items() if not any(f"norms_block.{j}." in k for j in range(3))}
    inputs = {k: p.detach().numpy().copy() for k, p in names.items()}
    rng = np.random.default_rng(15)
    S = v["image_size"]
    # V-JEPA: whole tubelets of both views (2 frames each), the future encoder at 96 px (a 6 x 6
    # grid: another size than the context's, as the paper's 256 against 224).
    Sf = 96 if vjepa else S
    counts = ((3, 4, 4, 0.37), (5, 8, 4, 0.81)) if vjepa else ((3, 2, 1, 0.37), (5, 1, 2, 0.81))
    batch = []
    for i, (n_text, n_img, n_fut, t) in enumerate(counts):
        b = dict(text=[int(x) for x in rng.integers(0, c["vocab_size"], n_text)],
                 images=[torch.tensor(f32(rng, 3, S, S)) for _ in range(n_img)],
                 future_images=[torch.tensor(f32(rng, 3, Sf, Sf)) for _ in range(n_fut)],
                 state=torch.tensor(f32(rng, Sd)), a=torch.tensor(f32(rng, T, A)),
                 eps=torch.tensor(f32(rng, T, A)), t=t,
                 mask=torch.tensor((rng.random((T, A)) < 0.8).astype(np.float32)))
        batch.append(b)
        inputs.update({f"text{i}": np.array(b["text"], np.int32),
                       f"images{i}": np.stack([x.numpy() for x in b["images"]]),
                       f"future_images{i}": np.stack([x.numpy() for x in b["future_images"]]),
                       f"state{i}": b["state"].numpy(), f"a{i}": b["a"].numpy(),
                       f"eps{i}": b["eps"].numpy(), f"mask{i}": b["mask"].numpy(),
                       f"t{i}": np.array([t], np.float32)})
    n = 6
    P = torch.tensor(f32(rng, Hu, n) / np.sqrt(n))
    inputs["P"] = P.numpy()
    w = dict(align=0.3, norm=0.2, rank=0.1, tau=9.0, align_layers=2, P=P)
    steps, lr, wd, clip = 20, 1e-3, 0.01, 1.0
    dims = dict(Hu=Hu, Ha=e["hidden_size"], Fu=c["intermediate_size"], Fa=e["intermediate_size"],
                H=c["num_attention_heads"], Hk=c["num_key_value_heads"], D=c["head_dim"],
                L=c["num_hidden_layers"], K=K, T=T, A=A, Sd=Sd, vocab=c["vocab_size"], S=S,
                p=v["patch_size"], vD=v["hidden_size"], vF=v["intermediate_size"],
                vheads=v["num_attention_heads"], vlayers=v["num_hidden_layers"],
                ln_eps=v.get("layer_norm_eps", 1e-6), conn_eps=cfg.get("connector_layer_norm_eps", 1e-5),
                eps=c["rms_norm_eps"], theta=c["rope_theta"], r_heads=4, r_Fr=96, r_blocks=1,
                B=len(batch), w_align=w["align"], w_norm=w["norm"], w_rank=w["rank"], tau=w["tau"],
                align_layers=w["align_layers"], n=n, steps=steps, lr=lr, wd=wd, clip=clip,
                resume_at=7)  # also: stop at 7, save the state file, resume = the straight run
    if vjepa:
        dims.update(vjepa=1, t=v["tubelet_size"], modality=1, rope_grid=16, V=cfg["num_views"],
                    Sf=Sf)
    return model, res, fut, names, inputs, batch, dims, w


@pytest.mark.parametrize("preset", ["tiny", "tiny_vjepa"])
def test_twenty_trainer_steps_follow_the_pytorch_reference(preset):
    """The whole trainer (ViT, frozen future encoder, resampler, packed dual-branch step, vision
    backward, clipping, AdamW, schedule) for 20 steps on one batch of two samples with images,
    against train_ref.ref_train: every tensor's final value (the issue's trajectory bar, 1e-4).
    tiny_vjepa: the V-JEPA encoder over tubelets of both views (the trainer's grouping against
    the reference's reading of bh07_train.h), the frozen future encoder at its own 96 px."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
    from train_ref import ref_train
    model, res, fut, names, inputs, batch, dims, w = tiny_trainer_setup(preset=preset)
    steps, lr, wd, clip = dims["steps"], dims["lr"], dims["wd"], dims["clip"]
    totals = ref_train(model, res, fut, batch, w, steps, lr, wd, clip)
    ref = {k: p for k, p in names.items() if k != "language_model.lm_head.weight"}
    ref["totals"] = torch.tensor(totals)
    # Key biases get no gradient in exact arithmetic (they shift all of a query's scores alike),
    # only rounding noise, which Adam's normalisation turns into steps of about lr in a direction
    # rounding picks: those slices are held to lr * steps absolutely, the rest to the bar.
    key_slices = {}
    for k, p in ref.items():
        if k.endswith(("attn.qkv.bias", "self_qkv.bias")):
            n3 = p.shape[0] // 3
            key_slices[k] = slice(n3, 2 * n3)
        elif k.endswith("cross_k.bias"):
            key_slices[k] = slice(0, p.shape[0])
    moved = max(float((p.detach() - torch.tensor(inputs[k])).abs().max()) for k, p in ref.items()
                if k != "totals")
    print(f"losses {totals[0]:.4f} -> {totals[-1]:.4f}; parameters moved by up to {moved:.3g}")
    assert totals[-1] < totals[0] and moved > 1e-3
    strict = {k: p for k, p in ref.items() if k not in key_slices}
    check("train", dims, inputs, strict, bar=1e-4, per_tensor=False)
    for k, sl in key_slices.items():
        got = np.fromfile(WORK / "train" / f"out_{k}.f32", dtype=np.float32)
        want = ref[k].detach().numpy()
        keep = np.ones(got.shape[0], dtype=bool)
        keep[sl] = False
        if keep.any():
            assert rel(got[keep], want[keep]) <= 1e-4, k
        assert np.abs(got[sl] - want[sl]).max() <= lr * steps, k


@pytest.mark.parametrize("preset", ["tiny", "toy"])
def test_an_exported_model_gives_the_runtime_the_trainers_answers(preset):
    """bh07-train's export path: the trainer's tensors as a runtime GGUF (posterior dropped);
    bh07's session on it (its own preprocessing, window and sampler) against the trainer's prior
    branch on the same inputs: latents, one velocity and a sampled chunk within 1e-5. On tiny
    (two views) and on toy (one view, 7-pixel patches: the toy task's policy)."""
    model, res, fut, names, inputs, batch, dims, w = tiny_trainer_setup(preset=preset)
    rng = np.random.default_rng(16)
    W, H = 61, 47
    inputs["rgb"] = rng.integers(0, 256, size=(1 if preset == "toy" else 2, H, W, 3), dtype=np.uint8)
    dims = dict(dims, imgW=W, imgH=H, preset=preset)
    d = WORK / f"export_{preset}"
    d.mkdir(parents=True, exist_ok=True)
    for name, a in inputs.items():
        a.tofile(d / f"{name}.bin")
    (d / "manifest.json").write_text(json.dumps(dims))
    r = subprocess.run([TOOL, "export", str(d), "2"], capture_output=True, text=True)
    print(r.stdout, r.stderr)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "runtime vs trainer" in r.stdout
