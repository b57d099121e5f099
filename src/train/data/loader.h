// Batches of training windows, read ahead by a thread of their own so a step never waits on the
// disk: a seeded shuffle (a fresh permutation of every window each epoch), two batches in
// flight (the one the caller trains on, the one being read). The order depends only on the seed
// and the start, never on timing. HDF5 (Debian's build is not thread-safe) is called only from
// the loader's thread while it runs.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "bh07_train.h"
#include "train/data/dataset.h"

namespace bh07::train::data {

class Loader {
  public:
    // batch windows per step; start: batches already consumed (a resumed run's steps).
    Loader(const Dataset &ds, uint32_t batch, uint64_t seed, uint64_t start);
    ~Loader();
    Loader(const Loader &) = delete;
    Loader &operator=(const Loader &) = delete;

    // The next batch; its samples and images stay valid until the next call. "" or the reader's
    // error (the loader then stops).
    std::string next(const bh07_train_sample **batch);
    // The windows of batch k of n_windows (what next() returns k-th, counting from 0).
    static std::vector<size_t> batch_windows(size_t n_windows, uint32_t batch, uint64_t seed,
                                             uint64_t k);

  private:
    struct Slot {
        std::vector<SampleBuffers> buffers;
        std::vector<bh07_train_sample> samples;
        std::vector<std::vector<bh07_image>> images, future;
        bool ready = false;
        std::string error;
    };
    void run(uint64_t start);
    void fill(Slot &s, uint64_t k, Hdf5File &f);

    const Dataset &ds_;
    uint32_t batch_;
    uint64_t seed_;
    Slot slots_[2];
    uint64_t next_batch_;  // the consumer's
    bool started_ = false;
    std::string failed_;
    std::vector<size_t> perm_;  // the loader thread's: the epoch it is reading
    uint64_t perm_epoch_ = ~uint64_t(0);
    std::mutex mu_;
    std::condition_variable cv_;
    bool stop_ = false;
    std::thread worker_;
};

}  // namespace bh07::train::data
