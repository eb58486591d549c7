// The service's priority-inheritance mutex (host/service/pi_mutex.h): a mutex, and one whose
// holder runs at the priority of a SCHED_FIFO thread that waits for it.
#include <pthread.h>
#include <sched.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "service/pi_mutex.h"

namespace forcefield::service {
namespace {

using namespace std::chrono_literals;

// Field 18 of /proc/self/task/<tid>/stat: the kernel's priority of the thread as scheduled now
// (20 for SCHED_OTHER at nice 0; −1 − p for SCHED_FIFO priority p, boosted or not).
int kernel_priority(pid_t tid) {
  std::ifstream in("/proc/self/task/" + std::to_string(tid) + "/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::istringstream fields(stat.substr(stat.rfind(')') + 2));  // after "pid (comm) "
  std::string field;
  for (int i = 3; i <= 18; ++i) fields >> field;  // fields 3 … 18
  return std::stoi(field);
}

TEST(PriorityInheritanceMutex, ExcludesAndCounts) {
  PriorityInheritanceMutex m;
  m.lock();
  std::atomic<bool> got{true};
  std::thread([&] { got = m.try_lock(); }).join();
  EXPECT_FALSE(got.load()) << "try_lock succeeded while another thread held the mutex";
  m.unlock();
  std::thread([&] {
    got = m.try_lock();
    if (got) m.unlock();
  }).join();
  EXPECT_TRUE(got.load());

  constexpr int kThreads = 4, kIncrements = 20'000;
  int64_t counter = 0;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < kIncrements; ++i) {
        std::lock_guard lock(m);
        ++counter;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(counter, int64_t{kThreads} * kIncrements);
}

TEST(PriorityInheritanceMutex, AHolderRunsAtThePriorityOfASchedFifoWaiter) {
  constexpr int kWaiterPriority = 10;
  PriorityInheritanceMutex m;
  std::atomic<pid_t> holder_tid{0};
  std::atomic<bool> release{false}, waiter_ready{false}, waiter_done{false}, waiter_fifo{false};
  std::thread holder([&] {
    holder_tid = static_cast<pid_t>(::syscall(SYS_gettid));
    m.lock();
    while (!release.load()) std::this_thread::sleep_for(1ms);
    m.unlock();
  });
  while (holder_tid.load() == 0) std::this_thread::sleep_for(1ms);
  std::this_thread::sleep_for(20ms);  // the holder has the lock
  const int normal = kernel_priority(holder_tid.load());
  std::thread waiter([&] {
    sched_param param{};
    param.sched_priority = kWaiterPriority;
    waiter_fifo = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param) == 0;
    waiter_ready = true;
    if (!waiter_fifo) return;
    m.lock();
    m.unlock();
    waiter_done = true;
  });
  while (!waiter_ready.load()) std::this_thread::sleep_for(1ms);
  if (!waiter_fifo.load()) {
    release = true;
    holder.join();
    waiter.join();
    GTEST_SKIP() << "this process may not use SCHED_FIFO (needs CAP_SYS_NICE or an rtprio limit), so priority "
                    "inheritance cannot be observed";
  }
  // While the SCHED_FIFO waiter blocks, the holder is boosted to its priority.
  int boosted = normal;
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  while (boosted == normal && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(1ms);
    boosted = kernel_priority(holder_tid.load());
  }
  release = true;
  holder.join();
  waiter.join();
  EXPECT_TRUE(waiter_done.load());
  EXPECT_EQ(normal, 20) << "the holder runs SCHED_OTHER at nice 0 before a waiter comes";
  EXPECT_EQ(boosted, -1 - kWaiterPriority) << "the holder was not boosted to the waiter's SCHED_FIFO priority";
}

}  // namespace
}  // namespace forcefield::service
