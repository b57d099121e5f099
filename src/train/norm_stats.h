// The training data's normalisation statistics per unified slot, the ones LeRobot and openpi
// keep (mean, std, 1st and 99th percentiles, and which slots the data fills). State files carry
// them, and exported models hold them as beingh07.norm.{state,action}.{mean,std,p01,p99,used},
// for the deployment side to use.
#pragma once

#include <cstdint>
#include <vector>

#include "base/status.h"
#include "format/gguf.h"

namespace bh07::train {

struct NormStats {
    std::vector<float> state[4], action[4];  // mean, std, p01, p99: [state_dim] / [action_dim]
    std::vector<int32_t> state_used, action_used;  // 1 where the data fills the slot
    bool empty() const { return state_used.empty(); }
    void write(gguf::Writer &w) const;  // nothing when empty
    // From a file that may lack them (then empty); sizes checked against the model.
    Status read(const gguf::File &f, uint32_t state_dim, uint32_t action_dim);
};

}  // namespace bh07::train
