#include "impactsim/schema/document.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <sstream>

#include <google/protobuf/descriptor.h>

#include "impactsim/schema/numbers.hpp"

namespace impactsim::schema {

namespace pb = google::protobuf;

namespace {

std::string upper_snake(const std::string& camel) {
  std::string out;
  for (std::size_t i = 0; i < camel.size(); ++i) {
    const char c = camel[i];
    if (std::isupper(static_cast<unsigned char>(c)) && i > 0) out += '_';
    out += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  }
  return out;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string join_path(const std::string& parent, const std::string& field) {
  return parent.empty() ? field : parent + "." + field;
}

std::string describe(const YAML::Node& node) {
  switch (node.Type()) {
    case YAML::NodeType::Map: return "a mapping";
    case YAML::NodeType::Sequence: return "a list";
    case YAML::NodeType::Scalar: return "'" + node.Scalar() + "'";
    case YAML::NodeType::Null: return "null";
    default: return "nothing";
  }
}

bool parse_double(const std::string& text, double& out) {
  const std::string t = lower(text);
  if (t == ".nan" || t == "nan") {
    out = std::numeric_limits<double>::quiet_NaN();
    return true;
  }
  if (t == ".inf" || t == "+.inf" || t == "inf" || t == "infinity") {
    out = std::numeric_limits<double>::infinity();
    return true;
  }
  if (t == "-.inf" || t == "-inf" || t == "-infinity") {
    out = -std::numeric_limits<double>::infinity();
    return true;
  }
  // Locale-independent (std::from_chars): '.' whatever the process locale.
  return schema::parse_number(text, out);
}

bool parse_integer(const std::string& text, long long lo, long long hi, long long& out) {
  std::string_view digits = text;
  if (!digits.empty() && digits.front() == '+') digits.remove_prefix(1);
  if (digits.empty() || (text.front() == '+' && digits.front() == '-')) return false;
  const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), out);
  return r.ec == std::errc() && r.ptr == digits.data() + digits.size() && out >= lo && out <= hi;
}

// The offset of the first byte that does not start a well-formed UTF-8
// sequence (no overlong forms, surrogates or code points past U+10FFFF), or
// npos. Protobuf string fields must hold UTF-8: the server cannot parse a
// message that carries anything else.
std::size_t invalid_utf8(const std::string& s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      ++i;
      continue;
    }
    std::size_t len = 0;
    std::uint32_t cp = 0, min = 0;
    if ((c & 0xE0) == 0xC0) {
      len = 2, cp = c & 0x1Fu, min = 0x80;
    } else if ((c & 0xF0) == 0xE0) {
      len = 3, cp = c & 0x0Fu, min = 0x800;
    } else if ((c & 0xF8) == 0xF0) {
      len = 4, cp = c & 0x07u, min = 0x10000;
    } else {
      return i;
    }
    if (len > s.size() - i) return i;
    for (std::size_t k = 1; k < len; ++k) {
      const unsigned char cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xC0) != 0x80) return i;
      cp = (cp << 6) | (cc & 0x3Fu);
    }
    if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return i;
    i += len;
  }
  return std::string::npos;
}

// Walks a YAML tree into a message. Its pieces are also used by set_path.
// `budget` bounds the mapping entries and list items read: text without YAML
// aliases has fewer of them than it has bytes, while aliases may repeat an
// anchor's content without bound (a 35 kB file that expands to 25 million
// numbers, say).
class Parser {
 public:
  Parser(std::vector<Issue>& issues, std::size_t budget) : issues_(issues), budget_(budget) {}

  bool spend(const std::string& path) {
    if (budget_ > 0) {
      --budget_;
      return true;
    }
    if (!exhausted_)
      fail(path, "the document expands to more values than it has bytes (YAML aliases repeat "
                 "their anchor's content): not read further");
    exhausted_ = true;
    return false;
  }

