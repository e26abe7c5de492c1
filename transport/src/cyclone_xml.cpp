// The Cyclone DDS XML built from a DdsConfig (element names: Cyclone 0.10 ddsi_cfgelems.h).
#include <arpa/inet.h>

#include <sstream>
#include <string>

#include "pceslam/transport/dds.hpp"

namespace pceslam::transport {
namespace {

std::string xml_escape(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (const char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

bool is_ip_address(const std::string& s) {
  unsigned char buf[16];
  return inet_pton(AF_INET, s.c_str(), buf) == 1 || inet_pton(AF_INET6, s.c_str(), buf) == 1;
}

}  // namespace

std::string cyclone_xml(const DdsConfig& cfg) {
  std::ostringstream x;
  // id="any": the domain's id inside this process may differ from the wire domain (see
  // participant.cpp); ExternalDomainId fixes the wire domain and with it the RTPS ports.
  // No commas anywhere: Cyclone splits its configuration string at commas between sources.
  x << "<CycloneDDS xmlns=\"https://cdds.io/config\"><Domain id=\"any\">";
  x << "<General>";
  if (!cfg.network_interface.empty()) {
    const char* attr = is_ip_address(cfg.network_interface) ? "address" : "name";
    // lo has no MULTICAST flag on Linux: Cyclone then turns multicast off, picks a participant
    // index and sends discovery to the local host's ports, so "lo" alone works without peers.
    x << "<Interfaces><NetworkInterface " << attr << "=\"" << xml_escape(cfg.network_interface) << "\"/></Interfaces>";
  }
  if (!cfg.peers.empty()) x << "<AllowMulticast>false</AllowMulticast>";
  x << "</General>";
  x << "<Discovery><ExternalDomainId>" << cfg.domain_id << "</ExternalDomainId>";
  if (!cfg.peers.empty()) {
    // Unicast discovery needs predictable ports: a participant index per DDSI instance on a host,
    // and SPDP sent to every index up to MaxAutoParticipantIndex on each peer.
    x << "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>";
    x << "<Peers>";
    for (const auto& peer : cfg.peers) x << "<Peer address=\"" << xml_escape(peer) << "\"/>";
    x << "</Peers>";
  }
  x << "</Discovery>";
  x << "<SharedMemory><Enable>" << (cfg.shared_memory ? "true" : "false")
    << "</Enable><LogLevel>error</LogLevel></SharedMemory>";
  x << "</Domain></CycloneDDS>";
  return x.str();
}

}  // namespace pceslam::transport
