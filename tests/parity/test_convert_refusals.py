"""The converter on official-layout checkpoints: every feature it cannot run is refused with a
message naming it (no tensor is dropped silently but lm_head), and --views/--frames supply what
the official config.json lacks. Checkpoints from tests/reference/make_checkpoint.py."""
import json
import os
import shutil
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "reference"))
sys.path.insert(0, os.path.join(HERE, "..", "..", "bindings", "python"))
CONVERT = os.environ.get("BH07_CONVERT", "bh07-convert")
WORK = os.environ.get("BH07_WORKDIR", "/tmp/bh07_convert_refusals")


@pytest.fixture(scope="module")
def checkpoint():
    # Made afresh each run (a second): a checkpoint left by an older reference would test old keys.
    path = os.path.join(WORK, "tiny_ckpt")
    shutil.rmtree(path, ignore_errors=True)
    subprocess.run(["/usr/bin/python3", os.path.join(HERE, "..", "reference", "make_checkpoint.py"),
                    "--preset", "tiny", "--layers", "1", "--dtype", "f32", "--out", path],
                   check=True, capture_output=True)
    return path


def variant(checkpoint, name, edit_config=None, extra_tensors=None):
    path = os.path.join(WORK, name)
    shutil.rmtree(path, ignore_errors=True)
    shutil.copytree(checkpoint, path)
    if edit_config:
        with open(os.path.join(path, "config.json")) as f:
            cfg = json.load(f)
        edit_config(cfg)
        with open(os.path.join(path, "config.json"), "w") as f:
            json.dump(cfg, f)
    if extra_tensors:
        import torch
        from safetensors_io import save_file
        save_file({k: torch.zeros(4) for k in extra_tensors}, os.path.join(path, "extra.safetensors"))
    return path


def convert(path, *args):
    out = os.path.join(WORK, os.path.basename(path) + ".gguf")
    r = subprocess.run([CONVERT, path, out, *args], capture_output=True, text=True)
    return r.returncode, r.stderr, out


def setter(section, key, value):
    def edit(cfg):
        (cfg[section] if section else cfg)[key] = value
    return edit


REFUSED = [
    ("select_layer", setter(None, "select_layer", -2), "select_layer = -2"),
    ("qkv_bias", setter("vit_config", "qkv_bias", False), "vit_config.qkv_bias = false"),
    ("qk_norm", setter("vit_config", "qk_normalization", True), "qk_normalization = true"),
    ("norm_type", setter("vit_config", "norm_type", "rms_norm"), "norm_type = rms_norm"),
    ("vit_act", setter("vit_config", "hidden_act", "quick_gelu"), "hidden_act = quick_gelu"),
    ("llm_act", setter("llm_config", "hidden_act", "gelu"), "llm_config.hidden_act = gelu"),
    ("attn_bias", setter("llm_config", "attention_bias", True), "attention_bias = true"),
    ("rope_scaling", setter("llm_config", "rope_scaling", {"type": "linear", "factor": 2.0}),
     "rope_scaling"),
    ("expert_eps", lambda c: c["llm_config"]["expert_config"].update(rms_norm_eps=1e-5),
     "expert_config.rms_norm_eps"),
    ("action_tokens", setter(None, "use_flow_matching", False), "use_flow_matching = false"),
    ("no_expert", setter(None, "use_expert", False), "use_expert = false"),
    ("full_attention", setter(None, "attn_mode", "full"), "attn_mode = full"),
    ("force_size", setter(None, "force_image_size", 448), "force_image_size 448 differs"),
]


@pytest.mark.parametrize("name,edit,message", REFUSED, ids=[r[0] for r in REFUSED])
def test_unsupported_config_values_are_refused_by_name(checkpoint, name, edit, message):
    rc, err, out = convert(variant(checkpoint, "cfg_" + name, edit_config=edit))
    assert rc != 0 and message in err, err
    assert not os.path.exists(out)


@pytest.mark.parametrize("key,default", [("qkv_bias", "false"), ("qk_normalization", "true"),
                                         ("norm_type", "rms_norm")])
def test_absent_keys_mean_the_official_defaults(checkpoint, key, default):
    rc, err, _ = convert(variant(checkpoint, "absent_" + key,
                                 edit_config=lambda c: c["vit_config"].pop(key)))
    assert rc != 0 and f"vit_config.{key} is absent, which officially means {default}" in err, err


def test_absent_use_flow_matching_means_action_tokens(checkpoint):
    rc, err, _ = convert(variant(checkpoint, "absent_flow",
                                 edit_config=lambda c: c.pop("use_flow_matching")))
    assert rc != 0 and ".use_flow_matching is absent, which officially means false" in err, err