  void message(const YAML::Node& node, pb::Message& msg, const std::string& path) {
    if (node.IsNull()) return;
    if (!node.IsMap()) {
      fail(path, "must be a mapping of fields, got " + describe(node));
      return;
    }
    const pb::Descriptor* d = msg.GetDescriptor();
    std::vector<std::string> seen;  // a mapping's keys: a field once (review: a second
                                    // `simulation:` replaced the first without a word)
    for (const auto& kv : node) {
      if (!spend(path)) return;
      const std::string key = kv.first.IsScalar() ? kv.first.Scalar() : "?";
      const pb::FieldDescriptor* f = d->FindFieldByName(key);
      const std::string field_path = join_path(path, key);
      if (std::find(seen.begin(), seen.end(), key) != seen.end()) {
        fail(field_path, "is given twice (a field once per mapping)");
        continue;
      }
      seen.push_back(key);
      if (f == nullptr) {
        std::string known;
        for (int i = 0; i < d->field_count(); ++i)
          known += (i ? ", " : "") + d->field(i)->name();
        fail(field_path, "unknown field (known fields: " + known + ")");
        continue;
      }
      if (kv.second.IsNull()) continue;  // "key: ~" leaves the default
      if (const pb::OneofDescriptor* o = f->real_containing_oneof()) {
        const pb::FieldDescriptor* set = msg.GetReflection()->GetOneofFieldDescriptor(msg, o);
        if (set != nullptr && set != f) {
          fail(field_path, "only one of " + oneof_names(o) + " may be set, and " + set->name() +
                               " already is");
          continue;
        }
      }
      if (f->is_repeated()) {
        repeated(kv.second, msg, f, field_path);
      } else {
        single(kv.second, msg, f, field_path);
      }
    }
  }

  static std::string oneof_names(const pb::OneofDescriptor* o) {
    std::string s;
    for (int i = 0; i < o->field_count(); ++i) s += (i ? ", " : "") + o->field(i)->name();
    return s;
  }

  void fail(const std::string& path, std::string msg) { issues_.push_back({path, std::move(msg)}); }

