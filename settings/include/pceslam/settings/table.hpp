#pragma once
/// The one configuration engine: a typed table of keys (name, type, unit, range, default,
/// description) that a part declares for its config struct, and what every program does with
/// it: YAML files read with FILE:LINE:COLUMN errors and "did you mean", `--set KEY=VALUE`, the
/// effective configuration printed as commented YAML, and the table as a JSON Schema for editors
/// and deployment tools. The daemon, the pipeline and the simulator each declare their keys
/// here; nothing else reads YAML.
///
/// A key is declared with an accessor that works on the config whether it is const or not:
///   table.real("mapping.voxel_m", "m", 0.01, 100, "map voxel", [](auto& c) -> auto& { return c.mapping.voxel_m; });
#include <charconv>
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <functional>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace pceslam::settings {

/// A bad configuration, with where it came from: "FILE:LINE:COLUMN: key: reason" or
/// "--set key=value: key: reason".
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// What a key's text is.
enum class Kind { real, integer, boolean, string, path, choice, list };

struct KeyInfo {
  std::string key;          ///< dotted: "source.udp.data_port"
  Kind kind = Kind::string;
  std::string type;         ///< for people: real, integer, boolean, string, path, list, "IPv4 address" or "a|b|c"
  std::string unit;         ///< "m", "deg", ""; printed after the description
  std::string description;
  std::string min, max;              ///< real and integer: the accepted range, as text (else empty)
  std::vector<std::string> choices;  ///< choice: the accepted values
  std::string default_value;         ///< the default as text (unquoted; a list's items joined by commas)
  /// "[lo, hi]" for real and integer keys, else "".
  [[nodiscard]] std::string range() const;
};

// Text to value and back; the parsers throw std::invalid_argument with the reason alone (the
// table adds the key and where it came from).
[[nodiscard]] std::string format_real(double v);
[[nodiscard]] double parse_real(const std::string& text, double lo, double hi);
[[nodiscard]] bool parse_boolean(const std::string& text);  ///< true/yes/on/1, false/no/off/0
/// A list's items, comma-separated, each trimmed ("" is no item); an empty item is refused
/// with `empty` as the reason.
[[nodiscard]] std::vector<std::string> split_list(const std::string& text, const std::string& empty);

/// An integer of type T in [lo, hi]. A whole number written as a real ("5.0", "1e2") is taken
/// too, as YAML and JSON Schema take it.
template <class T>
[[nodiscard]] T parse_integer(const std::string& text, T lo, T hi) {
  const auto out_of_range = [&] { return std::invalid_argument(text + " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]"); };
  T v{};
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec == std::errc() && end == text.data() + text.size()) {
    if (v < lo || v > hi) throw out_of_range();
    return v;
  }
  if (ec == std::errc::result_out_of_range) throw out_of_range();
  // A real: whole, and in range (checked in double, where lo and hi are exact enough at a
  // whole number's rounding: a real beyond 2^53 is no whole number to take anyway).
  double d = 0;
  const auto [dend, dec] = std::from_chars(text.data(), text.data() + text.size(), d);
  if (dec != std::errc() || dend != text.data() + text.size() || !std::isfinite(d) || d != std::floor(d)) {
    throw std::invalid_argument("'" + text + "' is not a whole number");
  }
  if (d < static_cast<double>(lo) || d > static_cast<double>(hi) || std::fabs(d) > 9007199254740992.0) throw out_of_range();
  return static_cast<T>(d);
}

/// The message for a key the table does not have, with the nearest name when one is close.
[[nodiscard]] std::string unknown_key_message(const std::vector<KeyInfo>& keys, const std::string& key);
/// Whether `key` names a group of keys ("source.udp").
[[nodiscard]] bool is_group(const std::vector<KeyInfo>& keys, const std::string& key);
/// A value in YAML: real, integer, boolean and choice as they are, strings and paths quoted, a
/// list in brackets.
[[nodiscard]] std::string yaml_text(const KeyInfo& key, const std::string& value);

/// One value of a YAML file, for the key at `index` in the table.
struct FileValue {
  std::size_t index = 0;
  std::string text;   ///< a scalar as written, a list's items joined by commas, "" for none
  std::string where;  ///< "FILE:LINE:COLUMN" of the value
};
/// The values of `file`'s one YAML document, a map of groups, in the file's order. Throws
/// ConfigError naming the file, the line, the column and the reason: unreadable, not UTF-8, not
/// YAML, a second document, an unknown key (with "did you mean"), a key given twice, a group
/// given a value, a value of the wrong shape, a quote not closed on its line.
[[nodiscard]] std::vector<FileValue> read_yaml(const std::filesystem::path& file, const std::vector<KeyInfo>& keys);

