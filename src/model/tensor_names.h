// The names tensors have inside a bh07 GGUF file: short, llama.cpp-style names (`blk.N.attn_q`,
// `v.blk.N.ffn_up`, ...) under ggml's 64-byte limit, mapped from the official checkpoint names in
// one table (tensor_names.cpp). Everything else in bh07 speaks the official names; only the code
// that reads or writes GGUF tensors passes them through here.
//
//   understanding expert   blk.N.{attn_q,attn_k,attn_v,attn_output,attn_q_norm,attn_k_norm,
//                          attn_norm,ffn_gate,ffn_up,ffn_down,ffn_norm}, token_embd, output_norm
//   action expert          the same under blk.N.act.* and act.output_norm
//   vision                 v.{cls_embd,patch_embd,position_embd,modality_embd,post_ln},
//                          v.blk.N.{attn_qkv,attn_out,ffn_up,ffn_down,ln1,ln2,ls1,ls2}
//                          (InternViT's and V-JEPA 2.1's official names map to the same ones)
//   connector              mm.{ln,fc1,fc2}
//   heads                  state_enc.fc{1,2}, act_enc.w{1,2,3}, act_dec.fc{1,2}; latent_queries
// with the official `.weight` / `.bias` suffixes kept.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace bh07 {

// The GGUF name of an official tensor name; "" for a name the table does not know.
std::string gguf_tensor_name(const std::string &official);

// The shape a tensor has in GGUF, which holds at most 4 dimensions (ggml's limit): V-JEPA's 3-D
// patch conv [D, 3, t, p, p] is stored as [D, 3*t, p, p], the same bytes in the same order.
std::vector<uint64_t> gguf_tensor_shape(const std::vector<uint64_t> &shape);

}  // namespace bh07
