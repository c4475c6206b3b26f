/* The batch closed loop, per chip and per sample, in compiled code (thermo_casadi.robustness.compiled).
 *
 * Appended after the CasADi-generated C of the controller law (LAW) and its
 * initial state (INIT). Python defines the macros before this file:
 * LAW, INIT, LAW_SZ_ARG, LAW_SZ_RES, LAW_SZ_IW, LAW_SZ_W, INIT_SZ_ARG,
 * INIT_SZ_RES, INIT_SZ_IW, INIT_SZ_W, LAW_NS (law states), LAW_ND (diagnostics),
 * IEC_C (the platinum C coefficient), TCB_GROUP (chips side by side); and, when the law has a lane
 * form (robustness/lanes.py: tcb_law_pre, tcb_law_lanes, LAW_NP, LAW_NH, put before this file),
 * TCB_LANES, which turns on the vectorised lane path.
 *
 * Every line mirrors a numpy operation of robustness/batch.py (same order of
 * floating-point operations; build with -ffp-contract=off so no FMA merges
 * them), so ADC and DAC codes equal the numpy batch's and the board's.
 */
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

/* cfg[]: scalars of the run */
enum {
  C_DT, C_AMP_GAIN, C_SENSE_I, C_AMP_OFFSET, C_ADC_VREF, C_ADC_MAX, C_VPC, C_DAC_LIMIT,
  C_MAX_T, C_DEBOUNCE, C_MAX_RATE, C_BAND, C_FAN_POLICY, C_Q_DOMAIN, C_LAW_V2, C_PLANT_V2,
  C_N_STEPS, C_NX, C_NPQ, C_NLQ, C_LIMIT, C_KIND, C_PLANT_DT, C_NSUB, C_ROW, C_LANES, C_N
};
/* C_KIND: the plant */
enum { K_HAMMERSTEIN, K_NETWORK };
/* a network chip's parameters (the start of its row; plant/network.py's NetworkParams) */
enum { N_C1, N_C2, N_G12, N_G1A, N_G2A, N_R0, N_A, N_B, N_FAN_FACTOR, N_N };
/* per-chip double state */
enum { D_V, D_LAST_T, D_SETPOINT, D_HOLD_START, D_LAST_TS, D_N };
/* per-chip int state */
enum { I_RUNNING, I_LATCHED, I_OVER, I_INDEX, I_ENTERED, I_FINISHED, I_ROWS, I_TRIP, I_FAN, I_LANED, I_N };
/* trip codes */
enum { T_NONE, T_BOARD, T_NONFINITE, T_OVER, T_RATE };
/* log columns (batch.BATCH_COLUMNS) */
enum { L_T, L_SP, L_TARGET, L_TEMP, L_VOLT, L_CMD, L_Q, L_INTEGRAL, L_SAT, L_ADC, L_DAC, L_FAN, L_STEP, L_N };

/* The Callendar-Van Dusen polynomial R/R0 above 0 C. */
static inline double cvd_poly(double t, double a, double b) { return 1.0 + a * t + b * t * t; }

static double cvd_r(double t, double r0, double a, double b) {
  double r = cvd_poly(t, a, b);
  if (t < 0.0) r = r + IEC_C * (t - 100.0) * pow(t, 3.0);
  return r0 * r;
}

/* The ADC code the board reads for a film resistance `res` (ohm). */
static inline double adc_code(const double* cfg, double res) {
  const double v_adc = cfg[C_AMP_GAIN] * (res * cfg[C_SENSE_I] - cfg[C_AMP_OFFSET]);
  const double code = nearbyint(v_adc / cfg[C_ADC_VREF] * cfg[C_ADC_MAX]); /* half to even, as np.round */
  const double low = code < 0.0 ? 0.0 : code;
  return low > cfg[C_ADC_MAX] ? cfg[C_ADC_MAX] : low;
}

static double c_to_code(const double* cfg, double t, double r0, double a, double b) {
  return adc_code(cfg, cvd_r(t, r0, a, b));
}

/* The film resistance (ohm) the host computes from an ADC code. */
static inline double code_to_ohm(const double* cfg, double code) {
  const double v = code * cfg[C_ADC_VREF] / cfg[C_ADC_MAX];
  return (v / cfg[C_AMP_GAIN] + cfg[C_AMP_OFFSET]) / cfg[C_SENSE_I];
}

/* The root of the Callendar-Van Dusen quadratic for R/R0 = `ratio` (the temperature if >= 0 C); NaN
 * where it has no real root. */
static inline double cvd_root(double ratio, double a, double b) {
  const double disc = a * a - 4.0 * b * (1.0 - ratio);
  return b == 0.0 ? (ratio - 1.0) / a : (-a + sqrt(disc)) / (2.0 * b);
}

static double code_to_c(const double* cfg, double code, double r0, double a, double b) {
  if (code <= 0.0 || code >= cfg[C_ADC_MAX]) return NAN;
  const double r = code_to_ohm(cfg, code);
  double t = cvd_root(r / r0, a, b);
  if (t != t) return NAN; /* no real root */
  if (t < 0.0) { /* platinum.cvd_temperature's Newton steps below 0 C */
    for (int it = 0; it < 20; ++it) {
      double f = cvd_r(t, r0, a, b) - r;
      double df = r0 * (a + 2 * b * t + IEC_C * (4 * pow(t, 3.0) - 300.0 * t * t));
      double step = f / df;
      t -= step;
      if (fabs(step) < 1e-12) break;
    }
  }
  return t;
}

