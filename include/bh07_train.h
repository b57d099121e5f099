/* bh07_train.h — the Being-H0.7 trainer's C API (libbh07_train, never part of libbh07).
 *
 * A trainer holds every tensor of a model in f32 (value, gradient, AdamW moments) plus the
 * training-only posterior branch: a frozen future-frame encoder (the context ViT and connector,
 * copied at create; InternViT or V-JEPA 2.1 as the model's, the latter at its own
 * future_image_size) and a Perceiver resampler whose K outputs pair with the K latent queries.
 * Each step packs the batch into one sequence with both branches (shared context; prior
 * [latents; actions]; posterior [future embeddings; actions]), computes
 *     L = L_FM(prior) + L_FM(post) + w_align L_align + w_norm R_norm + w_rank R_rank
 * and its gradients by hand-written backward passes, clips, and steps AdamW.
 *
 * A model without latent queries (n_latents 0) trains as a plain VLA of the same backbone: no
 * posterior branch, no future encoder or resampler, L = L_FM alone (the other terms report 0),
 * and future frames are not used.
 *
 * Rules as in bh07.h: opaque handles; structs carry struct_size (set it to sizeof, or use the
 * *_init functions); every call returns a bh07_status with a message
 * (bh07_trainer_last_error, or bh07_train_last_error when there is no trainer); out-parameters are
 * untouched on failure; a failed call leaves the trainer usable. One trainer is used by one
 * thread at a time; different trainers are independent. Results are bitwise the same for any
 * thread count.
 *
 * Memory is planned at create, as a session's is: the tensors' values, gradients and AdamW
 * moments in one arena each, and one step arena (every activation the backward needs, the
 * scratch, the batch's converted inputs) sized for the largest batch params allow (max_batch,
 * max_text, max_future). bh07_trainer_memory reports the sizes; compute and step allocate
 * nothing (the first call on a thread other than the creating one makes that thread's GEMM
 * scratch, once). A batch beyond the plan is refused with INVALID_ARGUMENT.
 */
#ifndef BH07_TRAIN_H
#define BH07_TRAIN_H

#include "bh07.h"

