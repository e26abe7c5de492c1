#include "pceslam/daemon/threads.hpp"

#include <pthread.h>
#include <sched.h>

#include <cstring>

namespace pceslam::daemon {

void setup_thread(const char* name, const ThreadConfig& t, spdlog::logger& log) {
  pthread_setname_np(pthread_self(), name);
  if (t.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<std::size_t>(t.cpu), &set);
    if (const int e = pthread_setaffinity_np(pthread_self(), sizeof(set), &set); e != 0) {
      log.warn("thread {}: cannot pin to CPU {} ({}); running on any CPU", name, t.cpu, std::strerror(e));
    }
  }
  if (t.priority > 0) {
    sched_param p{};
    p.sched_priority = t.priority;
    if (const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p); e != 0) {
      log.warn("thread {}: SCHED_FIFO priority {} not permitted ({}; needs CAP_SYS_NICE or RLIMIT_RTPRIO); normal scheduling",
               name, t.priority, std::strerror(e));
    }
  }
}

sigset_t daemon_signals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  return set;
}

void block_signals() {
  const sigset_t set = daemon_signals();
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

}  // namespace pceslam::daemon
