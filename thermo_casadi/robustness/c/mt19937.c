/* Python's random.Random for many chips at once (thermo_casadi.robustness.compiled, board/noise.py).
 *
 * CPython's _randommodule.c: random.seed(int) is init_by_array over the 32-bit words of |seed|
 * (little-endian, one word 0 for seed 0), and random() is genrand_res53. Integer arithmetic only,
 * so the state and the uniform doubles are Python's (and numpy RandomState's) on any CPU.
 * A chip's state is MT_N + 1 words: the 624 words, then the index of the next one.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#define MT_N 624
#define MT_M 397

/* CPython's init_genrand */
static void mt_init_genrand(uint32_t* mt, uint32_t s) {
  mt[0] = s;
  for (int i = 1; i < MT_N; ++i) mt[i] = 1812433253U * (mt[i - 1] ^ (mt[i - 1] >> 30)) + (uint32_t)i;
}

/* Generators seeded side by side (init_by_array's chains are independent from chip to chip). */
#define MT_SEED_LANES 16
/* Keys up to this many words (seeds below 2**128) are kept on the stack; longer ones on the heap. */
#define MT_SEED_KEY 4

/* CPython's init_by_array for MT_SEED_LANES generators at once, all with keys of `key_length` words:
 * kv[j][l] is word j of lane l's key; the states of the first `lanes` lanes go to out[l] (MT_N words and
 * the index). */
static void mt_seed_lanes(const uint32_t* base, int lanes, const uint32_t (*kv)[MT_SEED_LANES],
                          size_t key_length,
                          uint32_t* const* out) {
  uint32_t mt[MT_N][MT_SEED_LANES] __attribute__((aligned(32)));
  for (int s = 0; s < MT_N; ++s)
    for (int l = 0; l < MT_SEED_LANES; ++l) mt[s][l] = base[s];
  size_t i = 1, j = 0;
  for (size_t k = MT_N > key_length ? MT_N : key_length; k; --k) {
    for (int l = 0; l < MT_SEED_LANES; ++l)
      mt[i][l] = (mt[i][l] ^ ((mt[i - 1][l] ^ (mt[i - 1][l] >> 30)) * 1664525U)) + kv[j][l] + (uint32_t)j;
    ++i;
    ++j;
    if (i >= MT_N) {
      for (int l = 0; l < MT_SEED_LANES; ++l) mt[0][l] = mt[MT_N - 1][l];
      i = 1;
    }
    if (j >= key_length) j = 0;
  }
  for (size_t k = MT_N - 1; k; --k) {
    for (int l = 0; l < MT_SEED_LANES; ++l)
      mt[i][l] = (mt[i][l] ^ ((mt[i - 1][l] ^ (mt[i - 1][l] >> 30)) * 1566083941U)) - (uint32_t)i;
    ++i;
    if (i >= MT_N) {
      for (int l = 0; l < MT_SEED_LANES; ++l) mt[0][l] = mt[MT_N - 1][l];
      i = 1;
    }
  }
  for (int l = 0; l < lanes; ++l) {
    for (int s = 1; s < MT_N; ++s) out[l][s] = mt[s][l];
    out[l][0] = 0x80000000U;
    out[l][MT_N] = MT_N;
  }
}

/* Seed chip c from keys[key_start[c] .. key_start[c+1]-1] (CPython's init_by_array), runs of up to
 * MT_SEED_LANES chips whose keys have one length side by side. Returns 0, or -1 if a long key's words
 * could not be allocated. */