#ifdef __cplusplus
extern "C" {
#endif

#define BH07_TRAIN_ABI_VERSION 1

typedef struct bh07_trainer bh07_trainer;

/* How to train. Zeros in the "0:" fields mean the default written beside them. */
typedef struct bh07_train_params {
    uint32_t struct_size;
    int32_t n_threads;    /* 0: one per core the process may use (its CPU affinity)      */
    uint64_t seed;        /* noise, times, R_rank's projections, the resampler's init    */
    uint64_t total_steps; /* the schedule's length (1 .. 2^32-1); default 1000           */
    /* AdamW and its schedule (the official defaults): lr 1e-4, betas 0.9 / 0.999, eps 1e-8,
     * weight decay 1e-5 on tensors of two or more dimensions, warm-up min(warmup_ratio *
     * total_steps, warmup_steps) = min(5 %, 2000) steps, then cosine to min_lr 1e-7; clipping
     * of the global gradient norm at 1.0. */
    float lr, beta1, beta2, adam_eps, weight_decay, max_grad_norm, min_lr, warmup_ratio;
    uint32_t warmup_steps;
    /* Loss weights (the paper's): w_align 1e-3, w_norm 1e-4, w_rank 1e-4. */
    float w_align, w_norm, w_rank;
    float tau;             /* R_norm's floor on a latent state's norm; 0: sqrt(latent_dim)  */
    uint32_t align_layers; /* L_align over the last layers; 0: 9/28 of them, at least 1     */
    uint32_t rank_dim;     /* R_rank's projection width; 0: min(16, latent_dim)             */
    uint32_t resampler_blocks, resampler_heads, resampler_mlp; /* 0: 2, the LLM's heads, 4x */
    /* Training-time RTC (Being-H0.5's): each sample draws a delay d in 0 .. rtc_max_delay-1
     * (weights exp(max-1-d), favouring short ones, or uniform when rtc_uniform is 1); its first
     * min(d, chunk_len) action rows become a known prefix at t = 1 and take no loss. 0: off.
     * The model records it (bh07_model_info.rtc_max_delay of its exports), so the chunker
     * inpaints its prefixes. */
    uint32_t rtc_max_delay, rtc_uniform;
    /* The largest batch the step arena is planned for (larger ones are refused): samples per
     * call (1 .. 64; 0: 4), instruction ids per sample (0: the model's max_text_tokens), future
     * frames per sample (1 .. 64, whole tubelets; 0: n_views * tubelet; a plain VLA's is always 0). Memory grows with all
     * three: see bh07_trainer_memory. */
    uint32_t max_batch, max_text, max_future;
    /* Appended in ABI 1: the frozen future encoder's input side in pixels. 0: 256 for a V-JEPA 2.1
     * model (the paper's; its rotary positions take any grid), the model's image_size for an
     * InternViT one (its learned position table fixes it, so no other value is accepted). A
     * V-JEPA side must be a multiple of the patch with an even patch grid. Not kept in states:
     * a resumed trainer takes it from its params, like the schedule. */
    uint32_t future_image_size;
} bh07_train_params;
#define BH07_TRAIN_PARAMS_MIN_SIZE (offsetof(bh07_train_params, resampler_mlp) + sizeof(uint32_t))
/* Fills the defaults above (as zeros where "0:" says so). */
BH07_API void bh07_train_params_init(bh07_train_params *params);

/* A trainer from a runtime model file (f32, f16 or bf16; the paper's sequence layout, with latent
 * queries or, for a plain VLA, without), or from an official-layout checkpoint directory
 * (config.json + *.safetensors, as bh07_trainer_export_checkpoint writes it; its posterior tensors
 * are taken when all are there, else the posterior is made as for a model file). Statuses: IO,
 * FORMAT (as bh07_model_load), UNSUPPORTED (quantised weights, a sequence template with fixed
 * runs), INVALID_ARGUMENT (bad params). The posterior is initialised from params.seed. */
BH07_API bh07_status bh07_trainer_create(const char *model_path, const bh07_train_params *params,
                                         bh07_trainer **out_trainer);
/* A trainer from a state file of bh07_trainer_save_state: tensors, moments and step count as
 * saved; params give the rest (the schedule, weights, threads; its resampler sizes must match). */
BH07_API bh07_status bh07_trainer_resume(const char *state_path, const bh07_train_params *params,
                                         bh07_trainer **out_trainer);
/* NULL is a no-op. */
BH07_API void bh07_trainer_free(bh07_trainer *trainer);
/* Optimiser steps done (a resumed state's count included); 0 for NULL. */
BH07_API uint64_t bh07_trainer_steps_done(const bh07_trainer *trainer);
/* The model's sizes, as bh07_model_get_info gives them for the exported model. */
BH07_API bh07_status bh07_trainer_model_info(bh07_trainer *trainer, bh07_model_info *out_info);
/* What a trainer holds, in bytes: planned at create, fixed afterwards. */
typedef struct bh07_train_memory {
    uint32_t struct_size;
    uint64_t values;       /* every tensor's f32 values                                      */
    uint64_t grads;        /* gradients (not the frozen future encoder's)                     */
    uint64_t moments;      /* AdamW's two moments (idem)                                      */
    uint64_t activations;  /* the step arena: tapes, scratch, packed streams                  */
    uint64_t inputs;       /* the batch's converted inputs (images preprocessed, noise)       */
    uint64_t gemm_scratch; /* the threads' matrix-product packing buffers                     */
    uint64_t total;        /* the sum                                                         */
} bh07_train_memory;
#define BH07_TRAIN_MEMORY_MIN_SIZE (offsetof(bh07_train_memory, total) + sizeof(uint64_t))
BH07_API bh07_status bh07_trainer_memory(bh07_trainer *trainer, bh07_train_memory *out_memory);
/* Message of the trainer's last failed call ("" if none; "" for NULL). */
BH07_API const char *bh07_trainer_last_error(const bh07_trainer *trainer);
/* Message of this thread's last failed trainer call, with or without a trainer (never NULL). */
BH07_API const char *bh07_train_last_error(void);

/* One training sample. Context images: n_views * n_frames of them, oldest frame first, then by
 * view (the model's window; a V-JEPA model encodes each view's consecutive `tubelet` frames
 * together, as the runtime's window does); future images: 1 .. max_future frames after the chunk
 * starts, in the same order (with tubelet > 1: a multiple of n_views * tubelet, resized to
 * future_image_size), each view's consecutive tubelet frames one clip of the frozen future
 * encoder (a plain VLA reads neither future_images nor n_future). Images are preprocessed as the
 * runtime does (bh07_context_push_image); image.view is not read. */
typedef struct bh07_train_sample {
    uint32_t struct_size;
    const int32_t *text_ids; /* the instruction, n_text (<= max_text) ids below vocab_size  */
    uint32_t n_text;
    const bh07_image *images; /* n_images == n_views * n_frames                           */
    uint32_t n_images;
    const bh07_image *future_images;
    uint32_t n_future;
    const float *state;       /* state_dim values                                          */
    const float *actions;     /* chunk_len * action_dim, row-major, the chunk to learn     */
    const float *action_mask; /* the same size, 1 where a slot is the robot's; NULL: all 1 */
} bh07_train_sample;
#define BH07_TRAIN_SAMPLE_MIN_SIZE (offsetof(bh07_train_sample, action_mask) + sizeof(void *))

typedef struct bh07_train_losses {
    uint32_t struct_size;
    float total, fm_prior, fm_post, align, norm, rank; /* the loss and its terms (unweighted) */
    float grad_norm; /* before clipping (bh07_trainer_step only; 0 after compute)           */
    float lr;        /* the learning rate the step used                                      */
    uint64_t step;   /* optimiser steps done after the call                                  */
} bh07_train_losses;
#define BH07_TRAIN_LOSSES_MIN_SIZE (offsetof(bh07_train_losses, step) + sizeof(uint64_t))

/* Loss and gradients of a batch of n samples (1 .. max_batch), gradients overwritten; no update.
 * The noise and time of sample i at step k, and R_rank's projection, come from params.seed's
 * counter-based stream: the same (seed, step, batch) gives the same gradients.
 * INVALID_ARGUMENT for NULL or wrong-length arrays, NaN/Inf or values over
 * BH07_MAX_INPUT_MAGNITUDE, token ids outside the vocabulary, a wrong image count or size;
 * NUMERIC when the loss or a gradient is not finite (nothing is updated). */
BH07_API bh07_status bh07_trainer_compute(bh07_trainer *trainer, const bh07_train_sample *batch,
                                          uint32_t n, bh07_train_losses *out_losses);
/* compute, then clipping and one AdamW step. */
BH07_API bh07_status bh07_trainer_step(bh07_trainer *trainer, const bh07_train_sample *batch,
                                       uint32_t n, bh07_train_losses *out_losses);

/* Gradient accumulation: accumulate adds a batch's gradients to those held since the last
 * compute (the first accumulate after a step or apply starts afresh, as compute does); apply
 * then steps once on their mean (each micro-batch's gradients weighted 1 / their count, as
 * PyTorch's loss / accumulation_steps) with clipping and AdamW. Each micro-batch of a step has
 * noise and times of its own (seed, step, micro-batch, sample); R_rank's projection is the
 * step's. A NUMERIC failure drops what was held (other failures keep it). apply's out_losses carry
 * grad_norm, lr and step (the loss terms are zero); INVALID_ARGUMENT when nothing is held.
 * step is compute + apply. */
BH07_API bh07_status bh07_trainer_accumulate(bh07_trainer *trainer, const bh07_train_sample *batch,
                                             uint32_t n, bh07_train_losses *out_losses);
BH07_API bh07_status bh07_trainer_apply(bh07_trainer *trainer, bh07_train_losses *out_losses);

/* Tensors by their checkpoint names (the runtime's, plus posterior.future_encoder.* and
 * posterior.resampler.*). size: the element count; get/set copy exactly n floats (n must be
 * the size); the gradient is the last compute's. INVALID_ARGUMENT for an unknown name. */
BH07_API bh07_status bh07_trainer_param_size(bh07_trainer *trainer, const char *name, size_t *n);
BH07_API bh07_status bh07_trainer_get_param(bh07_trainer *trainer, const char *name, float *out,
                                            size_t n);
BH07_API bh07_status bh07_trainer_set_param(bh07_trainer *trainer, const char *name,
                                            const float *values, size_t n);
BH07_API bh07_status bh07_trainer_get_grad(bh07_trainer *trainer, const char *name, float *out,
                                           size_t n);
/* Trains or freezes every tensor whose name contains pattern (the future encoder stays frozen);
 * *n_matched tells how many matched: INVALID_ARGUMENT when none did. */
BH07_API bh07_status bh07_trainer_set_trainable(bh07_trainer *trainer, const char *pattern,
                                                int trainable, uint32_t *n_matched);

/* The training data's normalisation statistics per unified slot (what LeRobot and openpi keep):
 * mean, std, 1st and 99th percentiles, and which slots the data fills (used: 0 or 1), state_dim
 * values each for the state, action_dim for the actions. Kept in state files and written into
 * exported models as beingh07.norm.{state,action}.{mean,std,p01,p99,used}. bh07-train sets them
 * from an HDF5 dataset. INVALID_ARGUMENT for a NULL array, a value that is not finite, a negative
 * std, p01 above p99 or a used flag other than 0 and 1. */
typedef struct bh07_train_norm_stats {
    uint32_t struct_size;
    const float *state_mean, *state_std, *state_p01, *state_p99;
    const uint8_t *state_used;
    const float *action_mean, *action_std, *action_p01, *action_p99;
    const uint8_t *action_used;
} bh07_train_norm_stats;
#define BH07_TRAIN_NORM_STATS_MIN_SIZE \
    (offsetof(bh07_train_norm_stats, action_used) + sizeof(void *))
BH07_API bh07_status bh07_trainer_set_norm_stats(bh07_trainer *trainer,
                                                 const bh07_train_norm_stats *stats);

/* An embodiment for the exported model (bh07.h, "Embodiments"): how the training data's native
 * state and actions map into the unified slots and how they were normalised, so the runtime's
 * native calls undo it. The same struct bh07_model_get_embodiment fills; its arrays are copied.
 * One of the same name is replaced. The trainer starts with the embodiments of the model file it
 * was created from; states keep them; bh07_trainer_export writes them. bh07-train sets one from
 * its mapping (embodiment, normalize*). INVALID_ARGUMENT for NULL, a bad name, dims outside
 * 1 .. the model's widths, a slot past them or twice, a mode over BH07_NORM_BINARY, a statistic
 * that is not finite, lo > hi (min_max, q99) or a negative std; CAPACITY past
 * BH07_MAX_EMBODIMENTS. */
BH07_API bh07_status bh07_trainer_set_embodiment(bh07_trainer *trainer,
                                                 const bh07_embodiment_info *embodiment);

/* The whole state (tensors, moments, trainable flags, step count) in one file. */
BH07_API bh07_status bh07_trainer_save_state(bh07_trainer *trainer, const char *path);
/* A runtime model (f32 GGUF for bh07_model_load): the posterior is left out; the normalisation
 * statistics, when set, are in its metadata. */
BH07_API bh07_status bh07_trainer_export(bh07_trainer *trainer, const char *path);
/* An official-layout checkpoint directory (created if absent): config.json and an f32
 * model.safetensors with every tensor, the posterior's included, under its checkpoint name; for
 * PyTorch training elsewhere, bh07-convert, or bh07_trainer_create again (bit for bit). */
BH07_API bh07_status bh07_trainer_export_checkpoint(bh07_trainer *trainer, const char *dir);

#ifdef __cplusplus
}
#endif

#endif /* BH07_TRAIN_H */
