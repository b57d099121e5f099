// bh07_dataset_dump: the HDF5 dataset reader seen from a test (tests/train/test_dataset.py).
//
//   bh07_dataset_dump FILE MAPPING V H T A Sd OUT [WINDOW...]
//     opens FILE with the mapping for a model of V views, H frames, chunk T, A action and Sd
//     state slots; writes OUT/stats.txt and, per WINDOW, OUT/w<i>_{frames,future}.u8 and
//     _{state,actions,mask}.f32, _text.i32; checks that the loader's first batches hold exactly
//     the windows batch_windows() names. Instructions become their bytes as ids (a stand-in
//     tokenizer: the CLI uses the model's). Exit 3 with the reader's message on bad data.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "train/data/dataset.h"
#include "train/data/loader.h"
#include "train/kv_file.h"

using namespace bh07::train;

namespace {
template <class T>
void save(const std::string &path, const T *p, size_t n) {
    std::ofstream(path, std::ios::binary)
        .write(reinterpret_cast<const char *>(p), std::streamsize(n * sizeof(T)));
}
}  // namespace

int main(int argc, char **argv) {
    if (argc < 9) {
        std::fprintf(stderr, "usage: %s FILE MAPPING V H T A Sd OUT [WINDOW...]\n", argv[0]);
        return 2;
    }
    data::Mapping map;
    std::string err = read_kv_file(
        argv[2], [&](const std::string &k, const std::string &v) { return map.set(k, v); });
    const data::ModelShape shape{uint32_t(std::atoi(argv[3])), uint32_t(std::atoi(argv[4])),
                                 uint32_t(std::atoi(argv[5])), uint32_t(std::atoi(argv[6])),
                                 uint32_t(std::atoi(argv[7]))};
    if (err.empty()) err = map.finish(shape);
    std::unique_ptr<data::Dataset> ds;
    auto bytes = [](const std::string &text, std::vector<int32_t> *ids) {
        ids->assign(text.begin(), text.end());
        return std::string();
    };
    if (err.empty()) err = data::Dataset::open(argv[1], map, shape, bytes, &ds);
    if (!err.empty()) {
        std::printf("error: %s\n", err.c_str());
        return 3;
    }
    const std::string out = argv[8];
    {
        std::ofstream st(out + "/stats.txt");
        st << "windows " << ds->windows() << " demos " << ds->demos() << "\n";
        for (int which = 0; which < 2; ++which) {
            const data::SlotStats &s = which ? ds->action_stats() : ds->state_stats();
            for (size_t c = 0; c < s.mean.size(); ++c)
                if (s.used[c])
                    st << (which ? "action " : "state ") << c << " " << s.mean[c] << " " << s.std[c]
                       << " " << s.p01[c] << " " << s.p99[c] << "\n";
        }
    }
    std::unique_ptr<data::Hdf5File> f;
    data::Hdf5File::open(argv[1], &f);
    data::SampleBuffers b;
    ds->shape_buffers(&b);
    for (int i = 9; i < argc; ++i) {
        const size_t w = size_t(std::atoll(argv[i]));
        err = ds->fill(w, *f, &b);
        if (!err.empty()) {
            std::printf("error: %s\n", err.c_str());
            return 3;
        }
        const std::string p = out + "/w" + std::to_string(w) + "_";
        std::vector<uint8_t> frames, future;
        for (auto &x : b.frames) frames.insert(frames.end(), x.begin(), x.end());
        for (auto &x : b.future) future.insert(future.end(), x.begin(), x.end());
        save(p + "frames.u8", frames.data(), frames.size());
        save(p + "future.u8", future.data(), future.size());
        save(p + "state.f32", b.state.data(), b.state.size());
        save(p + "actions.f32", b.actions.data(), b.actions.size());
        save(p + "mask.f32", b.mask.data(), b.mask.size());
        save(p + "text.i32", b.text.data(), b.text.size());
    }
    f.reset();  // from here only the loader's thread reads the file
    // The loader: 6 batches of 2 from a start of 1 (into a second epoch for small files) hold
    // exactly what fill() gives for the windows batch_windows() names.
    std::vector<std::vector<uint8_t>> got;
    auto flat = [&](const bh07_train_sample &s) {
        std::vector<uint8_t> v;
        for (uint32_t i = 0; i < s.n_images; ++i)
            v.insert(v.end(), s.images[i].rgb,
                     s.images[i].rgb + size_t(s.images[i].width) * s.images[i].height * 3);
        for (uint32_t i = 0; i < s.n_future; ++i)
            v.insert(v.end(), s.future_images[i].rgb,
                     s.future_images[i].rgb +
                         size_t(s.future_images[i].width) * s.future_images[i].height * 3);
        const uint8_t *a = reinterpret_cast<const uint8_t *>(s.actions);
        v.insert(v.end(), a, a + sizeof(float) * shape.chunk_len * shape.action_dim);
        const uint8_t *st = reinterpret_cast<const uint8_t *>(s.state);
        v.insert(v.end(), st, st + sizeof(float) * shape.state_dim);
        return v;
    };
    {
        data::Loader loader(*ds, 2, 7, 1);
        for (int k = 0; k < 6; ++k) {
            const bh07_train_sample *batch = nullptr;
            err = loader.next(&batch);
            if (!err.empty()) {
                std::printf("error: loader: %s\n", err.c_str());
                return 3;
            }
            got.push_back(flat(batch[0])), got.push_back(flat(batch[1]));
        }
    }
    data::Hdf5File::open(argv[1], &f);
    std::printf("loader windows:");
    size_t at = 0;
    for (uint64_t k = 1; k <= 6; ++k)
        for (size_t w : data::Loader::batch_windows(ds->windows(), 2, 7, k)) {
            std::printf(" %zu", w);
            ds->fill(w, *f, &b);
            bh07_train_sample s;
            std::vector<bh07_image> im(b.frames.size()), fu(b.future.size());
            for (size_t i = 0; i < im.size(); ++i)
                im[i].width = b.frame_w[i], im[i].height = b.frame_h[i],
                im[i].rgb = b.frames[i].data();
            for (size_t i = 0; i < fu.size(); ++i)
                fu[i].width = b.future_w[i], fu[i].height = b.future_h[i],
                fu[i].rgb = b.future[i].data();
            s.images = im.data(), s.n_images = uint32_t(im.size());
            s.future_images = fu.data(), s.n_future = uint32_t(fu.size());
            s.actions = b.actions.data(), s.state = b.state.data();
            if (flat(s) != got[at++]) {
                std::printf("\nthe loader's batch differs from fill() of window %zu\n", w);
                return 4;
            }
        }
    std::printf("\nepoch orders:");  // the windows of each epoch, for the permutation check
    const size_t n = ds->windows();
    for (uint64_t k = 0; k < 2 * n; ++k)
        for (size_t w : data::Loader::batch_windows(n, 1, 7, k)) std::printf(" %zu", w);
    std::printf("\n");
    return 0;
}