TCB_CLONES __attribute__((flatten)) int tcb_mt_seed(int n, const uint32_t* keys, const int64_t* key_start,
                                                 uint32_t* states) {
  uint32_t base[MT_N];
  uint32_t small[MT_SEED_KEY][MT_SEED_LANES];
  mt_init_genrand(base, 19650218U);
  for (int c = 0; c < n;) {
    const size_t len = (size_t)(key_start[c + 1] - key_start[c]);
    int lanes = 1;
    while (lanes < MT_SEED_LANES && c + lanes < n &&
           (size_t)(key_start[c + lanes + 1] - key_start[c + lanes]) == len)
      ++lanes;
    uint32_t(*kv)[MT_SEED_LANES] = len <= MT_SEED_KEY ? small : malloc(len * sizeof *kv);
    if (kv == NULL) return -1;
    uint32_t* out[MT_SEED_LANES];
    for (size_t j = 0; j < len; ++j)
      for (int l = 0; l < MT_SEED_LANES; ++l) kv[j][l] = l < lanes ? keys[key_start[c + l] + (int64_t)j] : 0U;
    for (int l = 0; l < lanes; ++l) out[l] = states + (size_t)(c + l) * (MT_N + 1);
    mt_seed_lanes(base, lanes, (const uint32_t(*)[MT_SEED_LANES])kv, len, out);
    if (kv != small) free(kv);
    c += lanes;
  }
  return 0;
}

/* One word of the refill: the top bit of `hi`, the low 31 of `lo`, mixed with `far`. */
static inline uint32_t mt_mix(uint32_t hi, uint32_t lo, uint32_t far) {
  const uint32_t y = (hi & 0x80000000U) | (lo & 0x7fffffffU);
  return far ^ (y >> 1) ^ ((0U - (y & 0x1U)) & 0x9908b0dfU); /* mag01[y & 1], without a table */
}

/* CPython's genrand_uint32's refill of the 624 words, as vector loops: the first reads only words not
 * yet refilled, the second words refilled 227 steps before (so up to 227 lanes at once are safe). */
static void mt_twist(uint32_t* mt) {
#pragma omp simd
  for (int k = 0; k < MT_N - MT_M; ++k) mt[k] = mt_mix(mt[k], mt[k + 1], mt[k + MT_M]);
#pragma omp simd safelen(MT_N - MT_M)
  for (int k = MT_N - MT_M; k < MT_N - 1; ++k) mt[k] = mt_mix(mt[k], mt[k + 1], mt[k + (MT_M - MT_N)]);
  mt[MT_N - 1] = mt_mix(mt[MT_N - 1], mt[0], mt[MT_M - 1]);
  mt[MT_N] = 0;
}

/* The next n words of genrand_uint32: the tempering runs over whole runs of the state, not word by
 * word with a refill test each time (a loop the compiler vectorises). */
static void mt_words(uint32_t* mt, uint32_t* out, int n) {
  int done = 0;
  while (done < n) {
    if (mt[MT_N] >= MT_N) mt_twist(mt);
    const int at = (int)mt[MT_N];
    const int take = n - done < MT_N - at ? n - done : MT_N - at;
#pragma omp simd
    for (int j = 0; j < take; ++j) {
      uint32_t y = mt[at + j];
      y ^= (y >> 11);
      y ^= (y << 7) & 0x9d2c5680U;
      y ^= (y << 15) & 0xefc60000U;
      y ^= (y >> 18);
      out[done + j] = y;
    }
    mt[MT_N] += (uint32_t)take;
    done += take;
  }
}

/* Uniforms drawn per call of mt_words (its words on the stack: 4 KB). */
#define MT_BLOCK 512

/* The next n (at most MT_BLOCK) random() of generator `mt`: genrand_res53, exact (a 53-bit integer
 * / 2^53). */
static void mt_res53(uint32_t* mt, int n, double* out) {
  uint32_t words[2 * MT_BLOCK];
  mt_words(mt, words, 2 * n);
#pragma omp simd
  for (int c = 0; c < n; ++c) {
    const uint32_t a = words[2 * c] >> 5, b = words[2 * c + 1] >> 6;
    out[c] = (a * 67108864.0 + b) * (1.0 / 9007199254740992.0);
  }
}

/* The next `count` random() of each chip in `which` (m chips): out[r*count + c] for which[r]. */
void tcb_mt_uniforms(int m, const int64_t* which, uint32_t* states, int count, double* out) {
  for (int r = 0; r < m; ++r) {
    uint32_t* mt = states + (size_t)which[r] * (MT_N + 1);
    double* o = out + (size_t)r * count;
    for (int c0 = 0; c0 < count; c0 += MT_BLOCK)
      mt_res53(mt, count - c0 < MT_BLOCK ? count - c0 : MT_BLOCK, o + c0);
  }
}
