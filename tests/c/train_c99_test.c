/* The trainer's C API from C99 (libbh07_train) on the tiny model: create, steps on a synthetic
 * batch, gradients by name, bad input leaving the trainer usable, bitwise determinism across
 * thread counts, save/resume equal to never stopping, export to a model the runtime loads, the
 * memory plan (its report; no heap allocation in compute and step, malloc interposed; batches
 * beyond the plan refused).
 *
 *   bh07_train_c99_test TINY.gguf TINY_Q8_0.gguf NO_LATENTS.gguf WORK_DIR [TINY_VJEPA.gguf]
 *
 * With the V-JEPA model: its future frames go in whole tubelets of every view at
 * future_image_size (bad sizes and counts refused by name), steps train the encoder, the export
 * runs in the runtime. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "alloc_count.h"
#include "bh07.h"
#include "bh07_train.h"
#include "check.h"

enum { W = 40, H = 30, MAXI = 8, MAXF = 4 };
static uint8_t g_rgb[MAXI + MAXF][W * H * 3];
static bh07_image g_img[MAXI], g_fut[MAXF];
static float g_state[2][4096], g_actions[2][8 * 4096];
static int32_t g_text[2][5];
static bh07_model_info g_info;

static void make_batch(bh07_train_sample *batch, uint32_t n_images) {
    uint32_t s, i, j;
    for (i = 0; i < MAXI + MAXF; ++i)
        for (j = 0; j < W * H * 3; ++j) g_rgb[i][j] = (uint8_t)((j * 13 + i * 71 + j / 9) & 0xff);
    for (i = 0; i < MAXI; ++i) {
        g_img[i].struct_size = sizeof(bh07_image);
        g_img[i].view = 0;
        g_img[i].width = W;
        g_img[i].height = H;
        g_img[i].stride_bytes = 0;
        g_img[i].rgb = g_rgb[i];
    }
    for (i = 0; i < MAXF; ++i) {
        g_fut[i] = g_img[0];
        g_fut[i].rgb = g_rgb[MAXI + i];
    }
    for (s = 0; s < 2; ++s) {
        for (i = 0; i < g_info.state_dim; ++i) g_state[s][i] = (float)sin(0.3 * i + s);
        for (i = 0; i < g_info.chunk_len * g_info.action_dim; ++i)
            g_actions[s][i] = (float)cos(0.07 * i + s);
        for (i = 0; i < 5; ++i) g_text[s][i] = (int32_t)((7 * i + 3 * s + 1) % g_info.vocab_size);
        memset(&batch[s], 0, sizeof(batch[s]));
        batch[s].struct_size = sizeof(bh07_train_sample);
        batch[s].text_ids = g_text[s];
        batch[s].n_text = s ? 5 : 3;
        batch[s].images = g_img;
        batch[s].n_images = n_images;
        batch[s].future_images = g_fut;
        batch[s].n_future = s ? 2 : 1;
        batch[s].state = g_state[s];
        batch[s].actions = g_actions[s];
        batch[s].action_mask = NULL;
    }
}

static bh07_trainer *make(const char *path, int threads) {
    bh07_train_params p;
    bh07_trainer *t = NULL;
    bh07_train_params_init(&p);
    p.n_threads = threads;
    p.seed = 42;
    p.total_steps = 10;
    p.lr = 1e-3f;
    if (bh07_trainer_create(path, &p, &t) != BH07_OK) {
        printf("create: %s\n", bh07_train_last_error());
        exit(1);
    }
    return t;
}

static int same_param(bh07_trainer *a, bh07_trainer *b, const char *name) {
    size_t n = 0, i;
    float *x, *y;
    int same = 1;
    if (bh07_trainer_param_size(a, name, &n) != BH07_OK) return 0;
    x = (float *)malloc(n * sizeof(float));
    y = (float *)malloc(n * sizeof(float));
    bh07_trainer_get_param(a, name, x, n);
    bh07_trainer_get_param(b, name, y, n);
    for (i = 0; i < n; ++i) same &= memcmp(&x[i], &y[i], sizeof(float)) == 0;
    free(x);
    free(y);
    return same;
}

/* Exports t to DIR/NAME, loads it in the runtime and checks its latent count. */
/* embodied: the trainer was given the "c99arm" embodiment. */
static void check_export(bh07_trainer *t, const char *dir, const char *name, uint32_t n_latents,
                         int embodied) {
    char path[1024];
    bh07_model *model = NULL;
    snprintf(path, sizeof(path), "%s/%s", dir, name);
    CHECK(bh07_trainer_export(t, path) == BH07_OK, "export %s: %s", name,
          bh07_trainer_last_error(t));
    CHECK(bh07_model_load(path, NULL, &model) == BH07_OK, "runtime load of %s: %s", name,
          bh07_last_error());
    if (model) {
        bh07_model_info info;
        info.struct_size = sizeof(info);
        CHECK(bh07_model_get_info(model, &info) == BH07_OK && info.n_latents == n_latents,
              "%s: %u latents, expected %u", name, info.n_latents, n_latents);
        {
            bh07_embodiment_info e;
            uint32_t i = 0;
            e.struct_size = sizeof(e);
            CHECK(!embodied
                      ? bh07_model_n_embodiments(model) == 0
                      : bh07_model_n_embodiments(model) == 1 &&
                            bh07_model_find_embodiment(model, "c99arm", &i) == BH07_OK &&
                            bh07_model_get_embodiment(model, i, &e) == BH07_OK &&
                            e.action_dim == 3 && e.action_slots[2] == 18 && e.action_hi[1] == 3.0f,
                  "%s: the trainer's embodiment", name);
        }
        bh07_model_free(model);
    }
}

