/* Fused value-and-gradient kernel of a tanh MLP for FastValueFunction and FastMLP (compiled on first use by
 * controllers/native/__init__.py; the torch path is the fallback and the reference in tests).
 *
 * For every state s and pass i (R passes: the ego-first rows of a shared/player_input network, or one joint pass)
 *     h_0 = tanh(A_i x_s + c_i),  h_l = tanh(W_l h_{l-1} + b_l),  N_{i,o} = w_o . h_L + b_o
 *     dN_{i,o}/dx = A_i^T D_0 W_1^T D_1 ... W_L^T D_L w_o,  D_l = diag(1 - h_l^2),
 * giving M = R O rows (i, o) per state (M = 2 for a value network): values (count, M) and, unless the gradient
 * pointer is NULL (a forward pass alone), gradients (count, M, K) with K = n + 1 inputs.
 * States are processed in blocks of BLOCK rows whose activations stay in L1/L2; each layer is a register-tiled
 * product (ROWS rows x TILE hardware vectors per tile) in GCC/Clang vector types (AVX-512, AVX2, NEON or SSE, whatever
 * the compiler targets), so GEMM, bias, tanh and the derivative never leave the cache. Widths must be multiples
 * of 16 (the loader pads with zero units, which change nothing). float32 throughout.
 */

#include <stdlib.h>
#include <string.h>
#if defined(__AVX__)
#include <immintrin.h>
#endif

#define BLOCK 48 /* states per block (a multiple of ROWS) */
#define MAX_LAYERS 64 /* hidden layers at most (controllers/native/__init__.py says the same) */
#define LANES 16 /* widths are padded to a multiple of this (controllers/native/__init__.py says the same) */

/* one hardware vector: VLEN floats; a tile holds ROWS rows x TILE vectors of accumulators, sized so that the
 * accumulators, the loaded weights and one broadcast input fit the register file (32 zmm with AVX-512, 16 ymm with
 * AVX: 6 x 2 accumulators, enough independent FMA chains to cover the FMA latency; 16 xmm/q otherwise) */
#if defined(__AVX512F__)
#define VLEN 16
#define TILE 4
#define ROWS 4
#elif defined(__AVX__)
#define VLEN 8
#define TILE 2
#define ROWS 6
#else
#define VLEN 4
#define TILE 2
#define ROWS 4
#endif

typedef float vf __attribute__((vector_size(4 * VLEN)));
typedef float vfu __attribute__((vector_size(4 * VLEN), aligned(4)));
typedef int vi __attribute__((vector_size(4 * VLEN)));

#define LOAD(p) (*(const vfu *)(p))
#define STORE(p, v) (*(vfu *)(p) = (v))

/* Y[r, :N] = bias + X[r, :K] M[:K, :N] for ROWS rows r, NV vectors of columns from column offset of M, Y, bias. */
static inline __attribute__((always_inline)) void tile(const int NV, int K, const float *X, int ldx,
                                                       const float *M, int ldm, const float *bias, float *Y,
                                                       int ldy) {
    vf acc[ROWS][TILE];
    for (int v = 0; v < NV; v++) {
        vf start = bias ? (vf)LOAD(bias + VLEN * v) : (vf){0};
        for (int r = 0; r < ROWS; r++) acc[r][v] = start;
    }
    for (int k = 0; k < K; k++) {
        vf m[TILE];
        for (int v = 0; v < NV; v++) m[v] = LOAD(M + (size_t)k * ldm + VLEN * v);
        for (int r = 0; r < ROWS; r++) {
            const float x = X[r * ldx + k];
            for (int v = 0; v < NV; v++) acc[r][v] += x * m[v];
        }
    }
    for (int r = 0; r < ROWS; r++)
        for (int v = 0; v < NV; v++) STORE(Y + r * ldy + VLEN * v, acc[r][v]);
}

/* Y (rows, N) = bias + X (rows, K) M (K, N); rows a multiple of ROWS, N a multiple of 16; bias may be NULL. */
static void product(int rows, int K, int N, const float *X, int ldx, const float *M, const float *bias,
                    float *Y) {
    for (int r = 0; r < rows; r += ROWS) {
        const float *x = X + (size_t)r * ldx;
        float *y = Y + (size_t)r * N;
        int n = 0;
        for (; n + TILE * VLEN <= N; n += TILE * VLEN) tile(TILE, K, x, ldx, M + n, N, bias ? bias + n : NULL, y + n, N);
        for (; n < N; n += VLEN) tile(1, K, x, ldx, M + n, N, bias ? bias + n : NULL, y + n, N);
    }
}

/* tanh in float32: Eigen's rational approximation x P(x^2) / Q(x^2), clamped at |x| = 7.905 where it reaches
 * +-1 (NaN passes through); max error 3e-7. The AVX-512 and AVX builds divide by the hardware reciprocal (rcp14,
 * rcp) and a Newton step. */