static double horner_q(double u, const double* p, int np_) {
  double acc = 0.0;
  for (int j = np_ - 1; j >= 0; --j) acc = (acc + p[j]) * u;
  return u * (1.0 + acc);
}

static double volts_to_dac(const double* cfg, double v) {
  if (!isfinite(v) || !(v > 0.0)) return 0.0;
  double code = nearbyint(v / cfg[C_VPC]);
  return code < cfg[C_DAC_LIMIT] ? code : cfg[C_DAC_LIMIT];
}

/* plant/network.py's network_rk4 for one chip: RK4 with nsub sub-steps over dt */
static void network_rk4(const double* np_, double ta, double* t, double v, double dt, int nsub, int fan) {
  const double f = fan ? np_[N_FAN_FACTOR] : 1.0;
  const double g12 = np_[N_G12], g1a = np_[N_G1A] * f, g2a = np_[N_G2A] * f;
  const double c1 = np_[N_C1], c2 = np_[N_C2], v2 = v * v;
  const double h = dt * 1 / nsub;
  double t1 = t[0], t2 = t[1];
#define RHS(a, b, d1, d2)                                                           \
  do {                                                                              \
    const double flow_ = g12 * ((a) - (b));                                         \
    d1 = (v2 / cvd_r((a), np_[N_R0], np_[N_A], np_[N_B]) - flow_ - g1a * ((a) - ta)) / c1; \
    d2 = (flow_ - g2a * ((b) - ta)) / c2;                                           \
  } while (0)
  for (int s = 0; s < nsub; ++s) {
    double k1a, k1b, k2a, k2b, k3a, k3b, k4a, k4b;
    RHS(t1, t2, k1a, k1b);
    RHS(t1 + 0.5 * h * k1a, t2 + 0.5 * h * k1b, k2a, k2b);
    RHS(t1 + 0.5 * h * k2a, t2 + 0.5 * h * k2b, k3a, k3b);
    RHS(t1 + h * k3a, t2 + h * k3b, k4a, k4b);
    t1 = t1 + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a);
    t2 = t2 + h / 6 * (k1b + 2 * k2b + 2 * k3b + k4b);
  }
#undef RHS
  t[0] = t1;
  t[1] = t2;
}

/* per-chip parameter row: the plant's (Hammerstein: Ad (nx*nx, row-major), Bd (nx), q coefficients
 * (npq); network: N_N parameters), then: */
enum { P_AMBIENT, P_R0, P_A, P_B, P_VMAX, P_QUAD, P_OTC, P_TAIL };

/* An AVX2 build of a function next to the baseline one, chosen when the library is loaded (the lanes'
 * 4-wide vectors, inline rounding; the same IEEE operations and no FMA: the results do not depend on
 * which one runs). */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define TCB_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define TCB_CLONES
#endif

/* TCB_GROUP (compiled.LANES, defined by Python): chips stepped side by side, one sample each in turn
 * (their chains are independent); with TCB_LANES, the lane path's vectors (16 measured ~10 % faster
 * than 8 on the 2-core AMD VM: more independent division chains in flight). */

/* gauss.c (appended after this file): one chip's next `count` noise samples from its generator. */
static void gs_chip_noise(uint32_t* mt, int count, double std, double* out);
/* Words of one generator's state, and most samples drawn a call (mt19937.c's MT_N + 1 and MT_BLOCK). */
#define TCB_MT_WORDS 625
#define TCB_NOISE_MAX 512

/* What one tcb_run call shares between its chips. `noise` holds the current group's samples: chip i's
 * at noise[(i - noise_g0) * stride + (k - k0)]. */
typedef struct {
  const double *cfg, *chipp, *steps, *law_p, *lq;
  double* noise;
  int noise_g0;
  double *x, *zs, *dstate, *trip_val;
  double* const* cols;
  int* istate;
  size_t col_stride;
  int n, k0, stride, p_stride, nx, npq, nlq, n_steps, row_len, network, policy, nsub;
  double dt;
} run_t;

/* Steps 2-3 of chip i at sample k (time t_s): the host's calibration result `temp` through the
 * interlocks, then the sequencer. Returns 1 with the set point and step in *sp / *step, or 0 if the chip
 * stopped (a trip, recorded, or the program's end). */
