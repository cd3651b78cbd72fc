/* One rank's part of an exact two-level (interface Schur complement) Cholesky solve.
 *
 * The rank factors its diagonal block A_r (the owned rows and columns of the global SPD
 * matrix) with CHOLMOD, ordered so that its interface dofs G (owned rows that couple to
 * other ranks) come last. Then L = [L_II 0; L_GI L_GG] and
 *   L_GG L_GG^T = A_GG - A_GI A_II^-1 A_IG                      (pfs_schur)
 * which is this rank's part of the global interface Schur complement. A solve needs one
 * forward sweep (pfs_condense: y = L^-1 P b, g = L_GG y_G = b_G - A_GI A_II^-1 b_I, the
 * condensed right-hand side) and, once the interface values x_G are known from the global
 * Schur complement, one backward sweep (pfs_expand: L^T z = [y_I; L_GG^T x_G]), the same
 * work as one solve on the rank's own block. Nothing here communicates.
 *
 * The sweeps are this file's own loops over the supernodes, not cholmod_solve (see
 * `lsolve` below).
 *
 * Built by scripts/setup.sh (gcc, -lcholmod -llapack); loaded with ctypes
 * (pfpetsc/solvers/schur_factor.py). Indices are 32-bit, as PETSc's here.
 */
#include <stdlib.h>
#include <string.h>
#include <cholmod.h>

extern void dpotrf_(const char *, const int *, double *, const int *, int *);
extern void dpotrs_(const char *, const int *, const int *, const double *, const int *,
                    double *, const int *, int *);
extern void dsyrk_(const char *, const char *, const int *, const int *, const double *,
                   const double *, const int *, const double *, double *, const int *);
extern void dtrmv_(const char *, const char *, const char *, const int *, const double *,
                   const int *, double *, const int *);

typedef struct {
    cholmod_common c;
    cholmod_factor *L;
    cholmod_sparse A;     /* a header on the caller's CSR arrays (symmetric: CSR = CSC) */
    int n, ng, ni;
    int *gperm;           /* gperm[k]: the caller's interface index at permuted position ni+k */
    double *Lgg;          /* ng x ng, column-major, permuted interface order */
    double *t;            /* ng */
    double *y;            /* n: the forward sweep, kept for pfs_expand */
    double *w;            /* the largest supernode's rows */
    size_t *pp;           /* nsuper + 1: each supernode's start in the packed L->x */
    int packed;           /* L->x holds the packed columns (after a factorization) */
    int ordering;         /* the interior's ordering: CHOLMOD_AMD, CHOLMOD_METIS, ... */
    double lnz_amd, lnz_metis;   /* the interior factor's entries with each (-1: not tried) */
} pfs;

/* The triangular sweeps L y = c and L^T z = y on the supernodal factor, in place.
 * cholmod_solve calls BLAS (dtrsv, dgemv) on every supernode, and a 2D mesh's supernodes
 * are small (9-11 columns on average at 66k dofs): its solve streamed the factor at 6-7 GB/s
 * on this machine's AMD EPYC, against 16-25 GB/s of read bandwidth. These loops run each
 * supernode's columns straight through on a packed copy of the factor:
 * - packed: CHOLMOD stores a supernode as a dense nr x nc block, the zeros above the
 *   diagonal included; after each factorization `pack` moves every column's entries from
 *   its diagonal down to the front, in place (column j of a supernode: its rows j..nr-1),
 *   13 % less to stream at 66k rows (38.6 against 44.5 MB). CHOLMOD's next numeric
 *   factorization clears each supernode before assembling it, so the packed values it
 *   finds there do not matter (t_cholmod_super_numeric.c);
 * - the backward sweep's dot products run on 4 AVX2 accumulators: with one, each column
 *   waited for the latency of its last FMA (this sweep took 4.3-4.4 ms against the forward
 *   one's 2.7-2.8 at 66k rows; 3.6-3.7 with four);
 * - the forward sweep's updates are vectorized (omp simd).
 * Measured on the same-problem plate's u-operator (66k rows, METIS): in a C harness the
 * sweeps took 5.8-6.0 ms against 7.0-7.2 ms on the unpacked factor with one accumulator
 * (the baseline loops 8.7-9.0 ms), 30.0 against 33.8 ms at 264k rows; through KSPSolve
 * (scripts/bench/factor_choice.py) 6.4-6.8 ms against 10.5 ms for PETSc's CHOLMOD solve,
 * 29 against 46 ms at 264k. Another summation order, the same result to round-off.
 * w: the supernode's rows. Compiled twice, for AVX2 + FMA and for the baseline, and chosen
 * at run time. */