/// The keys with their values as nested YAML, each with a comment line: the description, the
/// unit, the type and the range. `values[i]` is keys[i]'s.
[[nodiscard]] std::string to_yaml(const std::vector<KeyInfo>& keys, const std::vector<std::string>& values);
/// The keys as a JSON Schema (draft 2020-12) of the YAML file: nested objects, no other
/// properties, each key's type, range or choices, default and description.
[[nodiscard]] std::string json_schema(const std::vector<KeyInfo>& keys, const std::string& title);

/// The typed table of a config struct C.
template <class C>
class Table {
 public:
  /// Sets the key from text; throws std::invalid_argument with the reason.
  using Set = std::function<void(C&, const std::string&)>;
  /// The key's value as text (unquoted; a list's items joined by commas).
  using Get = std::function<std::string(const C&)>;

  void add(KeyInfo info, Set set, Get get) {
    info.default_value = get(C{});
    keys_.push_back(std::move(info));
    entries_.push_back({std::move(set), std::move(get)});
  }

  template <class F>
  void real(std::string key, std::string unit, double lo, double hi, std::string what, F field) {
    KeyInfo k{std::move(key), Kind::real, "real", std::move(unit), std::move(what), format_real(lo), format_real(hi), {}, {}};
    add(std::move(k), [=](C& c, const std::string& v) { field(c) = parse_real(v, lo, hi); },
        [=](const C& c) { return format_real(field(c)); });
  }
  /// Any integral field; the range in its own type.
  template <class F, class T>
  void integer(std::string key, std::string unit, T lo, T hi, std::string what, F field) {
    using V = std::remove_cvref_t<decltype(field(std::declval<C&>()))>;
    KeyInfo k{std::move(key), Kind::integer, "integer", std::move(unit), std::move(what), std::to_string(lo), std::to_string(hi), {}, {}};
    add(std::move(k), [=](C& c, const std::string& v) { field(c) = static_cast<V>(parse_integer<T>(v, lo, hi)); },
        [=](const C& c) { return std::to_string(field(c)); });
  }
  template <class F>
  void boolean(std::string key, std::string what, F field) {
    KeyInfo k{std::move(key), Kind::boolean, "boolean", "", std::move(what), {}, {}, {}, {}};
    add(std::move(k), [=](C& c, const std::string& v) { field(c) = parse_boolean(v); },
        [=](const C& c) -> std::string { return field(c) ? "true" : "false"; });
  }
  /// A string field, or a path (std::filesystem::path) one.
  template <class F>
  void string(std::string key, std::string what, F field) {
    using V = std::remove_cvref_t<decltype(field(std::declval<C&>()))>;
    constexpr bool is_path = std::is_same_v<V, std::filesystem::path>;
    KeyInfo k{std::move(key), is_path ? Kind::path : Kind::string, is_path ? "path" : "string", "", std::move(what), {}, {}, {}, {}};
    add(std::move(k), [=](C& c, const std::string& v) { field(c) = v; },
        [=](const C& c) -> std::string {
          if constexpr (is_path) return field(c).string();
          else return field(c);
        });
  }
  /// A field of any type with named values: `names` pairs each name with its value.
  template <class F, class V>
  void choice(std::string key, std::vector<std::pair<std::string, V>> names, std::string what, F field) {
    KeyInfo k{std::move(key), Kind::choice, "", "", std::move(what), {}, {}, {}, {}};
    for (const auto& [n, v] : names) {
      k.type += (k.type.empty() ? "" : "|") + n;
      k.choices.push_back(n);
    }
    const std::string type = k.type;
    add(std::move(k),
        [=](C& c, const std::string& text) {
          for (const auto& [n, v] : names) {
            if (n == text) {
              field(c) = v;
              return;
            }
          }
          throw std::invalid_argument("'" + text + "' is not one of " + type);
        },
        [=](const C& c) -> std::string {
          for (const auto& [n, v] : names) {
            if (field(c) == v) return n;
          }
          // Set in code to a value that has no name: a string says itself, anything else "?".
          if constexpr (std::is_convertible_v<V, std::string>) return field(c);
          else return "?";
        });
  }
  /// A std::string field that takes one of `options`.
  template <class F>
  void choice(std::string key, const std::vector<std::string>& options, std::string what, F field) {
    std::vector<std::pair<std::string, std::string>> names;
    for (const auto& o : options) names.emplace_back(o, o);
    choice(std::move(key), std::move(names), std::move(what), field);
  }
  /// A std::vector<std::string> field (a YAML sequence, or comma-separated after --set) of
  /// `item`s ("peer address": an empty one is refused as such).
  template <class F>
  void list(std::string key, std::string item, std::string what, F field) {
    KeyInfo k{std::move(key), Kind::list, "list", "", std::move(what), {}, {}, {}, {}};
    add(std::move(k), [=](C& c, const std::string& v) { field(c) = split_list(v, "an empty " + item); },
        [=](const C& c) {
          std::string out;
          for (const auto& i : field(c)) out += (out.empty() ? "" : ",") + i;
          return out;
        });
  }
  /// Every key of `sub` under `prefix`, on the part of C that `part` gives (the keys are
  /// copied: `sub` may go away).
  template <class S, class F>
  void embed(const std::string& prefix, const Table<S>& sub, F part) {
    for (std::size_t i = 0; i < sub.keys().size(); ++i) {
      KeyInfo k = sub.keys()[i];
      k.key = prefix + "." + k.key;
      const auto e = sub.entry(i);
      add(std::move(k), [=](C& c, const std::string& v) { e.set(part(c), v); }, [=](const C& c) { return e.get(part(c)); });
    }
  }