#define TANH_BOUND 7.90531110763549805f
#define TANH_ONE 9.0f /* float32 tanh is 1 (to rounding) from here on: h = +-1 exactly, 1 - h^2 = 0 */
/* numerator P (odd part, times x) and denominator Q of the rational function, by Horner in x2 = x^2 */
#define TANH_P(x2) (((((-2.76076847742355e-16f * (x2) + 2.00018790482477e-13f) * (x2) - 8.60467152213735e-11f) \
    * (x2) + 5.12229709037114e-08f) * (x2) + 1.48572235717979e-05f) * (x2) + 6.37261928875436e-04f) * (x2) \
    + 4.89352455891786e-03f
#define TANH_Q(x2) ((1.19825839466702e-06f * (x2) + 1.18534705686654e-04f) * (x2) + 2.26843463243900e-03f) \
    * (x2) + 4.89352518554385e-03f

static inline float tanh_approx(float x) {
    if (x >= TANH_ONE) return 1.0f;
    if (x <= -TANH_ONE) return -1.0f;
    x = x > TANH_BOUND ? TANH_BOUND : x;
    x = x < -TANH_BOUND ? -TANH_BOUND : x;
    const float x2 = x * x;
    return x * (TANH_P(x2)) / (TANH_Q(x2));
}

/* the lanes of a where mask is set, else of b */
static inline vf select(vi mask, vf a, vf b) { return (vf)(((vi)a & mask) | ((vi)b & ~mask)); }

/* tanh_approx on a vector, without branches: comparisons with NaN are false, so a NaN input stays NaN */
static inline vf tanh_vector(vf input) {
    const vf bound = (vf){0} + TANH_BOUND, one = (vf){0} + 1.0f;
    vf x = select(input > bound, bound, input);
    x = select(x < -bound, -bound, x);
    const vf x2 = x * x, q = (TANH_Q(x2));
#if defined(__AVX512F__)
    vf r = (vf)_mm512_rcp14_ps((__m512)q); /* 1 / q to 14 bits, then one Newton step */
    r = r * (2.0f - q * r);
#elif defined(__AVX__)
    vf r = (vf)_mm256_rcp_ps((__m256)q); /* 1 / q to 12 bits, then one Newton step (q >= 4.9e-3: no overflow) */
    r = r * (2.0f - q * r);
#else
    const vf r = one / q;
#endif
    const vf result = x * (TANH_P(x2)) * r;
    const vi sign = (vi)input & (int)0x80000000u;
    const vf magnitude = (vf)((vi)input & 0x7fffffff);
    /* |input| >= TANH_ONE: +-1 exactly, the sign taken from the input */
    return select(magnitude >= TANH_ONE, (vf)(sign | (vi)one), result);
}

/* z = tanh(z) elementwise; count a multiple of VLEN */
static void activate(int count, float *z) {
    for (int j = 0; j < count; j += VLEN) STORE(z + j, tanh_vector(LOAD(z + j)));
}

/* h[r, units:width] = 0 for every row: padding units stay exactly zero even where an input is infinite
 * (their zero weights would make inf * 0 = NaN, which the zero outgoing weights would spread as NaN * 0) */
static void clear_padding(int rows, int units, int width, float *h) {
    if (units == width) return;
    for (int r = 0; r < rows; r++) memset(h + (size_t)r * width + units, 0, sizeof(float) * (width - units));
}

/* seed *= 1 - h^2 elementwise */
static void pull(int count, float *seed, const float *h) {
    for (int j = 0; j < count; j++) seed[j] *= 1.0f - h[j] * h[j];
}

/* a . b for count a multiple of VLEN, in VLEN partial sums */
static float dot(int count, const float *a, const float *b) {
    vf total = {0};
    for (int j = 0; j < count; j += VLEN) total += (vf)LOAD(a + j) * (vf)LOAD(b + j);
    float sum = 0.0f;
    for (int v = 0; v < VLEN; v++) sum += total[v];
    return sum;
}

/* y = tanh(x) elementwise over count floats, by the kernel's own code (vector path on whole vectors; for tests) */
void hj_tanh(int count, const float *x, float *y) {
    const int whole = count / VLEN * VLEN;
    memcpy(y, x, sizeof(float) * count);
    activate(whole, y);
    for (int j = whole; j < count; j++) y[j] = tanh_approx(y[j]);
}

/* Values (count, M) and gradients (count, M, K), M = R O, of the network at inputs x (count, K); see the file
 * comment. gradient may be NULL: the values alone (no backward pass).
 * first_t: R blocks of A_i^T (K, H_0); first: R blocks of A_i (H_0, KP), zero-padded to KP = K rounded up to 16
 * columns; first_bias: R blocks of c_i (H_0); hidden_t / hidden / hidden_bias: for l = 1 .. L-1 the blocks
 * W_l^T (H_{l-1}, H_l), W_l (H_l, H_{l-1}), b_l (H_l), concatenated; output (O, H_{L-1}), output_bias (O);
 * widths: the L layer widths, multiples of 16; units: the true widths (the rest is zero padding).
 * Returns 0, or -1 on bad sizes or failed allocation (nothing written then). */