int main(int argc, char **argv) {
    bh07_model *model = NULL;
    bh07_trainer *t, *t2, *t3, *sentinel = (bh07_trainer *)&g_pass;
    bh07_train_sample batch[2];
    bh07_train_losses l, l2;
    bh07_train_params p;
    bh07_status st;
    size_t n = 0;
    float *grad;
    char path[1024];
    uint32_t matched = 0;
    int i;
    const char *probe = "language_model.model.layers.0.mlp_mot_gen.down_proj.weight";
    if (argc < 5) {
        fprintf(stderr, "usage: %s TINY.gguf TINY_Q8_0.gguf NO_LATENTS.gguf WORK_DIR\n", argv[0]);
        return 2;
    }
    if (bh07_model_load(argv[1], NULL, &model) != BH07_OK) return 1;
    g_info.struct_size = sizeof(g_info);
    bh07_model_get_info(model, &g_info);
    bh07_model_free(model);

    /* --- create: refusals leave the out-parameter alone */
    bh07_train_params_init(&p);
    t = sentinel;
    CHECK(bh07_trainer_create(argv[2], &p, &t) == BH07_ERR_UNSUPPORTED && t == sentinel,
          "quantised model: %s", bh07_train_last_error());
    CHECK(bh07_trainer_create("/nonexistent.gguf", &p, &t) == BH07_ERR_IO, "missing file");
    p.beta1 = 1.5f;
    CHECK(bh07_trainer_create(argv[1], &p, &t) == BH07_ERR_INVALID_ARGUMENT, "beta1 1.5");
    CHECK(bh07_trainer_create(NULL, NULL, &t) == BH07_ERR_INVALID_ARGUMENT, "NULL path");
    bh07_train_params_init(&p);
    p.lr = NAN;
    CHECK(bh07_trainer_create(argv[1], &p, &t) == BH07_ERR_INVALID_ARGUMENT && t == sentinel,
          "NaN lr");
    bh07_train_params_init(&p);
    p.total_steps = 0;
    CHECK(bh07_trainer_create(argv[1], &p, &t) == BH07_ERR_INVALID_ARGUMENT, "0 total steps");
    bh07_train_params_init(&p);
    p.resampler_heads = 7; /* does not divide the width */
    CHECK(bh07_trainer_create(argv[1], &p, &t) == BH07_ERR_INVALID_ARGUMENT, "resampler heads");
    bh07_train_params_init(&p);

    /* --- steps: from the first, with the heap watched (nothing printed while counting: stdio
     * allocates its buffer on first use) */
    printf("steps on the tiny model\n");
    alloc_count_begin();
    CHECK(!COUNT_ALLOCS || (free(malloc(16)), alloc_count_end() == 1),
          "the allocation counter does not see malloc");
    t = make(argv[1], 2);
    {
        bh07_train_memory mem;
        memset(&mem, 0, sizeof(mem));
        mem.struct_size = sizeof(mem);
        CHECK(bh07_trainer_memory(t, &mem) == BH07_OK, "memory report");
        CHECK(mem.values > 0 && mem.grads > 0 && mem.moments == 2 * mem.grads &&
                  mem.grads < mem.values && mem.activations > 0 && mem.inputs > 0 &&
                  mem.total == mem.values + mem.grads + mem.moments + mem.activations + mem.inputs +
                                   mem.gemm_scratch,
              "memory report: values %llu grads %llu moments %llu activations %llu",
              (unsigned long long)mem.values, (unsigned long long)mem.grads,
              (unsigned long long)mem.moments, (unsigned long long)mem.activations);
        printf(
            "planned: values %llu, gradients %llu, moments %llu, step arena %llu, inputs %llu, "
            "GEMM scratch %llu bytes\n",
            (unsigned long long)mem.values, (unsigned long long)mem.grads,
            (unsigned long long)mem.moments, (unsigned long long)mem.activations,
            (unsigned long long)mem.inputs, (unsigned long long)mem.gemm_scratch);
    }
    make_batch(batch, g_info.n_views * g_info.n_frames);
    memset(&l, 0, sizeof(l));
    l.struct_size = sizeof(l);
    l2 = l;
    {
        bh07_status sts[3];
        bh07_train_losses ls[3];
        long allocs;
        alloc_count_begin();
        for (i = 0; i < 3; ++i) {
            ls[i] = l;
            sts[i] = bh07_trainer_step(t, batch, 2, &ls[i]);
        }
        st = bh07_trainer_compute(t, batch, 2, &l2);
        allocs = alloc_count_end();
        for (i = 0; i < 3; ++i) {
            l = ls[i];
            CHECK(sts[i] == BH07_OK, "step %d: %s", i, bh07_trainer_last_error(t));
            CHECK(isfinite(l.total) && l.total > 0 && isfinite(l.grad_norm) && l.grad_norm > 0,
                  "losses finite (%g, grad norm %g)", (double)l.total, (double)l.grad_norm);
            CHECK(l.step == (uint64_t)(i + 1), "step count %llu", (unsigned long long)l.step);
            printf(
                "step %d: total %.5f (fm %.5f / %.5f, align %.5f, norm %.5f, rank %.5f), "
                "grad norm %.4f, lr %.2e\n",
                i + 1, (double)l.total, (double)l.fm_prior, (double)l.fm_post, (double)l.align,
                (double)l.norm, (double)l.rank, (double)l.grad_norm, (double)l.lr);
        }
        CHECK(!COUNT_ALLOCS || allocs == 0, "%ld heap allocations in 3 steps and a compute",
              allocs);
        printf("heap allocations in 3 steps and a compute: %ld (counting %s)\n", allocs,
               COUNT_ALLOCS ? "on" : "off (sanitizer build)");
    }
    /* gradients by name after a compute */
    CHECK(st == BH07_OK && l2.step == 3, "compute");
    CHECK(bh07_trainer_param_size(t, probe, &n) == BH07_OK && n > 0, "param size");
    grad = (float *)calloc(n, sizeof(float));
    CHECK(bh07_trainer_get_grad(t, probe, grad, n) == BH07_OK, "get grad");
    {
        double ss = 0;
        size_t k;
        for (k = 0; k < n; ++k) ss += (double)grad[k] * grad[k];
        CHECK(ss > 0, "the probe's gradient is zero");
    }
    CHECK(bh07_trainer_get_grad(t, probe, grad, n - 1) == BH07_ERR_INVALID_ARGUMENT, "wrong n");
    CHECK(bh07_trainer_get_param(t, "no.such.tensor", grad, n) == BH07_ERR_INVALID_ARGUMENT,
          "unknown name");
    free(grad);

    /* --- normalisation statistics: checked, then kept for exports */
    {
        static float zero[4096], one[4096], bad[4096];
        static uint8_t used[4096];
        bh07_train_norm_stats ns;
        size_t k;
        for (k = 0; k < 4096; ++k) one[k] = 1.0f, bad[k] = 1.0f, used[k] = (uint8_t)(k < 3);
        memset(&ns, 0, sizeof(ns));
        ns.struct_size = sizeof(ns);
        ns.state_mean = zero, ns.state_std = one, ns.state_p01 = zero, ns.state_p99 = one;
        ns.state_used = used;
        ns.action_mean = zero, ns.action_std = bad, ns.action_p01 = zero, ns.action_p99 = one;
        ns.action_used = used;
        CHECK(bh07_trainer_set_norm_stats(t, &ns) == BH07_OK, "stats: %s",
              bh07_trainer_last_error(t));
        bad[2] = NAN;
        CHECK(bh07_trainer_set_norm_stats(t, &ns) == BH07_ERR_INVALID_ARGUMENT &&
                  strstr(bh07_trainer_last_error(t), "action slot 2") != NULL,
              "NaN std: %s", bh07_trainer_last_error(t));
        bad[2] = -1.0f;
        CHECK(bh07_trainer_set_norm_stats(t, &ns) == BH07_ERR_INVALID_ARGUMENT, "negative std");
        bad[2] = 1.0f;
        ns.state_p01 = one, ns.state_p99 = zero;
        CHECK(bh07_trainer_set_norm_stats(t, &ns) == BH07_ERR_INVALID_ARGUMENT, "p01 above p99");
        ns.state_p01 = zero, ns.state_p99 = one, ns.action_used = NULL;
        CHECK(bh07_trainer_set_norm_stats(t, &ns) == BH07_ERR_INVALID_ARGUMENT, "NULL used");
    }

    /* --- gradient accumulation */
    {
        bh07_trainer *a = make(argv[1], 2), *b = make(argv[1], 2);
        bh07_train_losses la, lb;
        float *g1, *g2;
        size_t k, ng = 0;
        la = l, lb = l;
        CHECK(bh07_trainer_apply(a, &la) == BH07_ERR_INVALID_ARGUMENT &&
                  strstr(bh07_trainer_last_error(a), "no gradients") != NULL,
              "apply with nothing held: %s", bh07_trainer_last_error(a));
        /* one micro-batch: accumulate + apply is step, bit for bit */
        CHECK(bh07_trainer_accumulate(a, batch, 2, &la) == BH07_OK && la.step == 0, "accumulate");
        CHECK(bh07_trainer_apply(a, &la) == BH07_OK && la.step == 1 && la.grad_norm > 0,
              "apply: %s", bh07_trainer_last_error(a));
        CHECK(bh07_trainer_step(b, batch, 2, &lb) == BH07_OK, "step");
        CHECK(la.grad_norm == lb.grad_norm && same_param(a, b, probe) &&
                  same_param(a, b, "posterior.resampler.queries"),
              "accumulate + apply differs from step");
        CHECK(bh07_trainer_apply(a, &la) == BH07_ERR_INVALID_ARGUMENT, "apply twice");
        /* micro-batches add their gradients: the action decoder learns only from the flow
         * loss, so a micro-batch with every action masked adds exact zeros to it; and each
         * micro-batch has noise of its own */
        {
            static float zeros[8 * 4096];
            const char *dec = "action_decoder.layer2.weight";
            bh07_train_losses l3 = l;
            double n1 = 0;
            int same = 1;
            CHECK(bh07_trainer_param_size(a, dec, &ng) == BH07_OK, "decoder size");
            g1 = (float *)malloc(ng * sizeof(float));
            g2 = (float *)malloc(ng * sizeof(float));
            CHECK(bh07_trainer_accumulate(a, batch, 2, &la) == BH07_OK &&
                      bh07_trainer_get_grad(a, dec, g1, ng) == BH07_OK,
                  "first micro-batch");
            batch[0].action_mask = batch[1].action_mask = zeros;
            CHECK(bh07_trainer_accumulate(a, batch, 2, &lb) == BH07_OK &&
                      bh07_trainer_get_grad(a, dec, g2, ng) == BH07_OK && lb.fm_prior == 0,
                  "a masked micro-batch: %s", bh07_trainer_last_error(a));
            batch[0].action_mask = batch[1].action_mask = NULL;
            for (k = 0; k < ng; ++k) {
                n1 += (double)g1[k] * g1[k];
                same = same && g1[k] == g2[k];
            }
            CHECK(n1 > 0 && same, "the masked micro-batch changed the held decoder gradient");
            CHECK(bh07_trainer_accumulate(a, batch, 2, &l3) == BH07_OK && l3.total != la.total,
                  "a third micro-batch with the first one's noise (%g)", (double)l3.total);
            CHECK(bh07_trainer_apply(a, &la) == BH07_OK && la.step == 2, "apply three");
        }
        /* compute starts afresh, whatever was held */
        CHECK(bh07_trainer_accumulate(a, batch, 2, &la) == BH07_OK &&
                  bh07_trainer_compute(a, batch, 2, &la) == BH07_OK &&
                  bh07_trainer_compute(b, batch, 2, &lb) == BH07_OK,
              "compute after accumulate");
        free(g1);
        free(g2);
        bh07_trainer_free(a);
        bh07_trainer_free(b);
    }

    /* --- bad input: a status, and the trainer goes on */
    CHECK(bh07_trainer_step(t, NULL, 2, &l) == BH07_ERR_INVALID_ARGUMENT, "NULL batch");
    CHECK(bh07_trainer_step(t, batch, 0, &l) == BH07_ERR_INVALID_ARGUMENT, "empty batch");
    batch[1].n_images = 1;
    CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_ERR_INVALID_ARGUMENT, "image count");
    batch[1].n_images = g_info.n_views * g_info.n_frames;
    g_actions[1][5] = NAN;
    CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_ERR_INVALID_ARGUMENT, "NaN action: %s",
          bh07_trainer_last_error(t));
    g_actions[1][5] = 0.5f;
    g_text[0][1] = (int32_t)g_info.vocab_size;
    CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_ERR_INVALID_ARGUMENT, "token id");
    g_text[0][1] = 1;
    CHECK(bh07_trainer_step(t, batch, 65, &l) == BH07_ERR_INVALID_ARGUMENT, "65 samples");
    {
        /* beyond the plan: max_batch 1, max_text 4, max_future 1 */
        bh07_train_sample two[2];
        bh07_train_params_init(&p);
        p.n_threads = 1, p.max_batch = 1, p.max_text = 4, p.max_future = 1;
        CHECK(bh07_trainer_create(argv[1], &p, &t2) == BH07_OK, "small plan: %s",
              bh07_train_last_error());
        two[0] = batch[0], two[1] = batch[0];
        CHECK(bh07_trainer_step(t2, two, 2, &l) == BH07_ERR_INVALID_ARGUMENT &&
                  strstr(bh07_trainer_last_error(t2), "max_batch") != NULL,
              "2 samples over max_batch 1: %s", bh07_trainer_last_error(t2));
        CHECK(bh07_trainer_step(t2, &batch[1], 1, &l) == BH07_ERR_INVALID_ARGUMENT &&
                  strstr(bh07_trainer_last_error(t2), "max_text") != NULL,
              "5 ids over max_text 4: %s", bh07_trainer_last_error(t2));
        two[0].n_future = 2;
        CHECK(bh07_trainer_step(t2, two, 1, &l) == BH07_ERR_INVALID_ARGUMENT &&
                  strstr(bh07_trainer_last_error(t2), "max_future") != NULL,
              "2 future frames over max_future 1: %s", bh07_trainer_last_error(t2));
        CHECK(bh07_trainer_step(t2, batch, 1, &l) == BH07_OK, "a batch inside the plan: %s",
              bh07_trainer_last_error(t2));
        bh07_trainer_free(t2);
        bh07_train_params_init(&p);
        p.max_batch = 65;
        CHECK(bh07_trainer_create(argv[1], &p, &t2) == BH07_ERR_INVALID_ARGUMENT, "max_batch 65");
        bh07_train_params_init(&p);
    }
    batch[0].n_future = 0;
    CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_ERR_INVALID_ARGUMENT, "no future frame");
    batch[0].n_future = 1;
    g_img[2].width = 0;
    CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_ERR_INVALID_ARGUMENT, "0-wide image");
    g_img[2].width = W;
    {
        static float mask[8 * 4096];
        size_t k, na = (size_t)g_info.chunk_len * g_info.action_dim;
        for (k = 0; k < na; ++k) mask[k] = 1.0f;
        mask[3] = 0.5f;
        batch[0].action_mask = mask;
        CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_ERR_INVALID_ARGUMENT, "mask of 0.5");
        batch[0].action_mask = NULL;
    }
    {
        float nan_value[1];
        nan_value[0] = NAN;
        CHECK(
            bh07_trainer_set_param(t, "latent_queries", nan_value, 1) == BH07_ERR_INVALID_ARGUMENT,
            "set_param with the wrong n");
    }
    {
        /* finite weights whose products overflow: NUMERIC, nothing updated, the step count kept */
        const char *bias = "action_decoder.layer2.bias";
        size_t nb = 0, k;
        float *saved, *huge;
        CHECK(bh07_trainer_param_size(t, bias, &nb) == BH07_OK && nb > 0, "bias size");
        saved = (float *)malloc(nb * sizeof(float));
        huge = (float *)malloc(nb * sizeof(float));
        CHECK(bh07_trainer_get_param(t, bias, saved, nb) == BH07_OK, "get bias");
        for (k = 0; k < nb; ++k) huge[k] = 3e38f;
        CHECK(bh07_trainer_set_param(t, bias, huge, nb) == BH07_OK, "set a huge bias");
        st = bh07_trainer_step(t, batch, 2, &l);
        CHECK(st == BH07_ERR_NUMERIC && strstr(bh07_trainer_last_error(t), "not finite") != NULL,
              "overflowing weights: %d %s", (int)st, bh07_trainer_last_error(t));
        CHECK(bh07_trainer_steps_done(t) == 3, "a failed step counted: %llu",
              (unsigned long long)bh07_trainer_steps_done(t));
        CHECK(bh07_trainer_get_param(t, bias, huge, nb) == BH07_OK && huge[0] == 3e38f,
              "a failed step updated the weights");
        CHECK(bh07_trainer_set_param(t, bias, saved, nb) == BH07_OK, "restore the bias");
        free(saved);
        free(huge);
    }
    CHECK(
        bh07_trainer_set_trainable(t, "no_such_pattern", 0, &matched) == BH07_ERR_INVALID_ARGUMENT,
        "pattern that matches nothing");
    CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_OK && l.step == 4, "usable after errors: %s",
          bh07_trainer_last_error(t));
    CHECK(bh07_trainer_set_trainable(t, "vit_model.", 0, &matched) == BH07_OK && matched > 0,
          "freeze the ViT");
    {
        const char *vit = "vit_model.encoder.layers.0.mlp.fc1.weight";
        size_t m = 0;
        float *before, *after;
        bh07_trainer_param_size(t, vit, &m);
        before = (float *)malloc(m * sizeof(float));
        after = (float *)malloc(m * sizeof(float));
        bh07_trainer_get_param(t, vit, before, m);
        CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_OK, "step with a frozen ViT");
        bh07_trainer_get_param(t, vit, after, m);
        CHECK(memcmp(before, after, m * sizeof(float)) == 0, "a frozen tensor moved");
        free(before);
        free(after);
    }
    bh07_trainer_free(t);

    /* --- determinism: 1 vs 3 threads, bitwise */
    t = make(argv[1], 1);
    t2 = make(argv[1], 3);
    for (i = 0; i < 2; ++i) {
        CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_OK &&
                  bh07_trainer_step(t2, batch, 2, &l2) == BH07_OK,
              "steps: %s", bh07_train_last_error());
        CHECK(memcmp(&l.total, &l2.total, sizeof(float)) == 0, "losses differ across threads");
    }
    CHECK(same_param(t, t2, probe) && same_param(t, t2, "posterior.resampler.queries") &&
              same_param(t, t2, "vit_model.embeddings.patch_embedding.weight"),
          "parameters differ across threads");

    /* --- save at step 2, resume, step once more == the straight trainer's third step */
    snprintf(path, sizeof(path), "%s/state.gguf", argv[4]);
    CHECK(bh07_trainer_save_state(t, path) == BH07_OK, "save: %s", bh07_trainer_last_error(t));
    bh07_train_params_init(&p);
    p.n_threads = 2;
    p.seed = 42;
    p.total_steps = 10;
    p.lr = 1e-3f;
    t3 = NULL;
    CHECK(bh07_trainer_resume(path, &p, &t3) == BH07_OK, "resume: %s", bh07_train_last_error());
    if (t3) {
        CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_OK &&
                  bh07_trainer_step(t3, batch, 2, &l2) == BH07_OK,
              "steps after resume: %s", bh07_train_last_error());
        CHECK(l2.step == 3 && memcmp(&l.total, &l2.total, sizeof(float)) == 0,
              "resumed loss differs");
        CHECK(same_param(t, t3, probe) && same_param(t, t3, "posterior.resampler.queries"),
              "resumed parameters differ");
        bh07_trainer_free(t3);
    }

    /* --- the official-layout checkpoint directory, and back: bit for bit */
    snprintf(path, sizeof(path), "%s/checkpoint", argv[4]);
    CHECK(bh07_trainer_export_checkpoint(t, path) == BH07_OK, "export checkpoint: %s",
          bh07_trainer_last_error(t));
    t3 = NULL;
    CHECK(bh07_trainer_create(path, &p, &t3) == BH07_OK, "create from the checkpoint: %s",
          bh07_train_last_error());
    if (t3) {
        CHECK(same_param(t, t3, probe) && same_param(t, t3, "posterior.resampler.queries") &&
                  same_param(t, t3,
                             "posterior.future_encoder.vit_model.embeddings.position_embedding") &&
                  same_param(t, t3, "vit_model.embeddings.patch_embedding.weight") &&
                  same_param(t, t3, "language_model.model.embed_tokens.weight"),
              "the checkpoint round trip is not bit-exact");
        bh07_trainer_free(t3);
    }

    /* --- export: a model the runtime loads, with the trained latent queries */
    /* --- an embodiment for the export: checked, then written (check_export loads it) */
    {
        uint32_t ss[2] = {0, 1}, as[3] = {0, 1, 18};
        uint8_t sm[2] = {BH07_NORM_MIN_MAX, BH07_NORM_IDENTITY},
                am[3] = {BH07_NORM_Q99, BH07_NORM_MEAN_STD, BH07_NORM_BINARY};
        float slo[2] = {-1, 0}, shi[2] = {1, 0}, alo[3] = {-2, 0, 0}, ahi[3] = {2, 3, 0};
        bh07_embodiment_info e;
        memset(&e, 0, sizeof(e));
        e.struct_size = sizeof(e);
        e.name = "c99arm";
        e.state_dim = 2, e.action_dim = 3;
        e.state_slots = ss, e.action_slots = as, e.state_modes = sm, e.action_modes = am;
        e.state_lo = slo, e.state_hi = shi, e.action_lo = alo, e.action_hi = ahi;
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_OK, "embodiment: %s",
              bh07_trainer_last_error(t));
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_OK, "the same name again (replaced)");
        CHECK(bh07_trainer_set_embodiment(t, NULL) == BH07_ERR_INVALID_ARGUMENT, "NULL");
        e.name = "two words";
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_ERR_INVALID_ARGUMENT, "bad name");
        e.name = "c99arm";
        as[2] = 0; /* slot 0 twice */
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_ERR_INVALID_ARGUMENT, "slot twice");
        as[2] = 4096;
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_ERR_INVALID_ARGUMENT, "slot past");
        as[2] = 18;
        alo[0] = 5; /* q01 over q99 */
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_ERR_INVALID_ARGUMENT, "lo > hi");
        alo[0] = -2;
        am[1] = 9;
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_ERR_INVALID_ARGUMENT, "mode 9");
        am[1] = BH07_NORM_MEAN_STD;
        ahi[1] = NAN;
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_ERR_INVALID_ARGUMENT, "NaN std");
        ahi[1] = 3;
        e.action_dim = 0;
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_ERR_INVALID_ARGUMENT, "no action dims");
        e.action_dim = UINT32_MAX;
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_ERR_INVALID_ARGUMENT, "2^32-1 dims");
        e.action_dim = 3, e.state_slots = NULL;
        CHECK(bh07_trainer_set_embodiment(t, &e) == BH07_ERR_INVALID_ARGUMENT, "NULL slots");
    }
    check_export(t, argv[4], "exported.gguf", g_info.n_latents, 1);
    bh07_trainer_free(t);
    bh07_trainer_free(t2);
    bh07_trainer_free(NULL);

    /* --- a model without latent queries trains as a plain VLA: the flow loss alone, no
     * posterior tensors, future frames not read; its export has no latents either */
    t = make(argv[3], 1);
    make_batch(batch, g_info.n_views * g_info.n_frames);
    batch[0].future_images = NULL, batch[0].n_future = 0;
    batch[1].future_images = NULL, batch[1].n_future = 1000; /* not read */
    CHECK(bh07_trainer_step(t, batch, 2, &l) == BH07_OK &&
              bh07_trainer_step(t, batch, 2, &l2) == BH07_OK,
          "plain VLA step: %s", bh07_trainer_last_error(t));
    CHECK(isfinite(l.fm_prior) && l.fm_prior > 0 && l.total == l.fm_prior && l.fm_post == 0 &&
              l.align == 0 && l.norm == 0 && l.rank == 0 && l2.fm_prior != l.fm_prior,
          "plain VLA losses: total %g fm %g/%g align %g norm %g rank %g", l.total, l.fm_prior,
          l.fm_post, l.align, l.norm, l.rank);
    CHECK(bh07_trainer_param_size(t, "latent_queries", &n) == BH07_ERR_INVALID_ARGUMENT &&
              bh07_trainer_param_size(t, "posterior.resampler.queries", &n) ==
                  BH07_ERR_INVALID_ARGUMENT,
          "a plain VLA holds latent or posterior tensors");
    check_export(t, argv[4], "plain.gguf", 0, 0);
    bh07_trainer_free(t);
    make_batch(batch, g_info.n_views * g_info.n_frames);

    /* --- training-time RTC: a delayed prefix changes the flow loss; a bad delay is refused */
    bh07_train_params_init(&p);
    p.seed = 42;
    p.rtc_max_delay = g_info.chunk_len + 1;
    CHECK(bh07_trainer_create(argv[1], &p, &t) == BH07_ERR_INVALID_ARGUMENT, "delay over T");
    p.rtc_max_delay = 4;
    CHECK(bh07_trainer_create(argv[1], &p, &t) == BH07_OK, "RTC trainer: %s",
          bh07_train_last_error());
    t2 = make(argv[1], 2);
    CHECK(bh07_trainer_compute(t, batch, 2, &l) == BH07_OK &&
              bh07_trainer_compute(t2, batch, 2, &l2) == BH07_OK,
          "RTC compute: %s", bh07_train_last_error());
    CHECK(isfinite(l.fm_prior) && l.fm_prior != l2.fm_prior, "RTC left the flow loss unchanged");
    CHECK(l.align == l2.align, "RTC touched the latents' terms");
    bh07_trainer_free(t);
    bh07_trainer_free(t2);

    if (argc > 5) { /* --- the V-JEPA 2.1 encoder: tubelets, the future encoder's own size */
        bh07_model *m = NULL;
        bh07_train_losses l3;
        uint32_t nf;
        CHECK(bh07_model_load(argv[5], NULL, &m) == BH07_OK, "load %s", argv[5]);
        g_info.struct_size = sizeof(g_info);
        CHECK(bh07_model_get_info(m, &g_info) == BH07_OK && g_info.tubelet == 2,
              "the V-JEPA model's tubelet %u", g_info.tubelet);
        bh07_model_free(m);
        nf = g_info.n_views * g_info.tubelet;
        memset(&l3, 0, sizeof(l3));
        l3.struct_size = sizeof(l3);
        bh07_train_params_init(&p);
        p.seed = 42, p.lr = 1e-3f, p.total_steps = 10;
        p.future_image_size = 40; /* 2.5 patches a side */
        CHECK(bh07_trainer_create(argv[5], &p, &t) == BH07_ERR_INVALID_ARGUMENT &&
                  strstr(bh07_train_last_error(), "future_image_size"),
              "a future side that is not whole patches: %s", bh07_train_last_error());
        p.future_image_size = 48; /* 3 patches: an odd grid the pixel shuffle cannot halve */
        CHECK(bh07_trainer_create(argv[5], &p, &t) == BH07_ERR_INVALID_ARGUMENT,
              "an odd future grid");
        p.future_image_size = 0;
        p.max_future = 3;
        CHECK(bh07_trainer_create(argv[5], &p, &t) == BH07_ERR_INVALID_ARGUMENT &&
                  strstr(bh07_train_last_error(), "tubelets"),
              "max_future of part tubelets: %s", bh07_train_last_error());
        p.max_future = 0;
        CHECK(bh07_trainer_create(argv[5], &p, &t) == BH07_OK, "V-JEPA trainer: %s",
              bh07_train_last_error());
        make_batch(batch, g_info.n_views * g_info.n_frames);
        batch[0].n_future = 1; /* half a tubelet */
        CHECK(bh07_trainer_compute(t, batch, 2, &l3) == BH07_ERR_INVALID_ARGUMENT &&
                  strstr(bh07_trainer_last_error(t), "tubelets"),
              "a future frame short of a tubelet: %s", bh07_trainer_last_error(t));
        batch[0].n_future = batch[1].n_future = nf;
        CHECK(bh07_trainer_compute(t, batch, 2, &l3) == BH07_OK && isfinite(l3.total) &&
                  l3.fm_prior > 0 && l3.align > 0,
              "V-JEPA compute: %s", bh07_trainer_last_error(t));
        {
            const char *qkv = "vit_model.blocks.0.attn.qkv.weight";
            size_t n = 0, i;
            float *g;
            double sum = 0;
            CHECK(bh07_trainer_param_size(t, qkv, &n) == BH07_OK && n > 0, "%s", qkv);
            g = (float *)malloc(n * sizeof(float));
            CHECK(g && bh07_trainer_get_grad(t, qkv, g, n) == BH07_OK, "the encoder's gradient: %s",
                  bh07_trainer_last_error(t));
            for (i = 0; g && i < n; ++i) sum += fabs(g[i]);
            CHECK(sum > 0, "the context encoder got no gradient");
            free(g);
            CHECK(bh07_trainer_param_size(
                      t, "posterior.future_encoder.vit_model.norms_block.3.weight", &n) == BH07_OK,
                  "the future encoder's tensors");
        }
        CHECK(bh07_trainer_step(t, batch, 2, &l3) == BH07_OK, "V-JEPA step: %s",
              bh07_trainer_last_error(t));
        check_export(t, argv[4], "vjepa.gguf", g_info.n_latents, 0);
        bh07_trainer_free(t);
    }
    printf("%d passed, %d failed\n", g_pass, g_fail);
    return g_fail ? 1 : 0;
}