def test_supported_values_stated_explicitly_convert(checkpoint):
    def explicit(cfg):
        cfg.update(use_mpg=False, select_layer=-1)
        cfg["vit_config"].update(qkv_bias=True, qk_normalization=False, norm_type="layer_norm",
                                 hidden_act="gelu")
        cfg["llm_config"].update(hidden_act="silu", attention_bias=False, rope_scaling=None)
    rc, err, _ = convert(variant(checkpoint, "cfg_explicit", edit_config=explicit))
    assert rc == 0, err


def test_mpg_needs_its_tensors(checkpoint):
    rc, err, _ = convert(variant(checkpoint, "mpg_without_tensors",
                                 edit_config=setter(None, "use_mpg", True)))
    assert rc != 0 and "missing: mpg.obs_proj.weight" in err and "action_to_vlm_proj" in err, err


def test_tensors_the_runtime_would_not_run_are_refused(checkpoint):
    path = variant(checkpoint, "mpg_tensors",
                   extra_tensors=["mpg.obs_proj.weight", "action_to_vlm_proj.bias"])
    rc, err, _ = convert(path)
    assert rc != 0, err
    assert "not run by this runtime: mpg.obs_proj.weight" in err, err
    assert "action_to_vlm_proj.bias" in err, err
    # The reference checkpoint has an lm_head, as the official ones do: dropped, and said so.
    rc, err, _ = convert(variant(checkpoint, "lm_head"))
    assert rc == 0 and "dropping unused tensor 'language_model.lm_head.weight'" in err, err


def test_views_and_frames_from_the_command_line(checkpoint):
    def no_counts(cfg):
        cfg.pop("num_views", None)
        cfg.pop("num_frames", None)
    path = variant(checkpoint, "no_counts", edit_config=no_counts)
    rc, err, out = convert(path, "--views", "3", "--frames", "2")
    assert rc == 0, err
    import bh07
    m = bh07.Model(out)
    assert (m.info.n_views, m.info.n_frames) == (3, 2)
    rc, err, _ = convert(path, "--views", "99")
    assert rc != 0 and "obs.view_count is 99" in err, err
    # Camera names, one per view, in view order; a wrong count is refused.
    rc, err, out = convert(path, "--views", "2", "--cameras", "agentview,wrist")
    assert rc == 0, err
    assert bh07.Model(out).camera_names() == ["agentview", "wrist"]
    rc, err, _ = convert(path, "--views", "2", "--cameras", "agentview")
    assert rc != 0 and "camera_names must name every view" in err, err


def test_training_time_rtc_is_recorded_for_the_chunker(checkpoint):
    """use_training_time_rtc with simulated_delay: the model was trained to be inpainted with
    prefixes of 0 .. simulated_delay-1 rows (bh07_model_info.rtc_max_delay); without either, 0."""
    import bh07
    cases = [({"use_training_time_rtc": True, "simulated_delay": 5}, 5),
             ({"use_training_time_rtc": True}, 0),             # the official model: no delay, no RTC
             ({"use_training_time_rtc": False, "simulated_delay": 5}, 0),
             ({}, 0)]
    for i, (keys, want) in enumerate(cases):
        def edit(cfg, keys=keys):
            cfg.pop("use_training_time_rtc", None)
            cfg.pop("simulated_delay", None)
            cfg.update(keys)
        rc, err, out = convert(variant(checkpoint, f"rtc{i}", edit_config=edit))
        assert rc == 0, err
        assert bh07.Model(out).info.rtc_max_delay == want, keys
    rc, err, _ = convert(variant(checkpoint, "rtc_long", edit_config=lambda cfg: cfg.update(
        use_training_time_rtc=True, simulated_delay=10 ** 6)))
    assert rc != 0 and "rtc_max_delay" in err, err


def test_official_checkpoints_need_their_tokenizer(checkpoint):
    def official(cfg):
        del cfg["sequence_template"]
        cfg["num_latent_queries"] = 0
        cfg["template"] = "being_h0"
    path = variant(checkpoint, "official_no_tokenizer", edit_config=official)
    rc, err, _ = convert(path)
    assert rc != 0 and "has no tokenizer.json: the official prompt" in err, err
    # A tokenizer larger than the embedding (the tiny reference has 256 rows, this one 304).
    rc, err, _ = convert(path, "--tokenizer", os.path.join(HERE, "..", "fixtures",
                                                            "qwen3_296.tokenizer.json"))
    assert rc != 0 and "304 tokens for an embedding of 256 rows" in err, err