#define PFS_SWEEPS(SUFFIX, ATTR, DOT)                                                    \
ATTR static void lsolve_##SUFFIX(const pfs *f, double *x, double *w)                     \
{                                                                                        \
    const cholmod_factor *L = f->L;                                                      \
    const int *Super = L->super, *Lpi = L->pi, *Ls = L->s;                               \
    const double *Lx = L->x;                                                             \
    for (size_t s = 0; s < L->nsuper; s++) {                                             \
        const int k1 = Super[s], nc = Super[s + 1] - k1, psi = Lpi[s];                   \
        const int nr = Lpi[s + 1] - psi;                                                 \
        const int *rows = Ls + psi;                                                      \
        const double *c = Lx + f->pp[s];  /* column j's diagonal; c[i - j]: row i */     \
        for (int i = 0; i < nc; i++) w[i] = x[k1 + i];                                   \
        for (int i = nc; i < nr; i++) w[i] = 0.0;                                        \
        for (int j = 0; j < nc; j++) {                                                   \
            const double wj = w[j] / c[0];                                               \
            const double *cj = c - j;                                                    \
            w[j] = wj;                                                                   \
            _Pragma("omp simd")                                                          \
            for (int i = j + 1; i < nr; i++) w[i] -= cj[i] * wj;                         \
            c += nr - j;                                                                 \
        }                                                                                \
        for (int i = 0; i < nc; i++) x[k1 + i] = w[i];                                   \
        for (int i = nc; i < nr; i++) x[rows[i]] += w[i];                                \
    }                                                                                    \
}                                                                                        \
ATTR static void ltsolve_##SUFFIX(const pfs *f, double *x, double *w)                    \
{                                                                                        \
    const cholmod_factor *L = f->L;                                                      \
    const int *Super = L->super, *Lpi = L->pi, *Ls = L->s;                               \
    const double *Lx = L->x;                                                             \
    for (size_t s = L->nsuper; s-- > 0;) {                                               \
        const int k1 = Super[s], nc = Super[s + 1] - k1, psi = Lpi[s];                   \
        const int nr = Lpi[s + 1] - psi;                                                 \
        const int *rows = Ls + psi;                                                      \
        const double *c = Lx + f->pp[s + 1];                                             \
        for (int i = 0; i < nc; i++) w[i] = x[k1 + i];                                   \
        for (int i = nc; i < nr; i++) w[i] = x[rows[i]];                                 \
        for (int j = nc - 1; j >= 0; j--) {                                              \
            c -= nr - j;                                                                 \
            w[j] = (w[j] - DOT(c - j, w, j + 1, nr)) / c[0];                             \
        }                                                                                \
        for (int i = 0; i < nc; i++) x[k1 + i] = w[i];                                   \
    }                                                                                    \
}

/* sum_{lo <= i < hi} c[i] w[i] */
static inline double dot_base(const double *c, const double *w, int lo, int hi)
{
    double a = 0.0;
    for (int i = lo; i < hi; i++) a += c[i] * w[i];
    return a;
}

PFS_SWEEPS(base, , dot_base)
static int baseline_only = 0;

/* 1: the baseline sweeps even where AVX2 is there (tests compare both); returns whether
 * the AVX2 ones exist here */
