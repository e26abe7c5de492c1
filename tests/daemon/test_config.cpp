// pceslamd's configuration schema: defaults, every kind of bad value, where it is reported.
#include <catch2/catch.hpp>

#include <algorithm>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "pceslam/daemon/config.hpp"
#include "support/support.hpp"

using pceslam::daemon::ConfigError;
using pceslam::daemon::DaemonConfig;
using pceslam::daemon::load_config;
namespace fs = std::filesystem;

namespace {

fs::path write_yaml(const std::string& name, const std::string& text) {
  const fs::path p = pceslam::test::scratch_dir("daemon-config") / name;
  std::ofstream(p) << text;
  return p;
}

std::string error_of(const fs::path& file, const std::vector<std::string>& overrides = {}) {
  try {
    (void)load_config(file, overrides);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("config: defaults, and the keys deployment scripts rely on", "[daemon][config]") {
  const DaemonConfig c = load_config({}, {});
  CHECK(c.source.type == pceslam::daemon::SourceType::udp);
  CHECK(c.source.udp.bind == "0.0.0.0");
  CHECK(c.source.udp.data_port == 2368);
  CHECK(c.source.udp.position_port == 8308);
  CHECK(c.source.pcap.rate == 1.0);
  CHECK(c.dds.domain_id == 0);
  CHECK_FALSE(c.sensor.model.has_value());
  for (const char* key : {"source.type", "source.udp.bind", "source.udp.data_port", "source.udp.position_port",
                          "source.pcap.path", "source.pcap.rate", "dds.domain_id"}) {
    INFO(key);
    CHECK_NOTHROW(pceslam::daemon::get_key(c, key));
  }
  // Every group of the issue is there.
  for (const char* group : {"source.", "sensor.", "pipeline.", "map.", "gps.", "dds.", "logging."}) {
    INFO(group);
    CHECK(std::any_of(pceslam::daemon::schema().begin(), pceslam::daemon::schema().end(),
                      [group](const auto& k) { return k.key.rfind(group, 0) == 0; }));
  }
}

TEST_CASE("config: a file sets nested keys, --set overrides it", "[daemon][config]") {
  const auto f = write_yaml("good.yaml", R"(source:
  type: pcap
  pcap:
    path: /tmp/x.pcap
    rate: 2.5
  udp:
    data_port: 3000
sensor:
  model: vlp16
pipeline:
  mapping:
    voxel_m: 0.25
  sweep_to_sweep:
    enabled: yes
  deskew: batch
dds:
  domain_id: 7
  peers: ["127.0.0.1", "10.0.0.2"]
  shared_memory: true
logging:
  file:
)");
  DaemonConfig c = load_config(f, {"source.pcap.rate=4", "dds.peers=127.0.0.1", "pipeline.cpu=1"});
  CHECK(c.source.type == pceslam::daemon::SourceType::pcap);
  CHECK(c.source.pcap.path == "/tmp/x.pcap");
  CHECK(c.source.pcap.rate == 4.0);
  CHECK(c.source.udp.data_port == 3000);
  CHECK(c.sensor.model == pceslam::drivers::SensorModel::vlp16);
  CHECK(c.pipeline.mapping.voxel_m == 0.25);
  CHECK(c.pipeline.sweep_to_sweep.enabled);
  CHECK(c.pipeline.deskew == pceslam::pipeline::Deskew::batch);
  CHECK(c.dds.domain_id == 7);
  CHECK(c.dds.peers == std::vector<std::string>{"127.0.0.1"});
  CHECK(c.dds.shared_memory);
  CHECK(c.pipeline_thread.cpu == 1);
  CHECK(c.logging.file.empty());
}

TEST_CASE("config: the printed configuration reads back to the same values", "[daemon][config]") {
  DaemonConfig c = load_config({}, {"source.type=pcap", "source.pcap.path=/a b/c.pcap", "dds.peers=1.2.3.4,5.6.7.8",
                                    "pipeline.mapping.voxel_m=0.3", "dds.partition=car 1"});
  const std::string yaml = pceslam::daemon::to_yaml(c);
  CHECK(yaml.find("# UDP port of the data packets") != std::string::npos);
  const auto f = write_yaml("printed.yaml", yaml);
  const DaemonConfig back = load_config(f, {});
  for (const auto& k : pceslam::daemon::schema()) {
    INFO(k.key);
    CHECK(pceslam::daemon::get_key(back, k.key) == pceslam::daemon::get_key(c, k.key));
  }
}

TEST_CASE("config: each bad value names the file, the line and the reason", "[daemon][config]") {
  struct Case {
    const char* name;
    const char* yaml;
    const char* expect;  // after "FILE:"
  };
  const Case cases[] = {
      {"unknown.yaml", "source:\n  udp:\n    data_prot: 2368\n", ":3:5: unknown key 'source.udp.data_prot' (did you mean 'source.udp.data_port'?)"},
      {"group.yaml", "sorce:\n  type: udp\n", ":1:1: unknown key 'sorce'"},
      {"type.yaml", "source:\n  udp:\n    data_port: abc\n", ":3:16: source.udp.data_port: 'abc' is not a whole number"},
      {"range.yaml", "source:\n  udp:\n    data_port: 70000\n", ":3:16: source.udp.data_port: 70000 is out of range [0, 65535]"},
      {"choice.yaml", "source:\n  type: serial\n", ":2:9: source.type: 'serial' is not one of udp|pcap"},
      {"bool.yaml", "dds:\n  shared_memory: maybe\n", ":2:18: dds.shared_memory: 'maybe' is not a boolean"},
      {"real.yaml", "source:\n  pcap:\n    rate: -1\n", ":3:11: source.pcap.rate: -1 is out of range [0, 1000]"},
      {"pipeline.yaml", "pipeline:\n  mapping:\n    voxel_m: 500\n", ":3:14: pipeline.mapping.voxel_m: 500 is out of range [0.01, 100]"},
      {"pipekey.yaml", "pipeline:\n  mapping:\n    voxel: 0.5\n", ":3:5: unknown key 'pipeline.mapping.voxel' (did you mean 'pipeline.mapping.voxel_m'?)"},
      {"map.yaml", "source: 3\n", ":1:1: source is a group of keys, not a value"},
      {"list.yaml", "dds:\n  peers: 1.2.3.4\n", ":2:10: dds.peers: must be a list"},
      {"nested.yaml", "dds:\n  domain_id: [1, 2]\n", ":2:14: dds.domain_id: must be a single integer value, not a list"},
      {"yaml.yaml", "source:\n  type: [udp\n", ": not valid YAML"},
      {"root.yaml", "- a\n- b\n", ":1:1: the file must be a map of groups"},
      {"whole.yaml", "source:\n  type: pcap\n", ": source.type is pcap but source.pcap.path is empty"},
      {"ports.yaml", "source:\n  udp:\n    data_port: 5000\n    position_port: 5000\n", ": source.udp.data_port and source.udp.position_port are both 5000"},
      // A bind address the socket would refuse at start (issue 17): refused by --check-config.
      {"bind.yaml", "source:\n  udp:\n    bind: 192.168.1.300\n", ":3:11: source.udp.bind: '192.168.1.300' is not an IPv4 address"},
      {"bind_name.yaml", "source:\n  udp:\n    bind: localhost\n", ":3:11: source.udp.bind: 'localhost' is not an IPv4 address"},
      // YAML that is not what it seems (issue 17): yaml-cpp accepts each of these silently.
      {"twice.yaml", "dds:\n  domain_id: 3\n  domain_id: 4\n", ":3:3: dds.domain_id is given twice (first at line 2)"},
      {"group_twice.yaml", "dds:\n  domain_id: 3\nsensor:\n  model: vlp16\ndds:\n  domain_id: 4\n", ":5:1: dds is given twice (first at line 1)"},
      {"quote.yaml", "map:\n  directory: \"/var/lib/x\nsensor:\n  model: vlp16\n", ":2:14: map.directory: the quote opened here is not closed on its line"},
      {"quote1.yaml", "map:\n  directory: '/var/lib/x\n", ":2:14: map.directory: the quote opened here is not closed on its line"},
      {"quote_list.yaml", "dds:\n  peers:\n    - \"127.0.0.1\n    - 127.0.0.2\n", ":3:7: dds.peers: the quote opened here is not closed on its line"},
      {"quote_list1.yaml", "dds:\n  peers:\n    - '127.0.0.1\nsensor:\n  model: vlp16\n", ":3:7: dds.peers: the quote opened here is not closed on its line"},
      {"quotes.yaml", "dds:\n  peers: [\"127.0.0.1\", \"127.0.0.2]\n", ":3:1: not valid YAML"},  // yaml-cpp finds this one
      {"documents.yaml", "dds:\n  domain_id: 3\n---\ndds:\n  domain_id: 4\n", ":4:1: a second YAML document (after ---); the configuration is one"},
      // yaml-cpp 0.7 loops on a stray comma and fills the memory (jbeder/yaml-cpp#1040): found by fuzz_config
      {"comma.yaml", ",", ":1:1: not valid YAML: ',' cannot start a value"},
      {"comma_map.yaml", "# a comment\n , source:\n  type: udp\n", ":2:2: not valid YAML: ',' cannot start a value"},
      {"utf8.yaml", "map:\n  directory: \"/var/lib/\xff\xfe\"\n", ":2:24: not valid UTF-8"},
      {"overlong.yaml", "# \xc0\xaf\n", ":1:3: not valid UTF-8"},
      {"truncated.yaml", "map:\n  directory: x\xe2\x82", ":2:15: not valid UTF-8"},
  };
  for (const auto& c : cases) {
    const auto f = write_yaml(c.name, c.yaml);
    const std::string err = error_of(f);
    INFO(c.name << ": " << err);
    CHECK(err.rfind(f.string(), 0) == 0);
    CHECK_THAT(err, Catch::Contains(c.expect));
  }
  CHECK_THAT(error_of("/nonexistent/pceslamd.yaml"), Catch::StartsWith("/nonexistent/pceslamd.yaml: cannot read the file (no such file)"));
}

TEST_CASE("config: quotes that close, escaped quotes, UTF-8 and one document's end marker are valid", "[daemon][config]") {
  const auto f = write_yaml("fine.yaml",
                            "# d\xc3\xa9j\xc3\xa0 vu, \xe2\x82\xac, \xf0\x9f\x9a\x97\n"
                            "map:\n  directory: 'it''s here'\n"
                            "logging:\n  level: \"info\"  # \"a comment\n"
                            "dds:\n  peers: [\"127.0.0.1\", '127.0.0.2']\n...\n");
  INFO(error_of(f));
  REQUIRE(error_of(f).empty());
  const DaemonConfig c = load_config(f, {});
  CHECK(c.map.directory == "it's here");
  const auto g = write_yaml("escaped.yaml", "map:\n  directory: \"a\\\"b\"\n");
  INFO(error_of(g));
  REQUIRE(error_of(g).empty());
  CHECK(load_config(g, {}).map.directory == "a\"b");
}

TEST_CASE("config: bad --set values name the override", "[daemon][config]") {
  CHECK_THAT(error_of({}, {"source.udp.data_port=x"}), Catch::StartsWith("--set source.udp.data_port=x: source.udp.data_port: 'x' is not a whole number"));
  CHECK_THAT(error_of({}, {"nokey=1"}), Catch::StartsWith("--set nokey=1: unknown key 'nokey'"));
  CHECK_THAT(error_of({}, {"source.type"}), Catch::Contains("expected KEY=VALUE"));
  CHECK_THAT(error_of({}, {"pipeline.deskew=fast"}), Catch::Contains("pipeline.deskew: 'fast' is not one of none|batch|continuous"));
  CHECK(error_of({}, {"pipeline.deskew=none", "sensor.model=hdl32e"}).empty());
}

TEST_CASE("config: --print-schema is a JSON Schema of every key, its type, range, choices and default", "[daemon][config]") {
  const auto schema = nlohmann::json::parse(pceslam::daemon::json_schema());
  CHECK(schema["$schema"] == "https://json-schema.org/draft/2020-12/schema");
  CHECK(schema["additionalProperties"] == false);
  const pceslam::daemon::DaemonConfig defaults;
  std::size_t seen = 0;
  for (const auto& k : pceslam::daemon::schema()) {
    INFO(k.key);
    // Down the groups: "source.udp.data_port" is properties.source.properties.udp.properties.data_port.
    const nlohmann::json* node = &schema;
    std::stringstream parts(k.key);
    for (std::string part; std::getline(parts, part, '.');) {
      REQUIRE((*node)["type"] == "object");
      REQUIRE((*node)["properties"].contains(part));
      node = &(*node)["properties"][part];
    }
    const nlohmann::json& p = *node;
    CHECK(p["description"].get<std::string>().rfind(k.description, 0) == 0);
    const std::string value = pceslam::daemon::get_key(defaults, k.key);
    switch (k.kind) {
      case pceslam::settings::Kind::real:
        CHECK(p["type"] == "number");
        CHECK(p["default"].get<double>() == Approx(std::stod(value)));
        if (p.contains("minimum")) CHECK(p["default"].get<double>() >= p["minimum"].get<double>());
        if (p.contains("maximum")) CHECK(p["default"].get<double>() <= p["maximum"].get<double>());
        break;
      case pceslam::settings::Kind::integer:
        CHECK(p["type"] == "integer");
        CHECK(std::to_string(p["default"].get<long long>()) == value);
        CHECK(p["default"].get<long long>() >= p["minimum"].get<long long>());
        break;
      case pceslam::settings::Kind::boolean: CHECK(p["default"].get<bool>() == (value == "true")); break;
      case pceslam::settings::Kind::choice:
        CHECK(std::find(p["enum"].begin(), p["enum"].end(), value) != p["enum"].end());
        CHECK(p["default"] == value);
        break;
      default: CHECK(p.contains("default")); break;
    }
    ++seen;
  }
  CHECK(seen == pceslam::daemon::schema().size());
  // What deployment tools check against it: the socket's address, the source's type, a range.
  const auto& source = schema["properties"]["source"]["properties"];
  CHECK(source["udp"]["properties"]["bind"]["format"] == "ipv4");
  CHECK(source["type"]["enum"] == nlohmann::json::array({"udp", "pcap"}));
  CHECK(source["udp"]["properties"]["data_port"]["maximum"] == 65535);
  CHECK(schema["properties"]["pipeline"]["properties"]["mapping"]["properties"]["voxel_m"]["minimum"] == 0.01);
}
