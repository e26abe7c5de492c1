// The configuration engine on a config of its own: each kind of key parsed, refused with the
// reason, printed and read back; YAML files with where each error is; the JSON Schema.
#include <catch2/catch.hpp>

#include <fstream>

#include <nlohmann/json.hpp>

#include "pceslam/settings/table.hpp"
#include "support/support.hpp"

namespace st = pceslam::settings;

namespace {

enum class Mode { fast, exact };

struct Inner {
  double gain = 0.5;
  std::size_t count = 4;
};

struct Toy {
  double rate_hz = 10.0;
  std::uint16_t port = 2368;
  std::int64_t offset = -3;
  std::uint64_t seed = 0;
  bool on = true;
  std::string name = "toy";
  std::filesystem::path file;
  Mode mode = Mode::exact;
  std::vector<std::string> peers;
  Inner inner;
};

const st::Table<Inner>& inner_table() {
  static const st::Table<Inner> table = [] {
    st::Table<Inner> t;
    t.real("gain", "", 0.0, 1.0, "a gain", [](auto& c) -> auto& { return c.gain; });
    t.integer("count", "", std::size_t{1}, std::size_t{20}, "a count", [](auto& c) -> auto& { return c.count; });
    return t;
  }();
  return table;
}

const st::Table<Toy>& table() {
  static const st::Table<Toy> table = [] {
    st::Table<Toy> t;
    t.real("rate_hz", "Hz", 0.1, 100.0, "how often", [](auto& c) -> auto& { return c.rate_hz; });
    t.integer("net.port", "", 0, 65535, "a port", [](auto& c) -> auto& { return c.port; });
    t.integer("net.offset", "", std::int64_t{-10}, std::int64_t{10}, "an offset", [](auto& c) -> auto& { return c.offset; });
    t.integer("seed", "", std::uint64_t{0}, std::numeric_limits<std::uint64_t>::max(), "a seed", [](auto& c) -> auto& { return c.seed; });
    t.boolean("on", "switched on", [](auto& c) -> auto& { return c.on; });
    t.string("name", "a name", [](auto& c) -> auto& { return c.name; });
    t.string("file", "a file", [](auto& c) -> auto& { return c.file; });
    t.choice("mode", std::vector<std::pair<std::string, Mode>>{{"fast", Mode::fast}, {"exact", Mode::exact}}, "how",
             [](auto& c) -> auto& { return c.mode; });
    t.list("net.peers", "peer address", "the peers", [](auto& c) -> auto& { return c.peers; });
    t.embed("inner", inner_table(), [](auto& c) -> auto& { return c.inner; });
    return t;
  }();
  return table;
}

std::string set_error(Toy& c, const std::string& key, const std::string& value) {
  try {
    table().set(c, key, value, "--set " + key + "=" + value);
    return "";
  } catch (const st::ConfigError& e) {
    return e.what();
  }
}

std::filesystem::path write(const std::string& name, const std::string& text) {
  const auto path = pceslam::test::scratch_dir("settings") / name;
  std::ofstream(path) << text;
  return path;
}

std::string read_error(const std::string& text) {
  Toy c;
  try {
    table().read(c, write("bad.yaml", text));
    return "";
  } catch (const st::ConfigError& e) {
    return e.what();
  }
}

}  // namespace