int pfs_sweeps_baseline(int on);
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
/* the same sum on four independent AVX2 accumulators */
__attribute__((target("avx2,fma")))
static inline double dot_avx2(const double *c, const double *w, int lo, int hi)
{
    __m256d s0 = _mm256_setzero_pd(), s1 = s0, s2 = s0, s3 = s0;
    int i = lo;
    for (; i + 16 <= hi; i += 16) {
        s0 = _mm256_fmadd_pd(_mm256_loadu_pd(c + i), _mm256_loadu_pd(w + i), s0);
        s1 = _mm256_fmadd_pd(_mm256_loadu_pd(c + i + 4), _mm256_loadu_pd(w + i + 4), s1);
        s2 = _mm256_fmadd_pd(_mm256_loadu_pd(c + i + 8), _mm256_loadu_pd(w + i + 8), s2);
        s3 = _mm256_fmadd_pd(_mm256_loadu_pd(c + i + 12), _mm256_loadu_pd(w + i + 12), s3);
    }
    for (; i + 4 <= hi; i += 4)
        s0 = _mm256_fmadd_pd(_mm256_loadu_pd(c + i), _mm256_loadu_pd(w + i), s0);
    s0 = _mm256_add_pd(_mm256_add_pd(s0, s1), _mm256_add_pd(s2, s3));
    __m128d h = _mm_add_pd(_mm256_castpd256_pd128(s0), _mm256_extractf128_pd(s0, 1));
    double a = _mm_cvtsd_f64(_mm_add_sd(h, _mm_unpackhi_pd(h, h)));
    for (; i < hi; i++) a += c[i] * w[i];
    return a;
}
PFS_SWEEPS(avx2, __attribute__((target("avx2,fma"))), dot_avx2)
static int has_avx2(void)
{
    static int known = -1;
    if (known < 0) {
        __builtin_cpu_init();
        known = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    }
    return known;
}
static int use_avx2(void) { return !baseline_only && has_avx2(); }
int pfs_sweeps_baseline(int on) { baseline_only = on; return has_avx2(); }
#define LSOLVE(f, x, w) (use_avx2() ? lsolve_avx2(f, x, w) : lsolve_base(f, x, w))
#define LTSOLVE(f, x, w) (use_avx2() ? ltsolve_avx2(f, x, w) : ltsolve_base(f, x, w))
#else
int pfs_sweeps_baseline(int on) { baseline_only = on; return 0; }
#define LSOLVE(f, x, w) lsolve_base(f, x, w)
#define LTSOLVE(f, x, w) ltsolve_base(f, x, w)
#endif

static int analyze(pfs *s, const int *perm, int postorder)
{
    s->c.nmethods = 1;
    s->c.method[0].ordering = CHOLMOD_GIVEN;
    s->c.postorder = postorder;
    s->L = cholmod_analyze_p(&s->A, (int *)perm, NULL, 0, &s->c);
    if (!s->L || s->c.status < 0) return -1;
    return 0;
}

/* the interface positions of the final ordering: all last, or -1 */
static int interface_last(pfs *s, const int *gidx)
{
    const int *P = (const int *)s->L->Perm;
    for (int k = s->ni; k < s->n; k++) {
        int g = gidx[P[k]];
        if (g < 0) return -1;
        s->gperm[k - s->ni] = g;
    }
    return 0;
}

void pfs_free(pfs *s)
{
    if (!s) return;
    cholmod_free_factor(&s->L, &s->c);
    cholmod_finish(&s->c);
    free(s->gperm);
    free(s->Lgg);
    free(s->t);
    free(s->y);
    free(s->w);
    free(s->pp);
    free(s);
}

/* Symbolic analysis of the n x n pattern (ia, ja: CSR, sorted, structurally symmetric)
 * with the ng interface rows `gamma` ordered last; the interior gets the fill-reducing
 * ordering of the smaller factor, AMD's or METIS's (below). The arrays must stay alive
 * while the handle is used. *info: 0, -1 (CHOLMOD failed), -2 (the interface could not be
 * kept last), -3 (out of memory). */
