#include "train/data/loader.h"

#include <cstring>

namespace bh07::train::data {

namespace {

uint64_t splitmix(uint64_t *s) {
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

// Epoch e's order of n windows: Fisher-Yates from (seed, e).
void permutation(uint64_t seed, uint64_t e, size_t n, std::vector<size_t> *p) {
    p->resize(n);
    for (size_t i = 0; i < n; ++i) (*p)[i] = i;
    uint64_t s = seed ^ (0xD1B54A32D192ED03ull * (e + 1));
    for (size_t i = n; i > 1; --i) {
        const size_t j = size_t(splitmix(&s) % i);
        std::swap((*p)[i - 1], (*p)[j]);
    }
}

}  // namespace

Loader::Loader(const Dataset &ds, uint32_t batch, uint64_t seed, uint64_t start)
    : ds_(ds), batch_(batch), seed_(seed), next_batch_(start) {
    for (Slot &s : slots_) {
        s.buffers.resize(batch), s.samples.resize(batch);
        s.images.resize(batch), s.future.resize(batch);
        for (uint32_t b = 0; b < batch; ++b) ds_.shape_buffers(&s.buffers[b]);
    }
    worker_ = std::thread([this, start] { run(start); });
}

Loader::~Loader() {
    {
        std::lock_guard<std::mutex> lock(mu_);
        stop_ = true;
    }
    cv_.notify_all();
    worker_.join();
}

std::vector<size_t> Loader::batch_windows(size_t n, uint32_t batch, uint64_t seed, uint64_t k) {
    std::vector<size_t> out, perm;
    uint64_t have = ~uint64_t(0);
    for (uint32_t j = 0; j < batch; ++j) {
        const uint64_t p = k * batch + j, e = p / n;
        if (e != have) permutation(seed, e, n, &perm), have = e;
        out.push_back(perm[size_t(p % n)]);
    }
    return out;
}

void Loader::fill(Slot &s, uint64_t k, Hdf5File &f) {
    const size_t n = ds_.windows();
    for (uint32_t b = 0; b < batch_ && s.error.empty(); ++b) {
        const uint64_t p = k * batch_ + b, e = p / n;  // batch_windows' order, one epoch kept
        if (e != perm_epoch_) permutation(seed_, e, n, &perm_), perm_epoch_ = e;
        SampleBuffers &x = s.buffers[b];
        s.error = ds_.fill(perm_[size_t(p % n)], f, &x);
        auto views = [](std::vector<std::vector<uint8_t>> &rgb, std::vector<uint32_t> &wd,
                        std::vector<uint32_t> &ht, std::vector<bh07_image> *out) {
            out->resize(rgb.size());
            for (size_t i = 0; i < rgb.size(); ++i) {
                bh07_image &im = (*out)[i];
                std::memset(&im, 0, sizeof(im));
                im.struct_size = sizeof(im);
                im.width = wd[i], im.height = ht[i], im.rgb = rgb[i].data();
            }
        };
        views(x.frames, x.frame_w, x.frame_h, &s.images[b]);
        views(x.future, x.future_w, x.future_h, &s.future[b]);
        bh07_train_sample &t = s.samples[b];
        std::memset(&t, 0, sizeof(t));
        t.struct_size = sizeof(t);
        t.text_ids = x.text.data(), t.n_text = uint32_t(x.text.size());
        t.images = s.images[b].data(), t.n_images = uint32_t(s.images[b].size());
        t.future_images = s.future[b].data(), t.n_future = uint32_t(s.future[b].size());
        t.state = x.state.data(), t.actions = x.actions.data(), t.action_mask = x.mask.data();
    }
}

void Loader::run(uint64_t start) {
    std::unique_ptr<Hdf5File> f;
    std::string err = Hdf5File::open(ds_.path(), &f);
    for (uint64_t k = start;; ++k) {
        Slot &s = slots_[k % 2];
        {
            std::unique_lock<std::mutex> lock(mu_);
            cv_.wait(lock, [&] { return stop_ || !s.ready; });
            if (stop_) return;
        }
        s.error = err;
        if (err.empty()) fill(s, k, *f);
        {
            std::lock_guard<std::mutex> lock(mu_);
            s.ready = true;
        }
        cv_.notify_all();
        if (!s.error.empty()) return;
    }
}

std::string Loader::next(const bh07_train_sample **batch) {
    if (!failed_.empty()) return failed_;  // the reader has stopped
    std::unique_lock<std::mutex> lock(mu_);
    if (started_) {  // the caller is done with the previous batch: its slot may be refilled
        slots_[(next_batch_ - 1) % 2].ready = false;
        cv_.notify_all();
    }
    started_ = true;
    Slot &s = slots_[next_batch_ % 2];
    cv_.wait(lock, [&] { return s.ready; });
    ++next_batch_;
    if (!s.error.empty()) return failed_ = s.error;
    *batch = s.samples.data();
    return "";
}

}  // namespace bh07::train::data