static inline int host_and_sequencer(const run_t* r, int i, int k, double temp, int latched, double* sp,
                                     int* step) {
  const double* cfg = r->cfg;
  int* is = r->istate + (size_t)i * I_N;
  double* ds = r->dstate + (size_t)i * D_N;
  const double t_s = k * r->dt;
  /* 2. the host: calibration and interlocks */
  const int bad = !isfinite(temp);
  is[I_OVER] = temp > cfg[C_MAX_T] ? is[I_OVER] + 1 : 0;
  const int hot = is[I_OVER] >= cfg[C_DEBOUNCE];
  const double rate = (temp - ds[D_LAST_T]) / r->dt;
  const int fast = isfinite(rate) && fabs(rate) > cfg[C_MAX_RATE];
  ds[D_LAST_T] = temp;
  if (latched || bad || hot || fast) {
    is[I_TRIP] = latched ? T_BOARD : bad ? T_NONFINITE : hot ? T_OVER : T_RATE;
    r->trip_val[2 * i] = is[I_TRIP] == T_RATE ? rate : temp;
    r->trip_val[2 * i + 1] = is[I_OVER];
    is[I_RUNNING] = 0;
    return 0;
  }
  /* 3. the sequencer (robustness/sequencer.py as a state machine) */
  const int n_steps = r->n_steps;
  const double* steps = r->steps;
  const double dts = is[I_ENTERED] ? t_s - ds[D_LAST_TS] : 0.0;
  ds[D_LAST_TS] = t_s;
  for (int it = 0; it <= n_steps; ++it) {
    if (!is[I_FINISHED] && is[I_INDEX] >= n_steps) is[I_FINISHED] = 1;
    if (is[I_FINISHED]) break;
    int j = is[I_INDEX] < n_steps - 1 ? is[I_INDEX] : n_steps - 1;
    const double target = steps[4 * j], ramp = steps[4 * j + 1], hold = steps[4 * j + 2];
    const int pause = steps[4 * j + 3] != 0.0;
    if (!is[I_ENTERED]) {
      is[I_ENTERED] = 1;
      ds[D_HOLD_START] = NAN;
      if (isnan(ds[D_SETPOINT])) ds[D_SETPOINT] = isnan(ramp) ? target : temp;
    }
    if (!pause && isnan(ds[D_HOLD_START]) && fabs(ds[D_SETPOINT] - target) < 1e-9 &&
        fabs(temp - target) <= cfg[C_BAND])
      ds[D_HOLD_START] = t_s;
    if (!(pause || t_s - ds[D_HOLD_START] >= hold)) break;
    is[I_INDEX] += 1;
    is[I_ENTERED] = 0;
  }
  if (is[I_FINISHED]) {
    is[I_RUNNING] = 0;
    return 0;
  }
  const int j = is[I_INDEX] < n_steps - 1 ? is[I_INDEX] : n_steps - 1;
  const double target = steps[4 * j], ramp = steps[4 * j + 1];
  if (isnan(ramp)) {
    ds[D_SETPOINT] = target;
  } else {
    const double max_move = ramp * dts, delta = target - ds[D_SETPOINT];
    ds[D_SETPOINT] = fabs(delta) <= max_move ? target : ds[D_SETPOINT] + max_move * (delta > 0 ? 1.0 : -1.0);
  }
  *sp = ds[D_SETPOINT];
  *step = j;
  return 1;
}

/* Step 5 of chip i at sample k: the fan policy, and the log row (the columns asked for). `diag` is the
 * law's diagnostics output, read at stride `dstride` (1 for one chip, the lane count for lanes). */
static inline void fan_and_log(const run_t* r, int i, int k, double sp, int j, double temp, double applied,
                               double adc, double v_cmd, const double* diag, int dstride) {
  const double* cfg = r->cfg;
  int* is = r->istate + (size_t)i * I_N;
  const double fan = r->policy == 0 ? 1.0 : r->policy == 1 ? 0.0 : (sp < temp - 0.5 ? 1.0 : 0.0);
  is[I_FAN] = fan != 0.0; /* the board's fan during the next plant step */
  double* const* cols = r->cols;
  const size_t at = (size_t)i * r->col_stride + k; /* chip-major: a chip's samples are adjacent */
  if (cols[L_Q]) {
    double q;
    if (cfg[C_Q_DOMAIN] != 0.0) {
      q = diag[2 * dstride];
    } else {
      double u = cfg[C_LAW_V2] != 0.0 ? v_cmd * v_cmd : v_cmd;
      q = horner_q(u, r->lq, r->nlq);
    }
    cols[L_Q][at] = q;
  }
  if (cols[L_T]) cols[L_T][at] = k * r->dt;
  if (cols[L_SP]) cols[L_SP][at] = sp;
  if (cols[L_TARGET]) cols[L_TARGET][at] = r->steps[4 * j];
  if (cols[L_TEMP]) cols[L_TEMP][at] = temp;
  if (cols[L_VOLT]) cols[L_VOLT][at] = applied * cfg[C_VPC];
  if (cols[L_CMD]) cols[L_CMD][at] = v_cmd;
  if (cols[L_INTEGRAL]) cols[L_INTEGRAL][at] = diag[5 * dstride];
  if (cols[L_SAT]) cols[L_SAT][at] = diag[4 * dstride];
  if (cols[L_ADC]) cols[L_ADC][at] = adc;
  if (cols[L_DAC]) cols[L_DAC][at] = applied;
  if (cols[L_FAN]) cols[L_FAN][at] = fan;
  if (cols[L_STEP]) cols[L_STEP][at] = j;
  is[I_ROWS] += 1;
}

/* One sample of chip i (the numpy loop's steps 1-5). Returns 1 if it runs on, 0 if it stopped, -1 if
 * the law's generated C failed. */
