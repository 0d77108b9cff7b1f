#include "meshmosaic/core/process.h"

#include <sys/resource.h>

#include <cstdlib>
#include <fstream>
#include <string>

namespace mm {

double process_cpu_seconds() {
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  return double(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) + 1e-6 * double(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

int64_t process_status_bytes(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string prefix = std::string(key) + ":";
  while (std::getline(in, line))
    if (line.rfind(prefix, 0) == 0) return std::atoll(line.c_str() + prefix.size()) * 1024;
  return 0;
}

int64_t peak_rss_bytes() {
  const int64_t hwm = process_status_bytes("VmHWM");
  if (hwm > 0) return hwm;
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  return int64_t(ru.ru_maxrss) * 1024;
}

double load_average() {
  std::ifstream in("/proc/loadavg");
  double v = -1.0;
  in >> v;
  return in ? v : -1.0;
}

}  // namespace mm
