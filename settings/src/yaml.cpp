#include <yaml-cpp/eventhandler.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdint>
#include <fstream>
#include <map>
#include <sstream>

#include "pceslam/settings/table.hpp"

namespace pceslam::settings {

namespace {

std::string where(const std::filesystem::path& file, const YAML::Mark& m) {
  // yaml-cpp counts from 0.
  return file.string() + ":" + std::to_string(m.line + 1) + ":" + std::to_string(m.column + 1);
}

/// The first byte of `text` that is not UTF-8 (overlong forms, surrogates and code points beyond
/// U+10FFFF included), as a line and column counted from 1; none: line 0.
std::pair<std::size_t, std::size_t> first_invalid_utf8(const std::string& text) {
  std::size_t line = 1, column = 1;
  for (std::size_t i = 0; i < text.size();) {
    const auto b = static_cast<unsigned char>(text[i]);
    std::size_t n = b < 0x80 ? 1 : (b >> 5) == 0x6 ? 2 : (b >> 4) == 0xE ? 3 : (b >> 3) == 0x1E ? 4 : 0;
    if (n == 0 || i + n > text.size()) return {line, column};
    std::uint32_t cp = n == 1 ? b : n == 2 ? (b & 0x1FU) : n == 3 ? (b & 0x0FU) : (b & 0x07U);
    for (std::size_t j = 1; j < n; ++j) {
      const auto c = static_cast<unsigned char>(text[i + j]);
      if ((c >> 6) != 0x2) return {line, column};
      cp = (cp << 6) | (c & 0x3FU);
    }
    const bool overlong = (n == 2 && cp < 0x80) || (n == 3 && cp < 0x800) || (n == 4 && cp < 0x10000);
    if (overlong || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return {line, column};
    if (b == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
    i += n;
  }
  return {0, 0};
}

/// The file being read: its name and its lines (for what yaml-cpp does not check).
struct Source {
  std::filesystem::path file;
  std::vector<std::string> lines;
};

/// A quoted value must close on its line: yaml-cpp takes an unclosed quote to the end of the
/// file as one value (the keys after it swallowed), which a configuration never means.
void check_quote_closed(const Source& src, const YAML::Node& v, const std::string& key) {
  if (!v.IsScalar() || v.Tag() != "!") return;  // yaml-cpp tags quoted scalars "!"
  const YAML::Mark m = v.Mark();
  if (m.line < 0 || static_cast<std::size_t>(m.line) >= src.lines.size()) return;
  const std::string& l = src.lines[static_cast<std::size_t>(m.line)];
  const auto open = static_cast<std::size_t>(m.column);
  if (open >= l.size() || (l[open] != '"' && l[open] != '\'')) return;
  const char q = l[open];
  for (std::size_t i = open + 1; i < l.size(); ++i) {
    if (q == '"' && l[i] == '\\') {
      ++i;
    } else if (l[i] == q) {
      if (q == '\'' && i + 1 < l.size() && l[i + 1] == '\'') {
        ++i;  // '' is a quote inside single quotes
      } else {
        return;
      }
    }
  }
  throw ConfigError(where(src.file, m) + ": " + key + ": the quote opened here is not closed on its line");
}

/// Where each of the first two documents of a YAML stream starts: the mark of its first node.
class DocumentStarts final : public YAML::EventHandler {
 public:
  std::vector<YAML::Mark> starts;

 private:
  void at(const YAML::Mark& m) {
    if (open_) starts.push_back(m);
    open_ = false;
  }
  void OnDocumentStart(const YAML::Mark&) override { open_ = true; }
  void OnDocumentEnd() override { open_ = false; }
  void OnNull(const YAML::Mark& m, YAML::anchor_t) override { at(m); }
  void OnAlias(const YAML::Mark& m, YAML::anchor_t) override { at(m); }
  void OnScalar(const YAML::Mark& m, const std::string&, YAML::anchor_t, const std::string&) override { at(m); }
  void OnSequenceStart(const YAML::Mark& m, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override { at(m); }
  void OnSequenceEnd() override {}
  void OnMapStart(const YAML::Mark& m, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override { at(m); }
  void OnMapEnd() override {}
  bool open_ = false;
};

/// The file's one YAML document (null when empty). Not YAML::LoadAll: in yaml-cpp 0.7 (Debian 12)
/// a ',' where a document's first node belongs makes the parser report an empty document without
/// consuming the ',', again and again, and LoadAll appends documents until memory runs out
/// (jbeder/yaml-cpp#1040, fixed upstream by #1319 in 2024): a file holding only "," made
/// pceslamd --check-config die of bad_alloc. Here at most two documents are looked at; a second
/// one starting where the first did is that stuck token.
YAML::Node load_one_document(const std::filesystem::path& file, const std::string& text) {
  std::istringstream in(text);
  YAML::Parser parser(in);
  DocumentStarts docs;
  for (int i = 0; i < 2 && parser.HandleNextDocument(docs); ++i) {
  }
  if (docs.starts.size() > 1) {
    const YAML::Mark& first = docs.starts[0];
    const YAML::Mark& second = docs.starts[1];
    if (second.pos == first.pos) {
      const auto at = static_cast<std::size_t>(std::max(second.pos, 0));
      const std::string token = at < text.size() ? std::string(1, text[at]) : std::string("end of file");
      throw ConfigError(where(file, second) + ": not valid YAML: '" + token + "' cannot start a value");
    }
    throw ConfigError(where(file, second) + ": a second YAML document (after ---); the configuration is one");
  }
  return YAML::Load(text);
}

void read_node(std::vector<FileValue>& out, const std::vector<KeyInfo>& keys, const Source& src, const std::string& prefix,
               const YAML::Node& node) {
  const std::filesystem::path& file = src.file;
  std::map<std::string, YAML::Mark> seen;
  for (const auto& kv : node) {
    const YAML::Node& k = kv.first;
    const YAML::Node& v = kv.second;
    const std::string at = where(file, k.Mark());
    if (!k.IsScalar()) throw ConfigError(at + ": a key must be a plain name");
    const std::string key = prefix.empty() ? k.Scalar() : prefix + "." + k.Scalar();
    if (const auto [first, fresh] = seen.emplace(k.Scalar(), k.Mark()); !fresh) {
      throw ConfigError(at + ": " + key + " is given twice (first at line " + std::to_string(first->second.line + 1) + ")");
    }
    const auto it = std::find_if(keys.begin(), keys.end(), [&key](const KeyInfo& e) { return e.key == key; });
    if (it == keys.end()) {
      if (v.IsMap() && is_group(keys, key)) {
        read_node(out, keys, src, key, v);
        continue;
      }
      if (is_group(keys, key)) throw ConfigError(at + ": " + key + " is a group of keys, not a value");
      throw ConfigError(at + ": " + unknown_key_message(keys, key));
    }
    const KeyInfo& e = *it;
    // A null's mark is where the next token starts: the key's says where it was left empty.
    FileValue fv{static_cast<std::size_t>(it - keys.begin()), "", where(file, v.IsNull() ? k.Mark() : v.Mark())};
    const auto bad = [&](const std::string& why) { return ConfigError(fv.where + ": " + key + ": " + why); };
    if (e.kind == Kind::list) {
      if (v.IsSequence()) {
        for (const auto& item : v) {
          if (!item.IsScalar()) throw bad("the list holds something that is not a plain value");
          check_quote_closed(src, item, key);
          if (item.Scalar().find(',') != std::string::npos) throw bad("'" + item.Scalar() + "' holds a comma");
          fv.text += (fv.text.empty() ? "" : ",") + item.Scalar();
        }
      } else if (!v.IsNull()) {
        throw bad("must be a list, e.g. [\"192.168.1.20\"]");
      }
    } else if (v.IsNull()) {
      // Free text and paths may be left empty; a validated string (an address) may not.
      if (e.type != "string" && e.kind != Kind::path) throw bad("has no value");
    } else if (!v.IsScalar()) {
      throw bad(std::string("must be a single ") + e.type + " value, not a " + (v.IsMap() ? "map" : "list"));
    } else {
      check_quote_closed(src, v, key);
      fv.text = v.Scalar();
    }
    out.push_back(std::move(fv));
  }
}

std::string quote(const std::string& s) {
  if (s.empty()) return "\"\"";
  YAML::Emitter e;
  e << s;
  return e.c_str();
}

}  // namespace

std::string yaml_text(const KeyInfo& key, const std::string& value) {
  switch (key.kind) {
    case Kind::string:
    case Kind::path: return quote(value);
    case Kind::list: {
      std::string out = "[";
      for (const auto& item : split_list(value, "")) out += (out.size() > 1 ? ", " : "") + quote(item);
      return out + "]";
    }
    default: return value;
  }
}

std::vector<FileValue> read_yaml(const std::filesystem::path& file, const std::vector<KeyInfo>& keys) {
  std::ifstream probe(file);
  if (!probe) throw ConfigError(file.string() + ": cannot read the file (" + (std::filesystem::exists(file) ? "permission denied" : "no such file") + ")");
  Source src{file, {}};
  std::ostringstream whole;
  whole << probe.rdbuf();
  const std::string text = whole.str();
  if (const auto [line, column] = first_invalid_utf8(text); line > 0) {
    throw ConfigError(file.string() + ":" + std::to_string(line) + ":" + std::to_string(column) + ": not valid UTF-8");
  }
  std::istringstream split(text);
  for (std::string l; std::getline(split, l);) src.lines.push_back(l);
  YAML::Node root;
  try {
    root = load_one_document(file, text);
  } catch (const YAML::Exception& ex) {
    throw ConfigError(where(file, ex.mark) + ": not valid YAML: " + ex.msg);
  }
  std::vector<FileValue> out;
  if (root.IsNull()) return out;  // an empty file: all defaults
  if (!root.IsMap()) throw ConfigError(where(file, root.Mark()) + ": the file must be a map of groups of keys");
  read_node(out, keys, src, "", root);
  return out;
}

}  // namespace pceslam::settings