__attribute__((flatten)) static inline int chip_sample(const run_t* r, int i, int k) {
  const double* cfg = r->cfg;
  const int nx = r->nx;
  int* is = r->istate + (size_t)i * I_N;
  double* ds = r->dstate + (size_t)i * D_N;
  const double* row = r->chipp + (size_t)i * r->row_len;
  const double *Ad = row, *Bd = row + nx * nx, *pq = row + nx * nx + nx, *tail = row + r->row_len - P_TAIL;
  const double* law_p = r->law_p + (size_t)i * r->p_stride;
  double* xi = r->x + (size_t)i * nx;
  double* zi = r->zs + (size_t)i * LAW_NS;
  const double* l_arg[LAW_SZ_ARG > INIT_SZ_ARG ? LAW_SZ_ARG : INIT_SZ_ARG];
  double* l_res[LAW_SZ_RES > INIT_SZ_RES ? LAW_SZ_RES : INIT_SZ_RES];
  casadi_int iw[(LAW_SZ_IW > INIT_SZ_IW ? LAW_SZ_IW : INIT_SZ_IW) + 1];
  double w[(LAW_SZ_W > INIT_SZ_W ? LAW_SZ_W : INIT_SZ_W) + 1];
  double xn[64], znew[LAW_NS], diag[LAW_ND];
  /* 1. the exchange: DAC of the previous command, the board's latch, ADC with noise, plant step */
  double dac = volts_to_dac(cfg, ds[D_V]);
  double t_true = r->network ? xi[0] : xi[nx - 1] + tail[P_AMBIENT];
  if (is[I_LATCHED]) dac = 0.0;
  if (c_to_code(cfg, t_true, tail[P_R0], tail[P_A], tail[P_B]) >= tail[P_OTC]) is[I_LATCHED] = 1;
  if (is[I_LATCHED]) dac = 0.0;
  const int latched = is[I_LATCHED];
  const double adc =
      c_to_code(cfg, t_true + r->noise[(size_t)(i - r->noise_g0) * r->stride + (k - r->k0)], tail[P_R0],
                tail[P_A], tail[P_B]);
  const double applied = dac;
  double v = applied * cfg[C_VPC];
  v = v + tail[P_QUAD] * v * v;
  v = v > 0.0 ? v : 0.0;
  v = v < tail[P_VMAX] ? v : tail[P_VMAX];
  if (r->network) {
    network_rk4(row, tail[P_AMBIENT], xi, v, cfg[C_PLANT_DT], r->nsub, is[I_FAN]);
  } else {
    double u = cfg[C_PLANT_V2] != 0.0 ? v * v : v;
    double q = horner_q(u, pq, r->npq);
    for (int a = 0; a < nx; ++a) {
      double acc = Ad[a * nx] * xi[0];
      for (int c = 1; c < nx; ++c) acc = acc + Ad[a * nx + c] * xi[c];
      xn[a] = acc;
    }
    for (int a = 0; a < nx; ++a) xi[a] = xn[a] + Bd[a] * q;
  }
  /* 2-3. the host and the sequencer */
  const double temp = code_to_c(cfg, adc, tail[P_R0], tail[P_A], tail[P_B]);
  double sp;
  int j;
  if (!host_and_sequencer(r, i, k, temp, latched, &sp, &j)) return 0;
  /* 4. the law (CasADi-generated C) */
  if (k == 0) {
    l_arg[0] = &sp;
    l_arg[1] = &temp;
    l_arg[2] = law_p;
    l_res[0] = zi;
    if (INIT(l_arg, l_res, iw, w, 0)) return -1;
  }
  double v_cmd;
  l_arg[0] = &sp;
  l_arg[1] = &temp;
  l_arg[2] = zi;
  l_arg[3] = law_p;
  l_res[0] = &v_cmd;
  l_res[1] = znew;
  l_res[2] = diag;
  if (LAW(l_arg, l_res, iw, w, 0)) return -1;
  for (int s = 0; s < LAW_NS; ++s) zi[s] = znew[s];
  ds[D_V] = v_cmd;
  /* 5. the fan policy, and the log row */
  fan_and_log(r, i, k, sp, j, temp, applied, adc, v_cmd, diag, 1);
  return 1;
}

#ifdef TCB_LANES
/* The lane path: TCB_GROUP chips of a Hammerstein batch stepped as one, each stage a loop over the
 * lanes that the compiler vectorises (c_to_code, the plant, code_to_c and the law, lanes.py), the
 * interlocks and the sequencer chip by chip; a chip that stopped keeps its lane, masked. A sample
 * where a running chip leaves the common path (below 0 C, the board's latch, an ADC code at a rail,
 * no real root of the film's quadratic) changes nothing and is run by chip_sample instead, so every
 * lane computes what chip_sample computes. */
#define LANE_NX 8
#define LANE_NPQ 8
#define LN TCB_GROUP
typedef struct {
  double x[LANE_NX][LN], z[LAW_NS][LN], v[LN]; /* first: every row 64-byte aligned (no peeled lanes) */
  double ad[LANE_NX * LANE_NX][LN], bd[LANE_NX][LN], pq[LANE_NPQ][LN];
  double amb[LN], r0[LN], a[LN], b[LN], vmax[LN], quad[LN], otc[LN];
  double pre[LAW_NH][LN];
  /* host_and_sequencer's state of each lane's chip (the chip's own istate/dstate are written back
   * before a chip-by-chip call and at the flush), and its step: target, ramp, hold, index; `plain` is 1
   * while the step is entered, not a pause and the program not finished (the lanes' common case) */
  double over[LN], last_t[LN], last_ts[LN], hold_start[LN], setpoint[LN];
  double target[LN], ramp[LN], hold[LN], step[LN], plain[LN];
  /* the log rows the lanes write, per kept column: sample k's LN values at tile[c][(k - k0) * LN], in
   * whole vectors; copied to the chips' rows of the columns when the group's samples are done
   * (lanes_tile_out); tiled[k - k0]: sample k is in the tiles */
  double* tile[L_N];
  unsigned char tiled[TCB_NOISE_MAX];
  int loaded;
} __attribute__((aligned(64))) lanes_t; /* whole vectors: no peeled, scalar lanes */
#define ALIGNED __attribute__((aligned(64)))

