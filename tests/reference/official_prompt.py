"""The official Being-H0.5 policy's prompt, as its packed-input assembly lays it out
(BeingH/inference/beingh_policy.py), written from what that code does:

  [<|im_start|> enc("system\\n" + system_message) <|im_end|> enc("\\n")]
  [<|im_start|> enc("user\\n") <img> IMAGES </img> <|state_start|> STATE <|state_end|>
   enc(instruction) <|im_end|> enc("\\n")]
  [<|im_start|> enc("assistant\\n") ACTIONS <|im_end|>]

one causal mask over all of it, position ids 0..L-1; IMAGES are every frame of the first camera,
then every frame of the next (view-major); enc() is the checkpoint's tokenizer on each string
alone; instruction = the instruction template with the task and k = chunk length. The trailing
<|im_end|> sits after every action token, so under the causal mask it changes nothing and is
left out here (as in the runtime).
"""
from hf_tokenizer import encode, special_ids

LONG = "According to the instruction '{task_description}', what's the micro-step actions in the next {k} steps?"
SHORT = "{task_description}"
SYSTEM_MESSAGES = {
    "being_h0": "You are Being-H0, a helpful and harmless AI assistant developed by BeingBeyond.",
}


def official_template(cfg, tokenizer_json, task):
    """(segments, instruction ids): segments for BeingH07.embed_sequence, where a fixed run is
    ("fixed", ids) and "text" is the instruction."""
    system = cfg.get("system_message") or SYSTEM_MESSAGES[cfg["template"]]
    template = SHORT if cfg.get("prompt_template", "long") == "short" else LONG
    instruction = template.format(task_description=task, k=cfg["action_chunk_length"])
    sys_ids, user_ids, asst_ids, nl, inst = encode(
        tokenizer_json, ["system\n" + system, "user\n", "assistant\n", "\n", instruction])
    assert len(nl) == 1
    sp = special_ids(tokenizer_json)
    bos, eos = sp["<|im_start|>"], sp["<|im_end|>"]
    segments = [
        ("fixed", [bos] + sys_ids + [eos, nl[0]] + [bos] + user_ids + [sp["<img>"]]),
        "obs",
        ("fixed", [sp["</img>"], sp["<|state_start|>"]]),
        "state",
        ("fixed", [sp["<|state_end|>"]]),
        "text",
        ("fixed", [eos, nl[0], bos] + asst_ids),
    ]
    if cfg.get("num_latent_queries", 0):
        segments.append("latents")
    segments.append("actions")
    return segments, inst
