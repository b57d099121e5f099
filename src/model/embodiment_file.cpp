// The embodiment table in a model file's metadata (keys: model/embodiment.h).
#include "format/gguf.h"
#include "model/embodiment.h"

namespace bh07 {

namespace {

std::string key(uint32_t e, const char *rest) {
    return "beingh07.embodiment." + std::to_string(e) + "." + rest;
}

Status read_map(const gguf::File &f, uint32_t e, const char *side, uint32_t unified_dim,
                NativeMap *m) {
    std::vector<int32_t> slots, modes;
    const std::string p = std::string(side) + ".";
    BH07_TRY(f.get_i32_array(key(e, (p + "slots").c_str()), &slots));
    BH07_TRY(f.get_i32_array(key(e, (p + "modes").c_str()), &modes));
    BH07_TRY(f.get_f32_array(key(e, (p + "lo").c_str()), &m->lo));
    BH07_TRY(f.get_f32_array(key(e, (p + "hi").c_str()), &m->hi));
    if (modes.size() != slots.size())
        return make_error(BH07_ERR_FORMAT, "embodiment %u: %s.modes has %zu entries, slots %zu", e,
                          side, modes.size(), slots.size());
    m->slot.resize(slots.size());
    m->mode.resize(modes.size());
    for (size_t i = 0; i < slots.size(); ++i) {
        if (slots[i] < 0 || modes[i] < 0 || uint32_t(modes[i]) >= kNormModes)
            return make_error(BH07_ERR_FORMAT,
                              "embodiment %u: %s dimension %zu has slot %d, mode %d (modes are "
                              "0 .. %u)",
                              e, side, i, slots[i], modes[i], kNormModes - 1);
        m->slot[i] = uint32_t(slots[i]);
        m->mode[i] = uint8_t(modes[i]);
    }
    Status st = m->validate(unified_dim, side);
    if (!st.ok()) {
        char ctx[64];
        std::snprintf(ctx, sizeof(ctx), "embodiment %u", e);
        return with_context(st, ctx);
    }
    return Status::Ok();
}

void write_map(gguf::Writer &w, uint32_t e, const char *side, const NativeMap &m) {
    const std::string p = std::string(side) + ".";
    w.add_i32_array(key(e, (p + "slots").c_str()),
                    std::vector<int32_t>(m.slot.begin(), m.slot.end()));
    w.add_i32_array(key(e, (p + "modes").c_str()),
                    std::vector<int32_t>(m.mode.begin(), m.mode.end()));
    w.add_f32_array(key(e, (p + "lo").c_str()), m.lo);
    w.add_f32_array(key(e, (p + "hi").c_str()), m.hi);
}

}  // namespace

Status read_embodiments(const gguf::File &f, uint32_t state_dim, uint32_t action_dim,
                        std::vector<Embodiment> *out) {
    std::vector<Embodiment> list;
    if (f.find("beingh07.embodiment.count")) {
        uint32_t count = 0;
        BH07_TRY(f.get_u32("beingh07.embodiment.count", &count));
        if (count > kMaxEmbodiments)
            return make_error(BH07_ERR_UNSUPPORTED, "%u embodiments (this build takes at most %u)",
                              count, kMaxEmbodiments);
        list.resize(count);
        for (uint32_t e = 0; e < count; ++e) {
            Embodiment &em = list[e];
            BH07_TRY(f.get_string(key(e, "name"), &em.name));
            if (!valid_embodiment_name(em.name))
                return make_error(BH07_ERR_FORMAT,
                                  "embodiment %u: the name must be 1 .. %u printable ASCII bytes "
                                  "without spaces",
                                  e, kMaxEmbodimentName);
            for (uint32_t o = 0; o < e; ++o)
                if (list[o].name == em.name)
                    return make_error(BH07_ERR_FORMAT, "two embodiments are named \"%s\"",
                                      em.name.c_str());
            BH07_TRY(read_map(f, e, "state", state_dim, &em.state));
            BH07_TRY(read_map(f, e, "action", action_dim, &em.action));
        }
    }
    *out = std::move(list);
    return Status::Ok();
}

void write_embodiments(gguf::Writer &w, const std::vector<Embodiment> &list) {
    if (list.empty()) return;
    w.add_u32("beingh07.embodiment.count", uint32_t(list.size()));
    for (uint32_t e = 0; e < list.size(); ++e) {
        w.add_string(key(e, "name"), list[e].name);
        write_map(w, e, "state", list[e].state);
        write_map(w, e, "action", list[e].action);
    }
}

bool is_embodiment_key(const std::string &k) {
    return k.rfind("beingh07.embodiment.", 0) == 0;
}

}  // namespace bh07