TEST_CASE("settings: each kind of key takes its text and refuses the rest with the reason", "[settings]") {
  Toy c;
  CHECK(set_error(c, "rate_hz", "20.5").empty());
  CHECK(c.rate_hz == 20.5);
  CHECK(set_error(c, "rate_hz", "200") == "--set rate_hz=200: rate_hz: 200 is out of range [0.1, 100]");
  CHECK(set_error(c, "rate_hz", "fast") == "--set rate_hz=fast: rate_hz: 'fast' is not a number");
  CHECK(set_error(c, "rate_hz", "nan").find("is not a number") != std::string::npos);
  // Integers: a whole real is one, a fraction is not; the range in the field's own type.
  CHECK(set_error(c, "net.port", "5.0e2").empty());
  CHECK(c.port == 500);
  CHECK(set_error(c, "net.port", "70000") == "--set net.port=70000: net.port: 70000 is out of range [0, 65535]");
  CHECK(set_error(c, "net.port", "1.5") == "--set net.port=1.5: net.port: '1.5' is not a whole number");
  CHECK(set_error(c, "net.port", "-1") == "--set net.port=-1: net.port: -1 is out of range [0, 65535]");
  CHECK(set_error(c, "net.offset", "-10").empty());
  CHECK(c.offset == -10);
  CHECK(set_error(c, "seed", "18446744073709551615").empty());
  CHECK(c.seed == 18446744073709551615ULL);
  CHECK(set_error(c, "seed", "18446744073709551616").find("is out of range") != std::string::npos);
  // One boolean rule.
  for (const char* t : {"true", "yes", "on", "1"}) {
    c.on = false;
    CHECK(set_error(c, "on", t).empty());
    CHECK(c.on);
  }
  for (const char* f : {"false", "no", "off", "0"}) {
    c.on = true;
    CHECK(set_error(c, "on", f).empty());
    CHECK_FALSE(c.on);
  }
  CHECK(set_error(c, "on", "maybe").find("'maybe' is not a boolean") != std::string::npos);
  CHECK(set_error(c, "mode", "fast").empty());
  CHECK(c.mode == Mode::fast);
  CHECK(set_error(c, "mode", "slow").find("'slow' is not one of fast|exact") != std::string::npos);
  CHECK(set_error(c, "net.peers", "10.0.0.1, 10.0.0.2").empty());
  CHECK(c.peers == std::vector<std::string>{"10.0.0.1", "10.0.0.2"});
  CHECK(set_error(c, "net.peers", "10.0.0.1,,x").find("an empty peer address") != std::string::npos);
  CHECK(set_error(c, "inner.count", "20").empty());
  CHECK(c.inner.count == 20);
  CHECK(set_error(c, "nett.port", "1").find("unknown key 'nett.port' (did you mean 'net.port'?)") != std::string::npos);
  CHECK(table().get(c, "name") == "toy");
  CHECK(table().get(c, "net.peers") == "[10.0.0.1, 10.0.0.2]");
}

TEST_CASE("settings: the printed YAML reads back to the same config, comments and all", "[settings]") {
  Toy c;
  c.rate_hz = 0.1 + 0.2;  // no ten-digit text gives this double back
  c.seed = 18446744073709551615ULL;
  c.name = "two words: and a colon";
  c.file = "/var/lib/x y";
  c.mode = Mode::fast;
  c.peers = {"a", "b"};
  c.inner.gain = 0.25;
  const std::string yaml = table().to_yaml(c);
  CHECK(yaml.find("# how often, Hz (real [0.1, 100])\nrate_hz: ") != std::string::npos);
  CHECK(yaml.find("net:\n  # a port (integer [0, 65535])\n  port: 2368\n") != std::string::npos);
  CHECK(yaml.find("inner:\n  # a gain (real [0, 1])\n  gain: 0.25\n") != std::string::npos);
  Toy back;
  table().read(back, write("round.yaml", yaml));
  CHECK(back.rate_hz == c.rate_hz);
  CHECK(back.seed == c.seed);
  CHECK(back.name == c.name);
  CHECK(back.file == c.file);
  CHECK(back.mode == Mode::fast);
  CHECK(back.peers == c.peers);
  CHECK(back.inner.gain == 0.25);
  CHECK(table().to_yaml(back) == yaml);
  // Every problem of a config built in code, not only the first.
  Toy wrong;
  wrong.rate_hz = 1000.0;
  wrong.inner.count = 0;
  const auto problems = table().problems(wrong);
  REQUIRE(problems.size() == 2);
  CHECK(problems[0] == "rate_hz: 1000 is out of range [0.1, 100]");
  CHECK(problems[1] == "inner.count: 0 is out of range [1, 20]");
  CHECK(table().problems(Toy{}).empty());
}