  [[nodiscard]] const std::vector<KeyInfo>& keys() const noexcept { return keys_; }
  [[nodiscard]] std::optional<std::size_t> find(const std::string& key) const {
    for (std::size_t i = 0; i < keys_.size(); ++i) {
      if (keys_[i].key == key) return i;
    }
    return std::nullopt;
  }

  /// Sets one key from text, as --set does; ConfigError "where: key: reason" (or the unknown
  /// key's message).
  void set(C& config, const std::string& key, const std::string& value, const std::string& where) const {
    const auto i = find(key);
    if (!i) throw ConfigError(where + ": " + unknown_key_message(keys_, key));
    apply(config, *i, value, where);
  }
  /// Each "KEY=VALUE" in order, as --set gives them.
  void set_all(C& config, const std::vector<std::string>& assignments) const {
    for (const auto& a : assignments) {
      const auto eq = a.find('=');
      if (eq == std::string::npos || eq == 0) throw ConfigError("--set " + a + ": expected KEY=VALUE");
      set(config, a.substr(0, eq), a.substr(eq + 1), "--set " + a);
    }
  }
  /// The key's value as YAML text; ConfigError when there is no such key.
  [[nodiscard]] std::string get(const C& config, const std::string& key) const {
    const auto i = find(key);
    if (!i) throw ConfigError(unknown_key_message(keys_, key));
    return yaml_text(keys_[*i], entries_[*i].get(config));
  }
  /// Applies what read_yaml() gives.
  void apply(C& config, const std::vector<FileValue>& values) const {
    for (const auto& v : values) apply(config, v.index, v.text, v.where);
  }
  /// Reads a YAML file (read_yaml) into `config`.
  void read(C& config, const std::filesystem::path& file) const { apply(config, read_yaml(file, keys_)); }
  /// Each value set again from its own text: one message per key out of its range or choices
  /// ("key: reason"; a config built in code bypasses the parsers).
  [[nodiscard]] std::vector<std::string> problems(const C& config) const {
    std::vector<std::string> out;
    C probe = config;
    for (std::size_t i = 0; i < keys_.size(); ++i) {
      try {
        entries_[i].set(probe, entries_[i].get(config));
      } catch (const std::invalid_argument& e) {
        out.push_back(keys_[i].key + ": " + e.what());
      }
    }
    return out;
  }
  [[nodiscard]] std::string to_yaml(const C& config) const {
    std::vector<std::string> values;
    for (const auto& e : entries_) values.push_back(e.get(config));
    return settings::to_yaml(keys_, values);
  }
  [[nodiscard]] std::string json_schema(const std::string& title) const { return settings::json_schema(keys_, title); }

  struct Entry {
    Set set;
    Get get;
  };
  [[nodiscard]] const Entry& entry(std::size_t i) const { return entries_.at(i); }

 private:
  void apply(C& config, std::size_t i, const std::string& value, const std::string& where) const {
    try {
      entries_[i].set(config, value);
    } catch (const std::invalid_argument& e) {
      throw ConfigError(where + ": " + keys_[i].key + ": " + e.what());
    }
  }
  std::vector<KeyInfo> keys_;
  std::vector<Entry> entries_;
};

}  // namespace pceslam::settings