/* Chip i's interlock and sequencer state into lane l (host_and_sequencer's view of it). */
static void lane_seq_load(const run_t* r, lanes_t* L, int l, int i) {
  const int* is = r->istate + (size_t)i * I_N;
  const double* ds = r->dstate + (size_t)i * D_N;
  const int n_steps = r->n_steps, j = is[I_INDEX] < n_steps - 1 ? is[I_INDEX] : n_steps - 1;
  L->over[l] = is[I_OVER];
  L->last_t[l] = ds[D_LAST_T];
  L->last_ts[l] = ds[D_LAST_TS];
  L->hold_start[l] = ds[D_HOLD_START];
  L->setpoint[l] = ds[D_SETPOINT];
  L->target[l] = r->steps[4 * j];
  L->ramp[l] = r->steps[4 * j + 1];
  L->hold[l] = r->steps[4 * j + 2];
  L->step[l] = j;
  L->plain[l] = is[I_ENTERED] && !is[I_FINISHED] && is[I_INDEX] < n_steps && r->steps[4 * j + 3] == 0.0;
}

/* Lane l's interlock and sequencer state back to chip i (the index and flags never change in a lane). */
static void lane_seq_store(const run_t* r, const lanes_t* L, int l, int i) {
  int* is = r->istate + (size_t)i * I_N;
  double* ds = r->dstate + (size_t)i * D_N;
  is[I_OVER] = (int)L->over[l];
  ds[D_LAST_T] = L->last_t[l];
  ds[D_LAST_TS] = L->last_ts[l];
  ds[D_HOLD_START] = L->hold_start[l];
  ds[D_SETPOINT] = L->setpoint[l];
}

/* Chips g0 .. g0+LN-1's state and constants into the lanes. */
static void lanes_load(const run_t* r, lanes_t* L, int g0) {
  const int nx = r->nx, npq = r->npq;
  double p[LAW_NP][LN];
  for (int l = 0; l < LN; ++l) {
    const int i = g0 + l;
    const double* row = r->chipp + (size_t)i * r->row_len;
    const double* tail = row + r->row_len - P_TAIL;
    for (int a = 0; a < nx; ++a) L->x[a][l] = r->x[(size_t)i * nx + a];
    for (int s = 0; s < LAW_NS; ++s) L->z[s][l] = r->zs[(size_t)i * LAW_NS + s];
    L->v[l] = r->dstate[(size_t)i * D_N + D_V];
    for (int a = 0; a < nx * nx; ++a) L->ad[a][l] = row[a];
    for (int a = 0; a < nx; ++a) L->bd[a][l] = row[nx * nx + a];
    for (int c = 0; c < npq; ++c) L->pq[c][l] = row[nx * nx + nx + c];
    L->amb[l] = tail[P_AMBIENT];
    L->r0[l] = tail[P_R0];
    L->a[l] = tail[P_A];
    L->b[l] = tail[P_B];
    L->vmax[l] = tail[P_VMAX];
    L->quad[l] = tail[P_QUAD];
    L->otc[l] = tail[P_OTC];
    for (int c = 0; c < LAW_NP; ++c) p[c][l] = r->law_p[(size_t)i * r->p_stride + c];
    lane_seq_load(r, L, l, i);
  }
  tcb_law_pre(p, L->pre);
  L->loaded = 1;
}

/* The lanes' state back to the chips. */
static void lanes_flush(const run_t* r, lanes_t* L, int g0) {
  const int nx = r->nx;
  for (int l = 0; l < LN; ++l) {
    const int i = g0 + l;
    for (int a = 0; a < nx; ++a) r->x[(size_t)i * nx + a] = L->x[a][l];
    for (int s = 0; s < LAW_NS; ++s) r->zs[(size_t)i * LAW_NS + s] = L->z[s][l];
    r->dstate[(size_t)i * D_N + D_V] = L->v[l];
    lane_seq_store(r, L, l, i);
  }
  L->loaded = 0;
}

/* The lanes' log rows of this call's samples to the chips' rows of the columns (chip-major, as
 * fan_and_log writes them), then the tiles are empty. */
static void lanes_tile_out(const run_t* r, lanes_t* L, int g0) {
  for (int c = 0; c < L_N; ++c) {
    const double* t = L->tile[c];
    if (!t) continue;
    for (int l = 0; l < LN; ++l) {
      double* row = r->cols[c] + (size_t)(g0 + l) * r->col_stride + r->k0;
      for (int k = 0; k < r->stride; ++k)
        if (L->tiled[k]) row[k] = t[(size_t)k * LN + l];
    }
  }
  for (int k = 0; k < r->stride; ++k) L->tiled[k] = 0;
}

/* Sample k of the LN chips from g0 (k > 0; a stopped chip's lane is computed and dropped). Returns 1 if
 * done, 2 if done and no chip runs on, 0 if nothing was changed because a running chip's lane needs
 * chip_sample. */
