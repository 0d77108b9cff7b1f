// Facts about the running process that benchmarks and reports print: CPU time, resident memory,
// and the machine's load (figures are only as good as the CPU time the process actually got).
#pragma once

#include <cstdint>

namespace mm {

// User + system CPU time of the whole process (all threads), in seconds.
double process_cpu_seconds();

// Peak resident set size of the process so far (VmHWM), in bytes.
int64_t peak_rss_bytes();

// A field of /proc/self/status in bytes ("RssFile", "RssAnon", "VmRSS"...); 0 when absent.
int64_t process_status_bytes(const char* key);

// Memory a new allocation can still get: MemAvailable of /proc/meminfo, or less when the
// process's cgroup (v2) has a limit (memory.max − memory.current). -1 when unknown.
int64_t available_memory_bytes();

// 1-minute load average of the machine; -1 when unknown.
double load_average();

}  // namespace mm
