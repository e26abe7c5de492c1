#include "pceslam/daemon/logging.hpp"

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/dist_sink.h>
#include <spdlog/sinks/rotating_file_sink.h>
#include <spdlog/sinks/stdout_sinks.h>

#include <cstdlib>

namespace pceslam::daemon {

namespace {

/// "<N>": the syslog priority of the level, as journald reads it from a stream (sd-daemon(3)).
class PriorityFlag final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&, spdlog::memory_buf_t& dest) override {
    int prio = 6;
    switch (msg.level) {
      case spdlog::level::trace:
      case spdlog::level::debug: prio = 7; break;
      case spdlog::level::info: prio = 6; break;
      case spdlog::level::warn: prio = 4; break;
      case spdlog::level::err: prio = 3; break;
      case spdlog::level::critical: prio = 2; break;
      default: prio = 6; break;
    }
    const char text[4] = {'<', static_cast<char>('0' + prio), '>', '\0'};
    dest.append(text, text + 3);
  }
  [[nodiscard]] std::unique_ptr<custom_flag_formatter> clone() const override { return std::make_unique<PriorityFlag>(); }
};

}  // namespace

/// The file sink sits in a dist_sink, whose sink list is swapped under its own mutex: a reopen
/// never races a thread that is logging.
class FileSinkHolder {
 public:
  std::shared_ptr<spdlog::sinks::dist_sink_mt> dist = std::make_shared<spdlog::sinks::dist_sink_mt>();
};

Log::Log(const LoggingConfig& config) : config_(config), file_(std::make_shared<FileSinkHolder>()) {
  journal_ = std::getenv("JOURNAL_STREAM") != nullptr;
  auto err = std::make_shared<spdlog::sinks::stderr_sink_mt>();
  auto formatter = std::make_unique<spdlog::pattern_formatter>();
  if (journal_) {
    formatter->add_flag<PriorityFlag>('*').set_pattern("%*%v");
  } else {
    formatter->set_pattern("%Y-%m-%d %H:%M:%S.%e %^%-5l%$ %v");
  }
  err->set_formatter(std::move(formatter));
  logger_ = std::make_shared<spdlog::logger>("pceslamd", spdlog::sinks_init_list{err, file_->dist});
  logger_->set_level(spdlog::level::from_str(config.level));
  logger_->flush_on(spdlog::level::info);
  if (!config_.file.empty()) {
    auto f = std::make_shared<spdlog::sinks::rotating_file_sink_mt>(config_.file.string(), config_.file_max_bytes, config_.file_count);
    f->set_pattern("%Y-%m-%d %H:%M:%S.%e %-5l %v");
    file_->dist->set_sinks({f});
  }
}

void Log::reopen() {
  if (config_.file.empty()) return;
  try {
    auto f = std::make_shared<spdlog::sinks::rotating_file_sink_mt>(config_.file.string(), config_.file_max_bytes, config_.file_count);
    f->set_pattern("%Y-%m-%d %H:%M:%S.%e %-5l %v");
    file_->dist->set_sinks({f});
    logger_->info("log file {} reopened", config_.file.string());
  } catch (const spdlog::spdlog_ex& e) {
    logger_->error("cannot reopen the log file {}: {}", config_.file.string(), e.what());
  }
}

}  // namespace pceslam::daemon
