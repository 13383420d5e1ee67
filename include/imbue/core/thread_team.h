#pragma once

// A fixed team of threads that runs f(0..n-1) side by side, for the agents'
// independent steps.
//
// Why not an OpenMP parallel for: libgomp's idle threads spin for
// milliseconds before they sleep, and a rollout enters a parallel region on
// every environment step. With more runnable threads than cores (two runs on
// two cores, a test suite run with -j) the spinners took the cores from the
// threads with work and an iteration became hundreds of times slower. Here an
// idle thread spins for at most kSpinMicros and then sleeps on a condition
// variable, so being descheduled costs a bounded amount.
//
// Work item i always runs on thread i % size(), and each item must touch only
// its own data: the results are then the same for every team size.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <thread>
#include <type_traits>
#include <vector>

namespace imbue {

class ThreadTeam {
 public:
  // How long an idle thread (or the caller waiting for the others) polls
  // before it sleeps: longer than the gap between two rollout steps, far
  // shorter than a scheduler time slice.
  static constexpr int kSpinMicros = 50;

  // size 1 runs everything on the calling thread and starts no thread.
  explicit ThreadTeam(int size = 1);
  ~ThreadTeam();
  // A copy is a new team of the same size; a team's threads are its own.
  ThreadTeam(const ThreadTeam& other) : ThreadTeam(other.size()) {}
  ThreadTeam& operator=(const ThreadTeam& other);

  int size() const { return size_; }

  // Runs f(i) for every i in [0, n) and returns when all have finished. The
  // calling thread takes its share. An exception thrown by f is rethrown here
  // (the first, if several threw). Allocates nothing.
  template <class F>
  void ForEach(int n, F&& f) {
    if (size_ == 1 || n <= 1) {
      for (int i = 0; i < n; ++i) f(i);
      return;
    }
    using Fn = std::remove_reference_t<F>;
    Run(n, &f, [](void* context, int i) { (*static_cast<Fn*>(context))(i); });
  }

 private:
  using Call = void (*)(void* context, int item);

  void Run(int n, void* context, Call call);
  void WorkerLoop(int member);
  void RunShare(int member);
  void Stop();

  int size_ = 1;
  std::vector<std::thread> workers_;

  // The task being run: written by the caller before generation_ moves on.
  void* context_ = nullptr;
  Call call_ = nullptr;
  int items_ = 0;

  std::mutex mutex_;
  std::condition_variable work_ready_;
  std::condition_variable work_done_;
  // Bumped once per task (and once to stop); workers wait for it to change.
  std::atomic<uint64_t> generation_{0};
  // Workers still running the current task.
  std::atomic<int> pending_{0};
  std::atomic<bool> stopping_{false};
  std::exception_ptr error_;
};

}  // namespace imbue
