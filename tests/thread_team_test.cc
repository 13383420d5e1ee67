#include "imbue/core/thread_team.h"

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace imbue {
namespace {

TEST(ThreadTeam, RunsEveryItemOnceOnItsFixedThread) {
  for (int size : {1, 2, 3}) {
    ThreadTeam team(size);
    for (int n : {0, 1, 2, 5, 7}) {
      std::vector<int> runs(n, 0);
      std::vector<std::thread::id> where(n);
      team.ForEach(n, [&](int i) {
        ++runs[i];
        where[i] = std::this_thread::get_id();
      });
      for (int i = 0; i < n; ++i) {
        EXPECT_EQ(runs[i], 1) << "size " << size << ", n " << n << ", item " << i;
        // Item i runs on member i % size; member 0 is the caller.
        if (i % size == 0) {
          EXPECT_EQ(where[i], std::this_thread::get_id()) << "item " << i;
        } else {
          EXPECT_NE(where[i], std::this_thread::get_id()) << "item " << i;
        }
        if (i >= size) EXPECT_EQ(where[i], where[i - size]) << "item " << i;
      }
    }
  }
}

TEST(ThreadTeam, ManyTasksInARowLoseNoWork) {
  // Back-to-back tasks keep the workers spinning; a lost hand-over would hang
  // (the test's timeout) or drop items (the sum).
  ThreadTeam team(2);
  std::vector<long> per_item(2, 0);
  for (int task = 0; task < 200000; ++task) team.ForEach(2, [&](int i) { per_item[i] += task; });
  const long expected = 200000L * 199999L / 2;
  EXPECT_EQ(per_item[0], expected);
  EXPECT_EQ(per_item[1], expected);
}

TEST(ThreadTeam, WorkersThatFellAsleepWakeForTheNextTask) {
  // Gaps longer than the spin make every worker sleep on the condition
  // variable, and the caller too when the worker's item is the slow one.
  ThreadTeam team(3);
  std::vector<int> runs(3, 0);
  for (int task = 0; task < 30; ++task) {
    std::this_thread::sleep_for(std::chrono::microseconds(ThreadTeam::kSpinMicros * 4));
    team.ForEach(3, [&](int i) {
      if (i == 2) std::this_thread::sleep_for(std::chrono::microseconds(ThreadTeam::kSpinMicros * 4));
      ++runs[i];
    });
  }
  EXPECT_EQ(runs, (std::vector<int>{30, 30, 30}));
}

TEST(ThreadTeam, AnExceptionOnAWorkerReachesTheCallerAndTheTeamGoesOn) {
  ThreadTeam team(2);
  std::atomic<int> finished{0};
  EXPECT_THROW(team.ForEach(4,
                            [&](int i) {
                              if (i == 3) throw std::runtime_error("item 3");
                              ++finished;
                            }),
               std::runtime_error);
  // Every other item still ran: the worker's item 1 before its item 3 threw.
  EXPECT_EQ(finished.load(), 3);
  std::vector<int> runs(2, 0);
  team.ForEach(2, [&](int i) { ++runs[i]; });
  EXPECT_EQ(runs, (std::vector<int>{1, 1}));
}

TEST(ThreadTeam, ACopyHasItsOwnThreads) {
  ThreadTeam original(2);
  std::thread::id original_worker, copy_worker;
  original.ForEach(2, [&](int i) {
    if (i == 1) original_worker = std::this_thread::get_id();
  });
  ThreadTeam copy = original;
  EXPECT_EQ(copy.size(), 2);
  copy.ForEach(2, [&](int i) {
    if (i == 1) copy_worker = std::this_thread::get_id();
  });
  EXPECT_NE(original_worker, copy_worker);
  ThreadTeam single(1);
  single = original;
  EXPECT_EQ(single.size(), 2);
  std::thread::id assigned_worker;
  single.ForEach(2, [&](int i) {
    if (i == 1) assigned_worker = std::this_thread::get_id();
  });
  EXPECT_NE(assigned_worker, std::this_thread::get_id());
}

TEST(ThreadTeam, RefusesAnEmptyTeam) { EXPECT_THROW(ThreadTeam(0), std::invalid_argument); }

}  // namespace
}  // namespace imbue