TCB_CLONES __attribute__((noinline, flatten)) static int lanes_sample(const run_t* r, lanes_t* L, int g0,
                                                                      int k) {
  const double* cfg = r->cfg;
  const int nx = r->nx, npq = r->npq;
  const double vpc = cfg[C_VPC], dac_limit = cfg[C_DAC_LIMIT], adc_max = cfg[C_ADC_MAX];
  const double plant_v2 = cfg[C_PLANT_V2];
  const double* noise = r->noise + (size_t)(g0 - r->noise_g0) * r->stride + (k - r->k0);
  const size_t stride = (size_t)r->stride;
  double xn[LANE_NX][LN] ALIGNED, applied[LN] ALIGNED, adc[LN] ALIGNED, temp[LN] ALIGNED, off[LN] ALIGNED,
      u[LN] ALIGNED, acc[LN] ALIGNED;
  int run[LN];
  double running[LN] ALIGNED; /* run as 1.0 / 0.0: a mask the vector selects take */
  for (int l = 0; l < LN; ++l) {
    run[l] = r->istate[(size_t)(g0 + l) * I_N + I_RUNNING];
    running[l] = run[l] ? 1.0 : 0.0;
  }
  /* 1. the exchange (DAC, ADC with noise) and 2. the host's calibration */
#pragma omp simd
  for (int l = 0; l < LN; ++l) {
    const double vprev = L->v[l];
    const double dac_code = nearbyint(vprev / vpc); /* volts_to_dac */
    const double dac_c = dac_code < dac_limit ? dac_code : dac_limit;
    const double dac = (fabs(vprev) <= DBL_MAX) & (vprev > 0.0) ? dac_c : 0.0; /* finite and > 0 */
    const double t_true = L->x[nx - 1][l] + L->amb[l];
    const double tn = t_true + noise[l * stride];
    const double a = L->a[l], b = L->b[l];
    const double code = adc_code(cfg, L->r0[l] * cvd_poly(tn, a, b)); /* c_to_code, t >= 0 */
    double v = dac * vpc;
    v = v + L->quad[l] * v * v;
    v = v > 0.0 ? v : 0.0;
    v = v < L->vmax[l] ? v : L->vmax[l];
    u[l] = plant_v2 != 0.0 ? v * v : v;
    acc[l] = 0.0;
    const double t = cvd_root(code_to_ohm(cfg, code) / L->r0[l], a, b); /* code_to_c, t >= 0 */
    const double latch = adc_code(cfg, L->r0[l] * cvd_poly(t_true, a, b));
    const int leaves = (t_true < 0.0) | (tn < 0.0) | (latch >= L->otc[l]) | (code <= 0.0) |
                       (code >= adc_max) |
                       (t != t) | (t < 0.0);
    off[l] = leaves ? 1.0 : 0.0;
    applied[l] = dac;
    adc[l] = code;
    temp[l] = t;
  }
  /* the plant step: q(u) by Horner, then x <- Ad x + Bd q */
  for (int c = npq - 1; c >= 0; --c) {
#pragma omp simd
    for (int l = 0; l < LN; ++l) acc[l] = (acc[l] + L->pq[c][l]) * u[l];
  }
#pragma omp simd
  for (int l = 0; l < LN; ++l) u[l] = u[l] * (1.0 + acc[l]); /* now q */
  for (int a = 0; a < nx; ++a) {
#pragma omp simd
    for (int l = 0; l < LN; ++l) xn[a][l] = L->ad[a * nx][l] * L->x[0][l];
    for (int c = 1; c < nx; ++c) {
#pragma omp simd
      for (int l = 0; l < LN; ++l) xn[a][l] = xn[a][l] + L->ad[a * nx + c][l] * L->x[c][l];
    }
#pragma omp simd
    for (int l = 0; l < LN; ++l) xn[a][l] = xn[a][l] + L->bd[a][l] * u[l];
  }
  int leaving = 0;
  for (int l = 0; l < LN; ++l) leaving |= run[l] & (off[l] != 0.0);
  if (leaving) return 0;
  for (int a = 0; a < nx; ++a) {
#pragma omp simd
    for (int l = 0; l < LN; ++l) L->x[a][l] = running[l] != 0.0 ? xn[a][l] : L->x[a][l];
  }
  /* 2-3. the interlocks and the sequencer: host_and_sequencer's common case (no trip, the step held
   * on) for every lane at once; a lane with anything else (a trip, a hold that ends, a pause, a new
   * step) is run by host_and_sequencer itself, from the state before this sample */
  const double dt = r->dt, t_s = k * dt, max_t = cfg[C_MAX_T], debounce = cfg[C_DEBOUNCE];
  const double max_rate = cfg[C_MAX_RATE], band = cfg[C_BAND];
  double sp[LN] ALIGNED, vcmd[LN] ALIGNED, znew[LAW_NS][LN] ALIGNED, diag[LAW_ND][LN] ALIGNED;
  double event[LN] ALIGNED;
  int on[LN];
#pragma omp simd
  for (int l = 0; l < LN; ++l) {
    const double te = temp[l], tg = L->target[l], spt = L->setpoint[l], hs0 = L->hold_start[l];
    const double over = te > max_t ? L->over[l] + 1.0 : 0.0;
    const double rate = (te - L->last_t[l]) / dt;
    const int fast = (fabs(rate) <= DBL_MAX) & (fabs(rate) > max_rate); /* isfinite(rate) && ... */
    const int starts = (hs0 != hs0) & (fabs(spt - tg) < 1e-9) & (fabs(te - tg) <= band);
    const double hs = starts ? t_s : hs0;
    const int leaves = (over >= debounce) | fast | (t_s - hs >= L->hold[l]) | (L->plain[l] == 0.0);
    const double max_move = L->ramp[l] * (t_s - L->last_ts[l]), delta = tg - spt;
    const double moved = fabs(delta) <= max_move ? tg : spt + max_move * (delta > 0 ? 1.0 : -1.0);
    const double next = L->ramp[l] != L->ramp[l] ? tg : moved;
    const int keep = run[l] & !leaves;
    L->over[l] = keep ? over : L->over[l];
    L->last_t[l] = keep ? te : L->last_t[l];
    L->last_ts[l] = keep ? t_s : L->last_ts[l];
    L->hold_start[l] = keep ? hs : L->hold_start[l];
    L->setpoint[l] = keep ? next : spt;
    sp[l] = keep ? next : 0.0;
    event[l] = run[l] && leaves ? 1.0 : 0.0;
  }
  double step[LN] ALIGNED;
  for (int l = 0; l < LN; ++l) {
    on[l] = run[l];
    step[l] = L->step[l];
    if (event[l] == 0.0) continue;
    int j = 0;
    lane_seq_store(r, L, l, g0 + l);
    on[l] = host_and_sequencer(r, g0 + l, k, temp[l], 0, &sp[l], &j);
    lane_seq_load(r, L, l, g0 + l);
    step[l] = j;
  }
  /* 4. the law, every lane; 5. the running chips keep its result and log their row (fan_and_log's
   * columns, written a column at a time) */
  tcb_law_lanes(sp, temp, (const double(*)[LN])L->z, (const double(*)[LN])L->pre, vcmd, znew, diag);
  double fan[LN] ALIGNED, q[LN] ALIGNED, kept[LN] ALIGNED;
  const int policy = r->policy, q_domain = cfg[C_Q_DOMAIN] != 0.0, law_v2 = cfg[C_LAW_V2] != 0.0;
  for (int l = 0; l < LN; ++l) kept[l] = on[l] ? 1.0 : 0.0;
#pragma omp simd
  for (int l = 0; l < LN; ++l) {
    for (int s = 0; s < LAW_NS; ++s) L->z[s][l] = kept[l] != 0.0 ? znew[s][l] : L->z[s][l];
    L->v[l] = kept[l] != 0.0 ? vcmd[l] : L->v[l];
    fan[l] = policy == 0 ? 1.0 : policy == 1 ? 0.0 : (sp[l] < temp[l] - 0.5 ? 1.0 : 0.0);
    q[l] = law_v2 ? vcmd[l] * vcmd[l] : vcmd[l];
  }
  if (r->cols[L_Q]) {
    if (q_domain) {
      for (int l = 0; l < LN; ++l) q[l] = diag[2][l];
    } else { /* horner_q over the lanes */
      double acc_q[LN] ALIGNED;
      for (int l = 0; l < LN; ++l) acc_q[l] = 0.0;
      for (int j = r->nlq - 1; j >= 0; --j) {
#pragma omp simd
        for (int l = 0; l < LN; ++l) acc_q[l] = (acc_q[l] + r->lq[j]) * q[l];
      }
#pragma omp simd
      for (int l = 0; l < LN; ++l) q[l] = q[l] * (1.0 + acc_q[l]);
    }
  }
#define LANE_COLUMN(col, value)                                            \
  do {                                                                     \
    double* t_ = L->tile[col];                                             \
    if (t_) {                                                              \
      t_ += (size_t)(k - r->k0) * LN;                                      \
      _Pragma("omp simd") for (int l = 0; l < LN; ++l) t_[l] = (value);    \
    }                                                                      \
  } while (0)
  LANE_COLUMN(L_Q, q[l]);
  LANE_COLUMN(L_T, k * dt);
  LANE_COLUMN(L_SP, sp[l]);
  LANE_COLUMN(L_TARGET, r->steps[4 * (int)step[l]]);
  LANE_COLUMN(L_TEMP, temp[l]);
  LANE_COLUMN(L_VOLT, applied[l] * vpc);
  LANE_COLUMN(L_CMD, vcmd[l]);
  LANE_COLUMN(L_INTEGRAL, diag[5][l]);
  LANE_COLUMN(L_SAT, diag[4][l]);
  LANE_COLUMN(L_ADC, adc[l]);
  LANE_COLUMN(L_DAC, applied[l]);
  LANE_COLUMN(L_FAN, fan[l]);
  LANE_COLUMN(L_STEP, step[l]);
#undef LANE_COLUMN
  L->tiled[k - r->k0] = 1; /* rows past a chip's last one are written too: nobody reads them */
  int any_on = 0;
  for (int l = 0; l < LN; ++l) {
    if (!on[l]) continue;
    int* is = r->istate + (size_t)(g0 + l) * I_N;
    is[I_FAN] = fan[l] != 0.0;
    is[I_ROWS] += 1;
    is[I_LANED] += 1;
    any_on = 1;
  }
  return any_on ? 1 : 2;
}
#endif

