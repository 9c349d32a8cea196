/* A C program against include/ntc.h and the static library: opens a .ntc file, prints
 * what it is, decodes mip 0 into the file argv[2] (raw little-endian floats), lays out the
 * GPU upload, writes the HLSL library, and checks that bad input (truncated and corrupted
 * bytes, null pointers, out-of-range arguments) gives error codes with messages.
 * Built and run by tests/c_program.rs; prints "all checks passed" and exits 0 on success. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ntc.h"

static int failures = 0;

#define CHECK(cond, ...)                                 \
    do {                                                 \
        if (!(cond)) {                                   \
            fprintf(stderr, "FAILED %s: ", #cond);       \
            fprintf(stderr, __VA_ARGS__);                \
            fprintf(stderr, " (%s)\n", ntc_last_error()); \
            failures++;                                  \
        }                                                \
    } while (0)

static unsigned char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *bytes = malloc((size_t)n);
    if (bytes && fread(bytes, 1, (size_t)n, f) != (size_t)n) {
        free(bytes);
        bytes = NULL;
    }
    fclose(f);
    *len = (size_t)n;
    return bytes;
}

/* Opening damaged bytes fails with a code and a message, and leaves *out null. */
static void expect_rejected(const unsigned char *bytes, size_t len, const char *what) {
    NtcMaterial *m = (NtcMaterial *)1;
    NtcStatus s = ntc_material_open(bytes, len, NULL, &m);
    CHECK(s != NTC_STATUS_OK && m == NULL, "%s was accepted", what);
    CHECK(strlen(ntc_last_error()) > 0, "%s: no message", what);
    printf("%s: status %u: %s\n", what, (unsigned)s, ntc_last_error());
    ntc_material_free(m);
}

static void describe(NtcMaterial *m, const NtcInfo *info) {
    printf("ntc %s: %ux%u, %u mips, %u channels, %u feature levels, %s addressing\n",
           ntc_version(), info->width, info->height, info->mip_count, info->channel_count,
           info->feature_levels, info->addressing ? "clamp" : "wrap");
    printf("network: G0 %u + G1 %u latent channels, %u inputs, layers", info->g0_channels,
           info->g1_channels, info->network_inputs);
    for (uint32_t l = 0; l < info->layer_count; l++) printf(" %u", info->layer_outputs[l]);
    printf(", weights %s\n", info->weight_precision == NTC_PRECISION_INT8  ? "int8"
                             : info->weight_precision == NTC_PRECISION_F16 ? "f16"
                                                                          : "f32");
    for (uint32_t c = 0; c < info->channel_count; c++) {
        NtcChannelInfo ch;
        CHECK(ntc_material_channel(m, c, &ch) == NTC_STATUS_OK, "channel %u", c);
        printf("channel %u: %s (%s, %s)%s\n", c, ch.name, ntc_semantic_name(ch.semantic),
               ch.color_space ? "srgb" : "linear", ch.derived ? ", derived" : "");
    }
}

static void decode_mip0(NtcMaterial *m, const char *out_path) {
    size_t needed = 0;
    CHECK(ntc_material_decode_mip(m, 0, NULL, 0, &needed) == NTC_STATUS_BUFFER_TOO_SMALL,
          "asking the size");
    float *texels = malloc(needed * sizeof(float));
    size_t written = 0;
    CHECK(ntc_material_decode_mip(m, 0, texels, needed, &written) == NTC_STATUS_OK, "decode");
    CHECK(written == needed, "wrote %zu of %zu", written, needed);
    FILE *f = fopen(out_path, "wb");
    CHECK(f && fwrite(texels, sizeof(float), needed, f) == needed, "writing %s", out_path);
    if (f) fclose(f);
    printf("mip 0: %zu values decoded\n", needed);
    free(texels);
}

