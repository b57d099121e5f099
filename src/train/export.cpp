#include "train/export.h"

#include <cstring>

#include "format/gguf.h"
#include "model/embodiment.h"
#include "model/tensor_names.h"
#include "model/weights.h"

namespace bh07::train {

Status export_model(const std::string &path, const HParams &hp, ParamStore &store,
                    const StateInfo *extra) {
    BH07_TRY(hp.validate());
    struct Collect : TensorVisitor {
        std::vector<std::pair<std::string, std::vector<uint64_t>>> list;
        void tensor(const std::string &name, const std::vector<uint64_t> &shape, InitKind,
                    const float **, WeightMatrix *) override {
            list.push_back({name, shape});
        }
    } c;
    ModelWeights dummy;
    visit_tensors(hp, &dummy, c);
    gguf::Writer w;
    hp.write(w);
    w.add_string("general.source", "bh07-train");
    if (extra) {
        extra->norm.write(w);
        write_embodiments(w, extra->embodiments);
        if (extra->has_tokenizer) extra->tokenizer.write(w);
    }
    std::vector<const Param *> params;
    for (const auto &t : c.list) {
        const Param *p = store.find(t.first);
        uint64_t n = 1;
        for (uint64_t d : t.second) n *= d;
        if (!p || p->size() != n)
            return make_error(BH07_ERR_FORMAT,
                              "export: the trainer has no tensor %s of %llu values",
                              t.first.c_str(), (unsigned long long)n);
        BH07_TRY(
            w.add_tensor(gguf_tensor_name(t.first), gguf::GGML_F32, gguf_tensor_shape(t.second)));
        params.push_back(p);
    }
    return w.write(path, [&](size_t i, uint8_t *dst, size_t n) {
        std::memcpy(dst, params[i]->value.data(), n);
        return Status::Ok();
    });
}

}  // namespace bh07::train
