/* A downstream C program: one control step through the installed library. Built by
 * tests/consumer/run.sh with CMake (bh07::bh07, bh07::bh07_static) and with a plain cc line from
 * pkg-config; it uses libm itself only through the library. Prints the kernel path and exits 0
 * when every call returned OK and the actions are finite. */
#include <stdio.h>
#include <stdlib.h>

#include "bh07.h"

int main(int argc, char **argv) {
    bh07_model *m = NULL;
    bh07_session *s = NULL;
    bh07_model_info info;
    bh07_sample_params sp;
    static unsigned char px[32 * 24 * 3];
    float state[4096] = {0};
    float *act;
    size_t n, i;
    uint32_t v;
    if (argc < 2) return 2;
    if (bh07_model_load(argv[1], NULL, &m) != BH07_OK) {
        printf("load: %s\n", bh07_last_error());
        return 1;
    }
    info.struct_size = sizeof(info);
    if (bh07_model_get_info(m, &info) != BH07_OK || info.state_dim > 4096) return 1;
    if (bh07_session_create(m, NULL, &s) != BH07_OK) return 1;
    for (i = 0; i < sizeof(px); ++i) px[i] = (unsigned char)(i * 7);
    for (v = 0; v < info.n_views; ++v) {
        bh07_image img = {sizeof(bh07_image), 0, 32, 24, 0, px};
        img.view = v;
        if (bh07_context_push_image(s, &img) != BH07_OK) return 1;
    }
    if (bh07_context_push_state(s, state, info.state_dim) != BH07_OK) return 1;
    if (bh07_forward_latents(s) != BH07_OK) return 1;
    n = (size_t)info.chunk_len * info.action_dim;
    act = (float *)malloc(n * sizeof(float));
    bh07_sample_params_init(&sp);
    if (!act || bh07_sample_actions(s, &sp, act, n) != BH07_OK) return 1;
    for (i = 0; i < n; ++i)
        if (act[i] != act[i]) return 1;
    printf("consumer: ok (%s, %s, ABI %u)\n", bh07_version_string(), bh07_kernel_path(),
           bh07_abi_version());
    free(act);
    bh07_session_free(s);
    bh07_model_free(m);
    return 0;
}
