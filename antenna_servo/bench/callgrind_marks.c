/* Callgrind markers for bench/fmu_step_cost.py: zero the counters before a measured loop and
 * dump them, named, after it (a no-op outside valgrind). */
#include <valgrind/callgrind.h>

void bench_zero(void) { CALLGRIND_ZERO_STATS; }
void bench_dump(const char *name) { CALLGRIND_DUMP_STATS_AT(name); }