pfs *pfs_new(int n, const int *ia, const int *ja, int ng, const int *gamma, int *info)
{
    *info = -3;
    pfs *s = calloc(1, sizeof(pfs));
    if (!s) return NULL;
    cholmod_start(&s->c);
    s->c.print = 0;
    s->c.supernodal = CHOLMOD_SUPERNODAL;
    s->n = n; s->ng = ng; s->ni = n - ng;
    s->A.nrow = s->A.ncol = (size_t)n;
    s->A.nzmax = (size_t)ia[n];
    s->A.p = (void *)ia; s->A.i = (void *)ja;
    s->A.stype = 1; s->A.itype = CHOLMOD_INT; s->A.xtype = CHOLMOD_PATTERN;
    s->A.dtype = CHOLMOD_DOUBLE; s->A.sorted = 1; s->A.packed = 1;

    int *gidx = malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
    int *inner = malloc(sizeof(int) * (size_t)(s->ni > 0 ? s->ni : 1));
    int *perm = malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
    s->gperm = malloc(sizeof(int) * (size_t)(ng > 0 ? ng : 1));
    s->Lgg = calloc((size_t)(ng > 0 ? ng : 1) * (size_t)(ng > 0 ? ng : 1), sizeof(double));
    s->t = malloc(sizeof(double) * (size_t)(ng > 0 ? ng : 1));
    if (!gidx || !inner || !perm || !s->gperm || !s->Lgg || !s->t) goto fail;
    for (int i = 0; i < n; i++) gidx[i] = -1;
    for (int k = 0; k < ng; k++) gidx[gamma[k]] = k;
    int ni = 0;
    for (int i = 0; i < n; i++)
        if (gidx[i] < 0) inner[ni++] = i;
    if (ni != s->ni) { *info = -2; goto fail_quiet; }   /* repeated interface rows */
    /* inner[] holds the interior rows in increasing order; their new numbers: */
    int *newi = malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
    if (!newi) goto fail;
    for (int i = 0; i < n; i++) newi[i] = -1;
    for (int k = 0; k < ni; k++) newi[inner[k]] = k;

    /* the interior block's ordering, from CHOLMOD's default analysis of its pattern */
    size_t nnzi = 0;
    for (int k = 0; k < ni; k++) {
        int i = inner[k];
        for (int p = ia[i]; p < ia[i + 1]; p++) if (newi[ja[p]] >= 0) nnzi++;
    }
    cholmod_sparse *Aii = cholmod_allocate_sparse((size_t)ni, (size_t)ni, nnzi, 1, 1, 1,
                                                  CHOLMOD_PATTERN, &s->c);
    if (!Aii) { free(newi); goto fail; }
    int *Ap = Aii->p, *Ai = Aii->i;
    size_t q = 0;
    for (int k = 0; k < ni; k++) {
        int i = inner[k];
        Ap[k] = (int)q;
        for (int p = ia[i]; p < ia[i + 1]; p++) if (newi[ja[p]] >= 0) Ai[q++] = newi[ja[p]];
    }
    Ap[ni] = (int)q;
    free(newi);
    /* AMD and METIS both tried, the smaller factor kept. CHOLMOD's default tries METIS only
     * where AMD fills much, which on a 2D mesh it decides late: on the same-problem plate's
     * u-operator at 66k rows it kept AMD, 5.34M entries and 1.33 GFlop per factorization,
     * against METIS's 4.33M and 0.71 GFlop (numeric factorization 0.22-0.24 -> 0.18-0.20 s,
     * a solve 8.7-9.0 -> 8.0-8.1 ms); at 264k rows it chose METIS itself. Without METIS
     * in this CHOLMOD, its default. */
    s->c.nmethods = 2;
    s->c.method[0].ordering = CHOLMOD_AMD;
    s->c.method[1].ordering = CHOLMOD_METIS;
    cholmod_factor *Li = cholmod_analyze(Aii, &s->c);
    if (!Li || s->c.status < 0) {
        cholmod_free_factor(&Li, &s->c);
        s->c.status = CHOLMOD_OK;
        s->c.nmethods = 0;
        Li = cholmod_analyze(Aii, &s->c);
    }
    s->lnz_amd = s->lnz_metis = -1.0;
    if (Li && s->c.nmethods == 2) {
        s->lnz_amd = s->c.method[0].lnz;
        s->lnz_metis = s->c.method[1].lnz;
    }
    s->ordering = Li ? (s->c.nmethods ? s->c.method[s->c.selected].ordering : Li->ordering) : -1;
    cholmod_free_sparse(&Aii, &s->c);
    if (!Li || s->c.status < 0) { cholmod_free_factor(&Li, &s->c); *info = -1; goto fail_quiet; }
    const int *Pi = (const int *)Li->Perm;
    for (int k = 0; k < ni; k++) perm[k] = inner[Pi[k]];
    for (int k = 0; k < ng; k++) perm[ni + k] = gamma[k];
    cholmod_free_factor(&Li, &s->c);

    /* postordering (faster supernodes) keeps the interface last when the interface's
     * Schur complement is connected; otherwise without it */
    *info = -1;
    if (analyze(s, perm, 1)) goto fail_quiet;
    if (interface_last(s, gidx)) {
        cholmod_free_factor(&s->L, &s->c);
        if (analyze(s, perm, 0)) goto fail_quiet;
        if (interface_last(s, gidx)) { *info = -2; goto fail_quiet; }
    }
    if (!s->L->is_super) goto fail_quiet;   /* the sweeps below need supernodes */
    size_t maxrows = 1;
    s->pp = malloc(sizeof(size_t) * (s->L->nsuper + 1));
    if (!s->pp) { *info = -3; goto fail_quiet; }
    s->pp[0] = 0;
    for (size_t k = 0; k < s->L->nsuper; k++) {
        const int *Super = s->L->super, *Lpi = s->L->pi;
        size_t nr = (size_t)(Lpi[k + 1] - Lpi[k]), nc = (size_t)(Super[k + 1] - Super[k]);
        if (nr > maxrows) maxrows = nr;
        s->pp[k + 1] = s->pp[k] + nc * nr - nc * (nc - 1) / 2;
    }
    s->y = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
    s->w = malloc(sizeof(double) * maxrows);
    if (!s->y || !s->w) { *info = -3; goto fail_quiet; }
    free(gidx); free(inner); free(perm);
    *info = 0;
    return s;
fail:
    *info = -3;
fail_quiet:
    free(gidx); free(inner); free(perm);
    pfs_free(s);
    return NULL;
}

