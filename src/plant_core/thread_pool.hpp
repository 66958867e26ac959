// A small pool of worker threads for atrias_pin.sim.step_plants (bindings.cpp): run(k, jobs, f)
// calls f(0) ... f(jobs - 1) on the calling thread and k - 1 workers, and returns when all are
// done. The workers are started on first use and then wait on a condition variable between runs
// (no thread is created per call, and none spins). One run at a time: concurrent callers queue.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include <unistd.h>

namespace atrias_core
{

  class WorkerPool
  {
  public:
    // The process's pool. Never destroyed (its threads end with the process: no join at exit,
    // when the interpreter may already be gone); a forked child gets a new one.
    static WorkerPool & get()
    {
      static std::mutex guard;
      static WorkerPool * pool = nullptr;
      std::lock_guard<std::mutex> lock(guard);
      if (pool == nullptr || pool->pid_ != getpid())
        pool = new WorkerPool(); // the parent's threads do not exist in a forked child
      return *pool;
    }

    // f(i) for i < jobs on min(threads, jobs) threads (this one included). An exception thrown by
    // f is rethrown here after all jobs are done (the first one thrown).
    void run(int threads, std::size_t jobs, const std::function<void(std::size_t)> & f)
    {
      if (jobs == 0)
        return;
      std::lock_guard<std::mutex> one_run(run_mutex_);
      int helpers = threads - 1;
      if (static_cast<std::size_t>(helpers) > jobs - 1)
        helpers = static_cast<int>(jobs - 1);
      if (helpers < 0)
        helpers = 0;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        while (static_cast<int>(workers_.size()) < helpers)
        {
          const int index = static_cast<int>(workers_.size());
          workers_.emplace_back([this, index] { work(index); });
        }
        job_ = &f;
        jobs_ = jobs;
        next_ = 0;
        helpers_ = helpers;
        finished_ = 0;
        error_ = nullptr;
        ++generation_;
      }
      cv_.notify_all();
      drain();
      std::unique_lock<std::mutex> lock(mutex_);
      done_.wait(lock, [this] { return finished_ == helpers_; });
      job_ = nullptr;
      if (error_)
        std::rethrow_exception(error_);
    }

  private:
    WorkerPool()
    : pid_(getpid())
    {
    }

    void drain()
    {
      for (;;)
      {
        const std::size_t i = next_.fetch_add(1);
        if (i >= jobs_)
          return;
        try
        {
          (*job_)(i);
        }
        catch (...)
        {
          std::lock_guard<std::mutex> lock(mutex_);
          if (!error_)
            error_ = std::current_exception();
        }
      }
    }

    void work(int index)
    {
      long seen = 0;
      std::unique_lock<std::mutex> lock(mutex_);
      for (;;)
      {
        cv_.wait(lock, [&] { return generation_ != seen; });
        seen = generation_;
        if (index >= helpers_)
          continue; // not needed in this run
        lock.unlock();
        drain();
        lock.lock();
        ++finished_;
        if (finished_ == helpers_)
          done_.notify_one();
      }
    }

    const pid_t pid_;
    std::mutex run_mutex_; // one run at a time
    std::mutex mutex_;     // the fields below
    std::condition_variable cv_, done_;
    std::vector<std::thread> workers_;
    const std::function<void(std::size_t)> * job_ = nullptr;
    std::size_t jobs_ = 0;
    std::atomic<std::size_t> next_{0};
    int helpers_ = 0, finished_ = 0;
    long generation_ = 0;
    std::exception_ptr error_;
  };

} // namespace atrias_core
