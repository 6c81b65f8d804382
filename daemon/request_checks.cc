#include "daemon/request_checks.h"

#include <sys/statvfs.h>

#include <cmath>
#include <sstream>
#include <vector>

#include "storage/records.h"

namespace panoloc::daemon {

namespace {

std::string Num(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

std::string CheckCoordinate(double v, const std::string& field) {
  if (!std::isfinite(v)) return field + " is not finite (" + Num(v) + ")";
  if (std::abs(v) > storage::kMaxCoordinateM) {
    return field + " is " + Num(v) + " m; expected within +-" + Num(storage::kMaxCoordinateM) +
           " m of the origin";
  }
  return {};
}

std::string CheckHeadingDeg(double v, const std::string& field) {
  if (!std::isfinite(v)) return field + " is not finite (" + Num(v) + ")";
  if (std::abs(v) > 360.0) return field + " is " + Num(v) + " deg; expected within +-360 deg";
  return {};
}

bool EndsWith(const std::string& s, const char* suffix) {
  const std::string x(suffix);
  return s.size() >= x.size() && s.compare(s.size() - x.size(), x.size(), x) == 0;
}

std::string CheckValue(double v, const std::string& name, const std::string& field) {
  if (!std::isfinite(v)) return field + " is " + Num(v) + "; expected a finite value";
  if (EndsWith(name, "_s") && !(v >= 0.0 && v <= 86400.0)) {
    return field + " is " + Num(v) + "; expected 0..86400 (seconds, or a rate per second)";
  }
  if (EndsWith(name, "_m") && std::abs(v) > storage::kMaxCoordinateM) {
    return field + " is " + Num(v) + " m; expected within +-" + Num(storage::kMaxCoordinateM) +
           " m";
  }
  if (EndsWith(name, "_deg") && std::abs(v) > 3600.0) {
    return field + " is " + Num(v) + " deg; expected within +-3600 deg";
  }
  return {};
}

}  // namespace

std::string CheckValueRanges(const google::protobuf::Message& message, const std::string& prefix) {
  using google::protobuf::FieldDescriptor;
  const auto* reflection = message.GetReflection();
  std::vector<const FieldDescriptor*> fields;
  reflection->ListFields(message, &fields);
  for (const FieldDescriptor* f : fields) {
    const std::string path = prefix + f->name();
    const int n = f->is_repeated() ? reflection->FieldSize(message, f) : 1;
    for (int i = 0; i < n; ++i) {
      const std::string field = f->is_repeated() ? path + "[" + std::to_string(i) + "]" : path;
      std::string error;
      switch (f->cpp_type()) {
        case FieldDescriptor::CPPTYPE_DOUBLE:
          error = CheckValue(f->is_repeated() ? reflection->GetRepeatedDouble(message, f, i)
                                              : reflection->GetDouble(message, f),
                             f->name(), field);
          break;
        case FieldDescriptor::CPPTYPE_FLOAT:
          error = CheckValue(f->is_repeated() ? reflection->GetRepeatedFloat(message, f, i)
                                              : reflection->GetFloat(message, f),
                             f->name(), field);
          break;
        case FieldDescriptor::CPPTYPE_MESSAGE:
          error = CheckValueRanges(f->is_repeated() ? reflection->GetRepeatedMessage(message, f, i)
                                                    : reflection->GetMessage(message, f),
                                   field + ".");
          break;
        default:
          break;
      }
      if (!error.empty()) return error;
    }
  }
  return {};
}

std::string CheckRequest(const proto::Request& request) {
  switch (request.body_case()) {
    case proto::Request::kStartGoal: {
      const auto& goal = request.start_goal();
      if (goal.has_learn_spot() && goal.learn_spot().has_position()) {
        const auto& p = goal.learn_spot().position();
        if (auto e = CheckCoordinate(p.x_m(), "start_goal.learn_spot.position.x_m"); !e.empty()) {
          return e;
        }
        return CheckCoordinate(p.y_m(), "start_goal.learn_spot.position.y_m");
      }
      return {};
    }
    case proto::Request::kSimTeleport: {
      const auto& t = request.sim_teleport();
      if (auto e = CheckCoordinate(t.x_m(), "sim_teleport.x_m"); !e.empty()) return e;
      if (auto e = CheckCoordinate(t.y_m(), "sim_teleport.y_m"); !e.empty()) return e;
      return CheckHeadingDeg(t.heading_deg(), "sim_teleport.heading_deg");
    }
    case proto::Request::kSimAdvance: {
      const double s = request.sim_advance().seconds();
      if (!(s > 0 && s <= 3600)) {
        return "sim_advance.seconds must be in (0, 3600], got " + std::to_string(s);
      }
      return {};
    }
    default:
      return {};
  }
}

void CheckedService::Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) {
  if (std::string error = CheckRequest(request); !error.empty()) {
    reply(MakeReply(request.id(), proto::Status::INVALID_ARGUMENT, std::move(error)));
    return;
  }
  if (request.has_get_status() && !data_dir_.empty()) {
    inner_->Handle(session_id, request, [dir = data_dir_, reply](proto::Reply r) {
      struct statvfs fs {};
      if (r.has_get_status() && ::statvfs(dir.c_str(), &fs) == 0 && fs.f_blocks > 0) {
        auto* status = r.mutable_get_status();
        status->set_disk_free_bytes(static_cast<uint64_t>(fs.f_bavail) * fs.f_frsize);
        status->set_disk_used_fraction(1.0 - static_cast<double>(fs.f_bavail) /
                                                 static_cast<double>(fs.f_blocks));
      }
      reply(std::move(r));
    });
    return;
  }
  inner_->Handle(session_id, request, std::move(reply));
}

}  // namespace panoloc::daemon