/* Each supernode's columns from their diagonal down, moved to the front in place: column
 * j of supernode k (rows j..nr-1) to pp[k] + sum_{q<j} (nr - q). Every entry moves to a
 * lower or equal position and the moves run in increasing order, so no entry is
 * overwritten before it has moved (memmove for the overlaps). */
static void pack(pfs *s)
{
    const cholmod_factor *L = s->L;
    const int *Super = L->super, *Lpi = L->pi, *Lpx = L->px;
    double *Lx = L->x;
    for (size_t k = 0; k < L->nsuper; k++) {
        const int nc = Super[k + 1] - Super[k], nr = Lpi[k + 1] - Lpi[k];
        double *dst = Lx + s->pp[k];
        for (int j = 0; j < nc; j++) {
            memmove(dst, Lx + Lpx[k] + (size_t)j * nr + j, sizeof(double) * (size_t)(nr - j));
            dst += nr - j;
        }
    }
    s->packed = 1;
}

/* Numeric factorization with the values `a` (in the pattern's CSR order) and the interface
 * block of the factor. 0, 1 (not positive definite: *minor is the failing column), -1. */
int pfs_factor(pfs *s, const double *a, int *minor)
{
    s->packed = 0;      /* CHOLMOD writes its own layout (and a failure leaves it so) */
    s->A.x = (void *)a;
    s->A.xtype = CHOLMOD_REAL;
    int ok = cholmod_factorize(&s->A, s->L, &s->c);
    s->A.x = NULL;
    s->A.xtype = CHOLMOD_PATTERN;
    *minor = (int)s->L->minor;
    if (s->c.status == CHOLMOD_NOT_POSDEF || s->L->minor < s->L->n) return 1;
    if (!ok || s->c.status < 0) return -1;
    const int ng = s->ng, ni = s->ni;
    if (ng == 0) {
        pack(s);
        return 0;
    }
    memset(s->Lgg, 0, sizeof(double) * (size_t)ng * (size_t)ng);
    const int *Super = s->L->super, *Lpi = s->L->pi, *Lpx = s->L->px, *Ls = s->L->s;
    const double *Lx = s->L->x;
    for (size_t k = 0; k < s->L->nsuper; k++) {
        int k1 = Super[k], k2 = Super[k + 1];
        if (k2 <= ni) continue;
        int psi = Lpi[k], nsrow = Lpi[k + 1] - psi, psx = Lpx[k];
        for (int j = (k1 > ni ? k1 : ni); j < k2; j++) {
            int jj = j - k1;
            double *col = s->Lgg + (size_t)(j - ni) * ng;
            for (int r = jj; r < nsrow; r++)
                col[Ls[psi + r] - ni] = Lx[psx + (size_t)jj * nsrow + r];
        }
    }
    pack(s);
    return 0;
}

