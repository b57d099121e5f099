// Block-sparse attention mask over a token layout, built with CXSparse.
//
// The sequence is cut into blocks of `block` slots. The mask is a sparse matrix whose column qb
// lists the key blocks kb that query block qb may see (CSC, built from triplets by
// cs_di_compress). Each stored block is FULL (every pair allowed, every key always present) or
// PARTIAL (the element rule and the key-presence flags are checked per pair). Blocks with no
// allowed pair are not stored and never visited. The transpose (query blocks per key block) is
// kept for backward passes.
//
// Element rule:  allowed(q, k) = same sample && (k <= q || (bidirectional && q, k in one action
// block)).  Slots in [variable_begin, variable_end) (the instruction, whose length changes without
// re-planning) may be absent, so blocks touching them are PARTIAL.
#pragma once

#include <cstdint>
#include <vector>

#include "base/status.h"

namespace bh07 {

struct MaskLayout {
    int n_slots = 0;
    int variable_begin = 0, variable_end = 0;  // slots that may be absent
    int action_begin = 0, action_end = 0;      // the action tokens
    bool action_bidirectional = false;
};

class BlockMask {
  public:
    enum Kind : uint8_t { kFull = 1, kPartial = 2 };

    Status build(const MaskLayout &layout, int block);

    bool allowed(int q, int k) const {
        if (k <= q) return true;
        return layout_.action_bidirectional && q >= layout_.action_begin &&
               q < layout_.action_end && k >= layout_.action_begin && k < layout_.action_end;
    }

    int block() const { return block_; }
    int n_blocks() const { return n_blocks_; }
    int n_stored() const { return int(key_block_.size()); }
    const MaskLayout &layout() const { return layout_; }

    // Key blocks of query block qb: indices [col_begin(qb), col_end(qb)) into key_block()/kind().
    int col_begin(int qb) const { return col_ptr_[qb]; }
    int col_end(int qb) const { return col_ptr_[qb + 1]; }
    int key_block(int i) const { return key_block_[i]; }
    Kind kind(int i) const { return Kind(kind_[i]); }

    // Transposed view: query blocks that see key block kb.
    int row_begin(int kb) const { return row_ptr_[kb]; }
    int row_end(int kb) const { return row_ptr_[kb + 1]; }
    int query_block(int i) const { return query_block_[i]; }

  private:
    MaskLayout layout_;
    int block_ = 0, n_blocks_ = 0;
    std::vector<int> col_ptr_, key_block_, row_ptr_, query_block_;
    std::vector<uint8_t> kind_;
};

}  // namespace bh07
