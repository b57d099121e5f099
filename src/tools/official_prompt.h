// The official Being-H0.5 policy's prompt (BeingH/inference/beingh_policy.py, the packed-input
// assembly) as a bh07 sequence template, built from the checkpoint's own tokenizer:
//
//   fixed [BOS "system\n{system_message}" EOS "\n"  BOS "user\n" <img>]   obs (view-major)
//   fixed [</img> <|state_start|>]   state   fixed [<|state_end|>]   text (the instruction
//   template, filled by push_text)   fixed [EOS "\n" BOS "assistant\n"]   (latents)   actions
//
// BOS is <|im_start|>, EOS <|im_end|>; each quoted run is tokenised on its own, as the policy
// does. The policy's EOS after the action tokens is not stored: under its causal mask nothing
// before it attends to it. The system message is config.json's system_message, else the default
// of its conversation template ("template": being_h0, internvl2_5, internlm2-chat); the
// instruction template is config.json's prompt_template ("long", the default, or "short"), the
// same two the official server offers, with {k} = the chunk length.
#pragma once

#include <string>

#include "base/status.h"
#include "model/hparams.h"
#include "text/tokenizer.h"
#include "tools/json.h"

namespace bh07 {

struct OfficialPrompt {
    std::string system_message;
    std::string instruction_template;  // with {task_description}; {k} already replaced
};

// prompt_template: "" to take config.json's (default "long"), else "long" or "short".
Status official_prompt_from_config(const json::Value &cfg, const std::string &prompt_template,
                                   uint32_t chunk_len, OfficialPrompt *out);

// Sets hp->sequence, hp->fixed, hp->obs_order and hp->instruction_template.
Status build_official_template(const Tokenizer &tok, const OfficialPrompt &prompt, HParams *hp);

}  // namespace bh07