/* T (ng x ng, the caller's interface order) = L_GG L_GG^T = A_GG - A_GI A_II^-1 A_IG */
int pfs_schur(pfs *s, double *T)
{
    const int ng = s->ng;
    if (ng == 0) return 0;
    double *W = malloc(sizeof(double) * (size_t)ng * (size_t)ng);
    if (!W) return -3;
    const double one = 1.0, zero = 0.0;
    dsyrk_("L", "N", &ng, &ng, &one, s->Lgg, &ng, &zero, W, &ng);
    for (int b = 0; b < ng; b++)
        for (int a = b; a < ng; a++) {
            double v = W[a + (size_t)b * ng];
            T[s->gperm[a] + (size_t)s->gperm[b] * ng] = v;
            T[s->gperm[b] + (size_t)s->gperm[a] * ng] = v;
        }
    free(W);
    return 0;
}

/* Forward sweep of b (n, the caller's order); g (ng, the caller's interface order) gets the
 * condensed right-hand side b_G - A_GI A_II^-1 b_I. The sweep is kept for pfs_expand. */
int pfs_condense(pfs *s, const double *b, double *g)
{
    if (!s->packed) return -1;      /* no factor (or a failed one) to solve with */
    const int *P = (const int *)s->L->Perm;
    double *bx = s->y;
    for (int k = 0; k < s->n; k++) bx[k] = b[P[k]];
    LSOLVE(s, bx, s->w);
    const int ng = s->ng, inc = 1;
    if (ng == 0) return 0;
    memcpy(s->t, bx + s->ni, sizeof(double) * (size_t)ng);
    dtrmv_("L", "N", "N", &ng, s->Lgg, &ng, s->t, &inc);
    for (int k = 0; k < ng; k++) g[s->gperm[k]] = s->t[k];
    return 0;
}

/* Backward sweep after pfs_condense, with the interface values xg (the caller's interface
 * order): x (n, the caller's order) = A_r^-1-consistent solution, x_G = xg. */
int pfs_expand(pfs *s, const double *xg, double *x)
{
    if (!s->packed) return -1;
    const int ng = s->ng, inc = 1;
    double *bx = s->y;
    if (ng > 0) {
        for (int k = 0; k < ng; k++) s->t[k] = xg[s->gperm[k]];
        dtrmv_("L", "T", "N", &ng, s->Lgg, &ng, s->t, &inc);
        memcpy(bx + s->ni, s->t, sizeof(double) * (size_t)ng);
    }
    LTSOLVE(s, bx, s->w);
    const int *P = (const int *)s->L->Perm;
    for (int k = 0; k < s->n; k++) x[P[k]] = bx[k];
    return 0;
}

/* The interior's ordering (CHOLMOD_AMD 2, CHOLMOD_METIS 3, ...) and the interior factor's
 * entries with AMD and with METIS (-1 where not tried) */
int pfs_ordering(pfs *s, double *lnz_amd, double *lnz_metis)
{
    *lnz_amd = s->lnz_amd;
    *lnz_metis = s->lnz_metis;
    return s->ordering;
}
/* entries of the factor (its memory) */
double pfs_factor_entries(pfs *s) { return s->L->is_super ? (double)s->L->xsize : (double)s->L->nzmax; }

/* The dense interface Schur complement: Cholesky in place (lower), and solves with it. */
int pfs_dense_factor(int n, double *S)
{
    int info = 0;
    if (n > 0) dpotrf_("L", &n, S, &n, &info);
    return info;
}

int pfs_dense_solve(int n, const double *S, double *b)
{
    int info = 0, one = 1;
    if (n > 0) dpotrs_("L", &n, &one, S, &n, b, &n, &info);
    return info;
}
