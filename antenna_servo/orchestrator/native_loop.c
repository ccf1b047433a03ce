/* The master's tick schedule, interpreted in C (native_loop.py builds the table and runs it).

   The table is data made by algorithm.Engine (no text of any input is compiled): components
   with their fmi2DoStep/GetReal/SetReal pointers and buffers, links (source slot, destination
   slot, factor, offset, hold), per phase of the hyperperiod a list of operations, and the
   recordings (columns as pointers to buffer slots, extra reads, a ring of rows).  Every
   floating-point expression is the one the generated Python evaluates, in the same order
   (compiled with -ffp-contract=off: no fused multiply-add), so both paths give the same bits. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <time.h>

typedef int (*do_step_t)(void *, double, double, int);
typedef int (*get_real_t)(void *, const unsigned *, size_t, double *);
typedef int (*set_real_t)(void *, const unsigned *, size_t, const double *);
typedef int (*get_int_t)(void *, const unsigned *, size_t, int *);   /* Integer, Boolean */

/* every field 8 bytes: the ctypes mirror in native_loop.py has the same layout */
typedef struct {
    void *c;
    do_step_t do_step;
    get_real_t get_real;
    set_real_t set_real;
    get_int_t get_integer, get_boolean;
    const unsigned *iv; double *in; int64_t ni;
    const unsigned *ov; double *out; int64_t no;
    double h; int64_t m;
} comp_t;

typedef struct {
    const double *src;        /* an output slot, or a stimulus block indexed by k - k0 */
    double *dst;
    int64_t stimulus, k0, has_a, has_b, hold;
    double a, b;
} link_t;

typedef struct {
    int64_t every;            /* 0: off */
    int64_t ncol;
    const double **cols;
    int64_t nread;
    int64_t *read_comp;       /* component index of each extra read */
    const unsigned **rv; int64_t *nrv; double **r;
    int64_t ntyped;           /* Integer, Boolean, Enumeration columns: read as a double */
    int64_t *typed_comp; const unsigned *typed_vr; int64_t *typed_boolean; double *typed_value;
    double *ring;             /* slots rows of (k, t, values), after the two counts */
    int64_t *counts;          /* [written, read] */
    int64_t slots;
} rec_t;

enum { OP_TRANSFER = 0, OP_SET = 1, OP_GET = 2, OP_POINT = 3, OP_STEP = 4 };
enum { CALL_DO_STEP = 0, CALL_GET_REAL = 1, CALL_SET_REAL = 2 };
enum { DONE = 0, FAILED = 1, NOT_FINITE = 2, DRAIN = 3, RECORD_AGAIN = 4 };

typedef struct {
    int64_t ncomp; comp_t *comps;
    int64_t nlink; link_t *links;
    double *u, *q, *r;        /* per link: value used over the last step, hold history */
    double *mx, *pk;          /* the coupling monitor's accumulators (NULL: no monitor) */
    const int64_t *ops;       /* (opcode, argument) pairs */
    const int64_t *pat;       /* pattern i's operations: ops[pat[i]] .. ops[pat[i + 1]] */
    const int64_t *phase; int64_t L;
    int64_t num, den, kn, start_zero;
    double t0, foh, soh;
    int64_t nrec; rec_t *recs;
    double *fmu_time;         /* NULL: no timing */
    int64_t *where;           /* [component + 1 (0: none), call] before every FMU call */
    int64_t k;                /* out: the next tick to run */
    int64_t fail_comp, fail_call, fail_status, fail_link, fail_rec;
} sched_t;

/* built with -DCOUNT_FMU_CALLS (bench/case_cost.py), callgrind counts only inside FMU calls */
#ifdef COUNT_FMU_CALLS
#include <valgrind/callgrind.h>
#define FMU_CALL_EDGE() CALLGRIND_TOGGLE_COLLECT
#else
#define FMU_CALL_EDGE()
#endif

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

#define CALL(s, n, kind, expr) do {                                          \
        (s)->where[0] = (n) + 1; (s)->where[1] = (kind);                     \
        double a0_ = (s)->fmu_time ? now() : 0.0;                            \
        FMU_CALL_EDGE();                                                     \
        status = (expr);                                                     \
        FMU_CALL_EDGE();                                                     \
        if ((s)->fmu_time) *(s)->fmu_time += now() - a0_;                    \
        if (status > 1) {                                                    \
            (s)->fail_comp = (n); (s)->fail_call = (kind);                   \
            (s)->fail_status = status; return FAILED;                        \
        }                                                                    \
    } while (0)

