// bh07-convert --embodiment FILE: embodiments described in JSON, their statistics given inline or
// read from the `<dataset>_metadata.json` Being-H0.5 checkpoints carry beside their weights.
//
//   {"embodiments": [{
//      "name": "franka",                          1..64 printable ASCII bytes, no spaces
//      "statistics": "libero_metadata.json",      optional; relative to FILE's folder
//      "dataset": "libero",                       default: the statistics file's name before
//                                                 "_metadata.json"
//      "variant": "merged" | NAME,                optional: the official metadata_variant
//      "stats_selection": "auto",                 auto | task | embodiment | default (as the
//                                                 official stats_selection_mode; default auto)
//      "state":  [{"key": "eef_position", "slots": [0, 3], "mode": "min_max"}, ...],
//      "action": [{"key": "gripper", "slots": [18, 19], "mode": "binary"},
//                 {"key": "eef", "slots": [0, 3], "mode": "q99",
//                  "stats": {"q01": [...], "q99": [...]}}]   inline statistics win over the file's
//   }]}
//
// Each side's native vector is its keys' values concatenated in the order listed; key k fills
// unified slots [slots[0], slots[1]). "mode" is identity (the default, as for a key the official
// transforms do not normalise), min_max, q99, mean_std or binary; the statistics it needs
// (min/max, q01/q99, mean/std) come from "stats" or from the metadata's
// statistics.{state,action}.<key>, and must have slots[1] - slots[0] values each.
//
// Which statistics a metadata file gives, as the official policy chooses them
// (BeingH/inference/beingh_policy.py, _load_metadata): with a "<dataset>_variants" object, the
// named variant; "merged" or an unknown name: the dataset's top level ("merged" at once, an unknown
// name after the automatic choice below); without a variant, by stats_selection: task -> the first
// variant whose stats_level is "task", embodiment -> the first "embodiment" one, auto -> the first
// variant, else the top level. Without variants: the dataset's object, or its first member's when
// it has no "statistics" (the legacy nested layout).
#pragma once

#include <string>
#include <vector>

#include "base/status.h"
#include "model/embodiment.h"

namespace bh07::tools {

// Reads FILE: every embodiment, validated against the model's unified widths. `notes` gets one
// line per embodiment saying where its statistics came from.
Status read_embodiment_file(const std::string &path, uint32_t state_dim, uint32_t action_dim,
                            std::vector<Embodiment> *out, std::vector<std::string> *notes);

// `add` into `list`: an entry with a name already there replaces it in place, others append.
// UNSUPPORTED past kMaxEmbodiments.
Status merge_embodiments(std::vector<Embodiment> *list, const std::vector<Embodiment> &add);

}  // namespace bh07::tools
