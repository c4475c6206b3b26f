/* Python's random.Random for many chips at once (thermo_casadi.robustness.compiled, board/noise.py).
 *
 * CPython's _randommodule.c: random.seed(int) is init_by_array over the 32-bit words of |seed|
 * (little-endian, one word 0 for seed 0), and random() is genrand_res53. Integer arithmetic only,
 * so the state and the uniform doubles are Python's (and numpy RandomState's) on any CPU.
 * A chip's state is MT_N + 1 words: the 624 words, then the index of the next one.
 */
#include <stdint.h>

#define MT_N 624
#define MT_M 397

/* CPython's init_genrand */
static void mt_init_genrand(uint32_t* mt, uint32_t s) {
  mt[0] = s;
  for (int i = 1; i < MT_N; ++i) mt[i] = 1812433253U * (mt[i - 1] ^ (mt[i - 1] >> 30)) + (uint32_t)i;
}

/* Seed chip i from keys[key_start[i] .. key_start[i+1]-1] (CPython's init_by_array). */
void tcb_mt_seed(int n, const uint32_t* keys, const int64_t* key_start, uint32_t* states) {
  uint32_t base[MT_N];
  mt_init_genrand(base, 19650218U);
  for (int c = 0; c < n; ++c) {
    uint32_t* mt = states + (size_t)c * (MT_N + 1);
    const uint32_t* key = keys + key_start[c];
    const size_t key_length = (size_t)(key_start[c + 1] - key_start[c]);
    size_t i = 1, j = 0;
    for (int s = 0; s < MT_N; ++s) mt[s] = base[s];
    for (size_t k = MT_N > key_length ? MT_N : key_length; k; --k) {
      mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1664525U)) + key[j] + (uint32_t)j;
      ++i;
      ++j;
      if (i >= MT_N) {
        mt[0] = mt[MT_N - 1];
        i = 1;
      }
      if (j >= key_length) j = 0;
    }
    for (size_t k = MT_N - 1; k; --k) {
      mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1566083941U)) - (uint32_t)i;
      ++i;
      if (i >= MT_N) {
        mt[0] = mt[MT_N - 1];
        i = 1;
      }
    }
    mt[0] = 0x80000000U;
    mt[MT_N] = MT_N;
  }
}

/* CPython's genrand_uint32's refill of the 624 words */
static void mt_twist(uint32_t* mt) {
  static const uint32_t mag01[2] = {0x0U, 0x9908b0dfU};
  uint32_t y;
  int kk;
  for (kk = 0; kk < MT_N - MT_M; ++kk) {
    y = (mt[kk] & 0x80000000U) | (mt[kk + 1] & 0x7fffffffU);
    mt[kk] = mt[kk + MT_M] ^ (y >> 1) ^ mag01[y & 0x1U];
  }
  for (; kk < MT_N - 1; ++kk) {
    y = (mt[kk] & 0x80000000U) | (mt[kk + 1] & 0x7fffffffU);
    mt[kk] = mt[kk + (MT_M - MT_N)] ^ (y >> 1) ^ mag01[y & 0x1U];
  }
  y = (mt[MT_N - 1] & 0x80000000U) | (mt[0] & 0x7fffffffU);
  mt[MT_N - 1] = mt[MT_M - 1] ^ (y >> 1) ^ mag01[y & 0x1U];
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

/* The next `count` random() of each chip in `which` (m chips): out[r*count + c] for which[r]. */
void tcb_mt_uniforms(int m, const int64_t* which, uint32_t* states, int count, double* out) {
  uint32_t words[2 * MT_BLOCK];
  for (int r = 0; r < m; ++r) {
    uint32_t* mt = states + (size_t)which[r] * (MT_N + 1);
    double* o = out + (size_t)r * count;
    for (int c0 = 0; c0 < count; c0 += MT_BLOCK) {
      const int nc = count - c0 < MT_BLOCK ? count - c0 : MT_BLOCK;
      mt_words(mt, words, 2 * nc);
      for (int c = 0; c < nc; ++c) {
        const uint32_t a = words[2 * c] >> 5, b = words[2 * c + 1] >> 6;
        o[c0 + c] = (a * 67108864.0 + b) * (1.0 / 9007199254740992.0); /* exact: a 53-bit integer / 2^53 */
      }
    }
  }
}