int hj_value_gradient(int count, int K, int R, int O, int L, const int *widths, const int *units,
                      const float *first_t, const float *first, const float *first_bias, const float *hidden_t,
                      const float *hidden, const float *hidden_bias, const float *output, const float *output_bias,
                      const float *x,
                      float *values, float *gradient) {
    if (count < 0 || K < 1 || L < 1 || L > MAX_LAYERS || R < 1 || O < 1) return -1;
    const int M = R * O;
    const int KP = (K + LANES - 1) / LANES * LANES;
    size_t offsets[MAX_LAYERS], total = 0, widest = KP, hidden_size = 0;
    for (int l = 0; l < L; l++) {
        if (widths[l] < LANES || widths[l] % LANES || units[l] < 1 || units[l] > widths[l]) return -1;
        offsets[l] = total;
        total += (size_t)R * BLOCK * widths[l];
        if ((size_t)widths[l] > widest) widest = widths[l];
        if (l > 0) hidden_size += (size_t)widths[l - 1] * widths[l];  /* floats of all W_l */
    }
    /* activations of every layer and pass, two seed buffers, padded inputs */
    size_t floats = total + 2 * BLOCK * widest + (size_t)BLOCK * K;
    float *memory = aligned_alloc(64, ((floats * sizeof(float) + 63) / 64) * 64);
    if (!memory) return -1;
    float *seed = memory + total, *next = seed + BLOCK * widest, *inputs = next + BLOCK * widest;

    for (int start = 0; start < count; start += BLOCK) {
        const int rows = count - start < BLOCK ? count - start : BLOCK;
        const int padded = (rows + ROWS - 1) / ROWS * ROWS;
        memcpy(inputs, x + (size_t)start * K, sizeof(float) * rows * K);
        if (padded > rows) memset(inputs + (size_t)rows * K, 0, sizeof(float) * (padded - rows) * K);
        for (int i = 0; i < R; i++) {
            float *h = memory + offsets[0] + (size_t)i * BLOCK * widths[0];
            product(padded, K, widths[0], inputs, K, first_t + (size_t)i * K * widths[0],
                    first_bias + (size_t)i * widths[0], h);
            activate(padded * widths[0], h);
            clear_padding(padded, units[0], widths[0], h);
            const float *weights = hidden_t, *bias = hidden_bias;
            for (int l = 1; l < L; l++) {
                float *below = memory + offsets[l - 1] + (size_t)i * BLOCK * widths[l - 1];
                float *above = memory + offsets[l] + (size_t)i * BLOCK * widths[l];
                product(padded, widths[l - 1], widths[l], below, widths[l - 1], weights, bias, above);
                activate(padded * widths[l], above);
                clear_padding(padded, units[l], widths[l], above);
                weights += (size_t)widths[l - 1] * widths[l];
                bias += widths[l];
            }
        }
        for (int i = 0; i < R; i++) {
            for (int o = 0; o < O; o++) {
                const int row = i * O + o, top = widths[L - 1];
                const float *h = memory + offsets[L - 1] + (size_t)i * BLOCK * top;
                const float *w = output + (size_t)o * top;
                for (int s = 0; s < rows; s++) {
                    values[(size_t)(start + s) * M + row] = output_bias[o] + dot(top, h + (size_t)s * top, w);
                    if (!gradient) continue;
                    for (int j = 0; j < top; j++) {
                        const float a = h[(size_t)s * top + j];
                        seed[(size_t)s * top + j] = w[j] * (1.0f - a * a);
                    }
                }
                if (!gradient) continue;
                for (int s = rows; s < padded; s++) memset(seed + (size_t)s * top, 0, sizeof(float) * top);
                /* back through the hidden layers, last first: seed_{l-1} = (seed_l W_l) * (1 - h_{l-1}^2) */
                size_t back = hidden_size;
                for (int l = L - 1; l >= 1; l--) {
                    back -= (size_t)widths[l - 1] * widths[l];  /* W_l starts here in ``hidden`` */
                    const float *below = memory + offsets[l - 1] + (size_t)i * BLOCK * widths[l - 1];
                    product(padded, widths[l], widths[l - 1], seed, widths[l], hidden + back, NULL, next);
                    pull(padded * widths[l - 1], next, below);
                    float *swap = seed;
                    seed = next;
                    next = swap;
                }
                /* dN/dx = seed_0 A_i: a (padded, KP) product with A_i zero-padded to KP columns */
                product(padded, widths[0], KP, seed, widths[0], first + (size_t)i * widths[0] * KP, NULL, next);
                for (int s = 0; s < rows; s++)
                    memcpy(gradient + ((size_t)(start + s) * M + row) * K, next + (size_t)s * KP, sizeof(float) * K);
            }
        }
    }
    free(memory);
    return 0;
}