  void repeated(const YAML::Node& node, pb::Message& msg, const pb::FieldDescriptor* f,
                const std::string& path) {
    if (!node.IsSequence()) {
      fail(path, "must be a list, got " + describe(node));
      return;
    }
    const pb::Reflection* r = msg.GetReflection();
    std::size_t i = 0;
    for (const auto& item : node) {
      if (!spend(path)) return;
      const std::string item_path = path + "[" + std::to_string(i++) + "]";
      if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
        message(item, *r->AddMessage(&msg, f), item_path);
        continue;
      }
      if (!item.IsScalar()) {
        fail(item_path, "must be a " + type_name(f) + ", got " + describe(item));
        continue;
      }
      scalar(item.Scalar(), msg, f, item_path, /*add=*/true);
    }
  }

  void single(const YAML::Node& node, pb::Message& msg, const pb::FieldDescriptor* f,
              const std::string& path) {
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
      message(node, *msg.GetReflection()->MutableMessage(&msg, f), path);
      return;
    }
    if (!node.IsScalar()) {
      fail(path, "must be a " + type_name(f) + ", got " + describe(node));
      return;
    }
    scalar(node.Scalar(), msg, f, path, /*add=*/false);
  }

  static std::string type_name(const pb::FieldDescriptor* f) {
    switch (f->cpp_type()) {
      case pb::FieldDescriptor::CPPTYPE_DOUBLE:
      case pb::FieldDescriptor::CPPTYPE_FLOAT: return "number";
      case pb::FieldDescriptor::CPPTYPE_INT32:
      case pb::FieldDescriptor::CPPTYPE_INT64:
      case pb::FieldDescriptor::CPPTYPE_UINT32:
      case pb::FieldDescriptor::CPPTYPE_UINT64: return "whole number";
      case pb::FieldDescriptor::CPPTYPE_BOOL: return "boolean (true or false)";
      case pb::FieldDescriptor::CPPTYPE_ENUM: return "name";
      case pb::FieldDescriptor::CPPTYPE_STRING: return "string";
      case pb::FieldDescriptor::CPPTYPE_MESSAGE: return "mapping";
    }
    return "value";
  }

  void scalar(const std::string& text, pb::Message& msg, const pb::FieldDescriptor* f,
              const std::string& path, bool add) {
    const pb::Reflection* r = msg.GetReflection();
    switch (f->cpp_type()) {
      case pb::FieldDescriptor::CPPTYPE_DOUBLE:
      case pb::FieldDescriptor::CPPTYPE_FLOAT: {
        double v = 0;
        if (!parse_double(text, v)) return fail(path, "must be a number, got '" + text + "'");
        if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_FLOAT) {
          add ? r->AddFloat(&msg, f, static_cast<float>(v)) : r->SetFloat(&msg, f, static_cast<float>(v));
        } else {
          add ? r->AddDouble(&msg, f, v) : r->SetDouble(&msg, f, v);
        }
        return;
      }
      case pb::FieldDescriptor::CPPTYPE_INT32:
      case pb::FieldDescriptor::CPPTYPE_INT64: {
        const bool is32 = f->cpp_type() == pb::FieldDescriptor::CPPTYPE_INT32;
        const long long lo = is32 ? std::numeric_limits<std::int32_t>::min()
                                  : std::numeric_limits<std::int64_t>::min();
        const long long hi = is32 ? std::numeric_limits<std::int32_t>::max()
                                  : std::numeric_limits<std::int64_t>::max();
        long long v = 0;
        if (!parse_integer(text, lo, hi, v))
          return fail(path, "must be a whole number" + std::string(is32 ? " (32-bit)" : "") +
                                ", got '" + text + "'");
        if (is32) {
          add ? r->AddInt32(&msg, f, static_cast<std::int32_t>(v))
              : r->SetInt32(&msg, f, static_cast<std::int32_t>(v));
        } else {
          add ? r->AddInt64(&msg, f, v) : r->SetInt64(&msg, f, v);
        }
        return;
      }
      case pb::FieldDescriptor::CPPTYPE_UINT32:
      case pb::FieldDescriptor::CPPTYPE_UINT64: {
        long long v = 0;
        if (!parse_integer(text, 0, std::numeric_limits<std::int64_t>::max(), v))
          return fail(path, "must be a non-negative whole number, got '" + text + "'");
        if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_UINT32) {
          if (v > std::numeric_limits<std::uint32_t>::max())
            return fail(path, "must fit in 32 bits, got '" + text + "'");
          add ? r->AddUInt32(&msg, f, static_cast<std::uint32_t>(v))
              : r->SetUInt32(&msg, f, static_cast<std::uint32_t>(v));
        } else {
          add ? r->AddUInt64(&msg, f, static_cast<std::uint64_t>(v))
              : r->SetUInt64(&msg, f, static_cast<std::uint64_t>(v));
        }
        return;
      }
      case pb::FieldDescriptor::CPPTYPE_BOOL: {
        const std::string t = lower(text);
        if (t != "true" && t != "false")
          return fail(path, "must be true or false, got '" + text + "'");
        add ? r->AddBool(&msg, f, t == "true") : r->SetBool(&msg, f, t == "true");
        return;
      }
      case pb::FieldDescriptor::CPPTYPE_STRING: {
        if (const std::size_t bad = invalid_utf8(text); bad != std::string::npos) {
          char byte[8];
          std::snprintf(byte, sizeof byte, "0x%02x", static_cast<unsigned char>(text[bad]));
          return fail(path, "must be UTF-8 text, but byte " + std::to_string(bad) + " (" + byte +
                                ") does not start a valid UTF-8 character");
        }
        add ? r->AddString(&msg, f, text) : r->SetString(&msg, f, text);
        return;
      }
      case pb::FieldDescriptor::CPPTYPE_ENUM: {
        const pb::EnumDescriptor* e = f->enum_type();
        const std::string wanted = lower(text);
        std::string choices;
        for (int i = 0; i < e->value_count(); ++i) {
          const pb::EnumValueDescriptor* v = e->value(i);
          const std::string name = enum_short_name(*v);
          if (v->number() == 0) {
            // "unspecified" (as to_json writes it) means: the default.
            if (wanted == "unspecified" || text == v->name()) {
              add ? r->AddEnumValue(&msg, f, 0) : r->SetEnumValue(&msg, f, 0);
              return;
            }
            continue;
          }
          if (wanted == name || text == v->name()) {
            add ? r->AddEnumValue(&msg, f, v->number()) : r->SetEnumValue(&msg, f, v->number());
            return;
          }
          choices += (choices.empty() ? "" : ", ") + name;
        }
        return fail(path, "must be one of " + choices + ", got '" + text + "'");
      }
      case pb::FieldDescriptor::CPPTYPE_MESSAGE: break;
    }
  }

  std::vector<Issue>& issues_;
  std::size_t budget_;
  bool exhausted_ = false;
};