TEST_CASE("settings: a YAML file's errors say the line, the column and what is wrong", "[settings]") {
  CHECK(read_error("rate_hz: 5\nnet:\n  port: 80\n").empty());
  CHECK_THAT(read_error("net:\n  prot: 80\n"), Catch::EndsWith(":2:3: unknown key 'net.prot' (did you mean 'net.port'?)"));
  CHECK_THAT(read_error("rate_hz: 1\nrate_hz: 2\n"), Catch::EndsWith(":2:1: rate_hz is given twice (first at line 1)"));
  CHECK_THAT(read_error("net: 5\n"), Catch::EndsWith(":1:1: net is a group of keys, not a value"));
  CHECK_THAT(read_error("net:\n  port: [1, 2]\n"), Catch::EndsWith(":2:9: net.port: must be a single integer value, not a list"));
  CHECK_THAT(read_error("net:\n  port:\n"), Catch::EndsWith(":2:3: net.port: has no value"));
  CHECK_THAT(read_error("name: \"open\nrate_hz: 1\n"), Catch::EndsWith(":1:7: name: the quote opened here is not closed on its line"));
  CHECK_THAT(read_error("- a\n"), Catch::EndsWith(":1:1: the file must be a map of groups of keys"));
  CHECK_THAT(read_error("rate_hz: 1\n---\nrate_hz: 2\n"), Catch::Contains("a second YAML document"));
  CHECK_THAT(read_error("name: caf\xc3\n"), Catch::EndsWith(":1:10: not valid UTF-8"));
  CHECK_THAT(read_error("net:\n  peers: 10.0.0.1\n"), Catch::Contains("net.peers: must be a list"));
  CHECK(read_error("name:\nfile:\nnet:\n  peers:\n").empty());  // free text, paths and lists may be empty
  Toy c;
  CHECK_THROWS_WITH(table().read(c, "/nonexistent/x.yaml"), Catch::Contains("/nonexistent/x.yaml: cannot read the file (no such file)"));
}

TEST_CASE("settings: the JSON Schema has every key with its type, range, choices and default", "[settings]") {
  const auto s = nlohmann::json::parse(table().json_schema("toy"));
  CHECK(s["title"] == "toy");
  CHECK(s["additionalProperties"] == false);
  const auto& p = s["properties"];
  CHECK(p["rate_hz"]["type"] == "number");
  CHECK(p["rate_hz"]["minimum"] == 0.1);
  CHECK(p["rate_hz"]["default"] == 10.0);
  CHECK(p["rate_hz"]["description"] == "how often, Hz");
  CHECK(p["net"]["type"] == "object");
  CHECK(p["net"]["additionalProperties"] == false);
  CHECK(p["net"]["properties"]["port"]["type"] == "integer");
  CHECK(p["net"]["properties"]["port"]["maximum"] == 65535);
  CHECK(p["net"]["properties"]["offset"]["minimum"] == -10);
  CHECK(p["net"]["properties"]["offset"]["default"] == -3);
  CHECK(p["seed"]["maximum"].get<std::uint64_t>() == 18446744073709551615ULL);
  CHECK(p["on"]["type"] == "boolean");
  CHECK(p["on"]["default"] == true);
  CHECK(p["mode"]["enum"] == nlohmann::json::array({"fast", "exact"}));
  CHECK(p["mode"]["default"] == "exact");
  CHECK(p["name"]["default"] == "toy");
  CHECK(p["net"]["properties"]["peers"]["type"] == nlohmann::json::array({"array", "null"}));
  CHECK(p["inner"]["properties"]["count"]["minimum"] == 1);
  CHECK(s["properties"].size() == 8);  // rate_hz net seed on name file mode inner
}
