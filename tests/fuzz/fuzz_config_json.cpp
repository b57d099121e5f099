// The converter's config.json reader: JSON parsing, then the official keys into hyper-parameters,
// whose validation must accept only what a session can plan.
#include <cstdint>

#include "tools/checkpoint.h"
#include "tools/json.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    bh07::json::Value v;
    bh07::Status st = bh07::json::parse(reinterpret_cast<const char *>(data), size, &v);
    if (!st.ok()) return 0;
    bh07::HParams hp;
    st = bh07::hparams_from_config(v, &hp);
    if (st.ok()) {
        if (hp.sequence_slots(hp.max_text_tokens) > BH07_MAX_SEQUENCE) __builtin_trap();
    } else if (st.message[0] == 0) {
        __builtin_trap();
    }
    return 0;
}