// Slack over the text's length in bytes, for the budget above.
constexpr std::size_t kBudgetSlack = 16;

// ---------------------------------------------------------------- writer

class Writer {
 public:
  explicit Writer(const JsonOptions& o) : o_(o) {}

  void message(const pb::Message& msg, int depth) {
    const pb::Descriptor* d = msg.GetDescriptor();
    const pb::Reflection* r = msg.GetReflection();
    out_ += '{';
    bool first = true;
    for (int i = 0; i < d->field_count(); ++i) {
      const pb::FieldDescriptor* f = d->field(i);
      const bool is_message = f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE;
      bool present = f->is_repeated() || r->HasField(msg, f);
      bool null_value = false;
      if (!present && !is_message && !f->real_containing_oneof()) {
        if (f->has_presence()) {
          if (!o_.null_for_unset_optional) continue;
          null_value = true;
        }
        present = true;  // proto3 scalars: always written, defaults included
      }
      if (!present) continue;
      out_ += first ? "" : ",";
      first = false;
      newline(depth + 1);
      out_ += '"' + f->name() + "\":";
      if (o_.indent > 0) out_ += ' ';
      if (null_value) {
        out_ += "null";
      } else if (f->is_repeated()) {
        repeated(msg, f, depth + 1);
      } else {
        value(msg, f, -1, depth + 1);
      }
    }
    if (!first) newline(depth);
    out_ += '}';
  }

  std::string take() { return std::move(out_); }

 private:
  void newline(int depth) {
    if (o_.indent <= 0) return;
    out_ += '\n';
    out_.append(static_cast<std::size_t>(depth * o_.indent), ' ');
  }

  void repeated(const pb::Message& msg, const pb::FieldDescriptor* f, int depth) {
    const int n = msg.GetReflection()->FieldSize(msg, f);
    const bool is_message = f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE;
    out_ += '[';
    for (int i = 0; i < n; ++i) {
      if (i) out_ += o_.indent > 0 && !is_message ? ", " : ",";
      if (is_message) newline(depth + 1);
      value(msg, f, i, depth + 1);
    }
    if (is_message && n > 0) newline(depth);
    out_ += ']';
  }

  void number(double v) { out_ += json_number(v); }
  void string(const std::string& s) { out_ += json_string(s); }

