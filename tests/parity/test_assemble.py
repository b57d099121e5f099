"""bh07-convert assemble from public-part look-alikes in their publishers' layouts
(tests/reference/make_parts.py: Meta's torch.save V-JEPA 2.1 checkpoint, Qwen3 in Hugging Face's).

* Every tensor a part gives lands in the model unchanged (read back through bh07-train's
  checkpoint export, official names); the rest has init_tensor's documented kTraining values.
* The assembled model runs: the reference, built from the exported checkpoint, and the runtime on
  the assembled file agree (bh07_parity, tiny tolerance), and bh07-train trains it.
* Features bh07 does not run are refused by name: a V-JEPA position table, a SwiGLU MLP, an action
  expert whose heads differ; so are a missing state dict, a truncated file, an unknown width.
"""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
REF = os.path.join(HERE, "..", "reference")
sys.path.insert(0, REF)

SHAPE = ["--vision-heads", "2", "--image-size", "64", "--views", "2", "--frames", "4", "--chunk",
         "8", "--latents", "4", "--seed", "5"]


def tools():
    convert, parity, train = (os.environ.get(k) for k in ("BH07_CONVERT", "BH07_PARITY", "BH07_TRAIN"))
    if not convert or not parity or not train:
        pytest.skip("BH07_CONVERT / BH07_PARITY / BH07_TRAIN not set (run through ctest)")
    return convert, parity, train


def run(cmd, ok=True):
    print("+", " ".join(cmd), flush=True)
    res = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    print(res.stdout)
    assert (res.returncode == 0) == ok, f"{cmd[0]} exit {res.returncode}:\n{res.stdout}"
    return res.stdout


@pytest.fixture(scope="module")
def work():
    d = os.path.join(os.environ.get("BH07_WORKDIR", "/tmp/bh07_assemble"), "assemble")
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    run([sys.executable, os.path.join(REF, "make_parts.py"), "--out", os.path.join(d, "parts")])
    return d


