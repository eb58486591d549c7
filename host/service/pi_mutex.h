#pragma once
// A mutex with priority inheritance (POSIX PTHREAD_PRIO_INHERIT), for locks the SCHED_FIFO force
// thread shares with threads of normal priority.
//
// With a plain mutex, a normal thread that holds the lock (the main thread's dead-client check,
// the control thread's register_set) can be preempted by any other normal thread — on lavapipe,
// the driver's integration workers, which keep every core busy — while the force thread waits for
// the lock: an unbounded priority inversion. Measured before this lock (bench_service, 512³, the
// force thread on a reserved CPU): the service's own pose-to-result time had p99 190 µs, but the
// time from the client's write to the result p99 1580 µs, the difference being the wait for this
// lock. With priority inheritance the holder runs at the waiter's priority until it unlocks, so
// the wait is bounded by the critical section (microseconds: no I/O, no allocation beyond a
// registration's copy).
//
// Thread safety: a mutex (BasicLockable and Lockable: std::lock_guard, std::unique_lock, try_lock).
// Not copyable or movable.
#include <pthread.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <string>

namespace forcefield::service {

class PriorityInheritanceMutex {
 public:
  PriorityInheritanceMutex() {
    pthread_mutexattr_t attr;
    pthread_mutexattr_init(&attr);
    const int protocol_rc = pthread_mutexattr_setprotocol(&attr, PTHREAD_PRIO_INHERIT);
    const int init_rc = pthread_mutex_init(&mutex_, &attr);
    pthread_mutexattr_destroy(&attr);
    if (protocol_rc != 0 || init_rc != 0) {
      throw std::runtime_error(std::string("cannot create a priority-inheritance mutex: ") +
                               std::strerror(protocol_rc != 0 ? protocol_rc : init_rc));
    }
  }
  ~PriorityInheritanceMutex() { pthread_mutex_destroy(&mutex_); }
  PriorityInheritanceMutex(const PriorityInheritanceMutex&) = delete;
  PriorityInheritanceMutex& operator=(const PriorityInheritanceMutex&) = delete;

  void lock() {
    const int rc = pthread_mutex_lock(&mutex_);
    if (rc != 0) throw std::runtime_error(std::string("pthread_mutex_lock: ") + std::strerror(rc));
  }
  bool try_lock() noexcept { return pthread_mutex_trylock(&mutex_) == 0; }
  void unlock() noexcept { pthread_mutex_unlock(&mutex_); }

 private:
  pthread_mutex_t mutex_;
};

}  // namespace forcefield::service
