#include "train/norm_stats.h"

#include <string>

namespace bh07::train {

namespace {
const char *const kStat[4] = {"mean", "std", "p01", "p99"};
}

void NormStats::write(gguf::Writer &w) const {
    if (empty()) return;
    for (int part = 0; part < 2; ++part) {
        const std::string base = std::string("beingh07.norm.") + (part ? "action." : "state.");
        for (int k = 0; k < 4; ++k) w.add_f32_array(base + kStat[k], part ? action[k] : state[k]);
        w.add_i32_array(base + "used", part ? action_used : state_used);
    }
}

Status NormStats::read(const gguf::File &f, uint32_t state_dim, uint32_t action_dim) {
    *this = NormStats();
    if (!f.find("beingh07.norm.state.mean")) return Status::Ok();
    NormStats n;
    for (int part = 0; part < 2; ++part) {
        const std::string base = std::string("beingh07.norm.") + (part ? "action." : "state.");
        const size_t dim = part ? action_dim : state_dim;
        for (int k = 0; k < 4; ++k) {
            std::vector<float> &v = part ? n.action[k] : n.state[k];
            BH07_TRY(f.get_f32_array(base + kStat[k], &v));
            if (v.size() != dim)
                return make_error(BH07_ERR_FORMAT, "%s%s has %zu values for %zu slots",
                                  base.c_str(), kStat[k], v.size(), dim);
        }
        std::vector<int32_t> &u = part ? n.action_used : n.state_used;
        BH07_TRY(f.get_i32_array(base + "used", &u));
        if (u.size() != dim)
            return make_error(BH07_ERR_FORMAT, "%sused has %zu values for %zu slots", base.c_str(),
                              u.size(), dim);
    }
    *this = std::move(n);
    return Status::Ok();
}

}  // namespace bh07::train