  // index < 0: singular field.
  void value(const pb::Message& msg, const pb::FieldDescriptor* f, int index, int depth) {
    const pb::Reflection* r = msg.GetReflection();
    const bool rep = index >= 0;
    switch (f->cpp_type()) {
      case pb::FieldDescriptor::CPPTYPE_DOUBLE:
        number(rep ? r->GetRepeatedDouble(msg, f, index) : r->GetDouble(msg, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_FLOAT:
        number(rep ? r->GetRepeatedFloat(msg, f, index) : r->GetFloat(msg, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_INT32:
        out_ += std::to_string(rep ? r->GetRepeatedInt32(msg, f, index) : r->GetInt32(msg, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_INT64:
        out_ += std::to_string(rep ? r->GetRepeatedInt64(msg, f, index) : r->GetInt64(msg, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_UINT32:
        out_ += std::to_string(rep ? r->GetRepeatedUInt32(msg, f, index) : r->GetUInt32(msg, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_UINT64:
        out_ += std::to_string(rep ? r->GetRepeatedUInt64(msg, f, index) : r->GetUInt64(msg, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_BOOL:
        out_ += (rep ? r->GetRepeatedBool(msg, f, index) : r->GetBool(msg, f)) ? "true" : "false";
        break;
      case pb::FieldDescriptor::CPPTYPE_STRING:
        string(rep ? r->GetRepeatedString(msg, f, index) : r->GetString(msg, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_ENUM: {
        const pb::EnumValueDescriptor* v =
            rep ? r->GetRepeatedEnum(msg, f, index) : r->GetEnum(msg, f);
        string(v->number() == 0 ? std::string("unspecified") : enum_short_name(*v));
        break;
      }
      case pb::FieldDescriptor::CPPTYPE_MESSAGE:
        message(rep ? r->GetRepeatedMessage(msg, f, index) : r->GetMessage(msg, f), depth);
        break;
    }
  }

  const JsonOptions& o_;
  std::string out_;
};

}  // namespace

std::string enum_short_name(const pb::EnumValueDescriptor& value) {
  const std::string prefix = upper_snake(value.type()->name()) + "_";
  const std::string& name = value.name();
  return lower(name.compare(0, prefix.size(), prefix) == 0 ? name.substr(prefix.size()) : name);
}

std::vector<Issue> set_path(pb::Message& root, std::string_view path_text,
                            std::string_view value_text) {
  const std::string path(path_text);
  std::vector<Issue> issues;
  YAML::Node value;
  // A number (parse_number's: "-1.5e3", "+2", "inf", "nan") is a plain
  // scalar of the same text to YAML: no parser for it (a sweep's axis
  // values, one per point: YAML::Load took ~3 µs of set_path's ~3.7).
  double number = 0;
  if (schema::parse_number(value_text, number)) {
    value = YAML::Node(std::string(value_text));
  } else {
    try {
      value = YAML::Load(std::string(value_text));
    } catch (const YAML::Exception& e) {
      return {{path, "value '" + std::string(value_text) + "' is not valid YAML: " + e.what()}};
    }
  }
  Parser parser(issues, value_text.size() + kBudgetSlack);
  pb::Message* msg = &root;
  std::size_t pos = 0;
  std::string walked;
  while (pos <= path.size()) {
    const std::size_t dot = path.find('.', pos);
    std::string segment = path.substr(pos, dot == std::string::npos ? std::string::npos : dot - pos);
    const bool last = dot == std::string::npos;
    pos = last ? path.size() + 1 : dot + 1;
    long long index = -1;
    const std::size_t bracket = segment.find('[');
    if (bracket != std::string::npos) {
      if (segment.back() != ']' ||
          !parse_integer(segment.substr(bracket + 1, segment.size() - bracket - 2), 0,
                         std::numeric_limits<int>::max(), index))
        return {{path, "malformed index in '" + segment + "' (expected name[N])"}};
      segment = segment.substr(0, bracket);
    }
    const pb::Descriptor* d = msg->GetDescriptor();
    const pb::FieldDescriptor* f = d->FindFieldByName(segment);
    walked = join_path(walked, segment);
    if (f == nullptr) {
      std::string known;
      for (int i = 0; i < d->field_count(); ++i) known += (i ? ", " : "") + d->field(i)->name();
      return {{walked, "unknown field (known fields: " + known + ")"}};
    }
    const pb::Reflection* r = msg->GetReflection();
    if (index >= 0 && !f->is_repeated()) return {{walked, "is not a list, it takes no index"}};
    const int size = f->is_repeated() ? r->FieldSize(*msg, f) : 0;
    if (index > size)
      return {{walked, "index " + std::to_string(index) + " is out of range (" +
                           std::to_string(size) + " entries; " + std::to_string(size) +
                           " appends)"}};
    const std::string here = index >= 0 ? walked + "[" + std::to_string(index) + "]" : walked;
    const bool is_message = f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE;
    if (!last) {
      if (!is_message) return {{here, "is a " + Parser::type_name(f) + ", it has no fields"}};
      if (f->is_repeated() && index < 0) return {{walked, "is a list: give an index, " + walked + "[N]"}};
      msg = f->is_repeated() ? (index == size ? r->AddMessage(msg, f)
                                              : r->MutableRepeatedMessage(msg, f, static_cast<int>(index)))
                             : r->MutableMessage(msg, f);
      walked = here;
      continue;
    }
    // The last segment: replace its value.
    if (f->is_repeated() && index < 0) {
      r->ClearField(msg, f);
      parser.repeated(value, *msg, f, walked);
    } else if (f->is_repeated()) {
      pb::Message* target = nullptr;
      if (is_message) {
        target = index == size ? r->AddMessage(msg, f)
                               : r->MutableRepeatedMessage(msg, f, static_cast<int>(index));
        target->Clear();
        parser.message(value, *target, here);
      } else if (!value.IsScalar()) {
        issues.push_back({here, "must be a " + Parser::type_name(f) + ", got " + describe(value)});
      } else {
        parser.scalar(value.Scalar(), *msg, f, here, /*add=*/true);
        const int now = r->FieldSize(*msg, f);
        if (issues.empty() && index < size) {
          r->SwapElements(msg, f, static_cast<int>(index), now - 1);
          r->RemoveLast(msg, f);
        }
      }
    } else if (value.IsNull()) {
      r->ClearField(msg, f);
    } else if (is_message) {
      pb::Message* target = r->MutableMessage(msg, f);
      target->Clear();
      parser.message(value, *target, here);
    } else {
      parser.single(value, *msg, f, here);
    }
    break;
  }
  return issues;
}

std::vector<Issue> apply_assignment(pb::Message& root, std::string_view assignment) {
  const std::size_t eq = assignment.find('=');
  if (eq == std::string_view::npos || eq == 0)
    return {{"", "'" + std::string(assignment) + "' is not PATH=VALUE (e.g. simulation.dt=0.0005)"}};
  return set_path(root, assignment.substr(0, eq), assignment.substr(eq + 1));
}

std::vector<Issue> parse_node(const YAML::Node& node, pb::Message& message) {
  std::vector<Issue> issues;
  Parser(issues, kMaxDocumentBytes).message(node, message, "");
  return issues;
}

std::vector<Issue> parse_document(std::string_view text, pb::Message& message) {
  if (text.size() > kMaxDocumentBytes)
    return {{"", "document is " + std::to_string(text.size()) + " bytes, more than the limit of " +
                     std::to_string(kMaxDocumentBytes)}};
  YAML::Node root;
  try {
    root = YAML::Load(std::string(text));
  } catch (const YAML::Exception& e) {
    return {{"", "not valid YAML/JSON: " + std::string(e.what())}};
  }
  std::vector<Issue> issues;
  Parser(issues, text.size() + kBudgetSlack).message(root, message, "");
  return issues;
}

bool read_document_text(const std::string& path, std::string& text, std::string& error) {
  const std::string name = path == "-" ? std::string("standard input") : path;
  std::ifstream file;
  if (path != "-") {
    std::error_code ec;
    if (std::filesystem::is_directory(path, ec)) {
      error = "cannot read " + path + ": it is a directory";
      return false;
    }
    file.open(path, std::ios::binary);
    if (!file) {
      error = "cannot read " + path + ": " + std::strerror(errno);
      return false;
    }
  }
  std::istream& in = path == "-" ? std::cin : file;
  text.clear();
  char buf[1 << 16];
  while (in.read(buf, sizeof buf) || in.gcount() > 0) {
    text.append(buf, static_cast<std::size_t>(in.gcount()));
    if (text.size() > kMaxDocumentBytes) {
      error = name + " is more than the limit of " + std::to_string(kMaxDocumentBytes) + " bytes";
      text.clear();
      return false;
    }
  }
  if (in.bad()) {
    error = "cannot read " + name + ": " + std::strerror(errno);
    return false;
  }
  return true;
}

std::vector<Issue> load_document(const std::string& path, pb::Message& message) {
  std::string text, error;
  if (!read_document_text(path, text, error)) return {{"", error}};
  if (text.find_first_not_of(" \t\r\n") == std::string::npos)
    return {{"", (path == "-" ? std::string("standard input") : path) + " is empty"}};
  return parse_document(text, message);
}

std::string json_string(std::string_view s) {
  std::string q = "\"";
  for (const char c : s) {
    switch (c) {
      case '"': q += "\\\""; break;
      case '\\': q += "\\\\"; break;
      case '\n': q += "\\n"; break;
      case '\t': q += "\\t"; break;
      case '\r': q += "\\r"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          q += buf;
        } else {
          q += c;
        }
    }
  }
  return q + "\"";
}

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  // The shortest %g precision that round-trips (not to_chars' shortest
  // form, which writes 320 where this writes 3.2e+02), locale-independent.
  for (int p = 1; p < 17; ++p) {
    const std::string s = format_general(v, p);
    double back = 0.0;
    if (schema::parse_number(s, back) && back == v) return s;
  }
  return format_general(v, 17);
}

std::string to_json(const pb::Message& message, const JsonOptions& options) {
  Writer w(options);
  w.message(message, 0);
  return w.take();
}

std::string format_issues(const std::vector<Issue>& issues) {
  std::string s;
  for (const Issue& i : issues) s += (i.path.empty() ? "" : i.path + ": ") + i.message + "\n";
  return s;
}

}  // namespace impactsim::schema
