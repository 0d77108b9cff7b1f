#include "meshmosaic/core/process.h"

#include <sys/resource.h>

#include <algorithm>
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

namespace {

// The first number of a one-line file ("max" and unreadable files give -1).
int64_t read_number(const std::string& path) {
  std::ifstream in(path);
  std::string text;
  if (!(in >> text) || text.empty() || text[0] < '0' || text[0] > '9') return -1;
  return std::atoll(text.c_str());
}

// The cgroup v2 directory of this process ("0::/path" in /proc/self/cgroup), or empty.
std::string cgroup_directory() {
  std::ifstream in("/proc/self/cgroup");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("0::", 0) == 0) return "/sys/fs/cgroup" + line.substr(3);
  return {};
}

}  // namespace

int64_t available_memory_bytes() {
  int64_t available = -1;
  {
    std::ifstream in("/proc/meminfo");
    std::string line;
    while (std::getline(in, line))
      if (line.rfind("MemAvailable:", 0) == 0) available = std::atoll(line.c_str() + 13) * 1024;
  }
  if (const std::string dir = cgroup_directory(); !dir.empty()) {
    const int64_t limit = read_number(dir + "/memory.max"), used = read_number(dir + "/memory.current");
    if (limit >= 0 && used >= 0) {
      const int64_t room = limit > used ? limit - used : 0;
      available = available < 0 ? room : std::min(available, room);
    }
  }
  return available;
}

double load_average() {
  std::ifstream in("/proc/loadavg");
  double v = -1.0;
  in >> v;
  return in ? v : -1.0;
}

}  // namespace mm
