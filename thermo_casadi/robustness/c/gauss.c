/* The board's standard normals (board/noise.py's gauss_blocks) for the compiled batch loop.
 *
 * random.gauss's Box-Muller pairs: angle = u0 * 2 pi, radius = sqrt(-2 log(1 - u1)), then
 * cos(angle) * radius and sin(angle) * radius. log, sin and cos are fdlibm's algorithms (e_log.c,
 * e_rem_pio2.c's medium case with its second iteration, k_sin.c, k_cos.c) written in IEEE +, -, *, /
 * and exact bit operations, one C statement per numpy operation of noise.py in the same order (built
 * with -ffp-contract=off): no libm and no SIMD dispatch, so the result is the same on every CPU and
 * equals numpy's to the bit.
 * Appended after batch_loop.c (TCB_CLONES, the sizes it copies) and mt19937.c (mt_res53, MT_BLOCK).
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

static inline int64_t gs_bits(double x) { int64_t b; memcpy(&b, &x, 8); return b; }
static inline double gs_double(int64_t b) { double x; memcpy(&x, &b, 8); return x; }

/* fdlibm's constants as words (board/noise.py's names): e_log.c's ln 2 in two parts and LG1-LG7;
 * e_rem_pio2.c's 2/pi and pi/2 in three parts (33 + 33 + 53 bits); k_sin.c's S1-S6, k_cos.c's C1-C6. */
#define GS_D(w) gs_double((int64_t)(w##ULL))
#define LN2_HI GS_D(0x3FE62E42FEE00000)
#define LN2_LO GS_D(0x3DEA39EF35793C76)
#define LG1 GS_D(0x3FE5555555555593)
#define LG2 GS_D(0x3FD999999997FA04)
#define LG3 GS_D(0x3FD2492494229359)
#define LG4 GS_D(0x3FCC71C51D8E78AF)
#define LG5 GS_D(0x3FC7466496CB03DE)
#define LG6 GS_D(0x3FC39A09D078C69F)
#define LG7 GS_D(0x3FC2F112DF3E5244)
#define INV_PIO2 GS_D(0x3FE45F306DC9C883)
#define PIO2_1 GS_D(0x3FF921FB54400000)
#define PIO2_2 GS_D(0x3DD0B4611A600000)
#define PIO2_2T GS_D(0x3BA3198A2E037073)
#define S1 GS_D(0xBFC5555555555549)
#define S2 GS_D(0x3F8111111110F8A6)
#define S3 GS_D(0xBF2A01A019C161D5)
#define S4 GS_D(0x3EC71DE357B1FE7D)
#define S5 GS_D(0xBE5AE5E68A2B9CEB)
#define S6 GS_D(0x3DE5D93A5ACFD57C)
#define C1 GS_D(0x3FA555555555554C)
#define C2 GS_D(0xBF56C16C16C15177)
#define C3 GS_D(0x3EFA01A019CB1590)
#define C4 GS_D(0xBE927E4F809C52AD)
#define C5 GS_D(0x3E21EE9EBDB4B1C4)
#define C6 GS_D(0xBDA8FAE9BE8838D4)

/* log(y) for y in (0, 1] (noise.log_unit: fdlibm's e_log.c, its main formula). */
static inline double gs_log_unit(double y) {
  const int64_t b = gs_bits(y);
  int64_t hx = b >> 32;
  int64_t k = (hx >> 20) - 1023;
  hx = hx & 0xFFFFF;
  const int64_t i = (hx + 0x95F64) & 0x100000;
  const double x = gs_double(((hx | (i ^ 0x3FF00000)) << 32) | (b & 0xFFFFFFFF)); /* y or y/2 in [1, 2) */
  k = k + (i >> 20);
  const double f = x - 1.0;
  const double s = f / (2.0 + f);
  const double dk = (double)(int)k;
  const double z = s * s;
  const double w = z * z;
  const double t1 = w * (LG2 + w * (LG4 + w * LG6));
  const double t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
  const double r = t2 + t1;
  const double hfsq = 0.5 * f * f;
  return dk * LN2_HI - ((hfsq - (s * (hfsq + r) + dk * LN2_LO)) - f);
}