def test_assembled_model_holds_the_parts_and_runs(work):
    convert, parity, train = tools()
    from safetensors_io import load_file
    parts = os.path.join(work, "parts")
    model = os.path.join(work, "h07.gguf")
    out = run([convert, "assemble", model, "--vision", os.path.join(parts, "vjepa.pt"),
               "--und", os.path.join(parts, "qwen3_und"), "--act", os.path.join(parts, "qwen3_act")]
              + SHAPE)
    assert "start random" in out
    # One step at learning rate 0 (its warm-up starts there): the state holds the file's values.
    state = os.path.join(work, "state.gguf")
    run([train, "--model", model, "--data", "synthetic", "--steps", "1", "--set", "lr=0",
         "--save", state, "--quiet"])
    ckpt = os.path.join(work, "ckpt")
    run([train, "export-checkpoint", state, ckpt])
    got = {}
    for n in os.listdir(ckpt):
        if n.endswith(".safetensors"):
            got.update(load_file(os.path.join(ckpt, n)))

    # The V-JEPA encoder: Meta's names less module.backbone., under vit_model.
    pt = torch.load(os.path.join(parts, "vjepa.pt"))["ema_encoder"]
    n_vision = 0
    for k, v in pt.items():
        name = "vit_model." + k[len("module.backbone."):]
        if "patch_embed_img" in k or "img_mod_embed" in k or "norms_block.3" not in k and "norms_block" in k:
            assert name not in got, name
            continue
        assert torch.equal(got[name], v.float()), name
        n_vision += 1
    # The experts: Qwen3's names under language_model.; the action expert's with _mot_gen.
    und = load_file(os.path.join(parts, "qwen3_und", "model.safetensors"))
    act = load_file(os.path.join(parts, "qwen3_act", "model.safetensors"))
    n_llm = 0
    for k, v in und.items():
        if k == "lm_head.weight":
            continue
        assert torch.equal(got["language_model." + k], v.float()), k
        n_llm += 1
    renames = {"input_layernorm": "input_layernorm_mot_gen",
               "post_attention_layernorm": "post_attention_layernorm_mot_gen"}
    for k, v in act.items():
        if k in ("lm_head.weight", "model.embed_tokens.weight"):
            continue
        name = k.replace(".mlp.", ".mlp_mot_gen.")
        for a in ("q_proj", "k_proj", "v_proj", "o_proj", "q_norm", "k_norm"):
            name = name.replace(f"self_attn.{a}.", f"self_attn.{a}_mot_gen.")
        for a, b in renames.items():
            name = name.replace(f".{a}.", f".{b}.")
        name = name.replace("model.norm.weight", "model.norm_mot_gen.weight")
        assert torch.equal(got["language_model." + name], v.float()), name
        n_llm += 1
    # The rest: init_tensor's kTraining values (norms 1, biases 0, weights within 1/sqrt(fan_in)).
    random = [k for k in got if k.startswith(("connector.", "latent_queries", "proprio_encoder",
                                             "action_encoder", "action_decoder"))]
    assert len(random) == 21, random
    for k in random:
        v = got[k]
        if k.endswith("bias"):
            assert torch.all(v == 0), k
        elif k == "connector.mlp1.0.weight":
            assert torch.all(v == 1), k
        elif k == "latent_queries":
            assert 0.01 < float(v.std()) < 0.03, k
        else:
            bound = 1 / np.sqrt(v[0].numel())
            assert float(v.abs().max()) <= bound and float(v.std()) > bound / 3, k
    print(f"{n_vision} vision and {n_llm} expert tensors as the parts give them; "
          f"{len(random)} start random")

    # Numerics: the reference on the exported checkpoint (posterior left out) against the
    # runtime on the assembled file.
    ref_ckpt = os.path.join(work, "ref_ckpt")
    os.makedirs(ref_ckpt, exist_ok=True)
    with open(os.path.join(ckpt, "config.json")) as f:
        cfg = json.load(f)
    with open(os.path.join(ref_ckpt, "config.json"), "w") as f:
        json.dump(cfg, f)
    from safetensors_io import save_file
    save_file({k: v for k, v in got.items() if not k.startswith("posterior.")},
              os.path.join(ref_ckpt, "model.safetensors"), {"format": "pt"})
    golden = os.path.join(work, "golden")
    run([sys.executable, os.path.join(REF, "golden.py"), "--checkpoint", ref_ckpt, "--out", golden])
    assert "PASSED" in run([parity, model, golden, "--abs", "1e-4", "--threads", "2"])


@pytest.mark.parametrize("case,args,message", [
    ("pos_embed", ["--vision", "vjepa_pos_embed.pt"], "pos_embed"),
    ("swiglu", ["--vision", "vjepa_swiglu.pt"], "SwiGLU"),
    ("act_heads", ["--act", "qwen3_bad_heads"], "share the understanding expert"),
    ("no_key", ["--vision-key", "target_encoder"], "no state dict 'target_encoder'"),
    ("truncated", ["--vision", "truncated.pt"], "no end of central directory"),
    ("width", ["--vision-heads", "0"], "give --vision-heads"),
])
def test_refusals(work, case, args, message):
    convert, _, _ = tools()
    parts = os.path.join(work, "parts")
    with open(os.path.join(parts, "vjepa.pt"), "rb") as f:
        blob = f.read()
    with open(os.path.join(parts, "truncated.pt"), "wb") as f:
        f.write(blob[:len(blob) // 2])
    paths = {"--vision": "vjepa.pt", "--und": "qwen3_und", "--act": None}  # in the parts folder
    flags = list(SHAPE)
    for i in range(0, len(args), 2):
        if args[i] in paths:
            paths[args[i]] = args[i + 1]
        elif args[i] in flags:
            flags[flags.index(args[i]) + 1] = args[i + 1]
        else:
            flags += args[i:i + 2]
    cmd = [convert, "assemble", os.path.join(work, f"{case}.gguf")]
    for k, v in paths.items():
        if v:
            cmd += [k, os.path.join(parts, v)]
    out = run(cmd + flags, ok=False)
    assert message in out, out
