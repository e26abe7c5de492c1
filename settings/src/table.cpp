#include "pceslam/settings/table.hpp"

#include "pceslam/drivers/json.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <sstream>

namespace pceslam::settings {

using drivers::json_string;

std::string KeyInfo::range() const {
  if (min.empty() || (min == "-inf" && max == "inf")) return "";
  return "[" + min + ", " + max + "]";
}

std::string format_real(double v) {
  // Ten digits read well; where they do not give the value back, the shortest text that does
  // (a configuration printed and read again is the same configuration).
  std::ostringstream o;
  o.precision(10);
  o << v;
  if (std::strtod(o.str().c_str(), nullptr) == v || !std::isfinite(v)) return o.str();
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

double parse_real(const std::string& s, double lo, double hi) {
  double v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size() || !std::isfinite(v)) throw std::invalid_argument("'" + s + "' is not a number");
  if (v < lo || v > hi) throw std::invalid_argument(s + " is out of range [" + format_real(lo) + ", " + format_real(hi) + "]");
  return v;
}

bool parse_boolean(const std::string& s) {
  if (s == "true" || s == "yes" || s == "on" || s == "1") return true;
  if (s == "false" || s == "no" || s == "off" || s == "0") return false;
  throw std::invalid_argument("'" + s + "' is not a boolean (true or false)");
}

std::vector<std::string> split_list(const std::string& text, const std::string& empty) {
  std::vector<std::string> out;
  std::stringstream in(text);
  for (std::string item; std::getline(in, item, ',');) {
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    if (item.empty()) throw std::invalid_argument(empty);
    out.push_back(item);
  }
  return out;
}

namespace {

/// Levenshtein distance, for "did you mean".
std::size_t distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

std::vector<std::string> parts_of(const std::string& key) {
  std::vector<std::string> parts;
  std::stringstream in(key);
  for (std::string p; std::getline(in, p, '.');) parts.push_back(p);
  return parts;
}

/// The key's default as a JSON value.
std::string json_value(const KeyInfo& k) {
  switch (k.kind) {
    case Kind::real:
    case Kind::integer:
    case Kind::boolean: return k.default_value;
    case Kind::list: {
      std::string out = "[";
      for (const auto& item : split_list(k.default_value, "")) out += (out.size() > 1 ? ", " : "") + json_string(item);
      return out + "]";
    }
    default: return json_string(k.default_value);
  }
}

/// A group of the schema: its keys and subgroups in the table's order.
struct Group {
  std::vector<std::pair<std::string, const KeyInfo*>> keys;  ///< name, key (null: a subgroup)
  std::map<std::string, Group> groups;
};

/// `extra`: lines to put first (the root's "$schema" and "title").
void write_group(std::ostringstream& out, const Group& g, int depth, const std::string& extra = "") {
  const std::string in(static_cast<std::size_t>(2 * depth), ' ');
  out << "{\n" << extra << in << "  \"type\": \"object\",\n" << in << "  \"additionalProperties\": false,\n" << in << "  \"properties\": {";
  bool first = true;
  for (const auto& [name, k] : g.keys) {
    out << (first ? "\n" : ",\n") << in << "    " << json_string(name) << ": ";
    first = false;
    if (k == nullptr) {
      write_group(out, g.groups.at(name), depth + 2);
      continue;
    }
    out << "{";
    switch (k->kind) {
      case Kind::real:
      case Kind::integer:
        out << "\"type\": " << (k->kind == Kind::real ? "\"number\"" : "\"integer\"");
        // JSON has no infinity: an unbounded side is left out.
        if (k->min != "-inf") out << ", \"minimum\": " << k->min;
        if (k->max != "inf") out << ", \"maximum\": " << k->max;
        break;
      case Kind::boolean: out << "\"type\": \"boolean\""; break;
      case Kind::string:
      case Kind::path:
        // A validated string (an address) has no empty form; free text and paths may be left empty.
        out << (k->type == "IPv4 address" ? "\"type\": \"string\", \"format\": \"ipv4\"" : "\"type\": [\"string\", \"null\"]");
        break;
      case Kind::choice: {
        out << "\"enum\": [";
        for (std::size_t i = 0; i < k->choices.size(); ++i) out << (i ? ", " : "") << json_string(k->choices[i]);
        out << "]";
        break;
      }
      case Kind::list: out << "\"type\": [\"array\", \"null\"], \"items\": {\"type\": \"string\", \"minLength\": 1}"; break;
    }
    const std::string what = k->description + (k->unit.empty() ? "" : ", " + k->unit);
    out << ", \"default\": " << json_value(*k) << ", \"description\": " << json_string(what) << "}";
  }
  out << "\n" << in << "  }\n" << in << "}";
}

}  // namespace

std::string unknown_key_message(const std::vector<KeyInfo>& keys, const std::string& key) {
  std::string best;
  std::size_t best_d = 4;  // suggest only close names
  for (const auto& k : keys) {
    const std::size_t d = distance(key, k.key);
    if (d < best_d) {
      best_d = d;
      best = k.key;
    }
  }
  std::string msg = "unknown key '" + key + "'";
  if (!best.empty()) msg += " (did you mean '" + best + "'?)";
  return msg;
}

bool is_group(const std::vector<KeyInfo>& keys, const std::string& prefix) {
  const std::string p = prefix + ".";
  return std::any_of(keys.begin(), keys.end(), [&p](const KeyInfo& k) { return k.key.rfind(p, 0) == 0; });
}

std::string to_yaml(const std::vector<KeyInfo>& keys, const std::vector<std::string>& values) {
  // Nested maps in the table's order, each group's keys together where its first key comes (a
  // group written twice would be a key given twice).
  std::map<std::string, std::size_t> first;  // each group's first key
  for (std::size_t i = 0; i < keys.size(); ++i) {
    for (auto dot = keys[i].key.find('.'); dot != std::string::npos; dot = keys[i].key.find('.', dot + 1)) {
      first.emplace(keys[i].key.substr(0, dot), i);
    }
  }
  const auto rank = [&](std::size_t i) {
    std::vector<std::size_t> r;
    for (auto dot = keys[i].key.find('.'); dot != std::string::npos; dot = keys[i].key.find('.', dot + 1)) {
      r.push_back(first.at(keys[i].key.substr(0, dot)));
    }
    r.push_back(i);
    return r;
  };
  std::vector<std::size_t> order(keys.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return rank(a) < rank(b); });
  std::ostringstream out;
  std::vector<std::string> open;  // the groups of the previous key
  for (const std::size_t i : order) {
    const KeyInfo& k = keys[i];
    const std::vector<std::string> parts = parts_of(k.key);
    std::size_t common = 0;
    while (common < open.size() && common + 1 < parts.size() && open[common] == parts[common]) ++common;
    if (common == 0 && !open.empty()) out << '\n';
    for (std::size_t d = common; d + 1 < parts.size(); ++d) out << std::string(2 * d, ' ') << parts[d] << ":\n";
    open.assign(parts.begin(), parts.end() - 1);
    const std::string indent(2 * (parts.size() - 1), ' ');
    const std::string range = k.range();
    out << indent << "# " << k.description << (k.unit.empty() ? "" : ", " + k.unit) << " (" << k.type << (range.empty() ? "" : " " + range)
        << ")\n";
    out << indent << parts.back() << ": " << yaml_text(k, values[i]) << '\n';
  }
  return out.str();
}

std::string json_schema(const std::vector<KeyInfo>& keys, const std::string& title) {
  Group root;
  for (const auto& k : keys) {
    const std::vector<std::string> parts = parts_of(k.key);
    Group* g = &root;
    for (std::size_t d = 0; d + 1 < parts.size(); ++d) {
      if (g->groups.count(parts[d]) == 0) g->keys.emplace_back(parts[d], nullptr);
      g = &g->groups[parts[d]];
    }
    g->keys.emplace_back(parts.back(), &k);
  }
  std::ostringstream out;
  write_group(out, root, 0, "  \"$schema\": \"https://json-schema.org/draft/2020-12/schema\",\n  \"title\": " + json_string(title) + ",\n");
  out << "\n";
  return out.str();
}

}  // namespace pceslam::settings