/* Run samples k0 .. k0+nk-1 (at most C_LIMIT) for every running chip.
 * Each running chip's noise for the call is drawn first, TCB_GROUP chips at a time into `scratch`
 * (TCB_GROUP * stride doubles): `stride` (even, at most TCB_NOISE_MAX) samples from its generator, row
 * gen[i] of `mt_states` (-1: a noiseless chip, 0.0), times std[i] -- the board's blocks (gauss.c).
 * law_p + i*p_stride is its law's parameters (p_stride 0: one vector for all); cols[L_*] (NULL: not
 * kept) an (n, col_stride) column, written at [i*col_stride + k]. Returns the number of chips still
 * running, -1 if the law failed, -2 on a cfg[] of another layout or a stride it cannot draw, -3 if
 * the lanes' log tiles could not be allocated. */
TCB_CLONES __attribute__((flatten)) int tcb_run(int n, int k0, int nk, int stride, int ncfg,
                                                const double* cfg, const double* chipp, const double* steps,
                                                const double* law_p, int p_stride, const double* lq,
                                                double* x, double* zs, double* dstate, int* istate,
                                                uint32_t* mt_states,
                                                const int64_t* gen, const double* std, double* scratch,
                                                double* const* cols, int col_stride, double* trip_val) {
  if (ncfg != C_N || (int)cfg[C_NX] > 64) return -2; /* another layout: refuse, do not read past it */
  if (stride < 0 || stride > TCB_NOISE_MAX || stride % 2) return -2;
  run_t r = {cfg, chipp, steps, law_p, lq, scratch, 0, x, zs, dstate, trip_val, cols, istate,
             (size_t)col_stride, n, k0, stride, p_stride, (int)cfg[C_NX], (int)cfg[C_NPQ], (int)cfg[C_NLQ],
             (int)cfg[C_N_STEPS], (int)cfg[C_ROW], cfg[C_KIND] == K_NETWORK,
             (int)cfg[C_FAN_POLICY], (int)cfg[C_NSUB], cfg[C_DT]};
  const int limit = (int)cfg[C_LIMIT];
  int alive = 0;
#ifdef TCB_LANES
  lanes_t lanes;
  lanes.loaded = 0;
  const int lanes_fit = cfg[C_LANES] != 0.0 && !r.network && r.nx <= LANE_NX && r.npq <= LANE_NPQ;
  double* tiles = NULL;
  if (lanes_fit && n >= LN) {
    int kept = 0;
    for (int c = 0; c < L_N; ++c) kept += cols[c] != NULL;
    tiles = malloc((size_t)(kept ? kept : 1) * stride * LN * sizeof *tiles);
    if (tiles == NULL) return -3;
  }
  for (int c = 0, at = 0; c < L_N; ++c) {
    lanes.tile[c] = tiles && cols[c] ? tiles + (size_t)at++ * stride * LN : NULL;
  }
  for (int k = 0; k < TCB_NOISE_MAX; ++k) lanes.tiled[k] = 0;
#endif
  for (int g0 = 0; g0 < n; g0 += TCB_GROUP) {
    const int g1 = g0 + TCB_GROUP < n ? g0 + TCB_GROUP : n;
    r.noise_g0 = g0;
    for (int i = g0; i < g1; ++i) { /* stopped chips draw nothing: nobody reads their rows again */
      double* row = scratch + (size_t)(i - g0) * stride;
      if (!istate[(size_t)i * I_N + I_RUNNING]) continue;
      if (gen[i] < 0) {
        for (int c = 0; c < stride; ++c) row[c] = 0.0;
      } else {
        gs_chip_noise(mt_states + (size_t)gen[i] * TCB_MT_WORDS, stride, std[i], row);
      }
    }
    for (int k = k0; k < k0 + nk && k < limit; ++k) {
#ifdef TCB_LANES
      if (lanes_fit && k > 0 && g1 - g0 == LN) {
        if (!lanes.loaded) {
          int some = 0;
          for (int i = g0; i < g1; ++i) some |= istate[(size_t)i * I_N + I_RUNNING] != 0;
          if (!some) break;
          lanes_load(&r, &lanes, g0);
        }
        const int done = lanes_sample(&r, &lanes, g0, k);
        if (done == 2) break; /* every chip of the group stopped */
        if (done) continue;
      }
      if (lanes.loaded) lanes_flush(&r, &lanes, g0); /* chip by chip from here */
#endif
      int any = 0;
      for (int i = g0; i < g1; ++i) {
        if (!istate[(size_t)i * I_N + I_RUNNING]) continue;
        if (chip_sample(&r, i, k) < 0) {
#ifdef TCB_LANES
          free(tiles);
#endif
          return -1;
        }
        any = 1;
      }
      if (!any) break;
    }
#ifdef TCB_LANES
    if (lanes.loaded) lanes_flush(&r, &lanes, g0);
    if (tiles) lanes_tile_out(&r, &lanes, g0);
#endif
    for (int i = g0; i < g1; ++i) {
      const int* is = istate + (size_t)i * I_N;
      if (is[I_RUNNING] && is[I_ROWS] < limit) alive += 1;
    }
  }
#ifdef TCB_LANES
  free(tiles);
#endif
  return alive;
}