static void gpu_data(NtcMaterial *m) {
    NtcUpload up;
    CHECK(ntc_material_upload(m, NTC_PRECISION_F16, &up) == NTC_STATUS_OK, "upload");
    printf("upload: uniform %zu bytes, latents %zu, weights %zu (precision %u)\n",
           up.uniform_size, up.latents_size, up.weights_size, (unsigned)up.precision);
    NtcBindings b = ntc_bindings_default();
    b.group = 1;
    NtcBytes hlsl;
    CHECK(ntc_material_shader(m, NTC_LANG_HLSL, up.precision, &b, 0, &hlsl) == NTC_STATUS_OK,
          "hlsl");
    CHECK(strstr((const char *)hlsl.data, "ntc_sample_stochastic(") != NULL, "no function");
    CHECK(strstr((const char *)hlsl.data, "space1") != NULL, "no space1");
    printf("hlsl library: %zu bytes\n", hlsl.size);
    NtcBytes spirv;
    CHECK(ntc_material_shader(m, NTC_LANG_SPIRV, NTC_PRECISION_F32, NULL, 1, &spirv) ==
              NTC_STATUS_OK, "spirv");
    CHECK(spirv.size % 4 == 0 && spirv.size > 20, "spirv size %zu", spirv.size);
    printf("spirv kernel: %zu bytes\n", spirv.size);
}

static void bad_arguments(NtcMaterial *m, const NtcInfo *info) {
    size_t n = 0;
    NtcInfo i2;
    NtcBytes b;
    CHECK(ntc_material_info(NULL, &i2) == NTC_STATUS_NULL_ARGUMENT, "null material");
    CHECK(ntc_material_info(m, NULL) == NTC_STATUS_NULL_ARGUMENT, "null out");
    CHECK(ntc_material_decode_mip(m, info->mip_count, NULL, 0, &n) ==
              NTC_STATUS_INVALID_ARGUMENT, "mip past the chain");
    CHECK(ntc_material_shader(m, 99, NTC_PRECISION_F32, NULL, 0, &b) ==
              NTC_STATUS_INVALID_ARGUMENT, "language 99");
    CHECK(ntc_material_shader(m, NTC_LANG_GLSL, NTC_PRECISION_F16, NULL, 0, &b) == NTC_STATUS_OK &&
              strstr((const char *)b.data, "unpackHalf2x16") != NULL, "glsl f16");
    CHECK(ntc_material_shader(m, NTC_LANG_WGSL, 7, NULL, 0, &b) == NTC_STATUS_INVALID_ARGUMENT,
          "precision 7");
    NtcBindings clash = ntc_bindings_default();
    clash.latents = clash.material;
    CHECK(ntc_material_shader(m, NTC_LANG_HLSL, NTC_PRECISION_F32, &clash, 0, &b) ==
              NTC_STATUS_INVALID_ARGUMENT, "clashing bindings");
    NtcChannelInfo ch;
    CHECK(ntc_material_channel(m, info->channel_count, &ch) == NTC_STATUS_INVALID_ARGUMENT,
          "channel past the last");
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s FILE.ntc MIP0.f32\n", argv[0]);
        return 2;
    }
    size_t len = 0;
    unsigned char *bytes = read_file(argv[1], &len);
    if (!bytes) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 2;
    }
    NtcMaterial *m = NULL;
    CHECK(ntc_material_open(bytes, len, NULL, &m) == NTC_STATUS_OK, "open %s", argv[1]);
    if (!m) return 1;
    NtcInfo info;
    CHECK(ntc_material_info(m, &info) == NTC_STATUS_OK, "info");
    CHECK(info.file_bytes == len, "file_bytes");
    describe(m, &info);
    decode_mip0(m, argv[2]);
    gpu_data(m);
    bad_arguments(m, &info);
    ntc_material_free(m);

    size_t cuts[] = {0, 7, 8, 64, len / 2, len - 1};
    char what[64];
    for (size_t i = 0; i < sizeof cuts / sizeof cuts[0]; i++) {
        snprintf(what, sizeof what, "truncated to %zu bytes", cuts[i]);
        expect_rejected(bytes, cuts[i], what);
    }
    for (size_t at = 9; at < len; at += len / 7) {
        bytes[at] ^= 0x5a;
        snprintf(what, sizeof what, "byte %zu corrupted", at);
        expect_rejected(bytes, len, what);
        bytes[at] ^= 0x5a;
    }
    NtcLimits small = ntc_limits_default();
    small.max_dimension = 16;
    NtcMaterial *m2 = NULL;
    CHECK(ntc_material_open(bytes, len, &small, &m2) == NTC_STATUS_LIMIT_EXCEEDED,
          "a 16-texel limit");
    CHECK(ntc_material_open(NULL, len, NULL, &m2) == NTC_STATUS_NULL_ARGUMENT, "null bytes");
    free(bytes);
    if (failures) {
        fprintf(stderr, "%d checks failed\n", failures);
        return 1;
    }
    printf("all checks passed\n");
    return 0;
}
