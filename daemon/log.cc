#include "daemon/log.h"

#include <google/protobuf/descriptor.h>

#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace panoloc::daemon {

namespace {

std::atomic<int> g_level{static_cast<int>(LogLevel::kInfo)};
std::mutex g_output_mutex;
std::function<void(const std::string&)> g_output;

const char* LevelName(LogLevel level) {
  switch (level) {
    case LogLevel::kError:
      return "error";
    case LogLevel::kWarning:
      return "warning";
    case LogLevel::kInfo:
      return "info";
    case LogLevel::kDebug:
      return "debug";
  }
  return "?";
}

// "get_status", "start_goal", ...: the name of the request's body field.
std::string RequestName(const proto::Request& request) {
  const auto* field = request.GetDescriptor()->FindFieldByNumber(request.body_case());
  return field ? field->name() : "unknown request";
}

std::string GoalDescription(const proto::StartGoalRequest& g) {
  switch (g.goal_case()) {
    case proto::StartGoalRequest::kCalibrate:
      return "calibrate";
    case proto::StartGoalRequest::kLearnSpot:
      return "learn spot '" + g.learn_spot().name() + "'";
    case proto::StartGoalRequest::kGoTo:
      return "go to '" + g.go_to().name() + "'";
    default:
      return "unknown goal";
  }
}

std::string StateName(proto::EngineState s) {
  std::string name = proto::EngineState_Name(s);
  const std::string prefix = "ENGINE_STATE_";
  if (name.rfind(prefix, 0) == 0) name = name.substr(prefix.size());
  for (auto& c : name) c = static_cast<char>(std::tolower(c));
  return name;
}

}  // namespace

bool ParseLogLevel(const std::string& text, LogLevel* level) {
  for (LogLevel l : {LogLevel::kError, LogLevel::kWarning, LogLevel::kInfo, LogLevel::kDebug}) {
    if (text == LevelName(l)) {
      *level = l;
      return true;
    }
  }
  return false;
}

void SetLogLevel(LogLevel level) { g_level = static_cast<int>(level); }

bool LogEnabled(LogLevel level) { return static_cast<int>(level) <= g_level.load(); }

void Log(LogLevel level, const std::string& message) {
  if (!LogEnabled(level)) return;
  std::string line;
  line.reserve(message.size() + 32);
  line.append("<").append(std::to_string(static_cast<int>(level))).append(">panolocd: ");
  line.append(LevelName(level)).append(": ").append(message).append("\n");
  std::lock_guard<std::mutex> lock(g_output_mutex);
  if (g_output) {
    g_output(line);
  } else {
    std::fwrite(line.data(), 1, line.size(), stderr);
  }
}

void SetLogOutput(std::function<void(const std::string& line)> output) {
  std::lock_guard<std::mutex> lock(g_output_mutex);
  g_output = std::move(output);
}

void LoggingService::Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) {
  const bool quiet = request.body_case() == proto::Request::kGetStatus ||
                     request.body_case() == proto::Request::kGetGoalResult;
  std::string what = RequestName(request);
  if (request.has_start_goal()) what += " (" + GoalDescription(request.start_goal()) + ")";
  inner_->Handle(
      session_id, request,
      [session_id, quiet, what = std::move(what), reply = std::move(reply)](proto::Reply r) {
        const auto code = r.status().code();
        const LogLevel level = code != proto::Status::OK ? LogLevel::kWarning
                               : quiet                   ? LogLevel::kDebug
                                                         : LogLevel::kInfo;
        if (LogEnabled(level)) {
          std::ostringstream s;
          s << "session " << session_id << ": " << what << ": " << StatusCodeName(code);
          if (!r.status().message().empty()) s << ": " << r.status().message();
          if (code == proto::Status::OK && r.has_start_goal()) {
            s << " (goal " << r.start_goal().goal_id() << " accepted)";
          }
          Log(level, s.str());
        }
        reply(std::move(r));
      });
}

void LoggingSink::Publish(proto::Event event, uint64_t owner_session) {
  switch (event.body_case()) {
    case proto::Event::kState: {
      const auto& st = event.state();
      const bool fault = st.state() == proto::ENGINE_STATE_FAULT;
      Log(fault ? LogLevel::kError : LogLevel::kInfo,
          "state " + StateName(st.previous()) + " -> " + StateName(st.state()) +
              (st.reason().empty() ? "" : ": " + st.reason()));
      break;
    }
    case proto::Event::kGoalProgress: {
      const auto& p = event.goal_progress();
      std::lock_guard<std::mutex> lock(mutex_);
      auto& last = phases_[p.goal_id()];
      if (last != p.phase()) {
        last = p.phase();
        Log(LogLevel::kInfo, "goal " + std::to_string(p.goal_id()) + ": " + p.phase() + " (" +
                                 std::to_string(static_cast<int>(std::lround(100 * p.fraction()))) +
                                 "%)");
      }
      break;
    }
    case proto::Event::kGoalResult: {
      const auto& g = event.goal_result();
      {
        std::lock_guard<std::mutex> lock(mutex_);
        phases_.erase(g.goal_id());
      }
      Log(g.state() == proto::GoalInfo::SUCCEEDED ? LogLevel::kInfo : LogLevel::kWarning,
          "goal " + std::to_string(g.goal_id()) + " " + proto::GoalInfo::State_Name(g.state()) +
              (g.reason().empty() ? "" : ": " + g.reason()));
      break;
    }
    default:
      break;
  }
  inner_->Publish(std::move(event), owner_session);
}

}  // namespace panoloc::daemon