/* sin and cos of x in [0, 2 pi) (noise.sincos_turn: fdlibm's e_rem_pio2.c medium case, k_sin.c,
 * k_cos.c). */
static inline void gs_sincos(double x, double* sin_x, double* cos_x) {
  const double fn = nearbyint(x * INV_PIO2); /* the quadrant */
  const double t = x - fn * PIO2_1;          /* exact: fn <= 4 and PIO2_1 has 33 bits */
  double w = fn * PIO2_2;
  const double r = t - w;
  w = fn * PIO2_2T - ((t - r) - w);
  const double y0 = r - w, y1 = (r - y0) - w; /* x - fn pi / 2 as a head and a tail */
  const double z = y0 * y0;
  const double v = z * y0;
  const double rs = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
  const double sn = y0 - ((z * (0.5 * y1 - v * rs) - y1) - v * S1);
  const double rc = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
  const double ax = fabs(y0);
  const double quarter = gs_double(((gs_bits(ax) >> 32) - 0x200000) << 32); /* ~|y0| / 4, low word 0 */
  const double qx = ax < 0.3 ? 0.0 : ax > 0.78125 ? 0.28125 : quarter;
  const double hz = 0.5 * z - qx;
  const double a = 1.0 - qx;
  const double cs = a - (hz - (z * rc - y0 * y1));
  *sin_x = fn == 1.0 ? cs : fn == 2.0 ? -sn : fn == 3.0 ? -cs : sn;
  *cos_x = fn == 1.0 ? -sn : fn == 2.0 ? -cs : fn == 3.0 ? sn : cs;
}

/* Pairs of uniforms u (2 * pairs) to normals z (u0 -> cos, u1 -> sin), scaled: 0.0 + z * std. */
static void gs_transform(const double* restrict u, int pairs, double std, double* restrict out) {
#pragma omp simd
  for (int p = 0; p < pairs; ++p) {
    const double angle = u[2 * p] * (2.0 * 3.141592653589793);
    const double radius = sqrt(-2.0 * gs_log_unit(1.0 - u[2 * p + 1]));
    double s, c;
    gs_sincos(angle, &s, &c);
    out[2 * p] = 0.0 + c * radius * std;
    out[2 * p + 1] = 0.0 + s * radius * std;
  }
}

_Static_assert(TCB_MT_WORDS == MT_N + 1 && TCB_NOISE_MAX == MT_BLOCK, "batch_loop.c's copies of the sizes");

/* One chip's next `count` noise samples (even, at most MT_BLOCK) from its generator `mt` (moved on):
 * 0.0 + z * std into out[0 .. count-1]. */
static void gs_chip_noise(uint32_t* mt, int count, double std, double* out) {
  double u[MT_BLOCK] __attribute__((aligned(64)));
  mt_res53(mt, count, u);
  gs_transform(u, count / 2, std, out);
}

/* The next `count` noise samples (even, at most MT_BLOCK) of m chips, each in its own row of `out`:
 * chip[r]'s from generator gen[r] (a row of `states`), 0.0 + z * std[chip[r]] at out[chip[r] * count
 * ...]. Returns 0, or -1 (nothing drawn) for a count it cannot take. The batch loop draws its own
 * (tcb_run); this is the same draw on its own, for the tests. */
TCB_CLONES __attribute__((flatten)) int tcb_noise(int m, const int64_t* gen, const int64_t* chip,
                                                  uint32_t* states, int count, const double* std,
                                                  double* out) {
  if (count < 0 || count > MT_BLOCK || count % 2) return -1;
  for (int r = 0; r < m; ++r)
    gs_chip_noise(states + (size_t)gen[r] * (MT_N + 1), count, std[chip[r]], out + (size_t)chip[r] * count);
  return 0;
}

/* gauss_blocks on one row: 2 * pairs uniforms u to normals z (0.0 + z * 1.0, which is z but for -0.0).
 * The transform alone, for the tests. */
TCB_CLONES __attribute__((flatten)) void tcb_gauss(int pairs, const double* u, double* z) {
  gs_transform(u, pairs, 1.0, z);
}