/* the coupling monitor's comparison and the hold, as algorithm.Engine._transfer_code */
static int transfer(sched_t *s, int64_t li, int64_t k) {
    link_t *l = &s->links[li];
    double v = l->stimulus ? l->src[k - l->k0] : *l->src;
    if (l->has_a) v = v * l->a;
    if (l->has_b) v = v + l->b;
    if (s->mx) {
        double d = v - s->u[li];
        if (d < 0.0) d = -d;
        if (!(d <= s->mx[li])) {
            if (d != d || d == INFINITY) { s->fail_link = li; return NOT_FINITE; }
            s->mx[li] = d;
        }
        if (v > s->pk[li]) s->pk[li] = v;
        else if (-v > s->pk[li]) s->pk[li] = -v;
    }
    if (l->hold == 0) {
        s->u[li] = v;
        *l->dst = v;
        return DONE;
    }
    double q = s->q[li], w;
    if (l->hold == 1) {
        w = v + (v - q) * s->foh;
    } else {
        w = v + (v - q) * 0.5 + (v - q - q + s->r[li]) * s->soh;
        s->r[li] = q;
    }
    s->q[li] = v;
    s->u[li] = w;
    *l->dst = w;
    return DONE;
}

/* one row of recording i at tick k (Recording.sample): extra reads, finiteness, the ring */
static int record(sched_t *s, int64_t i, int64_t k, double t, int *drain) {
    rec_t *rc = &s->recs[i];
    int status;
    for (int64_t j = 0; j < rc->nread; j++) {
        int64_t n = rc->read_comp[j];
        comp_t *c = &s->comps[n];
        CALL(s, n, CALL_GET_REAL, c->get_real(c->c, rc->rv[j], (size_t)rc->nrv[j], rc->r[j]));
    }
    for (int64_t j = 0; j < rc->ntyped; j++) {
        comp_t *c = &s->comps[rc->typed_comp[j]];
        int value = 0;
        s->where[0] = rc->typed_comp[j] + 1;
        s->where[1] = CALL_GET_REAL;
        FMU_CALL_EDGE();
        status = (rc->typed_boolean[j] ? c->get_boolean : c->get_integer)(
            c->c, &rc->typed_vr[j], 1, &value);
        FMU_CALL_EDGE();
        if (status > 1) { s->fail_rec = i; return RECORD_AGAIN; }   /* Python says why */
        rc->typed_value[j] = (double)value;
    }
    double total = 0.0;
    for (int64_t j = 0; j < rc->ncol; j++) total += *rc->cols[j];
    if (total != total || total - total != 0.0) {
        for (int64_t j = 0; j < rc->ncol; j++)
            if (!isfinite(*rc->cols[j])) { s->fail_rec = i; return RECORD_AGAIN; }
    }
    int64_t n = rc->counts[0];
    double *slot = rc->ring + (n % rc->slots) * (rc->ncol + 2);
    slot[0] = (double)k;
    slot[1] = t;
    for (int64_t j = 0; j < rc->ncol; j++) slot[2 + j] = *rc->cols[j];
    __atomic_store_n(&rc->counts[0], n + 1, __ATOMIC_RELEASE);   /* after the row */
    if (n + 1 - __atomic_load_n(&rc->counts[1], __ATOMIC_ACQUIRE) >= rc->slots / 2 + 1)
        *drain = 1;
    return DONE;
}

/* Ticks k0 .. k1-1; returns at a tick's end when a ring is half full (DRAIN, s->k the next
   tick), or where the run must stop (FAILED, NOT_FINITE, ROW_NOT_FINITE; s->k that tick). */
int64_t run_ticks(sched_t *s, int64_t k0, int64_t k1) {
    int status;
    int drain = 0;
    for (int64_t k = k0; k < k1; k++) {
        s->k = k;
        double t = (double)(k * s->num) / (double)s->den;
        if (!s->start_zero) t = s->t0 + t;
        int64_t p = s->phase[k % s->L];
        for (int64_t o = s->pat[p]; o < s->pat[p + 1]; o++) {
            int64_t op = s->ops[2 * o], arg = s->ops[2 * o + 1];
            comp_t *c = op == OP_TRANSFER || op == OP_POINT ? NULL : &s->comps[arg];
            switch (op) {
            case OP_TRANSFER:
                if (transfer(s, arg, k) != DONE) { s->where[0] = 0; return NOT_FINITE; }
                break;
            case OP_SET:
                CALL(s, arg, CALL_SET_REAL, c->set_real(c->c, c->iv, (size_t)c->ni, c->in));
                break;
            case OP_GET:
                CALL(s, arg, CALL_GET_REAL, c->get_real(c->c, c->ov, (size_t)c->no, c->out));
                break;
            case OP_POINT:
                for (int64_t i = 0; i < s->nrec; i++) {
                    if (s->recs[i].every && k % s->recs[i].every == 0) {
                        int r = record(s, i, k, t, &drain);
                        if (r != DONE) { s->where[0] = 0; return r; }
                    }
                }
                break;
            case OP_STEP: {
                double h = c->h;
                if (s->kn - k < c->m)        /* the last, shorter step of a run (the tail) */
                    h = (double)((s->kn - k) * s->num) / (double)s->den;
                CALL(s, arg, CALL_DO_STEP, c->do_step(c->c, t, h, 1));
                break;
            }
            }
        }
        s->where[0] = 0;
        if (drain) { s->k = k + 1; return DRAIN; }
    }
    s->where[0] = 0;
    s->k = k1;
    return DONE;
}
