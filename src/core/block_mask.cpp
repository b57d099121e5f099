#include "core/block_mask.h"

#include <cs.h>  // CXSparse (declares its own extern "C")

#include <algorithm>
#include <memory>

namespace bh07 {

namespace {
struct CsFree {
    void operator()(cs_di *m) const { cs_di_spfree(m); }
};
}  // namespace

Status BlockMask::build(const MaskLayout &layout, int block) {
    if (block <= 0 || layout.n_slots <= 0)
        return make_error(BH07_ERR_INTERNAL, "block mask: bad layout");
    layout_ = layout;
    block_ = block;
    n_blocks_ = (layout.n_slots + block - 1) / block;
    const int nb = n_blocks_;

    std::unique_ptr<cs_di, CsFree> trip(cs_di_spalloc(nb, nb, std::max(1, nb * nb), 1, 1));
    if (!trip) return make_error(BH07_ERR_OUT_OF_MEMORY, "block mask: CXSparse allocation");
    for (int qb = 0; qb < nb; ++qb) {
        int q0 = qb * block, q1 = std::min(layout.n_slots, q0 + block);
        for (int kb = 0; kb < nb; ++kb) {
            int k0 = kb * block, k1 = std::min(layout.n_slots, k0 + block);
            // Per query row, the allowed keys of [k0, k1) are the causal run [k0, q] joined with
            // the action block when both sides are actions: count them without visiting pairs.
            long n_allowed = 0;
            for (int q = q0; q < q1; ++q) {
                int c_end = std::min(k1, q + 1);  // causal keys: [k0, c_end)
                long n = std::max(0, c_end - k0);
                bool q_act = layout.action_bidirectional && q >= layout.action_begin &&
                             q < layout.action_end;
                if (q_act) {  // add action keys beyond the causal run
                    int a0 = std::max({k0, layout.action_begin, c_end});
                    int a1 = std::min(k1, layout.action_end);
                    n += std::max(0, a1 - a0);
                }
                n_allowed += n;
            }
            if (n_allowed == 0) continue;
            bool touches_variable = k0 < layout.variable_end && layout.variable_begin < k1;
            bool full = n_allowed == long(q1 - q0) * (k1 - k0) && !touches_variable;
            // Row = key block, column = query block: column qb lists what qb attends to.
            if (!cs_di_entry(trip.get(), kb, qb, full ? kFull : kPartial))
                return make_error(BH07_ERR_OUT_OF_MEMORY, "block mask: CXSparse entry");
        }
    }
    std::unique_ptr<cs_di, CsFree> csc(cs_di_compress(trip.get()));
    if (!csc) return make_error(BH07_ERR_OUT_OF_MEMORY, "block mask: CXSparse compress");
    // Transposing twice sorts the key blocks of every column ascending (a fixed visiting order).
    std::unique_ptr<cs_di, CsFree> by_key(cs_di_transpose(csc.get(), 1));
    if (!by_key) return make_error(BH07_ERR_OUT_OF_MEMORY, "block mask: CXSparse transpose");
    std::unique_ptr<cs_di, CsFree> by_query(cs_di_transpose(by_key.get(), 1));
    if (!by_query) return make_error(BH07_ERR_OUT_OF_MEMORY, "block mask: CXSparse transpose");

    int nnz = by_query->p[nb];
    col_ptr_.assign(by_query->p, by_query->p + nb + 1);
    key_block_.assign(by_query->i, by_query->i + nnz);
    kind_.resize(size_t(nnz));
    for (int i = 0; i < nnz; ++i) kind_[size_t(i)] = uint8_t(by_query->x[i]);
    row_ptr_.assign(by_key->p, by_key->p + nb + 1);
    query_block_.assign(by_key->i, by_key->i + nnz);
    return Status::Ok();
}

}  // namespace bh07
