// Read-only PyTorch checkpoint (what torch.save writes, e.g. Meta's V-JEPA 2.1 encoders): a zip
// archive of stored (uncompressed) entries, <archive>/data.pkl — a pickle of the saved object —
// and <archive>/data/<key>, the raw little-endian bytes of each storage.
//
// Nothing in the file is run. The pickle goes through a restricted machine that knows the
// opcodes torch.save emits (protocols 2 to 4) and builds inert values: None, bools, ints, floats,
// strings, tuples, lists, dicts, and tensors from torch._utils._rebuild_tensor_v2 (or
// _rebuild_parameter) over a storage the persistent id names. Any other global is an opaque
// value: calling it or building it does nothing, so optimiser states and training arguments are
// read past, never executed. Every count, index, offset and size is bounded by the file; objects,
// memo entries and nesting have fixed maxima (kMax* in the .cpp), so a hostile file gets a
// FORMAT status, never a crash, a hang or a giant allocation.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "base/status.h"
#include "tools/safetensors.h"

namespace bh07 {

class TorchCheckpoint {
  public:
    static Status open(const std::string &path, std::unique_ptr<TorchCheckpoint> *out);
    // Over bytes the caller keeps alive (fuzzing, tests); `name` appears in messages.
    static Status parse_borrowed(const uint8_t *data, size_t size, const std::string &name,
                                 std::unique_ptr<TorchCheckpoint> *out);

    // The state dicts: every entry of the saved dict whose value maps names to tensors, by its
    // key ("ema_encoder", "target_encoder", ...); a saved state dict itself is under "".
    // Tensors are F32, F16 or BF16 (others are listed in skipped()); data points into the file,
    // or into a copy this object owns for a strided view.
    const std::map<std::string, std::map<std::string, SafeTensor>> &state_dicts() const {
        return dicts_;
    }
    // "dict/name (dtype)" of tensors left out for their element type.
    const std::vector<std::string> &skipped() const { return skipped_; }

  private:
    Status parse(const uint8_t *bytes, size_t size, const std::string &name);
    MappedFile file_;
    std::map<std::string, std::map<std::string, SafeTensor>> dicts_;
    std::vector<std::string> skipped_;
    std::vector<std::unique_ptr<std::vector<uint8_t>>> copies_;
};

}  // namespace bh07
